"""Errors of the filter layer: a filter on a mesh/file, a step of an ``.mlx`` script."""

from regrid.errors import InvalidMeshError, InvalidParameterError, RegridError

__all__ = ["FilterError", "ScriptError", "InputFileError", "MissingDependencyError", "InvalidMeshError",
           "InvalidParameterError"]


class FilterError(RegridError):
    """A filter failed while processing a mesh; the message names the filter and layer/file."""


class ScriptError(RegridError, ValueError):
    """An ``.mlx`` script is unusable; the message names the file, filter step, line and parameter."""


class InputFileError(RegridError, ValueError):
    """An input or output file is missing, unreadable, of the wrong kind, or holds an unusable mesh."""


class MissingDependencyError(RegridError, ImportError):
    """An optional dependency is not installed; the message names the ``pip install 'regrid[EXTRA]'`` to run."""
