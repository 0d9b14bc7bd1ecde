"""``regrid batch --scheduler``: a real dask scheduler and workers on 127.0.0.1, killed workers, thread limits."""

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from regrid import synthetic
from regrid.filters import io
from regrid.filters.cli import main

distributed = pytest.importorskip("distributed", reason="the dask extra (pip install 'regrid[dask]') is not installed")

FAST = ["--n-landmarks", "150", "--quiet"]
N_FILES = 6


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@contextlib.contextmanager
def dask_cluster(tmp_path, n_workers=2):
    """A ``dask scheduler`` and ``n_workers`` single-threaded ``dask worker`` processes; always torn down."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "cluster.log", "w")
    base = [sys.executable, "-m", "dask"]
    procs = []
    try:
        procs.append(subprocess.Popen(base + ["scheduler", "--host", "127.0.0.1", "--port", str(port),
                                              "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT))
        for _ in range(n_workers):
            # --no-nanny: one process per worker, so killing it removes the worker for good
            procs.append(subprocess.Popen(base + ["worker", address, "--nthreads", "1", "--no-nanny", "--host",
                                                  "127.0.0.1", "--no-dashboard"], stdout=log, stderr=subprocess.STDOUT))
        with distributed.Client(address, timeout="60s") as client:
            client.wait_for_workers(n_workers, timeout=120)
            by_pid = {pid: addr for addr, pid in client.run(os.getpid).items()}
        yield address, {by_pid[p.pid]: p for p in procs[1:]}
    finally:
        _stop(procs)
        log.close()


def _inputs(tmp_path, n, n_vertices=10_000):
    src = tmp_path / "in"
    src.mkdir()
    for seed in range(n):
        shape = synthetic.make("square" if seed % 2 == 0 else "oblique", n_vertices=n_vertices, seed=seed)
        io.write_ply(src / f"scan{seed}.ply", shape.V, shape.F)
    return src


def _rows(out):
    summary = json.loads((out / "summary.json").read_text())
    return summary, {os.path.basename(r["input"]): r for r in summary["files"]}


def test_one_file_on_a_real_scheduler_and_worker(tmp_path):
    """The default suite's cluster test: a `dask scheduler` and one `dask worker` process, one small file."""
    src = _inputs(tmp_path, 1, n_vertices=6_000)
    out = tmp_path / "out"
    with dask_cluster(tmp_path, n_workers=1) as (address, workers):
        assert main(["batch", str(src), "-o", str(out), "--scheduler", address] + FAST) == 0
    summary, rows = _rows(out)
    assert summary["ok"] == 1 and rows["scan0.ply"]["worker"] in workers      # it ran there, not here
    assert io.read_mesh(out / "scan0.ply").attributes["label"].max() > 0
    assert json.loads((out / "scan0.json").read_text())["grids"]


@pytest.mark.slow  # ~25 s: a scheduler and workers in processes; .ci/run runs it
def test_batch_on_a_dask_cluster_matches_the_serial_run_and_resumes(tmp_path):
    src = _inputs(tmp_path, N_FILES)
    (src / "broken.ply").write_text("ply\ngarbage")                 # fails alone, on whichever worker
    serial = tmp_path / "serial"
    assert main(["batch", str(src), "-o", str(serial), "--jobs", "1"] + FAST) == 1
    out = tmp_path / "cluster"
    with dask_cluster(tmp_path) as (address, workers):
        assert main(["batch", str(src), "-o", str(out), "--scheduler", address] + FAST) == 1
        summary, rows = _rows(out)
        assert summary["ok"] == N_FILES and len(rows) == N_FILES + 1
        broken = rows.pop("broken.ply")
        assert broken["status"] == "failed" and "unreadable or truncated PLY" in broken["error"]
        assert broken["worker"] in workers
        for name, row in rows.items():
            a = io.read_mesh(serial / name).attributes
            b = io.read_mesh(out / name).attributes
            assert b["label"].max() > 0                      # a grid was found: the comparison means something
            np.testing.assert_array_equal(a["label"], b["label"])
            np.testing.assert_array_equal(a["grid"], b["grid"])
            assert row["elements"] == _rows(serial)[1][name]["elements"] and row["seconds"] > 0
        assert {row["worker"] for row in rows.values()} == set(workers)     # both workers took files
        mtimes = {p.name: p.stat().st_mtime_ns for p in out.glob("*.ply")}
        assert main(["batch", str(src), "-o", str(out), "--scheduler", address] + FAST) == 1
        summary, rows = _rows(out)
        assert summary["skipped"] == N_FILES and summary["ok"] == 0 and rows["broken.ply"]["status"] == "failed"
        assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.ply")} == mtimes


