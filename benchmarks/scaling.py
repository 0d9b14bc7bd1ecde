"""Scaling benchmark: per-stage cost of `detect_regularity` against the vertex count.

Usage: python3 benchmarks/scaling.py [--sizes 50000,250000,1000000] [--shape square]
                                     [--sections stages,flatten,ncc] [--ncc-shapes ...] [--ncc-sizes ...]
                                     [--markdown]

Sections (each size runs in a fresh interpreter, so its peak RSS is its own;
numba kernels are loaded on a small mesh first, not timed):

- ``stages``: in-process wall time of every stage of one ``detect_regularity``
  run (500 landmarks) at each size, the generation of the synthetic shape,
  the peak RSS, and the ratios between consecutive sizes (a linear stage has
  the ratio of the sizes, 5x and 4x for the default sizes).
- ``flatten``: ``flatten`` with and without the coarse-to-fine path
  (``coarse_to_fine``), side by side: wall time and RMS of uv against the
  true flat coordinates after a rigid alignment, % of the sheet diameter.
- ``ncc``: the descriptor image of the new base-surface descriptor against
  the previous one (``n_smooth`` umbrella steps on the full mesh, the
  default step count, evaluated as the equal Chebyshev series), both
  rasterised on the same flattening and pixels: NCC over the covered
  pixels, and the detection run on each (grids, elements, generator lengths).
"""

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

from _markdown import Report, add_option

HERE = os.path.dirname(os.path.abspath(__file__))


def _warm_up():
    from regrid import detect_regularity, synthetic

    for name in ("square", "wall"):
        warm = synthetic.make(name, n_vertices=4000)
        detect_regularity(warm.V, warm.F, n_landmarks=100)
        detect_regularity(warm.V, warm.F, n_landmarks=100, flatten_options={"n_anchors": 30})
    # the clustered paths (copy + transfer) on a mesh fine enough for them
    warm = synthetic.make("square", n_vertices=30_000)
    detect_regularity(warm.V, warm.F, n_landmarks=60)


def _rms_pct(uv, flat):
    ok = np.isfinite(uv[:, 0])
    a = uv[ok] - uv[ok].mean(axis=0)
    b = flat[ok] - flat[ok].mean(axis=0)
    U, _, Wt = np.linalg.svd(a.T @ b)
    rms = float(np.sqrt(((a @ (U @ Wt) - b) ** 2).sum(axis=1).mean()))
    return 100.0 * rms / float(np.linalg.norm(np.ptp(flat, axis=0)))


def _summary(result):
    if not result:
        return {"detected": False, "reason": result.reason}
    return {"detected": True, "n_grids": len(result.grids), "elements": int(result.labels.max()),
            "lengths": [sorted(np.round(np.linalg.norm(g.generators, axis=1), 3).tolist()) for g in result.grids]}


def worker_stages(n, shape_name, n_landmarks):
    from regrid import detect_regularity, synthetic

    _warm_up()
    t = time.perf_counter()
    shape = synthetic.make(shape_name, n_vertices=n)
    generation = time.perf_counter() - t
    load = os.getloadavg()[0]
    result = detect_regularity(shape.V, shape.F, n_landmarks=n_landmarks)
    return {"n": len(shape.V), "generation": generation, "timings": result.timings,
            "rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "load": load,
            "rms_pct": _rms_pct(result.flattening.uv, shape.flat),
            "n_coarse": result.flattening.info.get("n_coarse_vertices", 0), **_summary(result)}


def worker_flatten(n, shape_name, n_landmarks):
    from regrid import flatten, synthetic

    _warm_up()
    shape = synthetic.make(shape_name, n_vertices=n)
    rows = []
    for c2f in (True, False):
        t = time.perf_counter()
        res = flatten(shape.V, shape.F, n_landmarks=n_landmarks, coarse_to_fine=c2f)
        rows.append({"coarse_to_fine": c2f, "wall": time.perf_counter() - t, "rms_pct": _rms_pct(res.uv, shape.flat),
                     "n_coarse": res.info["n_coarse_vertices"], "timings": res.timings})
    return {"n": len(shape.V), "shape": shape_name, "rows": rows}


def _ncc(a, b, mask):
    x = a[mask] - a[mask].mean()
    y = b[mask] - b[mask].mean()
    return float((x * y).sum() / np.sqrt((x * x).sum() * (y * y).sum()))


