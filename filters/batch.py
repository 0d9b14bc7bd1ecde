"""``regrid batch``: many files, one failure never stops the others, finished files skipped.

Each input ``NAME.ext`` gives ``OUT_DIR/NAME.ply``, ``OUT_DIR/NAME.thumb.png``,
optionally ``NAME.png`` (``--figures``) and ``NAME.html`` (``--views``), and
``OUT_DIR/NAME.json`` (each written atomically, the JSON last, so an existing
JSON marks a finished file); ``OUT_DIR/summary.json`` lists every file's
status and ``OUT_DIR/index.html`` shows them. ``--jobs N`` runs files in a
process pool, ``--scheduler`` on a dask.distributed cluster (:mod:`.cluster`).
"""

import glob
import json
import multiprocessing
import os
import socket
import sys
import time
import uuid
from concurrent.futures import ProcessPoolExecutor, as_completed

from . import io
from .errors import InputFileError, InvalidParameterError

__all__ = ["find_inputs", "process_one", "run_batch"]


def find_inputs(pattern):
    """Mesh files of a directory (sorted) or matching a glob."""
    if os.path.isdir(pattern):
        files = [os.path.join(pattern, f) for f in sorted(os.listdir(pattern))]
    else:
        files = sorted(glob.glob(pattern))
    files = [f for f in files if os.path.isfile(f) and os.path.splitext(f)[1].lower() in io.MESH_EXTENSIONS]
    if not files:
        raise InputFileError(f"{pattern}: no mesh files ({', '.join(io.MESH_EXTENSIONS)}) found.")
    return files


def _outputs(path, out_dir):
    """The files of one input: labelled PLY, report, thumbnail, stage figure, viewer page."""
    stem = os.path.join(out_dir, os.path.splitext(os.path.basename(path))[0])
    return {"ply": stem + ".ply", "report": stem + ".json", "thumbnail": stem + ".thumb.png",
            "figure": stem + ".png", "view": stem + ".html"}


def _this_process():
    return f"{socket.gethostname()} pid {os.getpid()}"


def process_one(path, out_dir, script, values, prepare_values, *, figure=False, view=False):
    """Process one file; returns a status dict (never raises for a bad file).

    Writes the labelled PLY, the thumbnail, the stage figure (``figure``, not
    with a script), the viewer page (``view``) and last the report, each
    atomically: a report on disk means every other output of the file is complete.
    """
    from regrid.errors import RegridError

    from . import commands, pages

    out = _outputs(path, out_dir)
    t0 = time.perf_counter()
    row = {"input": path, "worker": _this_process()}
    try:
        if script:
            report = commands.run_mlx(script, path, out["ply"], report=None)
        else:
            report, _ = commands.detect_one(path, out["ply"], values=values, prepare_values=prepare_values,
                                            figure=out["figure"] if figure else None)
            report.pop("detected", None), report.pop("reason", None)
        labelled = io.read_mesh(out["ply"])
        pages.write_thumbnail(out["thumbnail"], labelled)
        if view:
            pages.write_view(out["view"], labelled, report=report, title=os.path.basename(path))
        io.write_json(out["report"], report)
        grids = report.get("grids", [])
        row.update(status="ok", output=out["ply"], report=out["report"], grids=len(grids),
                   elements=sum(g.get("elements", 0) for g in grids), seconds=time.perf_counter() - t0)
    except (RegridError, OSError, ValueError, RuntimeError, MemoryError) as exc:
        row.update(status="failed", error=str(exc).strip().replace("\n", " "), seconds=time.perf_counter() - t0)
    except Exception as exc:  # pymeshlab raises its own exception types; one file must not stop the batch
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}", seconds=time.perf_counter() - t0)
    return row


def _on_worker(path, out_dir, script, values, prepare_values, figure, view):
    """The dask task of one file: the worker's thread limits, then :func:`process_one`."""
    from . import cluster

    cluster.prepare_worker()
    row = process_one(path, out_dir, script, values, prepare_values, figure=figure, view=view)
    row["worker"] = cluster.worker_address() or row["worker"]
    return row


def _finished_row(path, out):
    """The summary row of a file finished by an earlier run (its grids read back from its report)."""
    row = {"input": path, "status": "skipped", "output": out["ply"], "report": out["report"]}
    try:
        with open(out["report"]) as fh:
            grids = json.load(fh).get("grids", [])
        row.update(grids=len(grids), elements=sum(g.get("elements", 0) for g in grids))
    except (OSError, ValueError):
        pass                                    # an unreadable old report: the row says skipped only
    return row


