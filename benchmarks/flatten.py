"""Benchmarks of the flattening stages; prints one table per section.

Run ``python benchmarks/flatten.py [--n-vertices 50000] [--n-sources 500] [--quick]``
(``--quick``: regrid only, skip the slow peer methods).

Sections (one function each, returning table rows, so more can be added):

- ``geodesic_rows``: 500 sources x ~50K vertices, regrid's fast marching
  (both cores and one thread) against pymeshlab's geodesic filter, the
  potpourri3d heat method and edge Dijkstra; accuracy on an irregular flat
  plate (exact: Euclidean) and the same plate rolled onto a cylinder (exact:
  unrolled distance). Numba warm-up is timed and printed separately.
  Recorded (2-core AMD EPYC VM shared with other users, load average 7-8,
  so wall times are ~2x the CPU-bound idle figure), 500 x 50K, regrid FMM:

  ======================================  ===========  ==========
  kernel                                  CPU ms/src   2-thr wall
  ======================================  ===========  ==========
  lazy binary heap, CSR arrays (before)   22.3 - 25    22 - 34 s
  4-ary decrease-key heap, packed records   7.9 - 8.3  7.6 - 11 s
  ======================================  ===========  ==========

  (same process, alternating; errors unchanged: flat mean 0.000%, max
  0.342%). At ~8 ms CPU per source both cores idle would give ~2 s.

- ``flatten_rows``: whole ``regrid.flatten`` (500 landmarks) on synthetic
  "square" at ~50K vertices (steady state, warm), its sub-stage times and
  peak memory (tracemalloc of a second run; RSS), then ~200K vertices and,
  with ``--large``, ~1M vertices, each in its own subprocess so that its
  peak RSS is its own. ``--sections flatten`` runs only this section
  (``--sections flatten --large``: about 2.5 minutes, mesh generation included).
  Recorded (same VM, load average ~2 from other users' jobs, so often one
  free core: wall ~= CPU), 500 landmarks, wall s / peak RSS:

  ========  ===============  =====================  ==========================
  vertices  before (HEAD)    after                  after: main stages (s)
  ========  ===============  =====================  ==========================
  50K       7.7 / -          2.0 - 2.3 / 0.3 GB     distances 1.1, smacof 0.3
  200K      129 / -          6.2 - 7.7 / 0.7 GB     distances 3.0, prepare 1.1
  1M        824 / 3.6 GB     33 - 40 / 2.5 GB       distances 13.5 - 19, prepare 9.8
  ========  ===============  =====================  ==========================

  Above ``n * m = 5e6`` only 64-99 anchor landmarks get full rows, the rest
  bounded fronts (``regrid.lmds.flatten`` Notes); rms %diam 0.040 / 0.040 /
  0.030 (identical to full rows at 50K). At 1M, ~5 s of ``prepare`` is the
  relief low-pass (2000 umbrella steps equivalent, a degree-~390 Chebyshev series).

Timings on a shared machine are noisy: the load average is printed.
"""

import argparse
import os
import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import Delaunay

from _markdown import Report, add_option

SEED = 20100726


# ---------------------------------------------------------------- meshes


def irregular_plate(n_vertices, *, aspect=1.25, seed=SEED):
    """Delaunay of a jittered grid with about ``n_vertices`` vertices, spacing 1.

    Returns ``(V, F, P)``, P the (n, 2) planar coordinates.
    """
    ny = int(round(np.sqrt(n_vertices / aspect)))
    nx = int(round(n_vertices / ny))
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    P = np.c_[x.ravel(), y.ravel()]
    inner = (P[:, 0] > 0) & (P[:, 0] < nx - 1) & (P[:, 1] > 0) & (P[:, 1] < ny - 1)
    P[inner] += rng.uniform(-0.35, 0.35, (int(inner.sum()), 2))
    F = Delaunay(P).simplices.astype(np.int64)
    return np.c_[P, np.zeros(len(P))], F, P


