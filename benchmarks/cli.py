"""`regrid detect` and `regrid batch` as users run them: separate processes, cold and warm, peak RSS.

Usage:
    python3 benchmarks/cli.py [--sizes 50000,250000,1000000,2000000] [--timeout 900]
                              [--old /tmp/old] [--shapes square,oblique,...] [--shape-runs 2]
                              [--no-shapes] [--batch-files 20] [--markdown]

Before anything is timed, one untimed warm-up process per checkout
(``WARM_UP``: every numba kernel compiled or loaded into the checkout's cache,
pymeshlab's libraries read once) -- unless the cold runs of 1. do that.

1. Per size (the "square" shape, written once as a binary PLY): ``regrid
   detect IN.ply -o OUT.ply --report R.json`` as a fresh process. *cold* is
   the first run after numba's cache of the checkout (``regrid/**/__pycache__/
   *.nbi, *.nbc``) was removed: compilation included; the cache as it was is
   put back at the end (also on SIGTERM or Ctrl-C). *warm* is the median of
   ``--repeats`` later runs (default 3 up to 250K vertices, 1 above), the
   checkouts alternating run by run. *total* is the pipeline total the
   run reports, *overhead* = warm wall - total (being a process: imports,
   reading, numba cache loads, writing). *steady* is ``detect_regularity``
   in a process that detected before (``benchmarks/detect.py``'s warm-up),
   with its stage groups. Peak RSS of each child comes from ``os.wait4``.
2. Every named shape (``--shapes``, default all of ``synthetic.NAMES``) at
   ``--shape-vertices`` (50K) through each checkout's ``regrid detect`` (same
   PLY), after a warm-up process: the least wall of ``--shape-runs`` runs,
   interleaved (every shape and checkout once, then again), its ratio to the
   square's least wall in the same checkout beside the issue's bar (1.5x),
   and with ``--old`` the old checkout's and whether the labels are identical.
3. ``regrid batch`` on ``--batch-files`` generated files (square, seeds
   0..N-1), ``--jobs 1`` and ``--jobs 2``: files per minute and the
   amortised wall per file against the steady in-process total.

``--markdown`` heads the tables with the command, date, commit and machine.
A run longer than ``--timeout`` seconds is killed and printed as "timeout".
Each checkout runs its own code (``versus.cli_argv``: its ``regrid`` package
first on ``sys.path``, its ``filters/`` as ``regrid.filters``); runs of the
two checkouts alternate, so load changes hit both alike.
"""

import argparse
import glob
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _markdown import preamble, table  # noqa: E402  (sibling scripts, not a package)
from versus import cli_argv  # noqa: E402

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BENCH = os.path.dirname(os.path.abspath(__file__))
SIZES = (50_000, 250_000, 1_000_000, 2_000_000)

# detect_regularity after benchmarks/detect.py's warm-up, with the checkout ROOT's regrid.
STEADY = r"""
import json, sys
sys.path[:0] = [sys.argv[1], sys.argv[2]]
import detect as bench
from regrid import detect_regularity, synthetic
n, repeats = int(sys.argv[3]), int(sys.argv[4])
bench.warm_up()
shape = synthetic.make("square", n_vertices=n)
runs = [bench.stage_groups(detect_regularity(shape.V, shape.F, n_landmarks=500).timings) for _ in range(repeats)]
print(json.dumps(sorted(runs, key=lambda t: t["total"])[len(runs) // 2]))
"""


def run(argv, timeout):
    """Run ``argv``; ``{"wall", "rss_mib", "stdout"}``, or None past ``timeout`` s. Raises on failure."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=out, stderr=err, env=dict(os.environ, PYTHONWARNINGS="ignore"),
                                start_new_session=True)
        try:
            while True:
                pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
                wall = time.perf_counter() - t0
                if pid:
                    break
                if wall > timeout:
                    raise TimeoutError
                time.sleep(0.02)
        except BaseException as exc:                   # timeout, or this benchmark interrupted: no orphans
            os.killpg(proc.pid, signal.SIGKILL)
            os.wait4(proc.pid, 0)
            proc.returncode = -9                       # reaped here; keeps Popen from waiting again
            if isinstance(exc, TimeoutError):
                return None
            raise
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if proc.returncode:
            raise RuntimeError(f"{' '.join(argv[3:])} failed ({proc.returncode}): {err.read().decode()[-800:]}")
        return {"wall": wall, "rss_mib": usage.ru_maxrss / 1024, "stdout": out.read().decode()}


def numba_cache(root):
    """numba's cache files of a checkout (``cache=True`` writes them next to the modules)."""
    return sorted(glob.glob(os.path.join(root, "regrid", "**", "__pycache__", "*.nb[ic]"), recursive=True))