def run_batch(pattern, out_dir, *, script=None, jobs=1, scheduler=None, force=False, values=None,
              prepare_values=None, figures=False, views=False, quiet=False):
    """Run the batch; prints a summary table, writes ``summary.json`` and ``index.html``.

    ``scheduler`` (``tcp://HOST:PORT`` or ``local:N``) runs the files on a
    dask.distributed cluster instead of ``jobs`` local processes. Returns the
    exit status: 0, or 1 if any file failed.
    """
    from . import mlx, pages
    from .progress import ProgressBar

    files = find_inputs(pattern)
    if jobs < 1:
        raise InputFileError(f"--jobs must be >= 1; got {jobs}.")
    if scheduler is not None:
        from . import cluster

        cluster.parse_scheduler(scheduler)     # a bad value fails before any work
        if jobs != 1:
            raise InvalidParameterError(f"--jobs {jobs} and --scheduler {scheduler} exclude each other; "
                                        "the cluster's workers are the parallelism.")
    if script and figures:
        raise InvalidParameterError("--figures draws the stages of the default detection; it does not apply "
                                    "with --script.")
    if script:
        mlx.parse_script(script)               # validate once before any file runs
    os.makedirs(out_dir, exist_ok=True)
    todo, rows = [], []
    for f in files:
        out = _outputs(f, out_dir)
        if not force and os.path.exists(out["ply"]) and os.path.exists(out["report"]):
            rows.append(_finished_row(f, out))
        else:
            todo.append(f)
    _remove_stale_temporaries(todo, out_dir)
    bar = ProgressBar(quiet=quiet, prefix="batch ")
    options = (script, values, prepare_values, figures, views)
    if todo:
        bar(0.0, f"0/{len(todo)}")
    if scheduler is not None and todo:
        rows += _run_on_cluster(todo, out_dir, options, scheduler, bar)
    elif jobs == 1 or len(todo) <= 1:
        for done, f in enumerate(todo, start=1):
            rows.append(process_one(f, out_dir, *options[:3], figure=figures, view=views))
            bar(done / len(todo), f"{done}/{len(todo)} {os.path.basename(f)}")
    else:
        # "spawn", not fork: the parent may already run numba's OpenMP threads,
        # and a forked child of a multi-threaded process can deadlock.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            futures = {pool.submit(process_one, f, out_dir, *options[:3], figure=figures, view=views): f
                       for f in todo}
            for done, fut in enumerate(as_completed(futures), start=1):
                try:
                    rows.append(fut.result())
                except Exception as exc:  # a worker died (e.g. killed): that file failed, the rest go on
                    rows.append({"input": futures[fut], "status": "failed",
                                 "error": f"worker process failed: {type(exc).__name__}: {exc}"})
                bar(done / len(todo), f"{done}/{len(todo)}")
    bar.close()
    _remove_stale_temporaries(todo, out_dir)    # of attempts killed with their worker
    order = {f: i for i, f in enumerate(files)}
    rows.sort(key=lambda r: order[r["input"]])
    summary = {"version": 1, "inputs": len(files),
               "ok": sum(r["status"] == "ok" for r in rows),
               "skipped": sum(r["status"] == "skipped" for r in rows),
               "failed": sum(r["status"] == "failed" for r in rows), "files": rows}
    io.write_json(os.path.join(out_dir, "summary.json"), summary)
    pages.write_index(os.path.join(out_dir, "index.html"), summary, out_dir)
    if not quiet:
        _print_table(rows, sys.stderr)
    return 1 if summary["failed"] else 0


def _run_on_cluster(todo, out_dir, options, scheduler, bar):
    """One dask task per file (paths and parameters only); rows in the order the tasks finish."""
    from . import cluster

    rows = []
    with cluster.connect(scheduler) as client:
        futures = {}
        for f in todo:
            key = f"regrid-batch-{os.path.basename(f)}-{uuid.uuid4().hex[:8]}"
            fut = client.submit(_on_worker, os.path.abspath(f), os.path.abspath(out_dir), *options, key=key,
                                pure=False)
            futures[fut] = f
        for done, fut in enumerate(cluster.as_completed(list(futures)), start=1):
            f = futures[fut]
            try:
                row = dict(fut.result(), input=f)
            except Exception as exc:  # KilledWorker: the file's workers died more often than the scheduler allows
                row = {"input": f, "status": "failed",
                       "error": f"worker failed: {type(exc).__name__}: {str(exc).strip().splitlines()[0]}"}
            rows.append(row)
            bar(done / len(todo), f"{done}/{len(todo)} {os.path.basename(f)}")
    return rows


def _remove_stale_temporaries(files, out_dir):
    for f in files:
        for path in _outputs(f, out_dir).values():
            io.remove_stale_temporaries(path)


def _print_table(rows, stream):
    w = max(len(os.path.basename(r["input"])) for r in rows)
    stream.write(f"{'file':<{w}}  {'status':<8} {'elements':>8}  detail\n")
    for r in rows:
        detail = r.get("error", "") if r["status"] == "failed" else r.get("output", "")
        el = r.get("elements", "")
        stream.write(f"{os.path.basename(r['input']):<{w}}  {r['status']:<8} {el!s:>8}  {detail}\n")
