"""MeshLab ``.mlx`` filter scripts: parse and validate fully, then run; write scripts.

A script mixes MeshLab's own filters (by the display name MeshLab writes,
e.g. "Remove Duplicate Vertices"; run with ``ms.apply_filter(python_name,
**params)``) and regrid's filters (by display label, e.g. "Regularity: Detect
and Label", or snake_case name). MeshLab names and camelCase parameter names
are translated with ``meshlab_names.json``, generated from pymeshlab itself by
``tools/gen_meshlab_names.py``.

The whole script is parsed and validated (filter names, parameter names,
types and values) before its first filter runs; pymeshlab's own
``load_filter_script`` accepts unknown names and fails midway, so it is not
used. Every error names the file, the filter step, its line and the parameter:
``detect.mlx, filter 2 ("Regularity: Detect and Label"), line 7: unknown
parameter 'n_landmark'; did you mean 'n_landmarks'? known: ...``

Lengths: a ``RichAbsPerc`` value is in mesh units, as MeshLab writes it; a
``RichPercentage`` value is a percentage of the current mesh's bounding-box
diagonal when the filter runs (MeshLab's Percentage value type), so a script
written with it works whatever unit the scan is in (the shipped scripts do).
"""

import functools
import json
import os
import xml.parsers.expat
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

from regrid.errors import InvalidParameterError
from regrid.result import jsonable

from . import meshset
from ._declare import REGISTRY, Percentage, current_label, unknown_name_message
from .errors import FilterError, ScriptError

__all__ = ["Step", "parse_script", "run_script", "write_script", "script_text", "meshlab_names",
           "shipped_scripts", "resolve_script"]

_NAMES_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "meshlab_names.json")
# The shipped scripts: next to this module in an installed wheel (package data of
# regrid.filters.meshlab_scripts), at the repository root in a source checkout.
_SCRIPT_DIRS = (os.path.join(os.path.dirname(os.path.abspath(__file__)), "meshlab_scripts"),
                os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "meshlab_scripts"))
_STRING_TYPES = ("RichString", "RichFileOpen", "RichFileSave", "RichOpenFile", "RichSaveFile")


@functools.lru_cache(maxsize=1)
def meshlab_names():
    """The generated table: ``{"filters": {display name: {"python", "params"}}, ...}``."""
    with open(_NAMES_PATH) as fh:
        return json.load(fh)


def shipped_scripts():
    """The shipped ``.mlx`` scripts: ``{name: (path, one-line description)}``, name without ``.mlx``.

    The description is the first line of the script's leading comment, less its
    ``NAME.mlx:`` prefix.
    """
    folder = next((d for d in _SCRIPT_DIRS if os.path.isdir(d)), None)
    if folder is None:
        return {}
    out = {}
    for entry in sorted(os.listdir(folder)):
        if not entry.endswith(".mlx"):
            continue
        path = os.path.join(folder, entry)
        with open(path, encoding="utf-8", errors="replace") as fh:
            text = fh.read(4096)
        start = text.find("<!--")
        lines = text[start + 4:].strip().splitlines() if start >= 0 else []
        first = lines[0].strip() if lines else ""
        if first.startswith(entry + ":"):
            first = first[len(entry) + 1:].strip()
        out[entry[:-4]] = (path, first)
    return out


def resolve_script(script):
    """The path of ``script``: an existing file as given, else a shipped script by name
    (``detect`` or ``detect.mlx``, :func:`shipped_scripts`).

    Raises
    ------
    ScriptError
        Neither a file nor a shipped name; the message lists the shipped names.
    """
    script = os.fspath(script)
    if os.path.exists(script):
        return script
    shipped = shipped_scripts()
    name = script[:-4] if script.endswith(".mlx") else script
    if os.path.basename(name) == name and name in shipped:
        return shipped[name][0]
    known = ", ".join(shipped) or "none found"
    raise ScriptError(f"{script}: no such file, and not the name of a shipped script "
                      f"(shipped: {known}; `regrid scripts` lists them).")


@dataclass
class Step:
    """One validated ``<filter>`` of a script.

    index : 1-based position; name : as written; line : line of ``<filter>``;
    kind : ``"regrid"`` or ``"meshlab"``; target : regrid filter name or
    pymeshlab function name; params : checked keyword arguments.
    """

    index: int
    name: str
    line: int
    kind: str
    target: str
    params: dict = field(default_factory=dict)


def _where(path, index, name, line):
    return f'{os.path.basename(str(path))}, filter {index} ("{name}"), line {line}'