class CacheAside:
    """Moves each checkout's numba cache aside on entry and puts it back on exit; ``clear(root)`` empties it."""

    def __init__(self, roots):
        self.roots = roots

    def __enter__(self):
        self.backup = tempfile.mkdtemp(prefix="regrid-numba-cache-")
        for k, root in enumerate(self.roots):
            for f in numba_cache(root):
                dest = os.path.join(self.backup, str(k), os.path.relpath(f, root))
                os.makedirs(os.path.dirname(dest), exist_ok=True)
                shutil.move(f, dest)
        return self

    def clear(self, root):
        for f in numba_cache(root):
            os.remove(f)

    def __exit__(self, *exc):
        for k, root in enumerate(self.roots):
            self.clear(root)
            saved = os.path.join(self.backup, str(k))
            for f in glob.glob(os.path.join(saved, "**", "*.nb[ic]"), recursive=True):
                shutil.move(f, os.path.join(root, os.path.relpath(f, saved)))
        shutil.rmtree(self.backup, ignore_errors=True)


# Shapes are generated in a child: a child's peak RSS as os.wait4 reports it includes the
# image it was forked from (Linux keeps the pre-exec high-water mark), so this process stays small.
WRITE_SHAPE = r"""
import sys
from regrid import synthetic
from regrid.filters import io
shape = synthetic.make(sys.argv[2], n_vertices=int(sys.argv[3]), seed=int(sys.argv[4]))
io.write_ply(sys.argv[1], shape.V, shape.F)
print(len(shape.V))
"""


def _write_shape(path, name, n, seed=0):
    r = run([sys.executable, "-c", WRITE_SHAPE, path, name, str(n), str(seed)], 3600)
    return int(r["stdout"].split()[-1])


def _detect(root, ply, tmp, timeout):
    out, rep = os.path.join(tmp, "out.ply"), os.path.join(tmp, "r.json")
    r = run(cli_argv(root, "detect", ply, "-o", out, "--report", rep, "--quiet"), timeout)
    if r is not None:
        with open(rep) as fh:
            r["total"] = json.load(fh)["timings"]["total"]
    return r


def _labels(path):
    from regrid.filters import io

    return io.read_mesh(path).attributes["label"]


def _fmt(x, spec=".2f"):
    return "timeout" if x is None else format(x, spec)


