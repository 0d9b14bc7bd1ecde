"""Filter declarations: typed params, parameter groups, MeshLab categories, ``@filter_def``, ``REGISTRY``.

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
import math
import numbers
import warnings
from dataclasses import dataclass, field

from regrid._checks import _fail, _range_text
from regrid.errors import InvalidParameterError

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

#: The command-line and ``.mlx`` word for None of an optional param.
AUTO = "auto"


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
    """Base class of a declared filter parameter (MeshLab's ``RichParameter``).

    name, default, help : the snake_case name, the declared default and a one-line help.
    group : one of :data:`GROUPS`.
    auto : non-empty for an optional param: what None ("auto") means, e.g. "derived from the mesh".
    mlx_auto : the number ``.mlx`` files hold for None (see the module doc); outside the range.
    """

    name: str
    default: object
    help: str = ""
    group: str = ""
    auto: str = ""
    mlx_auto: object = None

    #: MeshLab's type name in ``.mlx`` files.
    mlx_type = "RichString"
    #: Name of the type in the filter list and docs.
    type_name = "str"

    @property
    def optional(self):
        """True when None ("auto") is a value of this param."""
        return bool(self.auto)

    def check(self, value, caller):
        """Return ``value`` converted (None for auto), or raise InvalidParameterError naming this param."""
        if value is None:
            if self.optional:
                return None
            self._reject(caller, self._constraint(), value)
        if self.optional and self._is_legacy_auto(value):
            warnings.warn(f"{caller}: {self.name}={value!r} for {AUTO} is deprecated; pass None "
                          f"(command line and .mlx: {AUTO})", DeprecationWarning, stacklevel=2)
            return None
        return self._check(value, caller)

    def _check(self, value, caller):
        """:meth:`check` of a value that is not None."""
        raise NotImplementedError

    def _constraint(self):
        """What a value must be, for error messages: ``an int in the range [1, 10]``."""
        return "a str"

    def _reject(self, caller, constraint, value):
        if self.optional:
            constraint += f" or None ({AUTO}: {self.auto})"
        _fail(self.name, caller, constraint, value)

    def _is_legacy_auto(self, value):
        """Whether ``value`` is the former sentinel ``mlx_auto`` (a number, not a bool)."""
        return (isinstance(value, numbers.Real) and not isinstance(value, bool)
                and value == self.mlx_auto)

    def parse_text(self, text, caller):
        """Parse a command-line string value (``auto`` is None), then :meth:`check` it."""
        if self.optional and str(text).strip().lower() == AUTO:
            return None
        return self.check(self._parse(str(text).strip(), caller), caller)

    def _parse(self, text, caller):
        return text

    def from_mlx(self, text, caller, *, mlx_type=None):
        """The value of a ``.mlx`` ``<Param value=...>`` of type ``mlx_type``: ``mlx_auto`` (or ``auto``) is
        None, silently (the file's encoding of None, not a deprecated spelling)."""
        t = str(text).strip()
        if self.optional and (t.lower() == AUTO or self._is_legacy_auto(_number_or_none(t))):
            return None
        return self.parse_text(t, caller)

    def to_text(self, value):
        """The text of a (checked) value on the command line and in the docs (``auto`` for None)."""
        return AUTO if value is None else self._to_text(value)

    def _to_text(self, value):
        return str(value)

    def constraint(self):
        """Human-readable range/choices, '' when unconstrained."""
        return ""

    def mlx_attributes(self, value, *, diagonal=None):
        """Attributes of the ``<Param>`` element MeshLab writes for ``value`` (``mlx_auto`` for None)."""
        tooltip = self.help + (f" {self._to_text(self.mlx_auto)}: {AUTO}, {self.auto}." if self.optional else "")
        return {"name": self.name, "type": self.mlx_type,
                "value": self._to_text(self.mlx_auto if value is None else value),
                "description": self.name.replace("_", " "), "tooltip": tooltip}

    def cli_default_text(self):
        return self.to_text(self.default)


def _number_or_none(text):
    try:
        return float(text)
    except ValueError:
        return None


def _bounds_ok(value, lo, hi, lo_exclusive=False):
    return ((lo is None or (value > lo if lo_exclusive else value >= lo)) and (hi is None or value <= hi))


def _bounds_text(lo, hi, lo_exclusive=False):
    """``[1, 10]``, ``>= 0``, ``> 0``: the range alone, '' when unbounded."""
    return _range_text("", lo, hi, lo_exclusive).strip()


@dataclass(frozen=True)
class Int(Param):
    """An integer parameter (``RichInt``), optionally bounded: ``min <= value <= max``."""

    min: int | None = None
    max: int | None = None
    mlx_type = "RichInt"
    type_name = "int"

    def _constraint(self):
        return _range_text("an int", self.min, self.max)

    def _check(self, value, caller):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) \
                or not _bounds_ok(int(value), self.min, self.max):
            self._reject(caller, self._constraint(), value)
        return int(value)

    def _parse(self, text, caller):
        try:
            return int(text)
        except ValueError:
            self._reject(caller, self._constraint(), text)

    def constraint(self):
        return _bounds_text(self.min, self.max)


@dataclass(frozen=True)
class Float(Param):
    """A finite float parameter (``RichFloat``), optionally bounded (``min_exclusive``: ``value > min``)."""

    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    mlx_type = "RichFloat"
    type_name = "float"

    def _constraint(self):
        return _range_text("a finite float", self.min, self.max, self.min_exclusive)

    def _check(self, value, caller):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
                or not _bounds_ok(float(value), self.min, self.max, self.min_exclusive):
            self._reject(caller, self._constraint(), value)
        return float(value)

    def _parse(self, text, caller):
        try:
            return float(text)
        except ValueError:
            self._reject(caller, self._constraint(), text)

    def _to_text(self, value):
        return repr(float(value))

    def constraint(self):
        return _bounds_text(self.min, self.max, self.min_exclusive)


@dataclass(frozen=True)
class Bool(Param):
    """A boolean parameter (``RichBool``; ``.mlx`` values ``true``/``false``)."""

    mlx_type = "RichBool"
    type_name = "bool"

    def _constraint(self):
        return "a bool"

    def _check(self, value, caller):
        if type(value).__name__ not in ("bool", "bool_"):
            self._reject(caller, self._constraint(), value)
        return bool(value)

    def _parse(self, text, caller):
        t = text.lower()
        if t in ("true", "1", "yes", "on"):
            return True
        if t in ("false", "0", "no", "off"):
            return False
        self._reject(caller, "a bool (true or false)", text)

    def _to_text(self, value):
        return "true" if value else "false"


@dataclass(frozen=True)
class String(Param):
    """A free-text parameter (``RichString``)."""

    mlx_type = "RichString"
    type_name = "str"

    def _check(self, value, caller):
        if not isinstance(value, str):
            self._reject(caller, self._constraint(), value)
        return value


@dataclass(frozen=True)
class Subset(Param):
    """A comma-separated, non-empty subset of a small documented set of strings (``RichString``).

    The value is normalised to the declared order of `choices` (``"frieze,lattice"`` is
    ``"lattice,frieze"``).
    """

    choices: tuple = ()
    mlx_type = "RichString"
    type_name = "subset"

    def _constraint(self):
        return "a comma-separated, non-empty subset of " + ", ".join(repr(c) for c in self.choices)

    def _check(self, value, caller):
        names = [n.strip() for n in value.split(",")] if isinstance(value, str) else None
        if not names or any(n not in self.choices for n in names):
            self._reject(caller, self._constraint(), value)
        return ",".join(c for c in self.choices if c in names)

    def constraint(self):
        return "subset of {" + ", ".join(repr(c) for c in self.choices) + "}"


@dataclass(frozen=True)
class Enum(Param):
    """One of a small documented set of strings (``RichEnum``; ``.mlx`` value = index)."""

    choices: tuple = ()
    mlx_type = "RichEnum"
    type_name = "enum"

    def _constraint(self):
        return "one of " + ", ".join(repr(c) for c in self.choices)

    def _check(self, value, caller):
        if not isinstance(value, str) or value not in self.choices:
            self._reject(caller, self._constraint(), value)
        return value

    def _parse(self, text, caller):
        if text in self.choices:
            return text
        if text.lstrip("-").isdigit():                # MeshLab writes the index
            i = int(text)
            if 0 <= i < len(self.choices):
                return self.choices[i]
        self._reject(caller, self._constraint() + f" (or an index 0..{len(self.choices) - 1})", text)

    def _to_text(self, value):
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
        return AUTO if self.default is None else self.default


@dataclass(frozen=True)
class Percentage(Param):
    """A length given in % of the current mesh's bounding-box diagonal (``RichAbsPerc``).

    The Python API and CLI take a percentage (or :class:`Absolute` /
    ``pymeshlab.PureValue`` in mesh units); ``.mlx`` files hold the absolute
    value as MeshLab writes it (or, type ``RichPercentage``, a percentage).
    The filter implementation always receives mesh units (resolved by
    :meth:`resolve`; None stays None).
    """

    min: float | None = 0.0
    max: float | None = 100.0
    min_exclusive: bool = False
    mlx_type = "RichAbsPerc"
    type_name = "percentage"

    def _constraint(self):
        return _range_text("a finite float (% of the bounding-box diagonal)", self.min, self.max,
                           self.min_exclusive) + " or Absolute(mesh units)"

    def _is_legacy_auto(self, value):
        if isinstance(value, Absolute) or type(value).__name__ in ("PureValue", "PercentageValue"):
            value = value.value if isinstance(value, Absolute) else value.value()
        return super()._is_legacy_auto(value)

    def _check(self, value, caller):
        if isinstance(value, Absolute) or type(value).__name__ == "PureValue":
            raw = value.value if isinstance(value, Absolute) else value.value()
            if isinstance(raw, bool) or not isinstance(raw, numbers.Real) or not math.isfinite(raw) \
                    or not _bounds_ok(raw, 0.0, None, self.min_exclusive):
                self._reject(caller, f"a {'positive' if self.min_exclusive else 'non-negative'} finite length "
                                     "in mesh units", raw)
            return Absolute(float(raw))
        if type(value).__name__ == "PercentageValue":
            value = value.value()
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
                or not _bounds_ok(float(value), self.min, self.max, self.min_exclusive):
            self._reject(caller, self._constraint(), value)
        return float(value)

    def _parse(self, text, caller):
        """CLI text: ``1.5`` (percent), ``1.5%`` (percent) or ``0.02abs`` (mesh units)."""
        try:
            if text.endswith("abs"):
                return Absolute(float(text[:-3]))
            return float(text.rstrip("%"))
        except ValueError:
            self._reject(caller, self._constraint(), text)

    def from_mlx(self, text, caller, *, mlx_type=None):
        """``RichAbsPerc`` (the default type) holds mesh units, ``RichPercentage`` % of the diagonal."""
        relative = mlx_type == "RichPercentage"
        t = str(text).strip()
        if self.optional and t.lower() == AUTO:
            return None
        x = _number_or_none(t)
        if x is None:
            what = "a percentage of the bounding-box diagonal" if relative else "a length in mesh units"
            self._reject(caller, what, t)
        if self.optional and self._is_legacy_auto(x):
            return None
        return self.check(x if relative else Absolute(x), caller)

    def resolve(self, value, diagonal):
        """Mesh units for a checked value (percent of ``diagonal`` or Absolute; None stays None)."""
        if value is None or isinstance(value, Absolute):
            return value if value is None else value.value
        return value / 100.0 * float(diagonal)

    def _to_text(self, value):
        if isinstance(value, Absolute):
            return repr(value.value)
        return repr(float(value))

    def mlx_attributes(self, value, *, diagonal=None):
        if diagonal is None:
            raise ValueError("a Percentage needs the mesh diagonal to be written as RichAbsPerc")
        attrs = super().mlx_attributes(value, diagonal=diagonal)
        absolute = self.mlx_auto if value is None else self.resolve(value, diagonal)
        attrs["value"] = f"{absolute:.9g}"
        attrs["min"] = f"{(self.min or 0.0) / 100.0 * diagonal:.9g}"
        attrs["max"] = f"{(self.max if self.max is not None else 100.0) / 100.0 * diagonal:.9g}"
        return attrs

    def constraint(self):
        return _bounds_text(self.min, self.max, self.min_exclusive) + " % of bbox diagonal"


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
