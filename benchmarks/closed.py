"""Closed and periodic surfaces against a disc of the same size, in one run.

Usage: python3 benchmarks/closed.py [--n-vertices 50000] [--seeds 0] [--runs 2] [--no-cli] [--markdown]
                                    [--shapes tube_family,capped_family,tyre_family,plain_tube,plain_capped,plain_cup]

First an untimed warm-up process and the same warm-up in this process
(``detect.warm_up_paths``: every numba kernel compiled or loaded), so the disc timed
first does not absorb the cache load. Then per seed, ``--runs`` rounds over
the shapes (a disc, ``square``, first; the closed families of
``regrid.synthetic.make_closed``; ``plain_tube``, ``plain_capped``,
``plain_cup``: the tube, capped tube and cup families' base surfaces without
any element, which must be decided "no grid"), and per shape: the topology,
how it was flattened (global or charts, and how many), the grids found, node
recall and precision, generator length error, whether the wrap equals the
truth's (up to the basis' mirror), the in-process detection time and the
wall of ``regrid detect`` as a process (what a user runs), each the least of
the rounds, with its ratio to the disc's and the issue's bar on the process
ratio: tube, capped cylinder and tyre <= 2x, a plain closed object <= 1.5x.
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _markdown import preamble, table  # noqa: E402  (sibling scripts, not a package)
from cli import warm_up, within  # noqa: E402
from detect import warm_up_paths  # noqa: E402

from regrid import detect_regularity, synthetic  # noqa: E402
from regrid.evaluation import score_detection  # noqa: E402

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHAPES = "tube_family,capped_family,tyre_family,plain_tube,plain_capped,plain_cup"
#: A plain closed object: the base surface (no element) of a closed family.
PLAIN = {"plain_tube": "tube_family", "plain_capped": "capped_family", "plain_cup": "cup_family"}
#: The issue's bars on the process wall as a multiple of the disc's.
BARS = {"square": 1.0, "tube_family": 2.0, "capped_family": 2.0, "tyre_family": 2.0,
        **{name: 1.5 for name in PLAIN}}


TITLE = "Closed and periodic surfaces against a 50K disc (in-process and `regrid detect` processes)"


def _make(name, seed, n):
    """``(V, F, shape or None)``; a plain object has no truth to score."""
    if name in PLAIN:
        shape = synthetic.make_closed(PLAIN[name], seed=seed, n_vertices=n)
        return shape.base, shape.F, None
    shape = synthetic.make_closed(name, seed=seed, n_vertices=n) if name in synthetic.CLOSED_FAMILIES \
        else synthetic.make(name, seed=seed, n_vertices=n)
    return shape.V, shape.F, shape


def _cli_seconds(V, F, tmp):
    from regrid.filters import io

    path = os.path.join(tmp, "in.ply")
    io.write_ply(path, V, F)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "regrid.filters", "detect", path, "-o", os.path.join(tmp, "out.ply"), "--quiet"],
                   check=True)
    return time.perf_counter() - t0


def _scores(shape, result):
    """recall, precision, length error %, wrap ok ("yes"/"no"/"-") of the shape's one lattice."""
    if shape is None:
        return None, None, None, "-"
    (m,) = score_detection(shape, result)["lattices"]
    truth = shape.params.get("wrap")
    wrap = result.wraps[m["grid"]] if result.detected and m["grid"] is not None else None
    wrap_ok = "-" if truth is None else (
        "yes" if wrap is not None and sorted(np.abs(wrap)) == sorted(np.abs(truth)) else "no")
    return m["recall"], m["precision"], 100 * m["length_error"], wrap_ok


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-vertices", type=int, default=50_000)
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--shapes", default=SHAPES)
    parser.add_argument("--runs", type=int, default=2, help="rounds over the shapes; times are the least")
    parser.add_argument("--no-cli", action="store_true", help="skip the process timings")
    parser.add_argument("--markdown", action="store_true", help="one markdown table headed by the command, date, "
                                                               "commit and machine")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",") if s]
    names = ["square"] + [n for n in args.shapes.split(",") if n and n != "square"]
    if args.markdown:
        print(f"## {TITLE}\n\n{preamble()}", flush=True)
    warm = (f"warm-up process (untimed): {warm_up(HERE):.1f} s; "
            f"warm-up in this process (untimed): {warm_up_paths():.1f} s")
    print(warm + ("\n" if args.markdown else ""), flush=True)
    header = ["shape", "seed", "vertices", "topology", "flattening", "grids", "recall", "precision", "len err %",
              "wrap", "detect s", "x disc", "cli s", "x disc", "bar", "within"]
    if not args.markdown:
        print(" | ".join(header), flush=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            meshes = {name: _make(name, seed, args.n_vertices) for name in names}
            seconds, cli, results = {}, {}, {}
            for _ in range(args.runs):                 # rounds: load changes hit every shape alike
                for name, (V, F, _shape) in meshes.items():
                    t0 = time.perf_counter()
                    results[name] = detect_regularity(V, F, seed=0)
                    seconds.setdefault(name, []).append(time.perf_counter() - t0)
                    cli.setdefault(name, []).append(np.nan if args.no_cli else _cli_seconds(V, F, tmp))
            d_s, d_cli = min(seconds["square"]), min(cli["square"])
            for name, (V, F, shape) in meshes.items():
                result = results[name]
                recall, precision, err, wrap_ok = _scores(shape, result)
                s, c = min(seconds[name]), min(cli[name])
                ratio = (s / d_s) if args.no_cli else (c / d_cli)
                bar = BARS.get(name)
                rows.append([name, seed, len(V), result.topology.kind if result.topology is not None else "?",
                             f"charts {len(result.charts)}" if result.charts else "global",
                             len(result.grids) if result.detected else 0, recall, precision, err, wrap_ok,
                             s, s / d_s, c, c / d_cli, "-" if bar is None else f"{bar:g}x",
                             "-" if name == "square" else within(ratio, bar)])
                if not args.markdown:
                    print(" | ".join("-" if x is None else f"{x:.2f}" if isinstance(x, float) else str(x)
                                     for x in rows[-1]), flush=True)
    if args.markdown:
        print(table(rows, header))
    print(f"\nbars on the process ratio ({'in-process: --no-cli' if args.no_cli else 'cli s / disc'}): "
          "tube, capped, tyre <= 2x; plain closed objects <= 1.5x")


if __name__ == "__main__":
    main()
