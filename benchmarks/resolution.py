"""Resolution invariance: the same shape detected at several vertex counts gives the same answer.

Usage: python3 benchmarks/resolution.py [--shapes wall,perforated,square,oblique]
                                        [--sizes 50000,250000,1000000] [--markdown]

Each shape of :func:`regrid.synthetic.make` is generated at every size (same
parameters, only the sampling differs) and detected with the defaults. The
first size is the reference. Per other size it prints:

- ``lattice %``, ``angle deg``, ``elements %``, ``IoU``: the measures of
  :func:`regrid.evaluation.agreement` against the reference;
- the bars: lattice within 1 %, elements within 2 %, IoU >= 0.9.

Each size runs in a fresh interpreter (its peak RSS is its own); the
numba kernels are loaded on a small mesh first.
"""

import argparse
import os
import pickle
import subprocess
import sys
import tempfile
from types import SimpleNamespace

from regrid.evaluation import agreement

LATTICE_BAR, ELEMENTS_BAR, IOU_BAR = 0.01, 0.02, 0.9


def _run_one(shape, n, out):
    """Detect `shape` at `n` vertices in this interpreter; pickle the mesh and the result to `out`."""
    from regrid import detect_regularity, synthetic

    warm = synthetic.make("square", n_vertices=4000)
    detect_regularity(warm.V, warm.F, n_landmarks=100)
    s = synthetic.make(shape, n_vertices=n)
    r = detect_regularity(s.V, s.F)
    light = SimpleNamespace(grids=[SimpleNamespace(generators=g.generators) for g in r.grids], labels=r.labels)
    with open(out, "wb") as f:
        pickle.dump((s.V, light), f)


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
                out = os.path.join(tmp, f"{shape}_{n}.pickle")
                subprocess.run([sys.executable, os.path.abspath(__file__), "--one", shape, str(n), out], check=True)
                with open(out, "rb") as f:
                    runs[n] = pickle.load(f)
            (V0, r0) = runs[sizes[0]]
            for n in sizes[1:]:
                V, r = runs[n]
                m = agreement(V0, r0, V, r)
                ok = m["lattice"] <= LATTICE_BAR and m["elements"] <= ELEMENTS_BAR and m["iou"] >= IOU_BAR
                rows.append((shape, n, len(r.grids), int(r.labels.max(initial=0)), int(r0.labels.max(initial=0)),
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
