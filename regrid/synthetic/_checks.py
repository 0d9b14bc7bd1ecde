"""Parameter checks of the shape generators (one message format, see regrid/_checks.py)."""

import numpy as np

from ..errors import InvalidParameterError


def _fail(name, caller, constraint, value):
    raise InvalidParameterError(
        f"The '{name}' parameter of {caller} must be {constraint}. Got {value!r} instead."
    )


def _check_real(value, name, caller, *, lo=None, hi=None, lo_open=False):
    text = "a float"
    if lo is not None and hi is not None:
        text += f" in the range {'(' if lo_open else '['}{lo}, {hi}]"
    elif lo is not None:
        text += f" {'>' if lo_open else '>='} {lo}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        _fail(name, caller, text, value)
    v = float(value)
    if not np.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and v > hi):
        _fail(name, caller, text, value)
    return v


def _check_int(value, name, caller, *, lo=None, hi=None):
    text = "an int" + (f" >= {lo}" if lo is not None and hi is None else "")
    if lo is not None and hi is not None:
        text = f"an int in the range [{lo}, {hi}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        _fail(name, caller, text, value)
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        _fail(name, caller, text, value)
    return v


def _check_choice(value, name, caller, choices):
    if not isinstance(value, str) or value not in choices:
        _fail(name, caller, "one of " + ", ".join(repr(c) for c in choices), value)
    return value


def _check_pair(value, name, caller, *, positive=True):
    text = "a pair of positive floats" if positive else "a pair of finite floats"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, caller, text, value)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        _fail(name, caller, text, value)
    return arr


def _check_generators(value, caller):
    text = "None or a (2, 2) array of two linearly independent lattice vectors (rows)"
    try:
        G = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail("generators", caller, text, value)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)):
        _fail("generators", caller, text, value)
    if abs(np.linalg.det(G)) <= 1e-9 * max(np.sum(G * G), 1e-300):
        _fail("generators", caller, text, value)
    return G
