"""`regrid batch` throughput: a process pool against dask.distributed, files per minute.

Usage:
    python3 benchmarks/batch.py [--files 12] [--vertices 50000] [--repeats 3] [--workers 2]

Generates ``--files`` synthetic scans ("square", seeds 0..N-1) once, then runs
``regrid batch IN -o OUT --force --quiet`` as a separate process per
configuration, the configurations alternating run by run so that load
changes hit all alike:

- ``--jobs W``: the process pool on this machine;
- ``--scheduler local:W``: a LocalCluster of W single-threaded workers,
  started and closed by the run (included in its wall time);
- ``--scheduler tcp://...``: an external cluster of W ``dask worker
  --nthreads 1`` processes (with nannies, as users start them) and a
  ``dask scheduler``, started once before the runs (not timed).

Prints the median wall time of each configuration, files per minute and the
ratio of each wall time to the pool's.
"""

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time

import numpy as np

from _markdown import Report, add_option


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cluster(n_workers, log):
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    base = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen(base + ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=log, stderr=subprocess.STDOUT)]
    procs += [subprocess.Popen(base + ["worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                                       "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT)
              for _ in range(n_workers)]
    from distributed import Client

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(n_workers, timeout=120)
    return address, procs


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--files", type=int, default=12)
    parser.add_argument("--vertices", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    add_option(parser)
    args = parser.parse_args()
    out_ = Report(args.markdown, f"Batch: `regrid batch` as a pool and on dask ({args.files} files, "
                                 f"{args.vertices:,} vertices)")
    from regrid import synthetic
    from regrid.filters import io

    tmp = tempfile.mkdtemp(prefix="regrid-bench-batch-")
    src = os.path.join(tmp, "in")
    os.makedirs(src)
    for seed in range(args.files):
        shape = synthetic.make("square", n_vertices=args.vertices, seed=seed)
        io.write_ply(os.path.join(src, f"scan{seed:03d}.ply"), shape.V, shape.F)
    log = open(os.path.join(tmp, "cluster.log"), "w")
    address, procs = _cluster(args.workers, log)
    w = args.workers
    configs = {f"--jobs {w}": ["--jobs", str(w)], f"--scheduler local:{w}": ["--scheduler", f"local:{w}"],
               f"--scheduler tcp:// ({w} external workers)": ["--scheduler", address]}
    walls = {name: [] for name in configs}
    try:
        cmd = [sys.executable, "-m", "regrid.filters", "batch", src, "--force", "--quiet"]
        subprocess.run(cmd + ["-o", os.path.join(tmp, "warm")], check=False)     # numba's cache, file cache
        for r in range(args.repeats):
            for k, (name, extra) in enumerate(configs.items()):
                out = os.path.join(tmp, f"out{r}_{k}")
                t0 = time.perf_counter()
                rc = subprocess.run(cmd + ["-o", out] + extra).returncode
                walls[name].append(time.perf_counter() - t0)
                if rc != 0:
                    print(f"{name}: exit status {rc}", file=sys.stderr)
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait()
        log.close()
    base = np.median(walls[f"--jobs {w}"])
    load = os.getloadavg()
    table = out_.table(["configuration", "wall (s)", "files / minute", "wall / --jobs wall"],
                       caption=f"`regrid batch` on {args.files} files (square, {args.vertices:,} vertices), median of "
                               f"{args.repeats}, {os.cpu_count()} CPUs, load average after {load[0]:.1f} / "
                               f"{load[1]:.1f} / {load[2]:.1f}")
    for name, t in walls.items():
        m = float(np.median(t))
        runs = ", ".join(f"{x:.1f}" for x in t)
        table.row(f"`{name}`", f"{m:.1f} ({runs})", f"{60 * args.files / m:.1f}", f"{m / base:.2f}")


if __name__ == "__main__":
    main()
