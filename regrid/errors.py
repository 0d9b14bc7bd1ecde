"""Exceptions and warnings raised by regrid."""

__all__ = ["RegridError", "InvalidMeshError", "InvalidParameterError", "RegridWarning"]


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
