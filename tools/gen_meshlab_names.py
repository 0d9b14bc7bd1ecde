#!/usr/bin/env python3
"""Regenerate ``filters/meshlab_names.json``: MeshLab display names -> pymeshlab names.

pymeshlab exposes no mapping from the filter names MeshLab writes in ``.mlx``
scripts ("Remove Duplicate Vertices") to its Python function names
(``meshing_remove_duplicate_vertices``), and ``.mlx`` files use MeshLab's
camelCase parameter names (``MinComponentDiag``) while ``apply_filter`` takes
lower-cased ones (``mincomponentdiag``). This script derives the exact mapping
from pymeshlab itself: for every name in ``pymeshlab.filter_list()`` it applies
the filter with its defaults on a small mesh in a fresh ``MeshSet`` and saves
the filter script, which MeshLab writes with the display name and the MeshLab
parameter names and types. Python parameter names and defaults come from
``MeshSet.filter_parameter_values``.

Each filter runs in a worker subprocess (some filters crash or hang on a toy
mesh); a filter that cannot be applied is listed under ``"unmapped"``.

Usage::

    python tools/gen_meshlab_names.py [-o filters/meshlab_names.json] [--timeout 20]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT_OUT = os.path.join(os.path.dirname(HERE), "filters", "meshlab_names.json")

_WORKER = r"""
import json, sys, os, tempfile
import pymeshlab

def setup(ms, kind):
    if kind == "mesh":
        ms.create_sphere(subdiv=2)
        ms.create_sphere(subdiv=1)           # a second layer for two-mesh filters
        ms.set_current_mesh(0)
    elif kind == "attributes":               # colour / quality / texture filters need them
        ms.create_sphere(subdiv=2)
        ms.compute_scalar_by_function_per_vertex(q="x")
        ms.compute_color_by_function_per_vertex()
        ms.compute_scalar_by_function_per_face(q="fnx")
        ms.compute_color_by_function_per_face()
    elif kind == "points":
        ms.create_sphere_points(pointnum=200)

def _py_type(v):
    name = type(v).__name__
    if name in ("bool", "int", "float", "str"):
        return name
    if name == "ndarray":
        return "array" + str(list(v.shape))
    return name

tmp = tempfile.mkdtemp()
for line in sys.stdin:
    name = line.strip()
    if not name:
        continue
    out = {"python": name}
    for kind in ("mesh", "attributes", "points"):
        ms = pymeshlab.MeshSet()
        try:
            setup(ms, kind)
            defaults = ms.filter_parameter_values(name)
            out["python_params"] = {k: _py_type(v) for k, v in defaults.items()}
            ms.clear_filter_script()
            ms.apply_filter(name)
            path = os.path.join(tmp, "s.mlx")
            ms.save_filter_script(path)
            out["script"] = open(path).read()
            break
        except Exception as exc:
            out["error"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
    sys.stdout.write("@@REC@@" + json.dumps(out) + "\n")
    sys.stdout.flush()
"""


def _run_worker(names, timeout):
    """Yield one record per name, restarting the worker after a crash or hang."""
    pending = list(names)
    while pending:
        proc = subprocess.Popen(
            [sys.executable, "-c", _WORKER],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        name = pending[0]
        try:
            while pending:
                name = pending[0]
                proc.stdin.write(name + "\n")
                proc.stdin.flush()
                line = _readline(proc, timeout)
                if line is None:
                    raise RuntimeError("hang or crash")
                pending.pop(0)
                yield json.loads(line)
        except (RuntimeError, BrokenPipeError):
            pending.pop(0)
            yield {"python": name, "error": "worker crashed or timed out"}
        finally:
            proc.kill()
            proc.wait()


def _readline(proc, timeout):
    import selectors

    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    import time

    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0 or not sel.select(left):
            return None
        line = proc.stdout.readline()
        if not line:
            return None
        if line.startswith("@@REC@@"):     # pymeshlab prints its own lines to stdout
            return line[len("@@REC@@"):]


def _parse_script(text, python_params):
    """Display name and parameter table of the last filter in a saved script."""
    root = ET.fromstring(text)
    filters = root.findall("filter")
    if not filters:
        return None
    node = filters[-1]
    lower = {k.lower(): k for k in python_params}
    params = {}
    for p in node.findall("Param"):
        mlx_name = p.get("name")
        python = lower.get(mlx_name.lower(), lower.get(mlx_name.lower() + "_"))   # lambda -> lambda_
        entry = {"python": python, "type": p.get("type")}
        if p.get("type") == "RichEnum":
            n = int(p.get("enum_cardinality", 0))
            entry["choices"] = [p.get(f"enum_val{i}") for i in range(n)]
        params[mlx_name] = entry
    return node.get("name"), params


def generate(timeout=20.0):
    import pymeshlab

    names = sorted(pymeshlab.filter_list())
    table, unmapped = {}, {}
    for rec in _run_worker(names, timeout):
        parsed = _parse_script(rec["script"], rec.get("python_params", {})) if "script" in rec else None
        if parsed is None:
            unmapped[rec["python"]] = rec.get("error", "not recorded in the filter script")
            continue
        display, params = parsed
        table[display] = {"python": rec["python"], "params": params}
    return {
        "generator": "tools/gen_meshlab_names.py",
        "pymeshlab": _pymeshlab_version(),
        "filters": dict(sorted(table.items())),
        "unmapped": dict(sorted(unmapped.items())),
    }


def _pymeshlab_version():
    try:
        from importlib.metadata import version

        return version("pymeshlab")
    except Exception:  # metadata missing in odd installs: the table still works
        return "unknown"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=DEFAULT_OUT)
    ap.add_argument("--timeout", type=float, default=20.0, help="seconds per filter")
    args = ap.parse_args(argv)
    data = generate(args.timeout)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(args.output)), suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=1, sort_keys=False)
        fh.write("\n")
    os.replace(tmp, args.output)
    print(f"{len(data['filters'])} filters mapped, {len(data['unmapped'])} unmapped -> {args.output}")


if __name__ == "__main__":
    main()
