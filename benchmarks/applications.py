"""Benchmark of the section-4 applications: measured errors and times next to their bars.

Run: ``python benchmarks/applications.py [--quick] [--markdown]``. Prints one table row per
application. Uses pymeshlab for the baseline hole fill (benchmarks may; regrid/
does not). Timings are wall-clock on a shared machine: noisy.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _markdown import Report, add_option  # noqa: E402
from regrid import detect_regularity, synthetic  # noqa: E402
from regrid.applications.correspondence import lattice_symmetries, structural_correspondence  # noqa: E402
from regrid.errors import NoGridError  # noqa: E402
from regrid.applications.decomposition import decompose  # noqa: E402
from regrid.applications.elements import stamp_element  # noqa: E402
from regrid.applications.sampling import point_to_surface_distance, sample_surface  # noqa: E402
from regrid.applications.detail_substitution import regularize_detail, substitute_detail  # noqa: E402
from regrid.applications.scan_completion import complete_scan  # noqa: E402
from regrid.applications.super_resolution import super_resolve  # noqa: E402
from regrid.filters.applications import close_holes  # noqa: E402  (MeshLab's fill: the filter's implementation)
from tests.regrid._app_helpers import cut_holes, gram, rms_to, true_heights, truth_frame  # noqa: E402

ROWS = []
TABLE = []          # the output table, set by main()


def row(name, measured, bar, seconds):
    ROWS.append((name, measured, bar, seconds))
    TABLE[0].row(name, measured, bar, f"{seconds:.1f}")


def substitution(seed, n):
    s = synthetic.stamped_sheet(n_vertices=n, seed=seed)
    r0 = detect_regularity(s.V, s.F, n_landmarks=200, seed=seed)
    t = time.perf_counter()
    out = substitute_detail(s.V, s.F, r0, stamp_element("dimple", r0.grids[0].generators, height=s.elevation))
    dt = time.perf_counter() - t
    r1 = detect_regularity(out.V, s.F, n_landmarks=200, seed=seed)
    g0, g1 = gram(r0.grids[0].generators), gram(r1.grids[0].generators)
    rel = float(np.max(np.abs(np.sqrt(g1[:2]) - np.sqrt(g0[:2])) / np.sqrt(g0[:2])))
    amp = decompose(out.V, s.F, r1).element.amplitude
    row(f"substitute bumps->dimples (seed {seed}, {n // 1000}K)", f"gen. length diff {100 * rel:.2f}%, element {amp:+.2f}",
        "<1%, element sign flipped", dt)


def regularize(seed, n):
    s = synthetic.stamped_sheet(n_vertices=n, seed=seed, element_heights=(0.7, 1.3))
    r = detect_regularity(s.V, s.F, n_landmarks=200, seed=seed)
    t = time.perf_counter()
    out = regularize_detail(s.V, s.F, r)
    dt = time.perf_counter() - t
    h0, h1 = true_heights(s, s.V), true_heights(s, out.V)
    xyz = r.node_xyz[0][r.elements[0].validated]
    kept = np.min(np.linalg.norm(s.nodes_xyz[:, None] - xyz[None], axis=2), axis=1) < 3.5
    d0 = np.abs(h0 / np.median(h0) - 1).max()
    d1 = np.abs(h1[kept] / np.median(h1[kept]) - 1)
    dec1 = decompose(out.V, s.F, r)
    move = np.abs(np.einsum("ij,ij->i", dec1.base - out.decomposition.base, out.decomposition.normals)).max()
    row(f"regularize (seed {seed}, {n // 1000}K)",
        f"var {100 * d0:.0f}% -> max {100 * d1.max():.1f}% rms {100 * np.sqrt(np.mean(d1**2)):.1f}%, base {100 * move / s.elevation:.2f}%",
        "var <5%, base <2% elev", dt)


def completion(seed, n, refine_in_pymeshlab):
    intact = synthetic.stamped_sheet(n_vertices=n, seed=seed)
    V, F, _ = cut_holes(intact, seed=seed)
    V2, F2, filled, new_faces = close_holes(V, F, edge_length=intact.edge_length if refine_in_pymeshlab else None)
    r = detect_regularity(V2, F2, n_landmarks=200, seed=seed) if refine_in_pymeshlab else detect_regularity(V, F, n_landmarks=200, seed=seed)
    t = time.perf_counter()
    healed = complete_scan(V2, F2, filled, r)
    dt = time.perf_counter() - t
    a = rms_to(intact, V2, F2, new_faces)
    b = rms_to(intact, healed.V, healed.F, healed.filled_per_vertex[healed.F].all(axis=1))
    kind = "refined fill, detect filled" if refine_in_pymeshlab else "coarse fill, detect holey"
    row(f"complete 20% holes ({kind}, s{seed})", f"RMS {b / intact.elevation:.3f} vs pymeshlab {a / intact.elevation:.3f} ({a / b:.1f}x)",
        "<=0.20 elev and >=3x lower", dt)


def correspondence(seed, n):
    a = synthetic.stamped_sheet(n_vertices=n, seed=seed, stamp="bump", bend="sine_roll")
    b = synthetic.stamped_sheet(n_vertices=n, seed=seed + 10, stamp="dimple", bend="cone")
    ra = detect_regularity(a.V, a.F, n_landmarks=200, seed=seed)
    rb = detect_regularity(b.V, b.F, n_landmarks=200, seed=seed)
    t = time.perf_counter()
    c = structural_correspondence(a.V, a.F, ra, b.V, b.F, rb)
    dt = time.perf_counter() - t
    ij = lambda s, p: np.round((p - s.nodes_flat[0]) @ np.linalg.inv(s.generators)).astype(int)
    src, dst = ij(a, a.flat[ra.node_vertex[0]]), ij(b, b.flat[rb.node_vertex[0]])
    va = ra.elements[0].validated
    has = va & (c.node_map >= 0)
    best = max(np.unique(dst[c.node_map[has]] - src[has] @ P, axis=0, return_counts=True)[1].max()
               for P in lattice_symmetries(a.generators))
    v = c.valid
    X = np.c_[a.flat[v], np.ones(v.sum())]
    coef, *_ = np.linalg.lstsq(X, b.flat[c.corr[v]], rcond=None)
    err = np.sqrt(np.mean(np.sum((X @ coef - b.flat[c.corr[v]]) ** 2, axis=1))) / 10.0
    row(f"correspondence roll/bumps->cone/dimples s{seed}", f"nodes {100 * best / va.sum():.0f}%, dense RMS {err:.3f} spacing",
        ">=95% nodes, <=0.1 spacing", dt)


def super_resolution(seed, n_fine, n_coarse, detected):
    fine = synthetic.stamped_sheet(n_vertices=n_fine, seed=seed, stamp="square")
    coarse = synthetic.stamped_sheet(n_vertices=n_coarse, seed=seed + 1, stamp="square")
    if detected:
        patch = synthetic.stamped_sheet(size=(50.0, 50.0), n_vertices=10_000, seed=seed + 2, stamp="square", bend="flat")
        element = decompose(patch.V, patch.F, detect_regularity(patch.V, patch.F, n_landmarks=150), pool_cells=True).element
        structure = detect_regularity(coarse.V, coarse.F, n_landmarks=150, seed=seed + 1)
    else:
        element = decompose(fine.V, fine.F, truth_frame(fine)).element
        structure = truth_frame(coarse)
    t = time.perf_counter()
    out = super_resolve(coarse.V, coarse.F, structure, element, n_subdivisions=2)
    dt = time.perf_counter() - t
    rms = lambda V, F: np.sqrt(np.mean(point_to_surface_distance(sample_surface(V, F, 50_000), fine.V, fine.F) ** 2))
    a, b = rms(coarse.V, coarse.F), rms(out.V, out.F)
    kind = "detected grids" if detected else "true grids"
    row(f"super-res {n_coarse // 1000}K->{len(out.V) // 1000}K vs {n_fine // 1000}K ({kind})",
        f"RMS {b:.4f} vs coarse {a:.4f} ({a / b:.1f}x)", ">=2x lower", dt)


def main():
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--quick", action="store_true", help="one seed, smaller meshes")
    add_option(p)
    args = p.parse_args()
    seeds = (0,) if args.quick else (0, 1, 2)
    n = 8_000 if args.quick else 15_000
    out = Report(args.markdown, "Applications (paper section 4)" + (" (--quick: one seed, smaller meshes)"
                                                                     if args.quick else ""))
    TABLE[:] = [out.table(["application", "measured", "bar", "time s"], widths=(44, 44, 34, 7))]
    for s in seeds:
        substitution(s, n)
    for s in seeds:
        regularize(s + 3, 15_000)
    for s in seeds:
        completion(s, 12_000, True)
    completion(0, 12_000, False)
    for s in seeds:
        correspondence(s, n)
    super_resolution(5, 200_000 if not args.quick else 40_000, 10_000 if not args.quick else 5_000, detected=False)
    try:
        super_resolution(5, 200_000 if not args.quick else 40_000, 12_000, detected=True)
    except NoGridError as exc:
        row("super-res (detected grids)", f"no grid: {exc}"[:44], ">=2x lower", 0.0)


if __name__ == "__main__":
    main()