def _read_xml(path, text):
    """Minimal expat parse keeping line numbers: [(name, line, attrs, [(attrs, line), ...])]."""
    base = os.path.basename(str(path))
    filters, stack = [], []
    parser = xml.parsers.expat.ParserCreate()
    state = {"root": None}

    def start(tag, attrs):
        line = parser.CurrentLineNumber
        if state["root"] is None:
            state["root"] = tag
            if tag != "FilterScript":
                raise ScriptError(f"{base}, line {line}: root element is <{tag}>; a MeshLab script starts "
                                  "with <FilterScript>.")
        elif tag in ("filter", "xmlfilter") and stack == ["FilterScript"]:
            filters.append({"name": attrs.get("name"), "line": line, "params": [], "tag": tag})
        elif tag in ("Param", "xmlparam") and len(stack) == 2 and stack[1] in ("filter", "xmlfilter"):
            filters[-1]["params"].append((attrs, line))
        stack.append(tag)

    def end(tag):
        stack.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(text, True)
    except xml.parsers.expat.ExpatError as exc:
        raise ScriptError(f"{base}: not a valid XML file (line {exc.lineno}, column {exc.offset}: "
                          f"{xml.parsers.expat.ErrorString(exc.code)}).") from None
    if state["root"] is None:
        raise ScriptError(f"{base}: empty script (no <FilterScript> element).")
    return filters


def parse_script(path, *, text=None):
    """Parse and fully validate an ``.mlx`` script; returns the list of :class:`Step`.

    Raises
    ------
    ScriptError
        Missing/unreadable file, not XML, unknown filter, unknown parameter,
        wrong parameter type or value; the message names the file, the filter
        step, its line and the parameter, with the nearest known names.
    """
    base = os.path.basename(str(path))
    if text is None:
        if not os.path.exists(path):
            raise ScriptError(f"{base}: no such file.")
        try:
            with open(path, "rb") as fh:
                text = fh.read()
        except OSError as exc:
            raise ScriptError(f"{base}: cannot read the script ({exc.strerror}).") from None
    raw = _read_xml(path, text)
    if not raw:
        raise ScriptError(f"{base}: the script contains no <filter> elements.")
    table = meshlab_names()["filters"]
    by_python = {v["python"]: k for k, v in table.items()}
    labels = {f.label: f for f in REGISTRY.values()}
    steps = []
    for i, f in enumerate(raw, start=1):
        name = f["name"]
        where = _where(path, i, name, f["line"])
        if not name:
            raise ScriptError(f"{where}: <filter> has no 'name' attribute.")
        name = current_label(name)
        if name in labels or name in REGISTRY:
            fdef = labels.get(name) or REGISTRY[name]
            steps.append(Step(i, name, f["line"], "regrid", fdef.name, _regrid_params(fdef, f, where, path, i, name)))
        elif name in table or name in by_python:
            display = name if name in table else by_python[name]
            entry = table[display]
            steps.append(Step(i, name, f["line"], "meshlab", entry["python"],
                              _meshlab_params(entry, f, path, i, name)))
        else:
            known = sorted(labels) + sorted(table)
            raise ScriptError(f"{where}: " + unknown_name_message("filter", name, known, max_known=8))
    return steps


def _param_where(path, i, name, line):
    return _where(path, i, name, line)


def _regrid_params(fdef, f, where, path, i, name):
    known = fdef.param_map
    values = {}
    for attrs, line in f["params"]:
        pw = _param_where(path, i, name, line)
        pname = attrs.get("name")
        if pname not in known:
            raise ScriptError(f"{pw}: " + unknown_name_message("parameter", str(pname), list(known)))
        p = known[pname]
        ptype = attrs.get("type")
        relative = isinstance(p, Percentage) and ptype == "RichPercentage"  # % of the bounding-box diagonal
        if ptype is not None and ptype != p.mlx_type and not relative:
            raise ScriptError(f"{pw}: parameter {pname!r} has type {ptype}; {fdef.label} declares {p.mlx_type}.")
        if "value" not in attrs:
            raise ScriptError(f"{pw}: parameter {pname!r} has no 'value' attribute.")
        try:
            values[pname] = p.from_mlx(attrs["value"], fdef.label, mlx_type=ptype)
        except InvalidParameterError as exc:
            raise ScriptError(f"{pw}: {exc}") from None
    try:
        fdef.check_params(values, caller=fdef.label)
    except InvalidParameterError as exc:
        raise ScriptError(f"{where}: {exc}") from None
    return values


def _meshlab_params(entry, f, path, i, name):
    known = entry["params"]
    values = {}
    for attrs, line in f["params"]:
        pw = _param_where(path, i, name, line)
        pname = attrs.get("name")
        if pname not in known:
            lower = {k.lower(): k for k in known}
            if str(pname).lower() in lower:                     # tolerate pymeshlab's lower-cased names
                pname = lower[str(pname).lower()]
            else:
                raise ScriptError(f"{pw}: " + unknown_name_message("parameter", str(pname), list(known)))
        spec = known[pname]
        if spec["python"] is None:
            raise ScriptError(f"{pw}: parameter {pname!r} of {name!r} has no pymeshlab equivalent.")
        ptype = attrs.get("type") or spec["type"]
        if ptype != spec["type"]:
            raise ScriptError(f"{pw}: parameter {pname!r} has type {ptype}; {name!r} expects {spec['type']}.")
        values[spec["python"]] = _meshlab_value(ptype, attrs, spec, pw, pname)
    return values


