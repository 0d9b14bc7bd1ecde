"""Input checks shared by every stage: one error format for bad parameters."""

import numbers

import numpy as np

from .errors import InvalidMeshError, InvalidParameterError


def raise_parameter_error(name, caller, constraint, value):
    raise InvalidParameterError(
        f"The '{name}' parameter of {caller} must be {constraint}. Got {value!r} instead."
    )


def check_int(value, name, caller, *, min=None, max=None):
    """Return ``value`` as int, or raise InvalidParameterError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise_parameter_error(name, caller, range_text("an int", min, max), value)
    value = int(value)
    if (min is not None and value < min) or (max is not None and value > max):
        raise_parameter_error(name, caller, range_text("an int", min, max), value)
    return value


def check_float(value, name, caller, *, min=None, max=None, min_exclusive=False):
    """Return ``value`` as float, or raise InvalidParameterError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise_parameter_error(name, caller, range_text("a float", min, max, min_exclusive), value)
    value = float(value)
    bad_min = min is not None and (value <= min if min_exclusive else value < min)
    if not np.isfinite(value) or bad_min or (max is not None and value > max):
        raise_parameter_error(name, caller, range_text("a float", min, max, min_exclusive), value)
    return value


def check_bool(value, name, caller):
    if not isinstance(value, (bool, np.bool_)):
        raise_parameter_error(name, caller, "a bool", value)
    return bool(value)


def check_choice(value, name, caller, choices):
    """Return ``value``, one of the string options ``choices``, or raise InvalidParameterError naming ``name``."""
    if not isinstance(value, str) or value not in choices:
        raise_parameter_error(name, caller, "one of " + ", ".join(repr(c) for c in choices), value)
    return value


def range_text(kind, lo, hi, lo_exclusive=False):
    if lo is None and hi is None:
        return kind
    if hi is None:
        return f"{kind} {'>' if lo_exclusive else '>='} {lo}"
    if lo is None:
        return f"{kind} <= {hi}"
    return f"{kind} in the range {'(' if lo_exclusive else '['}{lo}, {hi}]"


def mesh_problem(V, F, *, needs="regrid"):
    """What keeps ``V, F`` from being a triangle mesh, as a message, or None when nothing does.

    The one definition of a valid mesh (:func:`check_mesh` here; the filter
    layer's MeshSet and file readers, through :func:`regrid.mesh.mesh_problem`,
    put their layer or file name in front): ``V`` an (n, 3) numeric array with
    ``n >= 1`` and finite coordinates, ``F`` an (m, 3) array of integer
    (or integral float) indices into ``V`` with ``m >= 1``. `needs` names
    what needs the mesh.

    Examples
    --------
    >>> mesh_problem([[0.0, 0, 0]], np.zeros((0, 3), int), needs="flatten")
    'mesh has 0 faces (a point cloud); flatten needs a triangle mesh'
    """
    V = np.asarray(V)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        return f"V must be an (n, 3) array of vertex positions; got shape {V.shape}"
    if V.shape[0] == 0:
        return f"mesh has 0 vertices; {needs} needs a triangle mesh"
    if not np.issubdtype(V.dtype, np.number):
        return f"V must be numeric; got dtype {V.dtype}"
    finite = np.all(np.isfinite(V), axis=1)
    if not finite.all():
        return f"{int(np.count_nonzero(~finite))} of {len(V)} vertices have NaN or infinite coordinates"
    if F.size == 0:
        return f"mesh has 0 faces (a point cloud); {needs} needs a triangle mesh"
    if F.ndim != 2 or F.shape[1] != 3:
        return f"F must be an (m, 3) array of triangles; got shape {F.shape}"
    if not np.issubdtype(F.dtype, np.integer) and not (
            np.issubdtype(F.dtype, np.floating) and np.all(F == np.round(F))):
        return f"F must hold integer vertex indices; got dtype {F.dtype}"
    if F.min() < 0 or F.max() >= V.shape[0]:
        return f"face indices must lie in [0, {V.shape[0] - 1}]; got range [{int(F.min())}, {int(F.max())}]"
    return None


def check_mesh(V, F, caller):
    """Validate and convert a triangle mesh; returns ``(V float64 (n,3), F int64 (m,3))``.

    Raises InvalidMeshError for what :func:`mesh_problem` finds: empty
    meshes, point clouds (no faces), wrong shapes, non-finite coordinates and
    face indices out of range. Inputs are never modified (copies are made
    when a conversion is needed).
    """
    problem = mesh_problem(V, F, needs=caller)
    if problem is not None:
        raise InvalidMeshError(f"{caller}: {problem}.")
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    return V, F
