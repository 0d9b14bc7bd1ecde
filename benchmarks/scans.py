"""Real scans as they come, against a 50K disc, each as a ``regrid detect`` process.

Usage: python3 benchmarks/scans.py [--scans "../shared/scans/*.obj"] [--modes default,off,points]
                                   [--mem-limit-gb 8] [--timeout 600] [--python PYTHON] [--keep DIR]
                                   [--markdown]

For the disc reference (``regrid demo``'s square, 50K vertices, written as a
PLY here; run first, after half the scans and last, the ratios against the
median of the three) and every scan, once per mode of :data:`MODES` (the CLI flags
of that mode; edit them there when the CLI changes), runs ``PYTHON -m
regrid.filters detect SCAN -o OUT.ply --report OUT.json`` and prints one row:
file, mode, vertices (after preparation where the report says so), exit code,
grids or the reason there is none (the CLI's last stderr line otherwise;
in full below the table),
wall seconds, ratio to the disc's, and peak RSS of the process (MB, from
``os.wait4``). Each process runs under an address-space limit
(``--mem-limit-gb``, so a blow-up ends as a MemoryError, exit 1, rather than
taking the machine) and a wall-clock timeout (exit ``timeout``).

The numba kernels are compiled (or loaded from the cache) by warm-up runs on
a small sheet, slab and cup first (one flattening, flat panels, charts), so no
row pays for compiling.
"""

import argparse
import glob
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time

from _markdown import Report, add_option

#: CLI flags of each mode, after ``detect IN -o OUT --report R``: the
#: defaults (``--prepare auto``: resampled to 50K vertices where the scan is
#: coarse or has long thin triangles), the scan as it is, and the scan as a
#: point cloud (:data:`CLOUD_POINTS` points of :func:`regrid.synthetic.scan_points`,
#: no faces, no normals), reconstructed by ball pivoting.
MODES = {
    "default": [],
    "off": ["--prepare", "off"],
    "points": ["--reconstruct"],
}
#: Points of the "points" mode's cloud of each scan (about a 50K-vertex mesh's spacing, as a scanner's
#: clouds are denser than the meshes made of them).
CLOUD_POINTS = 60_000

_HERE = os.path.dirname(os.path.abspath(__file__))
_SCANS = os.path.join(_HERE, "..", "..", "shared", "scans", "*.obj")


def _count_vertices(path):
    if path.endswith(".obj"):
        with open(path, "rb") as f:
            return sum(1 for line in f if line.startswith(b"v "))
    return None


def _run(python, args, *, mem_limit, timeout, env):
    """``(exit code or 'timeout', seconds, peak RSS in MB, stderr)`` of one process."""

    def limit():
        if mem_limit:
            resource.setrlimit(resource.RLIMIT_AS, (mem_limit, mem_limit))
        os.setsid()

    with tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen([python, "-m", "regrid.filters", *args], stdout=subprocess.DEVNULL, stderr=err,
                                preexec_fn=limit, env=env)
        deadline = t0 + timeout
        status = rusage = None
        while True:
            pid, status, rusage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                os.killpg(proc.pid, signal.SIGKILL)
                _, status, rusage = os.wait4(proc.pid, 0)
                status = None
                break
            time.sleep(0.05)
        seconds = time.perf_counter() - t0
        proc.returncode = 0  # reaped above; keep Popen from waiting again
        err.seek(0)
        text = err.read().decode("utf-8", "replace")
    code = "timeout" if status is None else (os.waitstatus_to_exitcode(status))
    return code, seconds, rusage.ru_maxrss / 1024.0, text


