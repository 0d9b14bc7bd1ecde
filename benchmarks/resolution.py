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

from _markdown import Report, add_option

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
    add_option(parser)
    parser.add_argument("--one", nargs=3, metavar=("SHAPE", "N", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        _run_one(args.one[0], int(args.one[1]), args.one[2])
        return 0
    sizes = [int(x) for x in args.sizes.split(",")]
    out = Report(args.markdown, f"Resolution invariance (reference: {sizes[0]:,} vertices)")
    table = out.table(["shape", "vertices", "grids", "elements", f"at {sizes[0]}", "lattice %", "angle deg",
                       "elements %", "IoU", "bars met"])
    met = True
    with tempfile.TemporaryDirectory() as tmp:
        for shape in args.shapes.split(","):
            runs = {}
            for n in sizes:
                path = os.path.join(tmp, f"{shape}_{n}.pickle")
                subprocess.run([sys.executable, os.path.abspath(__file__), "--one", shape, str(n), path], check=True)
                with open(path, "rb") as f:
                    runs[n] = pickle.load(f)
            V0, r0 = runs[sizes[0]]
            for n in sizes[1:]:
                V, r = runs[n]
                m = agreement(V0, r0, V, r)
                ok = m["lattice"] <= LATTICE_BAR and m["elements"] <= ELEMENTS_BAR and m["iou"] >= IOU_BAR
                met &= ok
                table.row(shape, n, len(r.grids), int(r.labels.max(initial=0)), int(r0.labels.max(initial=0)),
                          f"{100 * m['lattice']:.2f}", f"{m['angle']:.2f}", f"{100 * m['elements']:.1f}",
                          f"{m['iou']:.3f}", "yes" if ok else "NO")
    out.note(f"bars: lattice within {LATTICE_BAR:.0%}, elements within {ELEMENTS_BAR:.0%}, IoU >= {IOU_BAR}")
    return 0 if met else 1


if __name__ == "__main__":
    sys.exit(main())