def rolled(P, *, span=1.5 * np.pi):
    """Roll planar coordinates onto a cylinder over ``span`` radians (isometry)."""
    R = np.ptp(P[:, 0]) / span
    th = (P[:, 0] - P[:, 0].min()) / R
    return np.c_[R * np.sin(th), P[:, 1], R * (1 - np.cos(th))]


def _relative_error(D, P, sources, h):
    exact = np.linalg.norm(P[sources][:, None] - P[None], axis=2)
    far = exact > 5 * h
    rel = np.abs(D[far] - exact[far]) / exact[far]
    return float(rel.mean()), float(rel.max())


# ---------------------------------------------------------------- methods
# Each returns a callable sources -> (k, n) distances, built once per mesh
# (prefactoring / solver construction is not timed as part of the sources).


def _regrid(V, F):
    from regrid.geodesics import GeodesicSolver

    solver = GeodesicSolver(V, F)
    return lambda src: solver.distances(src)


def _pymeshlab(V, F):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F))
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))

    def run(src):
        out = np.empty((len(src), len(V)))
        for i, s in enumerate(src):
            # default maxdistance cuts off at 50% of the bbox diagonal
            ms.compute_scalar_by_geodesic_distance_from_given_point_per_vertex(
                startpoint=V[s], maxdistance=pymeshlab.PureValue(10 * diag)
            )
            out[i] = ms.current_mesh().vertex_scalar_array()
        return out

    return run


def _heat(V, F):
    import potpourri3d as pp3d

    solver = pp3d.MeshHeatMethodDistanceSolver(V, F)
    return lambda src: np.stack([solver.compute_distance(int(s)) for s in src])


def _edge_dijkstra(V, F):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    E = np.unique(E, axis=0)
    L = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    A = coo_matrix((L, (E[:, 0], E[:, 1])), shape=(len(V), len(V))).tocsr()
    return lambda src: dijkstra(A, directed=False, indices=src)


def _timed(fn, src, repeats):
    """Best wall time over ``repeats`` and the process CPU time of that run."""
    best = (np.inf, np.inf)
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn(src)
        best = min(best, (time.perf_counter() - t0, time.process_time() - c0))
    return best, out


# ---------------------------------------------------------------- sections


