"""Detection accuracy on every named synthetic shape and every shape family.

Usage: python3 benchmarks/accuracy.py [--seeds 0,1,2] [--n-vertices 50000]
                                      [--shapes NAME,...] [--families NAME,...]

For each shape and seed, one row per true lattice: generator length error
(max over the two sorted lengths, %), angle error (degrees), node recall and
precision (a node matches within 0.35 x the shortest true generator, in 3D),
lattice-cell label IoU, elements in the wrong grid, and the seconds taken.
Negative shapes (no lattice: random bumps, a plain sheet, pure normal noise of
0.7 x the elevation on it, and the irregular bonds of ``bond_family``) print
the number of grids and nodes found, which must be 0, and the reason given.
The last tables give the decision statistics of positives and negatives side
by side: the generator confidence (threshold 0.3), the validation's rule
(validated nodes need 1.75 validated lattice neighbours on average;
positives' grids show their mean), the lattice share of every grid that
validated (the share of its element's matches around it that lie on its
lattice; rule >= 0.875), and for negatives past the confidence threshold
the reason they were rejected. Every accuracy
number in the README comes from this script.
"""

import argparse
import time

import numpy as np

from regrid import detect_regularity, synthetic
from regrid.evaluation import score_detection
from regrid.validation import MIN_DEGREE, MIN_LATTICE_SHARE

#: Extra negative shapes: name -> (named shape, overrides).
EXTRA = {"plain_noise": ("plain", {"noise": 0.7})}


def _run(shape, n_landmarks):
    t0 = time.perf_counter()
    result = detect_regularity(shape.V, shape.F, n_landmarks=n_landmarks, seed=0)
    return result, time.perf_counter() - t0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--n-vertices", type=int, default=50_000)
    parser.add_argument("--n-landmarks", type=int, default=500)
    parser.add_argument("--shapes", default=",".join(synthetic.NAMES + tuple(EXTRA)))
    parser.add_argument("--families", default=",".join(synthetic.FAMILIES + synthetic.NEGATIVE_FAMILIES))
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s]
    jobs = [(n, False) for n in args.shapes.split(",") if n] + [(n, True) for n in args.families.split(",") if n]

    header = (f"{'shape':<16}{'seed':>5}{'lat':>4}{'grid':>5}{'len err %':>10}{'ang err':>8}"
              f"{'recall':>8}{'precis.':>8}{'IoU':>6}{'wrong':>6}{'nodes':>7}{'s':>6}")
    print(header)
    print("-" * len(header))
    decisions = {"positive": [], "negative": []}
    degrees, rejections = [], []
    shares = {"positive": [], "negative": []}  # lattice share of validated grids (kept or rejected)
    worst = {}
    for name, family in jobs:
        for seed in seeds:
            if family:
                shape = synthetic.make_family(name, seed=seed, n_vertices=args.n_vertices)
            else:
                base, overrides = EXTRA.get(name, (name, {}))
                shape = synthetic.make(base, seed=seed, n_vertices=args.n_vertices, **overrides)
            result, seconds = _run(shape, args.n_landmarks)
            score = score_detection(shape, result)
            conf = float(result.generators.confidence) if result.generators is not None else 0.0
            kind = "positive" if shape.lattices else "negative"
            shares[kind].extend(float(e.info["lattice_share"]) for e in result.elements + result.rejected)
            if not shape.lattices:
                decisions["negative"].append(conf)
                if conf >= 0.3:
                    rejections.append(f"{name} {seed}: confidence {conf:.2f}, {result.reason}")
                print(f"{name:<16}{seed:>5}{'-':>4}{score['n_grids']:>5}{'':>10}{'':>8}{'':>8}{'':>8}"
                      f"{'':>6}{'':>6}{score['n_nodes']:>7}{seconds:>6.1f}"
                      + ("   FALSE POSITIVE" if score["n_grids"] else f"   {result.reason[:60]}"))
                continue
            decisions["positive"].append(conf)
            degrees.extend(float(e.info.get("mean_degree", np.nan)) for e in result.elements)
            for li, m in enumerate(score["lattices"]):
                grid = "-" if m["grid"] is None else str(m["grid"])
                print(f"{name:<16}{seed:>5}{li:>4}{grid:>5}{100 * m['length_error']:>10.2f}"
                      f"{m['angle_error_deg']:>8.2f}{m['recall']:>8.2f}{m['precision']:>8.2f}{m['iou']:>6.2f}"
                      f"{m['wrong_grid']:>6}{m.get('n_found', 0):>7}{seconds:>6.1f}")
                w = worst.setdefault(name, {"length_error": 0.0, "angle_error_deg": 0.0, "recall": 1.0,
                                            "precision": 1.0, "iou": 1.0, "wrong_grid": 0})
                for k in ("length_error", "angle_error_deg", "wrong_grid"):
                    w[k] = max(w[k], m[k])
                for k in ("recall", "precision", "iou"):
                    w[k] = min(w[k], m[k])
            if score["spurious_grids"]:
                print(f"{'':<16}{'':>5}   {score['spurious_grids']} spurious grid(s)")

    print("\nworst over seeds and lattices")
    print(f"{'shape':<16}{'len err %':>10}{'ang err':>8}{'recall':>8}{'precis.':>8}{'IoU':>6}{'wrong':>6}")
    for name, w in worst.items():
        print(f"{name:<16}{100 * w['length_error']:>10.2f}{w['angle_error_deg']:>8.2f}{w['recall']:>8.2f}"
              f"{w['precision']:>8.2f}{w['iou']:>6.2f}{w['wrong_grid']:>6}")
    print("\ngenerator confidence (detection threshold 0.30)")
    for kind, values in decisions.items():
        if values:
            v = np.sort(values)
            print(f"  {kind:<9} n={len(v):<3} min {v[0]:.2f}  median {np.median(v):.2f}  max {v[-1]:.2f}  "
                  f"all: {' '.join(f'{x:.2f}' for x in v)}")
    if degrees:
        d = np.sort(np.asarray(degrees)[np.isfinite(degrees)])
        print(f"\nvalidated lattice neighbours per node, positives' grids (rule: >= {MIN_DEGREE}): n={len(d)} "
              f"min {d[0]:.2f}  median {np.median(d):.2f}  max {d[-1]:.2f}")
    print(f"\nlattice share of the grids that validated (rule: >= {MIN_LATTICE_SHARE})")
    for kind, values in shares.items():
        if values:
            v = np.sort(values)
            print(f"  {kind:<9} n={len(v):<3} min {v[0]:.2f}  median {np.median(v):.2f}  max {v[-1]:.2f}")
    if rejections:
        print("negatives past the confidence threshold, rejected by validation or the lattice share:")
        for line in rejections:
            print("  " + line)


if __name__ == "__main__":
    main()
