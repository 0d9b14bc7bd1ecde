"""Near-regular lattices: one grid per pattern, its lattice and its drift.

Runs :func:`regrid.detect_regularity` with its defaults on draws of the
near-regular families of :mod:`regrid.synthetic` and prints, per draw, the
grids found, recall, precision, the error of the median lattice, the true
drift and the detected drift's error (in the truth's basis; the larger
generator's ``length`` and ``angle_deg``) and the time in process.

    python3 benchmarks/nearregular.py --seeds 10,11,12,13,14 [--markdown]
"""

import argparse
import time

import numpy as np

from _markdown import Report, add_option
from regrid import detect_regularity, synthetic
from regrid.evaluation import score_detection


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--families", default=",".join(synthetic.NEARREGULAR_FAMILIES))
    ap.add_argument("--seeds", default="10,11,12,13,14")
    ap.add_argument("--vertices", type=int, default=50_000)
    add_option(ap)
    args = ap.parse_args(argv)
    out = Report(args.markdown, f"Near-regular lattices ({args.vertices:,} vertices, detection defaults)",
                 argv=None if argv is None else [__file__] + list(argv))
    table = out.table(["family", "seed", "nodes", "grids", "recall", "precision", "lattice", "angle", "drift (true)",
                       "drift error", "s"])
    for fam in args.families.split(","):
        for seed in map(int, args.seeds.split(",")):
            shape = synthetic.make_family(fam, seed=seed, n_vertices=args.vertices)
            t = time.perf_counter()
            result = detect_regularity(shape.V, shape.F)
            dt = time.perf_counter() - t
            m = score_detection(shape, result)
            lat = m["lattices"][0]
            truth = shape.lattices[0].drift
            error = lat["drift_error"]  # in the truth's basis
            error = None if not error else {"length": [error["length"]], "angle_deg": error["angle_deg"]}
            fmt = lambda d: ("-" if not d else  # noqa: E731
                             f"{100 * max(d['length']):.1f} % / {d['angle_deg']:.1f} deg")
            table.row(fam, seed, len(shape.lattices[0].nodes_flat), m["n_grids"], f"{lat['recall']:.3f}",
                      f"{lat['precision']:.3f}", f"{100 * lat['length_error']:.2f} %", f"{lat['angle_error_deg']:.2f}",
                      fmt(truth), fmt(error), f"{dt:.1f}")


if __name__ == "__main__":
    main()