def geodesic_rows(n_vertices=50_000, n_sources=500, *, repeats=2, quick=False):
    """Rows (method, wall s for n_sources, CPU s, ms/source, flat mean/max rel err, cylinder mean/max, note).

    ``quick`` skips the peer methods (pymeshlab, heat method, edge Dijkstra).
    """
    import numba

    from regrid import mesh as regrid_mesh

    V, F, P = irregular_plate(n_vertices)
    Vc = rolled(P)
    h = regrid_mesh.mean_edge_length(V, F)
    rng = np.random.default_rng(SEED)
    src = rng.choice(len(V), n_sources, replace=False)
    acc_src = src[:40]  # accuracy from 40 sources (the error matrix is n wide)
    notes = {}

    t0 = time.perf_counter()
    from regrid.geodesics import GeodesicSolver

    solver_flat = GeodesicSolver(V, F)
    solver_flat.distances(src[:2])
    notes["warm-up (import, numba cache load/compile, solver build, 2 sources)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    solver_cyl = GeodesicSolver(Vc, F)
    notes[f"GeodesicSolver build ({len(V)} vertices, warm)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    solver_flat.farthest_point_sampling(n_sources)
    notes[f"farthest_point_sampling({n_sources})"] = time.perf_counter() - t0

    rows = []
    threads = numba.get_num_threads()
    flat_err = _relative_error(solver_flat.distances(acc_src, out_dtype=np.float64), P, acc_src, h)
    cyl_err = _relative_error(solver_cyl.distances(acc_src, out_dtype=np.float64), P, acc_src, h)
    for n_threads in (threads, 1):
        numba.set_num_threads(n_threads)
        try:
            (sec, cpu), _ = _timed(lambda s: solver_flat.distances(s), src, repeats)
        finally:
            numba.set_num_threads(threads)
        label = f"regrid FMM ({n_threads} thread{'s' if n_threads > 1 else ''})"
        rows.append((label, sec, cpu, 1e3 * sec / n_sources, *flat_err, *cyl_err, "measured"))

    others = [
        ("pymeshlab geodesic filter", _pymeshlab, 8),
        ("potpourri3d heat (prefactored)", _heat, n_sources),
        ("edge Dijkstra (scipy)", _edge_dijkstra, n_sources),
    ]
    if quick:
        others = []
    for label, make, n_timed in others:
        try:
            run_flat = make(V, F)
            run_cyl = make(Vc, F)
        except ImportError as exc:
            rows.append((label, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, np.nan, f"skipped: {exc}"))
            continue
        (sec, cpu), _ = _timed(run_flat, src[:n_timed], 1)
        total = sec * n_sources / n_timed
        cpu = cpu * n_sources / n_timed
        note = "measured" if n_timed == n_sources else f"{n_timed} sources, x{n_sources / n_timed:g}"
        k = min(len(acc_src), n_timed)
        fe = _relative_error(run_flat(acc_src[:k]), P, acc_src[:k], h)
        ce = _relative_error(run_cyl(acc_src[:k]), P, acc_src[:k], h)
        rows.append((label, total, cpu, 1e3 * total / n_sources, *fe, *ce, note))
    return rows, notes, dict(n_vertices=len(V), n_faces=len(F), h=h, n_sources=n_sources)


def print_geodesic_table(out, rows, notes, meta):
    table = out.table(["method", "total s", "cpu s", "ms/src", "cpu ms/src", "x regrid", "flat mean", "flat max",
                       "cyl mean", "cyl max", "note"], widths=(34, 9, 8, 8, 10, 9, 10, 9, 9, 9, 8),
                      caption=f"Geodesic distances: {meta['n_sources']} sources on an irregular plate, "
                              f"{meta['n_vertices']} vertices, {meta['n_faces']} faces, h={meta['h']:.3f}; "
                              "errors relative, over pairs > 5h")
    ref = rows[0][1]
    for label, sec, cpu, ms, fm, fx, cm, cx, note in rows:
        table.row(label, f"{sec:.2f}", f"{cpu:.2f}", f"{ms:.2f}", f"{1e3 * cpu / meta['n_sources']:.2f}",
                  f"{sec / ref:.1f}", f"{100 * fm:.3f}%", f"{100 * fx:.3f}%", f"{100 * cm:.3f}%", f"{100 * cx:.3f}%",
                  note)
    for key, value in notes.items():
        out.note(f"{key}: {value:.2f} s")


# ---------------------------------------------------------------- flatten (landmark MDS)
# Owned by the lmds engineer: whole `regrid.flatten` and its sub-stages.

FLATTEN_STAGES = ("prepare", "solver", "fps", "distances", "classical", "smacof", "interpolation")


def _flatten_once(n_vertices, n_landmarks, *, trace=False):
    """Flatten synthetic "square" (sine-rolled bump sheet); returns a row dict (wall, stages, memory)."""
    import resource
    import tracemalloc

    from regrid import flatten, synthetic

    shape = synthetic.make("square", n_vertices=n_vertices)
    if trace:
        tracemalloc.start()
    load = os.getloadavg()[0]
    t0, c0 = time.perf_counter(), time.process_time()
    res = flatten(shape.V, shape.F, n_landmarks=n_landmarks)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    traced = tracemalloc.get_traced_memory()[1] / 2**20 if trace else float("nan")
    if trace:
        tracemalloc.stop()
    a = res.uv - res.uv.mean(axis=0)
    b = shape.flat - shape.flat.mean(axis=0)
    U, _, Wt = np.linalg.svd(a.T @ b)
    rms = float(np.sqrt(((a @ (U @ Wt) - b) ** 2).sum(axis=1).mean()))
    diam = float(np.linalg.norm(np.ptp(shape.flat, axis=0)))
    return dict(
        n_vertices=len(shape.V), n_landmarks=n_landmarks, wall=wall, cpu=cpu, load=load,
        n_anchors=res.info.get("n_anchors", n_landmarks),
        stages={k: res.timings.get(k, float("nan")) for k in FLATTEN_STAGES},
        traced_mib=traced, rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        rms_pct=100 * rms / diam, iterations=res.info["iterations"], distortion=res.distortion,
    )


def _warm_up():
    """Load (or compile) every numba kernel flatten uses: full rows and anchored rows."""
    from regrid import flatten, synthetic

    shape = synthetic.make("square", n_vertices=3000)
    flatten(shape.V, shape.F, n_landmarks=50)
    flatten(shape.V, shape.F, n_landmarks=50, n_anchors=20)


def _flatten_child(n_vertices, n_landmarks):
    """Run one flatten row in a fresh interpreter so its peak RSS is its own."""
    import json
    import subprocess
    import sys

    code = (
        "import json, sys; sys.path.insert(0, %r); import flatten as b; "
        "b._warm_up(); "  # numba cache load, not timed
        "print(json.dumps(b._flatten_once(%d, %d)))" % (os.path.dirname(os.path.abspath(__file__)), n_vertices, n_landmarks)
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def flatten_rows(n_vertices=50_000, n_landmarks=500, *, sizes=(200_000,)):
    """Rows: whole flatten at n_vertices (in process, warm; plus a tracemalloc run), then each of ``sizes``
    in its own subprocess."""
    t0 = time.perf_counter()
    _warm_up()
    warm = time.perf_counter() - t0
    rows = [_flatten_once(n_vertices, n_landmarks)]
    rows[0]["traced_mib"] = _flatten_once(n_vertices, n_landmarks, trace=True)["traced_mib"]
    rows[0]["note"] = "in process (RSS includes the warm-up)"
    for n in sizes:
        row = _flatten_child(n, n_landmarks)
        row["note"] = "own subprocess"
        rows.append(row)
    return rows, warm


def print_flatten_table(out, rows, warm):
    columns = (["vertices", "m", "anch", "wall s", "cpu s", "load"] + [k[:8] for k in FLATTEN_STAGES]
               + ["traced MiB", "RSS MiB", "iter", "rms %diam", "note"])
    table = out.table(columns, widths=[9, 4, 4, 7, 6, 5] + [8] * len(FLATTEN_STAGES) + [10, 8, 5, 9, 8],
                      caption=f"flatten (landmark MDS) on synthetic 'square' (sine roll + bumps); warm-up "
                              f"{warm:.2f} s (not in rows)")
    for r in rows:
        table.row(f"{r['n_vertices']:,}", r["n_landmarks"], r["n_anchors"], f"{r['wall']:.2f}", f"{r['cpu']:.1f}",
                  f"{r['load']:.2f}", *(f"{r['stages'][k]:.2f}" for k in FLATTEN_STAGES), f"{r['traced_mib']:.0f}",
                  f"{r['rss_mib']:.0f}", r["iterations"], f"{r['rms_pct']:.3f}", r["note"])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-vertices", type=int, default=50_000)
    parser.add_argument("--n-sources", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--sections", default="geodesics,flatten", help="comma-separated: geodesics, flatten")
    parser.add_argument("--large", action="store_true", help="add the 1M-vertex flatten row (minutes)")
    parser.add_argument("--quick", action="store_true", help="geodesics: regrid only, skip the slow peer methods")
    parser.add_argument("--child-sizes", default="200000",
                        help="flatten: the sizes run in their own subprocess (comma-separated; empty: none)")
    add_option(parser)
    args = parser.parse_args(argv)
    sections = args.sections.split(",")
    out = Report(args.markdown, f"Geodesics and flattening ({args.n_vertices:,} vertices, {args.n_sources} sources)",
                 argv=None if argv is None else [__file__] + list(argv))
    out.note(f"load average before: {os.getloadavg()[0]:.2f}")
    if "geodesics" in sections:
        rows, notes, meta = geodesic_rows(args.n_vertices, args.n_sources, repeats=args.repeats, quick=args.quick)
        print_geodesic_table(out, rows, notes, meta)
    if "flatten" in sections:
        sizes = [int(s) for s in args.child_sizes.split(",") if s] + ([1_000_000] if args.large else [])
        rows, warm = flatten_rows(args.n_vertices, args.n_sources, sizes=sizes)
        print_flatten_table(out, rows, warm)
    out.note(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
