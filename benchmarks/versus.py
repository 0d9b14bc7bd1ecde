"""Detection time of this checkout against another one (e.g. the previous main), in one run.

Usage:
    git worktree add /tmp/old <commit>
    python3 benchmarks/versus.py /tmp/old [--shapes square,oblique,wall] [--n-vertices 50000] [--repeats 3]
                                          [--files '../shared/scans/*.obj'] [--markdown]

Two tables. In process: each (checkout, shape) pair runs in its own process
with that checkout's ``regrid`` first on ``sys.path``; after a warm-up
detection (numba cache loads), ``detect_regularity`` is timed `--repeats`
times and the median is printed, with the grids found, and the median of its
grid search (the stages from the accumulation image to the labels, from the
result's timings). As users run it:
``regrid detect SHAPE.ply -o OUT.ply`` as a fresh process per call (each
checkout's own CLI, on the same PLY written once), wall time, median of
`--repeats` after one untimed run. The runs of the two checkouts alternate,
so load changes on the machine hit both alike. With `--files` (a glob of
mesh files, e.g. the real scans) a third table times each file the same way
and says whether the two checkouts wrote the same labelled PLY, byte for
byte; `--shapes ""` leaves the synthetic shapes out.
"""

import argparse
import filecmp
import glob
import json
import os
import subprocess
import sys
import tempfile
import time

from _markdown import Report, add_option

CHILD = r"""
import json, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from regrid import detect_regularity, synthetic
name, n, repeats = sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
# the stages after the descriptor image: the grid search, from accumulation to labels
SEARCH = ("accumulation", "generators", "phase", "refinement", "validation", "labels")
warm = synthetic.make(name, n_vertices=4000)
detect_regularity(warm.V, warm.F, n_landmarks=100)
shape = synthetic.make(name, n_vertices=n)
times, searches = [], []
for _ in range(repeats):
    t0 = time.perf_counter()
    r = detect_regularity(shape.V, shape.F, n_landmarks=500)
    times.append(time.perf_counter() - t0)
    searches.append(sum(v for k, v in r.timings.items() if k in SEARCH))
print(json.dumps({"times": times, "search": searches, "grids": len(r.grids) if r.detected else 0,
                  "elements": int(sum(e.validated.sum() for e in r.elements)) if r.detected else 0,
                  "labels": int(np.unique(r.labels).size)}))
"""


# Runs one checkout's CLI: its `regrid` package from ROOT and its `filters/`
# directory as `regrid.filters` (how pyproject.toml installs it).
CLI = r"""
import importlib.util, sys
root = sys.argv[1]
sys.path.insert(0, root)
import regrid
spec = importlib.util.spec_from_file_location("regrid.filters", root + "/filters/__init__.py",
                                              submodule_search_locations=[root + "/filters"])
module = importlib.util.module_from_spec(spec)
sys.modules["regrid.filters"] = module
spec.loader.exec_module(module)
from regrid.filters import cli
# the console script's entry (checkouts before it have only main)
sys.exit(getattr(cli, "console", cli.main)(sys.argv[2:]))
"""


def cli_argv(root, *args):
    """The command line that runs ``regrid ARGS`` with the checkout at ``root``."""
    return [sys.executable, "-c", CLI, os.fspath(root), *map(str, args)]


def _cli_wall(root, ply, out, repeats):
    times = []
    for k in range(repeats + 1):
        t0 = time.perf_counter()
        subprocess.run(cli_argv(root, "detect", ply, "-o", out, "--quiet"), check=True,
                       capture_output=True, env=dict(os.environ, PYTHONWARNINGS="ignore"))
        if k:  # the first run loads caches
            times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


def _run(root, name, n, repeats):
    out = subprocess.run([sys.executable, "-c", CHILD, root, name, str(n), str(repeats)], check=True,
                         capture_output=True, text=True, env=dict(os.environ, PYTHONWARNINGS="ignore"))
    return json.loads(out.stdout.strip().splitlines()[-1])


def _median(values):
    return sorted(values)[len(values) // 2]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("other", help="root of the other checkout (holds its regrid/ package)")
    parser.add_argument("--shapes", default="square,oblique,wall")
    parser.add_argument("--n-vertices", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--files", default="", help="glob of mesh files also timed as processes")
    add_option(parser)
    args = parser.parse_args()
    shapes = [name for name in args.shapes.split(",") if name]
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = Report(args.markdown, f"This checkout against {args.other} ({args.n_vertices:,} vertices)")
    if shapes:
        table = out.table(["shape", "this s", "other s", "ratio", "search", "other", "ratio", "grids/elements this",
                           "other"], widths=(12, 7, 7, 6, 7, 7, 6, 8, 8),
                          caption="In process: detect_regularity total, and its grid search (accumulation to labels)")
        for name in shapes:
            a = _run(here, name, args.n_vertices, args.repeats)
            b = _run(os.path.abspath(args.other), name, args.n_vertices, args.repeats)
            ta, tb = _median(a["times"]), _median(b["times"])
            sa, sb = _median(a["search"]), _median(b["search"])
            table.row(name, f"{ta:.2f}", f"{tb:.2f}", f"{ta / tb:.2f}", f"{sa:.2f}", f"{sb:.2f}", f"{sa / sb:.2f}",
                      f"{a['grids']}/{a['elements']}", f"{b['grids']}/{b['elements']}")
        table = out.table(["shape", "this s", "other s", "ratio"], widths=(12, 7, 7, 6),
                          caption=f"`regrid detect` as a process (wall, median of {args.repeats})")
        with tempfile.TemporaryDirectory() as tmp:
            for name in shapes:
                ply = os.path.join(tmp, f"{name}.ply")
                subprocess.run(cli_argv(here, "synth", name, "-o", ply, "--n-vertices", args.n_vertices, "--quiet"),
                               check=True, capture_output=True)
                ta = _cli_wall(here, ply, os.path.join(tmp, "a.ply"), args.repeats)
                tb = _cli_wall(os.path.abspath(args.other), ply, os.path.join(tmp, "b.ply"), args.repeats)
                table.row(name, f"{ta:.2f}", f"{tb:.2f}", f"{ta / tb:.2f}")
    files = sorted(glob.glob(args.files)) if args.files else []
    if files:
        table = out.table(["file", "this s", "other s", "ratio", "same PLY"], widths=(16, 7, 7, 6, 8),
                          caption=f"`regrid detect FILE` as a process (wall, median of {args.repeats})")
        with tempfile.TemporaryDirectory() as tmp:
            a, b = os.path.join(tmp, "a.ply"), os.path.join(tmp, "b.ply")
            for path in files:
                ta = _cli_wall(here, path, a, args.repeats)
                tb = _cli_wall(os.path.abspath(args.other), path, b, args.repeats)
                same = "yes" if filecmp.cmp(a, b, shallow=False) else "NO"
                table.row(os.path.basename(path), f"{ta:.2f}", f"{tb:.2f}", f"{ta / tb:.2f}", same)


if __name__ == "__main__":
    main()