def _median(runs):
    if any(r is None for r in runs):
        return None
    return sorted(runs, key=lambda r: r["wall"])[len(runs) // 2]


def sizes_table(checkouts, sizes, args, cache, tmp):
    print("`regrid detect` as a process, square shape; s = seconds, RSS = peak of the child (MiB)")
    print("| vertices | checkout | cold wall | warm wall | reported total | overhead | overhead/total "
          "| RSS warm | steady total | flatten | descriptor | 2D stages |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = {}
    for n in sizes:
        ply = os.path.join(tmp, f"square_{n}.ply")
        nv = _write_shape(ply, "square", n)
        repeats = args.repeats or (3 if n <= 250_000 else 1)
        cold, warm, steady = {}, {}, {}
        for label, root in checkouts:
            if args.cold:                              # the cold run also leaves the cache the warm runs load
                cache.clear(root)
            cold[label] = _detect(root, ply, tmp, args.timeout)
        # Warm runs alternate between the checkouts, run by run; a size that timed out cold is not run again.
        live = [(label, root) for label, root in checkouts if cold[label] is not None]
        for _ in range(repeats):
            for label, root in live:
                warm.setdefault(label, []).append(_detect(root, ply, tmp, args.timeout))
        for label, root in checkouts:
            w = warm[label] = _median(warm.get(label, [None]))
            steady[label] = {} if w is None else _steady(root, n, repeats, args.timeout)
        for label, _ in checkouts:
            w, s, c = warm[label], steady[label], cold[label]
            over = None if w is None else w["wall"] - w["total"]
            rows[(n, label)] = {"warm": w, "steady": s}
            print(f"| {nv:,} | {label} | {_fmt(c and c['wall']) if args.cold else '-'} "
                  f"| {_fmt(w and w['wall'])} | {_fmt(w and w['total'])} | {_fmt(over)} "
                  f"| {_fmt(over and over / w['total'] * 100, '.0f')}{' %' if over else ''} "
                  f"| {_fmt(w and w['rss_mib'], '.0f')} | {_fmt(s.get('total'))} | {_fmt(s.get('flatten'))} "
                  f"| {_fmt(s.get('descriptor'))} | {_fmt(s.get('2D stages'))} |", flush=True)
    if len(checkouts) == 2:
        print("\nwarm wall, old / this:", ", ".join(
            f"{n:,}: {_fmt(_ratio(rows[(n, 'old')]['warm'], rows[(n, 'this')]['warm']))}x" for n in sizes))
    return rows


def _ratio(a, b):
    return None if a is None or b is None else a["wall"] / b["wall"]


#: The issue's bar on a named shape's process wall, as a multiple of the square's (least of 2 interleaved runs).
SHAPE_BAR = 1.5


def within(ratio, bar):
    """``"yes"`` / ``"NO"`` / ``"-"`` for a ratio against its bar."""
    return "-" if ratio is None or bar is None else "yes" if ratio <= bar else "NO"


def shapes_table(checkouts, shapes, n, args, tmp):
    """Every named shape at ``n`` vertices through each checkout's `regrid detect`: the least of
    ``--shape-runs`` walls, the runs interleaved (all shapes and checkouts once, then again), and
    the ratio to the square's least wall in the same checkout, beside the bar."""
    plys = {}
    for name in dict.fromkeys(["square", *shapes]):
        plys[name] = os.path.join(tmp, f"{name}.ply")
        _write_shape(plys[name], name, n)
    walls, labels = {}, {}
    for _ in range(args.shape_runs):
        for name, ply in plys.items():
            for label, root in checkouts:
                r = _detect(root, ply, tmp, args.timeout)
                walls.setdefault((name, label), []).append(None if r is None else r["wall"])
                if r is not None:
                    labels[(name, label)] = _labels(os.path.join(tmp, "out.ply"))
    least = {k: None if None in v else min(v) for k, v in walls.items()}
    header = ["shape", "this wall (least)", "runs", "x square", "bar", "within"]
    if len(checkouts) == 2:
        header += ["old wall (least)", "old x square", "old / this", "labels identical"]
    header += ["elements"]
    rows = []
    for name in plys:
        this = least[(name, "this")]
        ratio = _over(this, least[("square", "this")])
        bar = 1.0 if name == "square" else SHAPE_BAR
        row = [name, this, ", ".join(_fmt(w) for w in walls[(name, "this")]), ratio, f"{bar:g}x",
               "-" if name == "square" else within(ratio, bar)]
        if len(checkouts) == 2:
            old = least[(name, "old")]
            a, b = labels.get((name, "this")), labels.get((name, "old"))
            same = a is not None and b is not None and np.array_equal(a, b)
            row += [old, _over(old, least[("square", "old")]), _over(old, this), "yes" if same else "NO"]
        lab = labels.get((name, "this"))
        row.append("-" if lab is None else len(np.unique(lab[lab > 0])))
        rows.append(row)
    print(f"\nNamed shapes, `regrid detect` as a process ({n:,} vertices, after the warm-up process; wall s, "
          f"least of {args.shape_runs} runs interleaved; bar: <= {SHAPE_BAR:g}x the square)")
    print(table(rows, header), flush=True)


def _over(a, b):
    return None if a is None or b is None else a / b


# One untimed process per checkout before any timing: numba compiles (or loads) every kernel into
# the checkout's cache (benchmarks/detect.py's warm_up_paths), pymeshlab's libraries come into the page cache.
WARM_UP = r"""
import sys
sys.path[:0] = [sys.argv[1], sys.argv[2]]
import detect as bench
bench.warm_up_paths()
import pymeshlab  # noqa: F401
"""


def warm_up(root, timeout=1800):
    """Run the untimed warm-up process for the checkout at ``root``; its wall seconds."""
    r = run([sys.executable, "-c", WARM_UP, os.fspath(root), BENCH], timeout)
    return r["wall"]


def _steady(root, n, repeats, timeout):
    """Stage groups of ``detect_regularity`` at ``n`` vertices in a warmed-up process, or {} on timeout."""
    r = run([sys.executable, "-c", STEADY, root, BENCH, str(n), str(repeats)], timeout)
    return {} if r is None else json.loads(r["stdout"].strip().splitlines()[-1])


def batch_table(checkouts, n_files, n, steady, args, tmp):
    src = os.path.join(tmp, "batch_in")
    os.makedirs(src, exist_ok=True)
    for k in range(n_files):
        _write_shape(os.path.join(src, f"square_{k:02d}.ply"), "square", n, seed=k)
    print(f"\n`regrid batch` on {n_files} generated files (square, {n:,} vertices, seeds 0..{n_files - 1})")
    print("| checkout | jobs | wall | files/min | wall per file | steady in-process total | RSS |")
    print("|---|---|---|---|---|---|---|")
    for jobs in (1, 2):
        for label, root in checkouts:
            out = os.path.join(tmp, f"batch_out_{label}_{jobs}")
            r = run(cli_argv(root, "batch", src, "-o", out, "--jobs", jobs, "--force", "--quiet"),
                    args.timeout * n_files)
            shutil.rmtree(out, ignore_errors=True)
            if label not in steady:                    # --sizes without the batch size
                steady[label] = _steady(root, n, 3, args.timeout)
            total = steady[label].get("total")
            print(f"| {label} | {jobs} | {_fmt(r and r['wall'], '.1f')} "
                  f"| {_fmt(r and n_files / r['wall'] * 60, '.1f')} | {_fmt(r and r['wall'] / n_files)} "
                  f"| {_fmt(total)} | {_fmt(r and r['rss_mib'], '.0f')} |", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join(map(str, SIZES)), help="vertex counts (default: %(default)s)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per run before 'timeout'")
    parser.add_argument("--repeats", type=int, default=0, help="warm runs per size (default 3 to 250K, 1 above)")
    parser.add_argument("--old", help="root of another checkout to run beside this one (e.g. the previous main)")
    parser.add_argument("--shapes", default=None, help="named shapes for the label check (default: all)")
    parser.add_argument("--shape-vertices", type=int, default=50_000)
    parser.add_argument("--batch-files", type=int, default=20, help="files of the batch run; 0 skips it")
    parser.add_argument("--batch-vertices", type=int, default=50_000)
    parser.add_argument("--no-cold", dest="cold", action="store_false", help="skip the cold runs")
    parser.add_argument("--shape-runs", type=int, default=2, help="interleaved runs per named shape (default 2)")
    parser.add_argument("--no-shapes", dest="shapes_on", action="store_false", help="skip the named-shape table")
    parser.add_argument("--markdown", action="store_true", help="head the tables with the command, date, commit "
                                                               "and machine (markdown)")
    args = parser.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))      # so the numba cache is put back
    checkouts = [("this", HERE)] + ([("old", os.path.abspath(args.old))] if args.old else [])
    sizes = [int(s) for s in args.sizes.split(",") if s]
    if args.markdown:
        print("## `regrid detect` as a process: cold and warm starts, the named shapes against the square\n")
        print(preamble())
    else:
        print(f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, {time.strftime('%Y-%m-%d %H:%M')}")
    with tempfile.TemporaryDirectory() as tmp, CacheAside([root for _, root in checkouts]) as cache:
        if not (sizes and args.cold):                  # cold runs compile; without them the warm-up does
            for label, root in checkouts:
                print(f"warm-up process ({label}, untimed): {warm_up(root, args.timeout):.1f} s", flush=True)
        rows = sizes_table(checkouts, sizes, args, cache, tmp) if sizes else {}
        if args.shapes_on:
            from regrid import synthetic

            if sizes and args.cold:                    # each size's cold run cleared the cache: fill it once more
                for label, root in checkouts:
                    print(f"\nwarm-up process ({label}, untimed): {warm_up(root, args.timeout):.1f} s", flush=True)
            shapes = args.shapes.split(",") if args.shapes else list(synthetic.NAMES)
            shapes_table(checkouts, shapes, args.shape_vertices, args, tmp)
        if args.batch_files:
            steady = {label: rows[(args.batch_vertices, label)]["steady"] for label, _ in checkouts
                      if (args.batch_vertices, label) in rows}
            batch_table(checkouts, args.batch_files, args.batch_vertices, steady, args, tmp)
    print(f"\nload at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