def _outcome(code, report_path, stderr):
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    last = lines[-1] if lines else ""
    if code == 0 and os.path.exists(report_path):
        with open(report_path) as f:
            rep = json.load(f)
        grids = rep.get("grids", [])
        if grids:
            return f"{len(grids)} grid(s), {sum(g.get('elements', 0) for g in grids)} elements", rep
        # the CLI's line: "NAME: no grid (REASON) -> OUT.ply"
        why = last.rsplit(" -> ", 1)[0].split(": no grid (", 1)[-1].removesuffix(")") if "no grid" in last else last
        return f"no grid: {why}", rep
    return last, None


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scans", default=_SCANS, help="glob of the scans (default: ../shared/scans/*.obj)")
    parser.add_argument("--modes", default=",".join(MODES), help=f"comma-separated, of {', '.join(MODES)}")
    parser.add_argument("--mem-limit-gb", type=float, default=8.0, help="address-space limit per process (0: none)")
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds per process")
    parser.add_argument("--python", default=sys.executable, help="the interpreter whose regrid runs")
    parser.add_argument("--keep", default=None, help="write outputs and reports here (default: a temporary folder)")
    parser.add_argument("--reason-width", type=int, default=70)
    add_option(parser)
    args = parser.parse_args()
    modes = [m for m in args.modes.split(",") if m]
    if not modes or set(modes) - set(MODES):
        parser.error(f"--modes: {args.modes!r}; give comma-separated modes of {', '.join(MODES)}")
    title = ("Real scans as point clouds, against a 50K disc (`regrid detect --reconstruct` processes)"
             if modes == ["points"] else "Real scans as they come, against a 50K disc (`regrid detect` processes)")
    report_out = Report(args.markdown, title)
    mem_limit = int(args.mem_limit_gb * 2**30) if args.mem_limit_gb > 0 else 0
    env = dict(os.environ)
    scans = sorted(glob.glob(args.scans))
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or tmp
        os.makedirs(out, exist_ok=True)
        disc = os.path.join(out, "disc_square_50k.ply")
        # warm-ups: a sheet (one flattening), a slab (flat panels) and a cup (charts), so that no
        # scan's row pays for compiling the kernels of its path
        warm = [os.path.join(out, f"warmup_{k}_5k.ply") for k in ("square", "slab", "cup")]
        code = (f"from regrid import synthetic; from regrid.filters import io\n"
                f"s = synthetic.make('square', n_vertices=50_000); io.write_ply({disc!r}, s.V, s.F)\n"
                f"s = synthetic.make('square', n_vertices=5_000); io.write_ply({warm[0]!r}, s.V, s.F)\n"
                f"for name, p in (('slab_family', {warm[1]!r}), ('cup_family', {warm[2]!r})):\n"
                f"    s = synthetic.make_closed(name, seed=0, n_vertices=5_000); io.write_ply(p, s.V, s.F)\n")
        subprocess.run([args.python, "-c", code], check=True, env=env)
        for path in warm:
            _run(args.python, ["detect", path, "-o", os.path.join(out, "warmup.ply"), "--quiet"],
                 mem_limit=mem_limit, timeout=args.timeout, env=env)
        clouds = {}
        if "points" in modes:  # each scan's cloud, written by this checkout's regrid (not timed)
            clouds = {s: os.path.join(out, os.path.splitext(os.path.basename(s))[0] + ".cloud.ply") for s in scans}
            code = ("import sys; from regrid import synthetic; from regrid.filters import io; import numpy as np\n"
                    "for scan, cloud in zip(sys.argv[1::2], sys.argv[2::2]):\n"
                    "    m = io.read_mesh(scan)\n"
                    f"    P = synthetic.scan_points(m.V, m.F, n_points={CLOUD_POINTS})\n"
                    "    io.write_ply(cloud, P, np.zeros((0, 3), np.int64))\n")
            subprocess.run([sys.executable, "-c", code, *[x for kv in clouds.items() for x in kv]], check=True)
        table = report_out.table(["file", "mode", "vertices", "exit", "grids / reason", "s", "x disc", "peak MB"],
                                 widths=(22, 10, 9, 6, args.reason_width, 7, 7, 9))
        full, rows = [], []
        scan_jobs = [(s, m) for s in scans for m in modes]
        half = len(scan_jobs) // 2
        # the disc before, amid and after the scans: the reference is their median (one run of it
        # moves by a third between runs on a shared machine)
        jobs = [(disc, "default"), *scan_jobs[:half], (disc, "default"), *scan_jobs[half:], (disc, "default")]
        for path, mode in jobs:
            name = os.path.basename(path)
            stem = f"{os.path.splitext(name)[0]}.{mode}"
            report = os.path.join(out, stem + ".json")
            if os.path.exists(report):
                os.remove(report)
            source = clouds[path] if mode == "points" else path
            cli = ["detect", source, "-o", os.path.join(out, stem + ".ply"), "--report", report, *MODES[mode]]
            code, seconds, rss, stderr = _run(args.python, cli, mem_limit=mem_limit, timeout=args.timeout, env=env)
            what, rep = _outcome(code, report, stderr)
            n = None
            if rep is not None:
                n = (rep.get("parameters", {}).get("prepare", {}) or {}).get("vertices_after") \
                    or rep.get("input", {}).get("vertices")
            if n is None:  # no report: the input's own count, marked when preparation would have changed it
                n = f"{_count_vertices(path)}{'*' if MODES[mode] else ''}"
            if code == 1 and "MemoryError" in stderr or "Cannot allocate" in stderr:
                what = f"memory limit ({args.mem_limit_gb:g} GB): {what}"
            if path != disc or not full:
                full.append((name, mode, what))
            what = what if len(what) <= args.reason_width - 1 else what[:args.reason_width - 2] + "…"
            rows.append((path == disc, [name, mode, n if n is not None else "?", code, what, seconds, rss]))
        disc_s = sorted(r[5] for is_disc, r in rows if is_disc)[1]
        for _, r in rows:
            table.row(*r[:5], f"{r[5]:.1f}", f"{r[5] / disc_s:.2f}", f"{r[6]:.0f}")
        report_out.note(f"x disc: against the median of the disc's three runs ({disc_s:.1f} s)")
        report_out.note("\\* vertices of the input (the run left no report of its preparation)"
                        if args.markdown else "* vertices of the input (the run left no report of its preparation)")
        for name, mode, what in full:
            report_out.note(f"- {name} ({mode}): {what}")


if __name__ == "__main__":
    main()