def worker_ncc(n, shape_name, n_landmarks):
    from regrid import detect_regularity, flatten, mesh, synthetic
    from regrid.descriptor import compute_descriptor, despike
    from regrid.descriptor_image import choose_pixel_size, rasterize_descriptor

    _warm_up()
    shape = synthetic.make(shape_name, n_vertices=n)
    V, F = shape.V, shape.F
    fl = flatten(V, F, n_landmarks=n_landmarks)
    t = time.perf_counter()
    new = compute_descriptor(V, F)
    t_new = time.perf_counter() - t
    t = time.perf_counter()
    steps = mesh.smoothing_steps(V, F)  # the previous default: umbrella steps on the mesh itself
    Xp = mesh.umbrella_power(V, F, steps)
    c = np.einsum("ij,ij->i", V - Xp, mesh.vertex_normals(Xp, F))
    referenced = np.zeros(len(V), bool)
    referenced[F.ravel()] = True
    c[~referenced] = 0.0
    old = despike(F, c, n_vertices=len(V))
    old[~referenced] = 0.0
    t_old = time.perf_counter() - t
    pixel = choose_pixel_size(F, fl.uv, old)
    out = {"n": len(V), "shape": shape_name, "steps_old": steps, "t_new": t_new, "t_old_chebyshev": t_old,
           "vertex_corr": float(np.corrcoef(old, new)[0, 1])}
    for scale, key in ((1.0, "ncc"), (0.5, "ncc_2x")):
        a = rasterize_descriptor(F, fl.uv, old, pixel_size=pixel * scale)
        b = rasterize_descriptor(F, fl.uv, new, pixel_size=pixel * scale)
        out[key] = _ncc(a.values, b.values, a.covered & b.covered)
    out["old"] = _summary(detect_regularity(V, F, n_landmarks=n_landmarks, flattening=fl, descriptor=old))
    out["new"] = _summary(detect_regularity(V, F, n_landmarks=n_landmarks, flattening=fl, descriptor=new))
    return out


def _child(kind, n, shape, n_landmarks):
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", kind, "--n", str(n), "--shape", shape,
           "--n-landmarks", str(n_landmarks)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.stderr.write(out.stderr)
        return {"n": n, "shape": shape, "error": out.stderr.strip().splitlines()[-1] if out.stderr else "failed"}
    return json.loads(out.stdout.strip().splitlines()[-1])


STAGE_ORDER = ("generation", "flatten.prepare", "flatten.coarsen", "flatten.solver", "flatten.fps",
               "flatten.distances", "flatten.classical", "flatten.smacof", "flatten.interpolation",
               "flatten.transfer", "flatten", "descriptor", "descriptor_image", "accumulation", "generators",
               "phase", "refinement", "validation", "labels", "total")


def section_stages(out, sizes, shape, n_landmarks):
    runs = [_child("stages", n, shape, n_landmarks) for n in sizes]
    runs = [r for r in runs if "error" not in r or out.note(f"size {r['n']}: {r['error']}")]
    if not runs:
        return
    table = out.table(["stage"] + [f"{r['n']:,}" for r in runs]
                      + [f"{b['n'] // 1000}K/{a['n'] // 1000}K" for a, b in zip(runs, runs[1:])],
                      caption=f"Per-stage wall time, '{shape}', {n_landmarks} landmarks (seconds, in process)",
                      widths=[22] + [9] * (2 * len(runs) - 1))
    blank = [""] * (len(runs) - 1)
    for stage in STAGE_ORDER:
        vals = [r["generation"] if stage == "generation" else r["timings"].get(stage) for r in runs]
        if all(v is None for v in vals):
            continue
        cells = [f"{v:.2f}" if v is not None else "-" for v in vals]
        ratios = [f"{b / a:.1f}x" if a and b and a > 0.02 else "-" for a, b in zip(vals, vals[1:])]
        name = f"**{stage}**" if stage == "total" and out.markdown else stage
        table.row(name, *cells, *ratios)
    table.row("peak RSS (MiB)", *(f"{r['rss_mib']:.0f}" for r in runs), *blank)
    table.row("total / first size", *(f"{r['timings']['total'] / runs[0]['timings']['total']:.1f}x" for r in runs),
              *blank)
    for r in runs:
        found = (f"{r['n_grids']} grid(s), {r['elements']} elements, lengths {r['lengths']}" if r["detected"]
                 else f"no grid: {r['reason']}")
        out.note(f"- {r['n']:,} vertices: {found}; flatten RMS {r['rms_pct']:.3f} % of the diameter; "
                 f"geodesic copy {r['n_coarse']:,} vertices (0 = the mesh itself); load {r['load']:.1f}")


