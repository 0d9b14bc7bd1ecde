"""Filter declarations: typed params, MeshLab categories, ``@filter_def`` and ``REGISTRY``.

One declaration per filter; the Python signature check, CLI options, ``.mlx``
parsing and validation, the filter list and ``docs/filters.md`` are all derived
from it (see STYLE.md section 4).
"""

import difflib
import enum
import functools
import inspect
import math
import numbers
from dataclasses import dataclass, field

from regrid.errors import InvalidParameterError

__all__ = [
    "Category",
    "Param",
    "Int",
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


def _fail(name, caller, constraint, value):
    raise InvalidParameterError(
        f"The '{name}' parameter of {caller} must be {constraint}. Got {value!r} instead."
    )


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


@dataclass(frozen=True)
class Absolute:
    """A Percentage parameter given in mesh units instead of % of the bounding-box diagonal.

    ``pymeshlab.PureValue(x)`` is accepted the same way.
    """

    value: float


@dataclass(frozen=True)
class Param:
    """Base class of a declared filter parameter (MeshLab's ``RichParameter``)."""

    name: str
    default: object
    help: str = ""

    #: MeshLab's type name in ``.mlx`` files.
    mlx_type = "RichString"
    #: Name of the type in the filter list and docs.
    type_name = "str"

    def check(self, value, caller):
        """Return ``value`` converted, or raise InvalidParameterError naming this param."""
        raise NotImplementedError

    def parse_text(self, text, caller):
        """Parse a CLI / ``.mlx`` string value, then :meth:`check` it."""
        return self.check(text, caller)

    def to_text(self, value):
        """The ``.mlx`` ``value`` attribute for a (checked) value."""
        return str(value)

    def constraint(self):
        """Human-readable range/choices, '' when unconstrained."""
        return ""

    def mlx_attributes(self, value, *, diagonal=None):
        """Attributes of the ``<Param>`` element MeshLab writes for ``value``."""
        return {"name": self.name, "type": self.mlx_type, "value": self.to_text(value),
                "description": self.name.replace("_", " "), "tooltip": self.help}

    def cli_default_text(self):
        return self.to_text(self.default)


def _range_text(kind, lo, hi):
    if lo is None and hi is None:
        return kind
    if hi is None:
        return f"{kind} >= {lo}"
    if lo is None:
        return f"{kind} <= {hi}"
    return f"{kind} in the range [{lo}, {hi}]"


@dataclass(frozen=True)
class Int(Param):
    """An integer parameter (``RichInt``), optionally bounded: ``min <= value <= max``."""

    min: int | None = None
    max: int | None = None
    mlx_type = "RichInt"
    type_name = "int"

    def check(self, value, caller):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            _fail(self.name, caller, _range_text("an int", self.min, self.max), value)
        value = int(value)
        if (self.min is not None and value < self.min) or (self.max is not None and value > self.max):
            _fail(self.name, caller, _range_text("an int", self.min, self.max), value)
        return value

    def parse_text(self, text, caller):
        try:
            value = int(str(text).strip())
        except ValueError:
            _fail(self.name, caller, _range_text("an int", self.min, self.max), text)
        return self.check(value, caller)

    def constraint(self):
        return _range_text("", self.min, self.max).strip()


@dataclass(frozen=True)
class Float(Param):
    """A finite float parameter (``RichFloat``), optionally bounded."""

    min: float | None = None
    max: float | None = None
    mlx_type = "RichFloat"
    type_name = "float"

    def _constraint(self):
        return _range_text("a finite float", self.min, self.max)

    def check(self, value, caller):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            _fail(self.name, caller, self._constraint(), value)
        value = float(value)
        if (not math.isfinite(value) or (self.min is not None and value < self.min)
                or (self.max is not None and value > self.max)):
            _fail(self.name, caller, self._constraint(), value)
        return value

    def parse_text(self, text, caller):
        try:
            value = float(str(text).strip())
        except ValueError:
            _fail(self.name, caller, self._constraint(), text)
        return self.check(value, caller)

    def to_text(self, value):
        return repr(float(value))

    def constraint(self):
        return _range_text("", self.min, self.max).strip()


@dataclass(frozen=True)
class Bool(Param):
    """A boolean parameter (``RichBool``; ``.mlx`` values ``true``/``false``)."""

    mlx_type = "RichBool"
    type_name = "bool"

    def check(self, value, caller):
        if type(value).__name__ not in ("bool", "bool_"):
            _fail(self.name, caller, "a bool", value)
        return bool(value)

    def parse_text(self, text, caller):
        t = str(text).strip().lower()
        if t in ("true", "1", "yes", "on"):
            return True
        if t in ("false", "0", "no", "off"):
            return False
        _fail(self.name, caller, "a bool (true or false)", text)

    def to_text(self, value):
        return "true" if value else "false"


@dataclass(frozen=True)
class String(Param):
    """A free-text parameter (``RichString``)."""

    mlx_type = "RichString"
    type_name = "str"

    def check(self, value, caller):
        if not isinstance(value, str):
            _fail(self.name, caller, "a str", value)
        return value


@dataclass(frozen=True)
class Enum(Param):
    """One of a small documented set of strings (``RichEnum``; ``.mlx`` value = index)."""

    choices: tuple = ()
    mlx_type = "RichEnum"
    type_name = "enum"

    def check(self, value, caller):
        if not isinstance(value, str) or value not in self.choices:
            _fail(self.name, caller, "one of " + ", ".join(repr(c) for c in self.choices), value)
        return value

    def parse_text(self, text, caller):
        t = str(text).strip()
        if t in self.choices:
            return t
        if t.lstrip("-").isdigit():                # MeshLab writes the index
            i = int(t)
            if 0 <= i < len(self.choices):
                return self.choices[i]
        _fail(self.name, caller, "one of " + ", ".join(repr(c) for c in self.choices)
              + f" (or an index 0..{len(self.choices) - 1})", text)

    def to_text(self, value):
        return str(self.choices.index(value))

    def constraint(self):
        return "{" + ", ".join(repr(c) for c in self.choices) + "}"

    def mlx_attributes(self, value, *, diagonal=None):
        attrs = super().mlx_attributes(value, diagonal=diagonal)
        attrs["enum_cardinality"] = str(len(self.choices))
        for i, c in enumerate(self.choices):
            attrs[f"enum_val{i}"] = c
        return attrs

    def cli_default_text(self):
        return self.default


@dataclass(frozen=True)
class Percentage(Param):
    """A length given in % of the current mesh's bounding-box diagonal (``RichAbsPerc``).

    The Python API and CLI take a percentage (or :class:`Absolute` /
    ``pymeshlab.PureValue`` in mesh units); ``.mlx`` files hold the absolute
    value as MeshLab writes it. The filter implementation always receives
    mesh units (resolved by :meth:`resolve`).
    """

    min: float | None = 0.0
    max: float | None = 100.0
    mlx_type = "RichAbsPerc"
    type_name = "percentage"

    def _constraint(self):
        return _range_text("a finite float (% of the bounding-box diagonal)", self.min, self.max) \
            + " or Absolute(mesh units)"

    def check(self, value, caller):
        if isinstance(value, Absolute) or type(value).__name__ == "PureValue":
            raw = value.value if isinstance(value, Absolute) else value.value()
            if isinstance(raw, bool) or not isinstance(raw, numbers.Real) or not math.isfinite(raw) or raw < 0:
                _fail(self.name, caller, "a non-negative finite length in mesh units", raw)
            return Absolute(float(raw))
        if type(value).__name__ == "PercentageValue":
            value = value.value()
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            _fail(self.name, caller, self._constraint(), value)
        value = float(value)
        if (not math.isfinite(value) or (self.min is not None and value < self.min)
                or (self.max is not None and value > self.max)):
            _fail(self.name, caller, self._constraint(), value)
        return value

    def parse_text(self, text, caller):
        """CLI text: ``1.5`` (percent), ``1.5%`` (percent) or ``0.02abs`` (mesh units)."""
        t = str(text).strip()
        try:
            if t.endswith("abs"):
                return self.check(Absolute(float(t[:-3])), caller)
            return self.check(float(t.rstrip("%")), caller)
        except ValueError:
            _fail(self.name, caller, self._constraint(), text)

    def resolve(self, value, diagonal):
        """Mesh units for a checked value (percent of ``diagonal`` or Absolute)."""
        if isinstance(value, Absolute):
            return value.value
        return value / 100.0 * float(diagonal)

    def to_text(self, value):
        if isinstance(value, Absolute):
            return repr(value.value)
        return repr(float(value))

    def mlx_attributes(self, value, *, diagonal=None):
        if diagonal is None:
            raise ValueError("a Percentage needs the mesh diagonal to be written as RichAbsPerc")
        absolute = self.resolve(value, diagonal)
        attrs = super().mlx_attributes(value, diagonal=diagonal)
        attrs["value"] = f"{absolute:.9g}"
        attrs["min"] = f"{(self.min or 0.0) / 100.0 * diagonal:.9g}"
        attrs["max"] = f"{(self.max if self.max is not None else 100.0) / 100.0 * diagonal:.9g}"
        return attrs

    def constraint(self):
        return _range_text("", self.min, self.max).strip() + " % of bbox diagonal"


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
        lines.append(f"{p.name} : {p.type_name}, default={p.default!r}")
        lines.append(f"    {p.help}" + (f" Range: {p.constraint()}." if p.constraint() else ""))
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
