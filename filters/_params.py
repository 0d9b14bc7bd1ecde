"""Typed filter parameters: :class:`Param` and its kinds (Int, Float, Bool, String, Subset, Enum, Percentage).

Each kind checks a Python value, parses command-line and ``.mlx`` text,
writes it back and describes its constraint; :mod:`filters._declare`
declares filters with them (see its module docstring for "auto" values).
"""

import math
import numbers
import warnings
from dataclasses import dataclass

from regrid._checks import raise_parameter_error, range_text

__all__ = ["AUTO", "Absolute", "Param", "Int", "Float", "Bool", "String", "Subset", "Enum", "Percentage"]


#: The command-line and ``.mlx`` word for None of an optional param.
AUTO = "auto"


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

    def _converted(self, text, convert, caller):
        """``convert(text)``; a text it refuses (ValueError) is rejected with the param's constraint."""
        try:
            return convert(text)
        except ValueError:
            self._reject(caller, self._constraint(), text)

    def _reject(self, caller, constraint, value):
        if self.optional:
            constraint += f" or None ({AUTO}: {self.auto})"
        raise_parameter_error(self.name, caller, constraint, value)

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
    return range_text("", lo, hi, lo_exclusive).strip()


@dataclass(frozen=True)
class Int(Param):
    """An integer parameter (``RichInt``), optionally bounded: ``min <= value <= max``."""

    min: int | None = None
    max: int | None = None
    mlx_type = "RichInt"
    type_name = "int"

    def _constraint(self):
        return range_text("an int", self.min, self.max)

    def _check(self, value, caller):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) \
                or not _bounds_ok(int(value), self.min, self.max):
            self._reject(caller, self._constraint(), value)
        return int(value)

    def _parse(self, text, caller):
        return self._converted(text, int, caller)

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
        return range_text("a finite float", self.min, self.max, self.min_exclusive)

    def _check(self, value, caller):
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
                or not _bounds_ok(float(value), self.min, self.max, self.min_exclusive):
            self._reject(caller, self._constraint(), value)
        return float(value)

    def _parse(self, text, caller):
        return self._converted(text, float, caller)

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
        return range_text("a finite float (% of the bounding-box diagonal)", self.min, self.max,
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
