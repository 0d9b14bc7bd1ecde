"""Parameter checks only the shape generators need: a pair of floats and a lattice basis, in the one
message format of regrid/_checks.py (whose int, float and choice checks the generators use directly)."""

import numpy as np

from .._checks import raise_parameter_error

__all__ = ["check_pair", "check_generators"]


def check_pair(value, name, caller, *, positive=True):
    """Return ``value`` as a (2,) float array (positive entries unless not `positive`), or raise
    InvalidParameterError naming ``name``."""
    text = "a pair of positive floats" if positive else "a pair of finite floats"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise_parameter_error(name, caller, text, value)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        raise_parameter_error(name, caller, text, value)
    return arr


def check_generators(value, caller):
    """Return ``value`` as a (2, 2) float array of two independent lattice vectors (rows), or raise
    InvalidParameterError naming ``generators``."""
    text = "None or a (2, 2) array of two linearly independent lattice vectors (rows)"
    try:
        G = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise_parameter_error("generators", caller, text, value)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)):
        raise_parameter_error("generators", caller, text, value)
    if abs(np.linalg.det(G)) <= 1e-9 * max(np.sum(G * G), 1e-300):
        raise_parameter_error("generators", caller, text, value)
    return G