def _meshlab_value(ptype, attrs, spec, pw, pname):
    import pymeshlab

    def bad(expect):
        shown = {k: v for k, v in attrs.items() if k not in ("description", "tooltip", "name", "type")}
        raise ScriptError(f"{pw}: parameter {pname!r} ({ptype}) must be {expect}; got {shown}.")

    value = attrs.get("value")
    try:
        if ptype == "RichInt" or ptype == "RichMesh":
            return int(value)
        if ptype in ("RichFloat", "RichDynamicFloat"):
            x = float(value)
            if not np.isfinite(x):
                bad("a finite float")
            return x
        if ptype in ("RichAbsPerc", "RichPercentage"):
            x = float(value)
            if not np.isfinite(x):
                bad("a finite length")
            if ptype == "RichPercentage":                      # % of the bounding-box diagonal
                return pymeshlab.PercentageValue(x)
            return pymeshlab.PureValue(x)                      # MeshLab writes the absolute value
        if ptype == "RichBool":
            t = str(value).strip().lower()
            if t not in ("true", "false", "1", "0"):
                bad("true or false")
            return t in ("true", "1")
        if ptype == "RichEnum":
            k = int(value)
            choices = spec.get("choices") or []
            if choices:
                if not 0 <= k < len(choices):
                    bad(f"an index in [0, {len(choices) - 1}] ({', '.join(choices)})")
                return choices[k]
            return k
        if ptype in _STRING_TYPES:
            if value is None:
                bad("a string value")
            return str(value)
        if ptype == "RichColor":
            return pymeshlab.Color(*(int(attrs[c]) for c in ("r", "g", "b", "a")))
        if ptype in ("RichPosition", "RichDirection", "RichPoint3f"):
            return np.array([float(attrs[c]) for c in ("x", "y", "z")])
        if ptype == "RichMatrix44f":
            return np.array([float(attrs[f"val{k}"]) for k in range(16)]).reshape(4, 4)
    except ScriptError:
        raise
    except (TypeError, ValueError, KeyError):
        bad({"RichInt": "an int", "RichMesh": "a mesh id (int)", "RichEnum": "an enum index (int)"}.get(
            ptype, "a number" if "Float" in ptype or "Perc" in ptype else f"a valid {ptype}"))
    raise ScriptError(f"{pw}: parameter {pname!r} has type {ptype}, which regrid cannot pass to pymeshlab.")


def run_script(ms, steps, *, path="script.mlx", progress=None):
    """Run validated steps on ``ms``; returns ``[{"filter", "kind", "result"}, ...]``.

    Raises
    ------
    FilterError
        A filter failed; the message names the file, step and filter.
    """
    return run_script_with_details(ms, steps, path=path, progress=progress)[0]


def run_script_with_details(ms, steps, *, path="script.mlx", progress=None):
    """:func:`run_script`, returning ``(results, details)``: ``details[k]`` what step ``k``'s filter
    returns beyond its dict (see :func:`meshset.run_filter_with_details`; None for most filters)."""
    import pymeshlab

    from regrid._progress import subprogress

    out, details = [], []
    for k, step in enumerate(steps):
        sub = subprogress(progress, k / len(steps), (k + 1) / len(steps))
        sub(0.0, step.name)
        try:
            if step.kind == "regrid":
                res, detail = meshset.run_filter_with_details(ms, REGISTRY[step.target], step.params, progress=sub)
            else:
                res, detail = ms.apply_filter(step.target, **step.params), None
        except pymeshlab.PyMeshLabException as exc:
            msg = str(exc).strip().replace("\n", " ")
            raise FilterError(f"{_where(path, step.index, step.name, step.line)}: {msg}") from exc
        except FilterError as exc:
            raise FilterError(f"{_where(path, step.index, step.name, step.line)}: {exc}") from exc
        out.append({"filter": step.name, "kind": step.kind, "result": jsonable(res)})
        details.append(detail)
    return out, details


def script_text(filters, *, diagonal, header=None):
    """MeshLab-style ``.mlx`` text for ``[(regrid filter name, values dict), ...]``.

    Percentage values are written as ``RichAbsPerc`` absolute values using
    ``diagonal`` (the bounding-box diagonal of the mesh they apply to).
    """
    lines = ["<!DOCTYPE FilterScript>"]
    if header:
        lines.append("<!--")
        lines += ["  " + h.replace("--", "- -") for h in header.splitlines()]
        lines.append("-->")
    lines.append("<FilterScript>")
    for name, values in filters:
        fdef = REGISTRY[name]
        checked = fdef.check_params(values)
        lines.append(f" <filter name={quoteattr(fdef.label)}>")
        for p in fdef.params:
            attrs = p.mlx_attributes(checked[p.name], diagonal=diagonal)
            body = " ".join(f"{k}={quoteattr(str(v))}" for k, v in attrs.items())
            lines.append(f"  <Param {body}/>")
        lines.append(" </filter>")
    lines.append("</FilterScript>")
    return "\n".join(lines) + "\n"


def write_script(path, filters, *, diagonal, header=None):
    """Write :func:`script_text` atomically to ``path``."""
    from .io import atomic_path

    text = script_text(filters, diagonal=diagonal, header=header)
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            fh.write(text)