@pytest.mark.slow  # ~16 s: a cluster of worker processes; .ci/run runs it
def test_a_worker_killed_mid_batch_leaves_every_file_done_once(tmp_path):
    n = 8
    src = _inputs(tmp_path, n)
    out = tmp_path / "out"
    with dask_cluster(tmp_path) as (address, workers):
        batch = subprocess.Popen([sys.executable, "-m", "regrid.filters", "batch", str(src), "-o", str(out),
                                  "--scheduler", address] + FAST, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                 text=True)
        try:
            deadline = time.monotonic() + 240
            while not list(out.glob("*.json")) and time.monotonic() < deadline and batch.poll() is None:
                time.sleep(0.05)
            victim = sorted(workers)[1]
            workers[victim].send_signal(signal.SIGKILL)          # mid-file: both workers are busy by now
            done_by_then = {p.stem + ".ply" for p in out.glob("scan*.json")}
            assert len(done_by_then) < n
            log, _ = batch.communicate(timeout=300)
        finally:
            if batch.poll() is None:
                batch.kill()
    assert batch.returncode == 0, log
    summary, rows = _rows(out)
    assert sorted(rows) == sorted(f"scan{k}.ply" for k in range(n)) and len(summary["files"]) == n
    assert all(r["status"] == "ok" for r in rows.values())
    survivor = next(a for a in workers if a != victim)
    for name, row in rows.items():
        if name not in done_by_then:
            assert row["worker"] == survivor, name           # the victim's unfinished file ran again elsewhere
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]     # no temporary file left
    for k in range(n):
        m = io.read_mesh(out / f"scan{k}.ply")                # every PLY complete and readable
        assert len(m.V) == len(io.read_mesh(src / f"scan{k}.ply").V) and m.attributes["label"].max() > 0
        assert json.loads((out / f"scan{k}.json").read_text())["grids"]


@pytest.mark.slow  # ~16 s: a cluster of worker processes; .ci/run runs it
def test_local_cluster_and_bad_schedulers(tmp_path, capsys):
    src = _inputs(tmp_path, 2)
    out = tmp_path / "out"
    assert main(["batch", str(src), "-o", str(out), "--scheduler", "local:2"] + FAST) == 0
    summary, rows = _rows(out)
    assert summary["ok"] == 2 and all(r["worker"].startswith("tcp://") for r in rows.values())
    capsys.readouterr()
    assert main(["batch", str(src), "-o", str(out), "--scheduler", "local:0", "--quiet"]) == 2
    assert "'--scheduler'" in capsys.readouterr().err
    assert main(["batch", str(src), "-o", str(out), "--scheduler", "local:2", "--jobs", "2", "--quiet"]) == 2
    assert "exclude each other" in capsys.readouterr().err
    port = _free_port()                                       # nobody listens there
    assert main(["batch", str(src), "-o", str(tmp_path / "o2"), "--scheduler", f"tcp://127.0.0.1:{port}",
                 "--force", "--quiet"]) == 2
    assert f"--scheduler tcp://127.0.0.1:{port}: no dask scheduler answers" in capsys.readouterr().err


def test_missing_dask_names_the_extra(tmp_path, capsys, monkeypatch):
    src = _inputs(tmp_path, 1)
    monkeypatch.setitem(sys.modules, "distributed", None)        # import distributed raises ImportError
    assert main(["batch", str(src), "-o", str(tmp_path / "out"), "--scheduler", "local:1", "--quiet"]) == 2
    assert "pip install 'regrid[dask]'" in capsys.readouterr().err


_THREADS = r"""
import glob, sys
import numpy as np
from regrid import synthetic
from regrid.filters import cluster
if sys.argv[1] == "limited":
    cluster.prepare_worker()
import pymeshlab
shape = synthetic.make("square", n_vertices=5000)
ms = pymeshlab.MeshSet()
ms.add_mesh(pymeshlab.Mesh(shape.V, shape.F.astype(np.int32)))
before = len(glob.glob("/proc/self/task/*"))
ms.apply_filter("compute_scalar_ambient_occlusion")      # Embree on TBB, plus OpenMP
print(before, len(glob.glob("/proc/self/task/*")))
"""


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="CPU affinity is Linux-only")
def test_prepared_worker_keeps_meshlab_filters_on_one_thread():
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}

    def threads(mode):
        out = subprocess.run([sys.executable, "-c", _THREADS, mode], capture_output=True, text=True, env=env,
                             check=True)
        return tuple(map(int, out.stdout.split()))

    before, after = threads("limited")
    assert after == before                                   # no TBB or OpenMP thread started
    if len(os.sched_getaffinity(0)) > 1:
        before, after = threads("free")
        assert after > before                                # the same filter fans out when not limited


_CLAIM = r"""
import sys
from regrid.filters import cluster
print(sorted(cluster._pin_process(1)), flush=True)
sys.stdin.read()
"""


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
                    reason="needs CPU affinity and two CPUs")
def test_worker_processes_of_one_host_claim_different_cpus():
    procs = [subprocess.Popen([sys.executable, "-c", _CLAIM], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True) for _ in range(2)]
    try:
        claimed = [json.loads(p.stdout.readline()) for p in procs]
    finally:
        for p in procs:
            p.communicate("")
    assert len(claimed[0]) == len(claimed[1]) == 1 and claimed[0] != claimed[1]
