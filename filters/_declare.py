"""Filter declarations: typed params, parameter groups, MeshLab categories, ``@filter_def``, ``REGISTRY``.

The param kinds live in :mod:`filters._params` and are re-exported here.

One declaration per filter; the Python signature check, CLI options, ``.mlx``
parsing and validation, the filter list and ``docs/filters.md`` are all derived
from it (see docs/STYLE.md section 4).

Groups
------
Every param names one of :data:`GROUPS` (``group="flattening"``); ``--help``,
``regrid filters`` and ``docs/filters.md`` list a filter's params by group, in
the order of :data:`GROUPS`.

Optional ("auto") parameters
----------------------------
A param declared with ``auto="what it means"`` is optional: ``None`` asks the
filter to derive the value (usually from the mesh), and the declared default
is often ``None``. The three front ends spell it

- Python: ``n_smooth=None`` (or leave the keyword out when the default is None);
- command line: ``--n-smooth auto`` (or leave the option out);
- ``.mlx``: ``value`` = the param's ``mlx_auto`` number (``-1`` for ``n_smooth``),
  written on export and read back as None, since MeshLab's ``RichInt`` /
  ``RichFloat`` / ``RichAbsPerc`` hold a number and MeshLab must still load the
  script; ``mlx_auto`` lies outside the param's range, so no explicit value is
  lost. A hand-written ``value="auto"`` is read as None too.

``mlx_auto`` is the sentinel these params took before they were optional
(``-1`` or ``0``): old ``.mlx`` scripts keep their meaning, and Python or CLI
values equal to it still mean auto but warn with DeprecationWarning.
"""

import difflib
import enum
import functools
import inspect
import numbers
import warnings
from dataclasses import dataclass, field

from regrid.errors import InvalidParameterError
from ._params import AUTO, Absolute, Bool, Enum, Float, Int, Param, Percentage, String, Subset

__all__ = [
    "Category",
    "GROUPS",
    "AUTO",
    "Param",
    "Int",
    "Subset",
    "Float",
    "Bool",
    "Enum",
    "Percentage",
    "String",
    "Absolute",
    "FilterDef",
    "filter_def",
    "REGISTRY",
    "get_filter",
    "suggest",
    "unknown_name_message",
]


class Category(enum.Flag):
    """MeshLab's ``FilterClass`` names (``filter_plugin.h``); combine with ``|``."""

    GENERIC = enum.auto()
    SELECTION = enum.auto()
    CLEANING = enum.auto()
    REMESHING = enum.auto()
    FACE_COLORING = enum.auto()
    VERTEX_COLORING = enum.auto()
    QUALITY = enum.auto()
    MEASURE = enum.auto()
    SMOOTHING = enum.auto()
    NORMAL = enum.auto()
    LAYER = enum.auto()
    SAMPLING = enum.auto()
    TEXTURE = enum.auto()
    POINT_SET = enum.auto()
    RANGE_MAP = enum.auto()

    @property
    def meshlab_names(self):
        """``["Quality", "VertexColoring"]``: the MeshLab spelling of each member."""
        return [_MESHLAB_NAMES[m] for m in Category if m in self]


_MESHLAB_NAMES = {
    Category.GENERIC: "Generic",
    Category.SELECTION: "Selection",
    Category.CLEANING: "Cleaning",
    Category.REMESHING: "Remeshing",
    Category.FACE_COLORING: "FaceColoring",
    Category.VERTEX_COLORING: "VertexColoring",
    Category.QUALITY: "Quality",
    Category.MEASURE: "Measure",
    Category.SMOOTHING: "Smoothing",
    Category.NORMAL: "Normal",
    Category.LAYER: "Layer",
    Category.SAMPLING: "Sampling",
    Category.TEXTURE: "Texture",
    Category.POINT_SET: "PointSet",
    Category.RANGE_MAP: "RangeMap",
}

#: Parameter groups, in the order ``--help`` and the docs list them: name -> what its params set.
GROUPS = {
    "scan preparation": "Cleaning and resampling with MeshLab's own filters, before detection.",
    "flattening": "Geodesic distances and the landmark-MDS flattening (paper section 3.1).",
    "descriptor": "The detail descriptor and its image (section 3.2).",
    "grid search": "Accumulation, generators, phase and validation (sections 3.2-3.3).",
    "element": "The element an application maps onto the grid (section 4).",
    "application": "How an application changes the mesh (section 4).",
    "output": "What else is written to the mesh.",
}


