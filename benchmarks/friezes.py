"""Frieze detection (issue 23) on the frieze families and their negatives.

Usage: python3 benchmarks/friezes.py [--seeds 0,1,2,3,4] [--n-vertices 30000] [--n-landmarks 300]

One row per true row of elements (``regrid.synthetic.FRIEZE_FAMILIES``): the kind of the grid
matched to it, the true and found element counts, the pitch error (%), node recall and precision
(a node matches within 0.35 pitch, in 3D), and the seconds of the whole detection and of its
frieze search. Negatives (``FRIEZE_NEGATIVE_FAMILIES``) print the grids found, which must be 0, and
the reason. The frieze numbers in the README come from this script.
"""

import argparse
import time

from regrid import detect_regularity, synthetic
from regrid.evaluation import score_detection


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2,3,4")
    parser.add_argument("--n-vertices", type=int, default=30_000)
    parser.add_argument("--n-landmarks", type=int, default=300)
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"{'family':22s} {'seed':>4s} {'kind':>7s} {'true':>4s} {'found':>5s} {'pitch %':>7s} {'recall':>6s} "
          f"{'prec.':>6s} {'s':>6s} {'frieze s':>8s}")
    for family in synthetic.FRIEZE_FAMILIES + synthetic.FRIEZE_NEGATIVE_FAMILIES:
        for seed in seeds:
            shape = synthetic.make_family(family, seed=seed, n_vertices=args.n_vertices)
            t0 = time.perf_counter()
            result = detect_regularity(shape.V, shape.F, n_landmarks=args.n_landmarks, seed=seed,
                                       kinds="lattice,frieze")
            seconds = time.perf_counter() - t0
            frieze_s = result.timings.get("friezes", float("nan"))
            score = score_detection(shape, result)
            if not shape.lattices:
                print(f"{family:22s} {seed:4d} {'-':>7s} {0:4d} {score['n_nodes']:5d} {'':>7s} {'':>6s} {'':>6s} "
                      f"{seconds:6.1f} {frieze_s:8.2f}  grids {score['n_grids']}: {result.reason}")
                continue
            for m in score["lattices"]:
                print(f"{family:22s} {seed:4d} {str(m['kind']):>7s} {m['n_true']:4d} {m.get('n_found', 0):5d} "
                      f"{100 * m['length_error']:7.2f} {m['recall']:6.3f} {m['precision']:6.3f} {seconds:6.1f} "
                      f"{frieze_s:8.2f}")
            if score["spurious_grids"]:
                print(f"{'':27s} spurious grids: {score['spurious_grids']}")


if __name__ == "__main__":
    main()