def _rows(table, kind, cases, n_landmarks, row):
    """One child run per (size, shape) case, one table row each (or its error)."""
    for n, shape in cases:
        r = _child(kind, n, shape, n_landmarks)
        if "error" in r:
            table.row(shape, f"{n:,}", f"error: {r['error']}", *[""] * (len(table.columns) - 3))
        else:
            table.row(*row(r))


def section_flatten(out, sizes, shapes, n_landmarks):
    table = out.table(["shape", "vertices", "copy vertices", "coarse-to-fine s", "RMS % diam", "full resolution s",
                       "RMS % diam"],
                      caption=f"Flattening: coarse-to-fine vs the mesh itself ({n_landmarks} landmarks)")

    def row(r):
        a, b = r["rows"]
        return (r["shape"], f"{r['n']:,}", f"{a['n_coarse']:,}", f"{a['wall']:.2f}", f"{a['rms_pct']:.3f}",
                f"{b['wall']:.2f}", f"{b['rms_pct']:.3f}")

    _rows(table, "flatten", [(n, s) for s in shapes for n in sizes], n_landmarks, row)


def section_ncc(out, sizes, shapes, n_landmarks):
    table = out.table(["shape", "vertices", "old steps", "NCC image", "NCC 2x image", "vertex corr", "new s",
                       "old s (Chebyshev)", "old: grids / elements", "new: grids / elements"],
                      caption="Descriptor image: base_offset vs umbrella steps on the full mesh")

    def cell(s):
        return f"{s['n_grids']} / {s['elements']}" if s["detected"] else "none"

    def row(r):
        return (r["shape"], f"{r['n']:,}", r["steps_old"], f"{r['ncc']:.4f}", f"{r['ncc_2x']:.4f}",
                f"{r['vertex_corr']:.4f}", f"{r['t_new']:.2f}", f"{r['t_old_chebyshev']:.2f}", cell(r["old"]),
                cell(r["new"]))

    _rows(table, "ncc", [(n, s) for n in sizes for s in shapes], n_landmarks, row)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="50000,250000,1000000")
    p.add_argument("--shape", default="square")
    p.add_argument("--n-landmarks", type=int, default=500)
    p.add_argument("--sections", default="stages,flatten,ncc")
    p.add_argument("--flatten-shapes", default="square,wall,sphere_cap,missing")
    p.add_argument("--flatten-sizes", default="250000,1000000")
    p.add_argument("--ncc-shapes", default="square,oblique,wall,sphere_cap,missing,gaussian_noise,shot_noise,perforated")
    p.add_argument("--ncc-sizes", default="250000")
    p.add_argument("--worker", choices=("stages", "flatten", "ncc"), help=argparse.SUPPRESS)
    p.add_argument("--n", type=int, help=argparse.SUPPRESS)
    add_option(p)
    args = p.parse_args()
    if args.worker:
        fn = {"stages": worker_stages, "flatten": worker_flatten, "ncc": worker_ncc}[args.worker]
        print(json.dumps(fn(args.n, args.shape, args.n_landmarks)))
        return
    out = Report(args.markdown, f"Scaling: per-stage cost against the vertex count ('{args.shape}')")
    out.note(f"machine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; {time.strftime('%Y-%m-%d %H:%M')}")
    sections = args.sections.split(",")
    ints = lambda s: [int(x) for x in s.split(",") if x]  # noqa: E731
    if "stages" in sections:
        section_stages(out, ints(args.sizes), args.shape, args.n_landmarks)
    if "flatten" in sections:
        section_flatten(out, ints(args.flatten_sizes), args.flatten_shapes.split(","), args.n_landmarks)
    if "ncc" in sections:
        section_ncc(out, ints(args.ncc_sizes), args.ncc_shapes.split(","), args.n_landmarks)


if __name__ == "__main__":
    main()
