"""End-to-end detection benchmark: per-stage wall time of `regrid detect`.

Usage: python3 benchmarks/detect.py [--shapes square,oblique,wall,sphere_cap] [--n-vertices 50000] [--markdown]

Prints one table row per shape (total, flatten, descriptor, the 2D stages,
the paper's Matlab total from its Table 1, 2 GHz Core Duo, and what was
found) and one per shape and stage. numba compilation is warmed up on a
small mesh first and reported separately, so the rows are steady state.
"""

import argparse
import resource
import time

import numpy as np

from _markdown import Report, add_option
from regrid import detect_regularity, synthetic

# Table 1 of the paper (seconds), for the closest shapes.
PAPER = {
    "square": {"FMM + MDS": 5, "interpolation": 11, "descriptor": 3, "accumulation": 23,
               "correlation": 31, "refinement": 13, "total": 86},
    "oblique": {"FMM + MDS": 5, "interpolation": 10, "descriptor": 4, "accumulation": 34,
                "correlation": 41, "refinement": 16, "total": 110},
    "wall": {"FMM + MDS": 6, "interpolation": 12, "descriptor": 4, "accumulation": 17,
             "correlation": 28, "refinement": 12, "total": 79},
    "sphere_cap": {"FMM + MDS": 4, "interpolation": 5, "descriptor": 4, "accumulation": 54,
                   "correlation": 59, "refinement": 18, "total": 144},
}
TWO_D = ("descriptor_image", "accumulation", "generators", "phase", "refinement", "validation", "labels")


def warm_up():
    """Load every numba kernel: full and anchored distance rows (large meshes), with and without
    holes (closed loops, boundary-constrained pairs). Returns the seconds it took."""
    t0 = time.perf_counter()
    for name in ("square", "wall"):
        warm = synthetic.make(name, n_vertices=4000)
        detect_regularity(warm.V, warm.F, n_landmarks=100)
        detect_regularity(warm.V, warm.F, n_landmarks=100, flatten_options={"n_anchors": 30})
    return time.perf_counter() - t0


def warm_up_paths():
    """:func:`warm_up`, then the kernels of the other paths: the clustered ones (copy + transfer, on a
    mesh fine enough for them), and charts and wraps on a closed surface. Returns the seconds it took."""
    t0 = time.perf_counter()
    warm_up()
    shape = synthetic.make("square", n_vertices=30_000)
    detect_regularity(shape.V, shape.F, n_landmarks=60)
    if hasattr(synthetic, "make_closed"):               # an older checkout's regrid may have none
        shape = synthetic.make_closed("capped_family", seed=0, n_vertices=6000)
        detect_regularity(shape.V, shape.F, n_landmarks=100)
    return time.perf_counter() - t0


def stage_groups(timings):
    """``{"flatten", "descriptor", "2D stages", "total"}`` seconds from ``result.timings``."""
    return {"flatten": timings.get("flatten", 0.0), "descriptor": timings.get("descriptor", 0.0),
            "2D stages": sum(timings.get(s, 0.0) for s in TWO_D), "total": timings["total"]}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", default="square,oblique,wall,sphere_cap")
    parser.add_argument("--n-vertices", type=int, default=50_000)
    parser.add_argument("--n-landmarks", type=int, default=500)
    add_option(parser)
    args = parser.parse_args(argv)

    out = Report(args.markdown, f"Detection: end to end in one process ({args.n_landmarks} landmarks)",
                 argv=None if argv is None else [__file__] + list(argv))
    out.note(f"warm-up (numba compile or cache load, not in the rows): {warm_up():.2f} s")
    results = []
    totals = out.table(["shape", "vertices", "total s", "flatten s", "descriptor s", "2D stages s", "paper (Matlab)",
                        "found", "truth"], caption="Totals (the descriptor runs beside the flattening)")
    for name in args.shapes.split(","):
        shape = synthetic.make(name, n_vertices=args.n_vertices)
        result = detect_regularity(shape.V, shape.F, n_landmarks=args.n_landmarks)
        results.append((name, len(shape.V), result.timings))
        g = stage_groups(result.timings)
        paper = PAPER.get(name, {}).get("total")
        found = (f"grid {np.round(result.grids[0].generators, 2).tolist()}, {int(result.labels.max())} elements"
                 if result else f"no grid: {result.reason}")
        truth = "-" if shape.generators is None else str(np.round(shape.generators, 2).tolist())
        totals.row(name, f"{len(shape.V):,}", f"{g['total']:.2f}", f"{g['flatten']:.2f}", f"{g['descriptor']:.2f}",
                   f"{g['2D stages']:.2f}", f"{paper} s ({paper / g['total']:.0f}x)" if paper else "-", found, truth)
    stages = out.table(["shape", "stage", "s"], caption="Every stage (seconds)")
    for name, _, t in results:
        for stage, seconds in t.items():
            stages.row(name, stage, f"{seconds:.3f}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out.note(f"peak RSS of the process: {peak:.0f} MiB")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