def suggest(name, known, n=3):
    """Nearest names to ``name`` among ``known`` (difflib), best first."""
    known = list(known)
    close = difflib.get_close_matches(name, known, n=n, cutoff=0.6)
    if not close:
        lower = {k.lower(): k for k in known}
        close = [lower[k] for k in difflib.get_close_matches(name.lower(), list(lower), n=n, cutoff=0.5)]
    return close


def unknown_name_message(kind, name, known, *, max_known=12):
    """``unknown parameter 'n_landmark'; did you mean 'n_landmarks'? known: a, b, ...``"""
    known = list(known)
    close = suggest(name, known)
    text = f"unknown {kind} {name!r}"
    if close:
        text += "; did you mean " + " or ".join(repr(c) for c in close) + "?"
    shown = ", ".join(known[:max_known]) + (", ..." if len(known) > max_known else "")
    return text + (f" known: {shown}" if known else " (none known)")


#: Every declared filter by name, in declaration order.
REGISTRY = {}


@dataclass(frozen=True)
class FilterDef:
    """One declared filter: name, display label, category, description, params, implementation."""

    name: str
    label: str
    category: Category
    description: str
    params: tuple
    func: object = field(repr=False)
    returns: str = ""
    #: The implementation returns ``(dict, details)``: the dict, and what the command line needs
    #: beyond it (the detection, the meshes before and after); see :func:`meshset.run_filter_with_details`.
    details: bool = False

    @property
    def param_map(self):
        return {p.name: p for p in self.params}

    def check_params(self, kwargs, *, caller=None):
        """Check a keyword dict: unknown names, types and ranges; fill defaults.

        Returns the full dict of checked values (Percentages not yet resolved).
        """
        caller = caller or self.name
        known = self.param_map
        for key in kwargs:
            if key not in known:
                raise InvalidParameterError(
                    f"{caller}: " + unknown_name_message("parameter", key, list(known))
                )
        values = {}
        for p in self.params:
            values[p.name] = p.check(kwargs[p.name], caller) if p.name in kwargs else p.check(p.default, caller)
        return values

    def params_by_group(self):
        """``[(group, [params])]`` in the order of :data:`GROUPS` (declaration order within a group)."""
        return [(g, [p for p in self.params if p.group == g]) for g in GROUPS
                if any(p.group == g for p in self.params)]

    def resolve(self, values, diagonal):
        """Percentages -> mesh units (the values the implementation receives)."""
        out = dict(values)
        for p in self.params:
            if isinstance(p, Percentage):
                out[p.name] = p.resolve(values[p.name], diagonal)
        return out


