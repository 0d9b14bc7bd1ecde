"""Exceptions and warnings raised by regrid."""

__all__ = [
    "RegridError",
    "InvalidMeshError",
    "InvalidParameterError",
    "RegridWarning",
    "NoGridError",
    "IncompatibleLatticesError",
    "InvalidElementError",
]


class RegridError(Exception):
    """Base class of every error regrid raises on purpose."""


class InvalidMeshError(RegridError, ValueError):
    """The mesh arrays ``V, F`` are unusable (empty, non-finite, out-of-range indices...)."""


class InvalidParameterError(RegridError, ValueError, TypeError):
    """A parameter has the wrong type or is out of range.

    The message follows one format: ``The 'name' parameter of caller must be
    <constraint>. Got <value> instead.``
    """


class RegridWarning(UserWarning):
    """Degraded but usable input (e.g. components dropped from the flattening)."""


class NoGridError(RegridError):
    """The structure holds no detected grid (or no validated node) for an application to work on."""


class IncompatibleLatticesError(RegridError):
    """Two lattices are not equivalent (no unimodular change of basis relates them)."""


class InvalidElementError(RegridError, ValueError):
    """A structural element is unusable (wrong shape, non-finite heights, no usable samples)."""
