"""Frieze detection on the frieze families and their negatives.

Usage: python3 benchmarks/friezes.py [--seeds 0,1,2,3,4] [--families F1,F2] [--n-vertices 30000]
[--n-landmarks 300] [--markdown]

One row per true row of elements (``regrid.synthetic.FRIEZE_FAMILIES``): the kind of the grid
matched to it, the true and found element counts, the pitch error (%), node recall and precision
(a node matches within 0.35 pitch, in 3D), and the seconds of the whole detection and of its
frieze search. Negatives (``FRIEZE_NEGATIVE_FAMILIES``) print the grids found, which must be 0, and
the reason.
"""

import argparse
import time

from _markdown import Report, add_option

from regrid import detect_regularity, synthetic
from regrid.evaluation import score_detection


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--families", default=",".join(synthetic.FRIEZE_FAMILIES + synthetic.FRIEZE_NEGATIVE_FAMILIES),
                        help="comma-separated families (default: every frieze family and negative)")
    parser.add_argument("--n-vertices", type=int, default=30_000)
    parser.add_argument("--n-landmarks", type=int, default=300)
    add_option(parser)
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    out = Report(args.markdown, f"Friezes ({args.n_vertices} vertices, {args.n_landmarks} landmarks)")
    rows = out.table(["family", "seed", "kind", "true", "found", "pitch %", "recall", "precision", "s", "frieze s",
                      "grids (negatives: reason)"])
    for family in args.families.split(","):
        for seed in seeds:
            shape = synthetic.make_family(family, seed=seed, n_vertices=args.n_vertices)
            t0 = time.perf_counter()
            result = detect_regularity(shape.V, shape.F, n_landmarks=args.n_landmarks, seed=seed,
                                       kinds="lattice,frieze")
            seconds = time.perf_counter() - t0
            frieze_s = result.timings.get("friezes", float("nan"))
            score = score_detection(shape, result)
            if not shape.lattices:
                rows.row(family, seed, "-", 0, score["n_nodes"], "", "", "", f"{seconds:.1f}", f"{frieze_s:.2f}",
                         f"{score['n_grids']}: {result.reason}")
                continue
            for m in score["lattices"]:
                rows.row(family, seed, m["kind"] or "-", m["n_true"], m.get("n_found", 0), f"{100 * m['length_error']:.2f}",
                         f"{m['recall']:.3f}", f"{m['precision']:.3f}", f"{seconds:.1f}", f"{frieze_s:.2f}",
                         f"spurious {score['spurious_grids']}" if score["spurious_grids"] else "")

if __name__ == "__main__":
    main()