def _declared_signature(params):
    sig = [inspect.Parameter("ms", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
    for p in params:
        sig.append(inspect.Parameter(p.name, inspect.Parameter.KEYWORD_ONLY, default=p.default))
    sig.append(inspect.Parameter("progress", inspect.Parameter.KEYWORD_ONLY, default=None))
    return inspect.Signature(sig)


def _check_mlx_auto(name, p):
    """An optional param's ``mlx_auto`` must be a number outside its range (else a value would read as auto)."""
    if not isinstance(p.mlx_auto, numbers.Real) or isinstance(p.mlx_auto, bool):
        raise TypeError(f"filter {name}: optional parameter {p.name!r} needs a number mlx_auto "
                        "(its value in .mlx files for None)")
    try:
        p._check(p.mlx_auto, "")
    except InvalidParameterError:
        return
    raise TypeError(f"filter {name}: mlx_auto {p.mlx_auto!r} of {p.name!r} is a valid value; it must lie "
                    "outside the range")


def filter_def(*, name, label, category, description, params, returns="", details=False):
    """Declare a filter and register it in :data:`REGISTRY`.

    The decorated function must have the signature
    ``func(ms, *, <one keyword-only argument per declared param>, progress=None)``;
    this is checked here, at import time. The returned callable checks its
    keyword arguments against the declaration, resolves Percentages against
    the current mesh and calls the implementation. With ``details=True`` the
    implementation returns ``(dict, details)``, and the filter the dict (the
    details reach a caller only through :func:`meshset.run_filter_with_details`).
    """
    params = tuple(params)
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise TypeError(f"filter {name}: duplicate parameter names in {names}")
    if name in REGISTRY or any(f.label == label for f in REGISTRY.values()):
        raise TypeError(f"filter {name!r} / label {label!r} declared twice")
    if category & Category.GENERIC:
        raise TypeError(f"filter {name}: Category.GENERIC should be avoided (MeshLab's filter_plugin.h)")
    for p in params:
        if p.name != p.name.lower() or "-" in p.name or not p.name.isidentifier():
            raise TypeError(f"filter {name}: parameter name {p.name!r} must be snake_case")
        if not p.help:
            raise TypeError(f"filter {name}: parameter {p.name!r} needs a one-line help")
        if p.group not in GROUPS:
            raise TypeError(f"filter {name}: parameter {p.name!r} has group {p.group!r}; "
                            f"groups: {', '.join(GROUPS)}")
        if p.optional:
            _check_mlx_auto(name, p)
        p.check(p.default, f"{name} (declared default)")

    def decorate(func):
        sig = inspect.signature(func)
        kw = [q.name for q in sig.parameters.values() if q.kind is inspect.Parameter.KEYWORD_ONLY]
        pos = [q.name for q in sig.parameters.values() if q.kind is not inspect.Parameter.KEYWORD_ONLY]
        declared = names + ["progress"]
        if pos != ["ms"] or kw != declared:
            missing = sorted(set(declared) - set(kw))
            extra = sorted(set(kw) - set(declared))
            raise TypeError(
                f"filter {name}: the keyword parameters of {func.__name__} must match the declared params "
                f"exactly (ms, *, {', '.join(declared)}); missing {missing}, undeclared {extra}"
                + ("" if pos == ["ms"] else f", positional {pos} (only 'ms')")
            )
        fdef = FilterDef(name=name, label=label, category=category, description=description,
                         params=params, func=func, returns=returns, details=details)
        REGISTRY[name] = fdef

        @functools.wraps(func)
        def wrapper(ms, progress=None, **kwargs):
            from . import meshset

            return meshset.run_filter(ms, fdef, kwargs, progress=progress)

        wrapper.__signature__ = _declared_signature(params)
        wrapper.filter = fdef
        wrapper.__doc__ = _docstring(fdef)
        return wrapper

    return decorate


def _docstring(fdef):
    lines = [fdef.label + ".", "", fdef.description, "", "Parameters", "----------",
             "ms : pymeshlab.MeshSet", "    The current mesh is read (and written where described)."]
    for p in fdef.params:
        lines.append(f"{p.name} : {p.type_name}{' or None' if p.optional else ''}, default={p.default!r}")
        lines.append(f"    {p.help}" + (f" Range: {p.constraint()}." if p.constraint() else "")
                     + (f" None (``{AUTO}``): {p.auto}." if p.optional else "") + f" Group: {p.group}.")
    lines += ["progress : callable, default=None", "    ``progress(fraction, message)``."]
    if fdef.returns:
        lines += ["", "Returns", "-------", "dict", "    " + fdef.returns]
    return "\n".join(lines)


#: Old display label -> current one; an old label still works and warns with DeprecationWarning.
DEPRECATED_LABELS = {"Regularity: Regularise Elements": "Regularity: Regularize Elements"}


def current_label(label):
    """`label`, or the current label if it is a deprecated one (with a DeprecationWarning)."""
    if label in DEPRECATED_LABELS:
        import warnings

        new = DEPRECATED_LABELS[label]
        warnings.warn(f"the filter label {label!r} is deprecated; use {new!r}", DeprecationWarning, stacklevel=3)
        return new
    return label


def get_filter(name_or_label):
    """The :class:`FilterDef` by snake_case name or display label, else InvalidParameterError."""
    name_or_label = current_label(name_or_label)
    if name_or_label in REGISTRY:
        return REGISTRY[name_or_label]
    for f in REGISTRY.values():
        if f.label == name_or_label:
            return f
    known = list(REGISTRY) + [f.label for f in REGISTRY.values()]
    raise InvalidParameterError(unknown_name_message("filter", name_or_label, known))
