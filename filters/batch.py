"""``regrid batch``: many files, one failure never stops the others, finished files skipped.

Each input ``NAME.ext`` gives ``OUT_DIR/NAME.ply`` and ``OUT_DIR/NAME.json``
(written atomically, the JSON last, so an existing JSON marks a finished
file); ``OUT_DIR/summary.json`` lists every file's status. ``--jobs N`` runs
files in a process pool.
"""

import glob
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

from . import io
from .errors import InputFileError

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
    stem = os.path.splitext(os.path.basename(path))[0]
    return os.path.join(out_dir, stem + ".ply"), os.path.join(out_dir, stem + ".json")


def process_one(path, out_dir, script, values, prepare_values):
    """Process one file; returns a status dict (never raises for a bad file)."""
    from regrid.errors import RegridError

    from . import commands

    ply, rep = _outputs(path, out_dir)
    t0 = time.perf_counter()
    try:
        if script:
            report = commands.run_mlx(script, path, ply, report=None)
        else:
            report, _ = commands.detect_one(path, ply, values=values, prepare_values=prepare_values)
            report.pop("detected", None), report.pop("reason", None)
        io.write_json(rep, report)
        grids = report.get("grids", [])
        return {"input": path, "status": "ok", "output": ply, "report": rep, "grids": len(grids),
                "elements": sum(g.get("elements", 0) for g in grids), "seconds": time.perf_counter() - t0}
    except (RegridError, OSError, ValueError, RuntimeError, MemoryError) as exc:
        return {"input": path, "status": "failed", "error": str(exc).strip().replace("\n", " "),
                "seconds": time.perf_counter() - t0}
    except Exception as exc:  # pymeshlab raises its own exception types; one file must not stop the batch
        return {"input": path, "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                "seconds": time.perf_counter() - t0}


def run_batch(pattern, out_dir, *, script=None, jobs=1, force=False, values=None, prepare_values=None,
              quiet=False, debug=False):
    """Run the batch; prints a summary table, writes ``summary.json``; exit status 0, or 1 if any failed."""
    from . import mlx
    from .progress import ProgressBar

    files = find_inputs(pattern)
    if jobs < 1:
        raise InputFileError(f"--jobs must be >= 1; got {jobs}.")
    if script:
        mlx.parse_script(script)               # validate once before any file runs
    os.makedirs(out_dir, exist_ok=True)
    todo, rows = [], []
    for f in files:
        ply, rep = _outputs(f, out_dir)
        if not force and os.path.exists(ply) and os.path.exists(rep):
            rows.append({"input": f, "status": "skipped", "output": ply, "report": rep})
        else:
            todo.append(f)
    bar = ProgressBar(quiet=quiet, prefix="batch ")
    done = 0
    if todo:
        bar(0.0, f"0/{len(todo)}")
    if jobs == 1 or len(todo) <= 1:
        for f in todo:
            rows.append(process_one(f, out_dir, script, values, prepare_values))
            done += 1
            bar(done / len(todo), f"{done}/{len(todo)} {os.path.basename(f)}")
    else:
        # "spawn", not fork: the parent may already run numba's OpenMP threads,
        # and a forked child of a multi-threaded process can deadlock.
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
            futures = {pool.submit(process_one, f, out_dir, script, values, prepare_values): f for f in todo}
            for fut in as_completed(futures):
                try:
                    rows.append(fut.result())
                except Exception as exc:  # a worker died (e.g. killed): that file failed, the rest go on
                    rows.append({"input": futures[fut], "status": "failed",
                                 "error": f"worker process failed: {type(exc).__name__}: {exc}"})
                done += 1
                bar(done / len(todo), f"{done}/{len(todo)}")
    bar.close()
    order = {f: i for i, f in enumerate(files)}
    rows.sort(key=lambda r: order[r["input"]])
    summary = {"version": 1, "inputs": len(files),
               "ok": sum(r["status"] == "ok" for r in rows),
               "skipped": sum(r["status"] == "skipped" for r in rows),
               "failed": sum(r["status"] == "failed" for r in rows), "files": rows}
    io.write_json(os.path.join(out_dir, "summary.json"), summary)
    if not quiet:
        _print_table(rows, sys.stderr)
    return 1 if summary["failed"] else 0


def _print_table(rows, stream):
    w = max(len(os.path.basename(r["input"])) for r in rows)
    stream.write(f"{'file':<{w}}  {'status':<8} {'elements':>8}  detail\n")
    for r in rows:
        detail = r.get("error", "") if r["status"] == "failed" else r.get("output", "")
        el = r.get("elements", "")
        stream.write(f"{os.path.basename(r['input']):<{w}}  {r['status']:<8} {el!s:>8}  {detail}\n")
