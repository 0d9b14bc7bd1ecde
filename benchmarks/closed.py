"""Closed and periodic surfaces against a disc of the same size, in one run.

Usage: python3 benchmarks/closed.py [--n-vertices 50000] [--seeds 0] [--shapes tube_family,capped_family,tyre_family]
                                    [--no-cli]

For each shape (a disc, ``square``, first, then the closed families of
``regrid.synthetic.make_closed``): the topology, how it was flattened
(global or charts, and how many), node recall and precision, generator
length error, whether the wrap equals the truth's (up to the basis' mirror),
the in-process detection time and its ratio to the disc's, and the wall
time of ``regrid detect`` as a process (what a user runs) with its ratio.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from regrid import detect_regularity, synthetic
from regrid.evaluation import score_detection


def _make(name, seed, n):
    if name in synthetic.CLOSED_FAMILIES:
        return synthetic.make_closed(name, seed=seed, n_vertices=n)
    return synthetic.make(name, seed=seed, n_vertices=n)


def _cli_seconds(shape, tmp):
    from regrid.filters import io

    path = os.path.join(tmp, "in.ply")
    io.write_ply(path, shape.V, shape.F)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "regrid.filters", "detect", path, "-o", os.path.join(tmp, "out.ply"), "--quiet"],
                   check=True)
    return time.perf_counter() - t0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-vertices", type=int, default=50_000)
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--shapes", default="tube_family,capped_family,tyre_family")
    parser.add_argument("--no-cli", action="store_true", help="skip the process timings")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s]
    names = ["square"] + [n for n in args.shapes.split(",") if n]
    header = (f"{'shape':<15}{'seed':>5}{'vertices':>9}  {'topology':<9}{'flattening':<12}{'recall':>7}"
              f"{'precis.':>8}{'len err %':>10}{'wrap':>6}{'detect s':>9}{'x disc':>7}{'cli s':>7}{'x disc':>7}")
    print(header)
    print("-" * len(header))
    disc = {}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            for name in names:
                shape = _make(name, seed, args.n_vertices)
                t0 = time.perf_counter()
                result = detect_regularity(shape.V, shape.F, seed=0)
                seconds = time.perf_counter() - t0
                cli = np.nan if args.no_cli else _cli_seconds(shape, tmp)
                if name == "square":
                    disc[seed] = (seconds, cli)
                (m,) = score_detection(shape, result)["lattices"]
                truth = shape.params.get("wrap")
                wrap = result.wraps[m["grid"]] if result.detected and m["grid"] is not None else None
                wrap_ok = "-" if truth is None else (
                    "yes" if wrap is not None and sorted(np.abs(wrap)) == sorted(np.abs(truth)) else "no")
                how = f"charts {len(result.charts)}" if result.charts else "global"
                kind = result.topology.kind if result.topology is not None else "?"
                d_s, d_cli = disc[seed]
                print(f"{name:<15}{seed:>5}{len(shape.V):>9}  {kind:<9}{how:<12}{m['recall']:>7.2f}"
                      f"{m['precision']:>8.2f}{100 * m['length_error']:>10.2f}{wrap_ok:>6}{seconds:>9.1f}"
                      f"{seconds / d_s:>7.1f}{cli:>7.1f}{cli / d_cli:>7.1f}", flush=True)


if __name__ == "__main__":
    main()
