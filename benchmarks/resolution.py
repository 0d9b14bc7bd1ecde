"""Resolution invariance: the same shape detected at several vertex counts gives the same answer.

Usage: python3 benchmarks/resolution.py [--shapes wall,perforated,square,oblique]
                                        [--sizes 50000,250000,1000000] [--markdown]

Each shape of :func:`regrid.synthetic.make` is generated at every size (same
parameters, only the sampling differs) and detected with the defaults. The
first size is the reference. Per other size it prints:

- ``lattice %`` and ``angle deg``: :func:`regrid.lattice.lattice_errors` of
  each grid against the reference grid it matches (the worst over grids);
- ``elements %``: relative difference of the element count;
- ``IoU``: intersection over union of the structured vertices (label > 0),
  each vertex of the finer mesh taking the label of its nearest reference
  vertex;
- the bars: lattice within 1 %, elements within 2 %, IoU >= 0.9.

Each size runs in a fresh interpreter (its peak RSS is its own); the
numba kernels are loaded on a small mesh first.
"""

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

LATTICE_BAR, ELEMENTS_BAR, IOU_BAR = 0.01, 0.02, 0.9


def _run_one(shape, n, out):
    """Detect `shape` at `n` vertices in this interpreter; save V, labels and the grids to `out` (.npz)."""
    from regrid import detect_regularity, synthetic

    warm = synthetic.make("square", n_vertices=4000)
    detect_regularity(warm.V, warm.F, n_landmarks=100)
    s = synthetic.make(shape, n_vertices=n)
    r = detect_regularity(s.V, s.F)
    gens = np.array([g.generators for g in r.grids]) if r.grids else np.zeros((0, 2, 2))
    np.savez(out, V=s.V, labels=r.labels, generators=gens, elements=int(r.labels.max()),
             reason=str(r.reason))


def compare(ref, other):
    """Measures of `other` (a dict of arrays, as saved by :func:`_run_one`) against `ref`."""
    from scipy.spatial import cKDTree

    from regrid.lattice import lattice_errors

    length, angle = 0.0, 0.0
    for g in other["generators"]:
        errs = [lattice_errors(g, h) for h in ref["generators"]]
        if not errs:
            return {"lattice": np.inf, "angle": np.inf, "elements": np.inf, "iou": 0.0}
        e = min(errs)
        length, angle = max(length, e[0]), max(angle, e[1])
    if len(other["generators"]) != len(ref["generators"]):
        length = angle = np.inf
    n_ref, n_other = int(ref["elements"]), int(other["elements"])
    elements = abs(n_other - n_ref) / max(n_ref, 1)
    nearest = cKDTree(ref["V"]).query(other["V"])[1]
    a = ref["labels"][nearest] > 0
    b = other["labels"] > 0
    union = np.count_nonzero(a | b)
    iou = np.count_nonzero(a & b) / union if union else 1.0
    return {"lattice": float(length), "angle": float(angle), "elements": float(elements), "iou": float(iou)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shapes", default="wall,perforated,square,oblique")
    parser.add_argument("--sizes", default="50000,250000,1000000")
    parser.add_argument("--markdown", action="store_true", help="Print the table as markdown.")
    parser.add_argument("--one", nargs=3, metavar=("SHAPE", "N", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        _run_one(args.one[0], int(args.one[1]), args.one[2])
        return 0
    sizes = [int(x) for x in args.sizes.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for shape in args.shapes.split(","):
            runs = {}
            for n in sizes:
                out = os.path.join(tmp, f"{shape}_{n}.npz")
                subprocess.run([sys.executable, os.path.abspath(__file__), "--one", shape, str(n), out], check=True)
                runs[n] = dict(np.load(out))
            ref = runs[sizes[0]]
            for n in sizes[1:]:
                m = compare(ref, runs[n])
                ok = m["lattice"] <= LATTICE_BAR and m["elements"] <= ELEMENTS_BAR and m["iou"] >= IOU_BAR
                rows.append((shape, n, len(runs[n]["generators"]), int(runs[n]["elements"]), int(ref["elements"]),
                             100 * m["lattice"], m["angle"], 100 * m["elements"], m["iou"], "yes" if ok else "NO"))
    header = ("shape", "vertices", "grids", "elements", f"at {sizes[0]}", "lattice %", "angle deg",
              "elements %", "IoU", "bars met")
    fmt = ["{}", "{}", "{}", "{}", "{}", "{:.2f}", "{:.2f}", "{:.1f}", "{:.3f}", "{}"]
    cells = [[f.format(v) for f, v in zip(fmt, row)] for row in rows]
    if args.markdown:
        print(f"`python3 benchmarks/resolution.py --shapes {args.shapes} --sizes {args.sizes}`\n")
        print("| " + " | ".join(header) + " |")
        print("|" + "---|" * len(header))
        for c in cells:
            print("| " + " | ".join(c) + " |")
    else:
        widths = [max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(header)]
        print("  ".join(h.rjust(w) for h, w in zip(header, widths)))
        for c in cells:
            print("  ".join(v.rjust(w) for v, w in zip(c, widths)))
    print(f"bars: lattice within {LATTICE_BAR:.0%}, elements within {ELEMENTS_BAR:.0%}, IoU >= {IOU_BAR}")
    return 0 if all(r[-1] == "yes" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
