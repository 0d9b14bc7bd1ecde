"""Parameter checks of the shape generators: the checks of regrid/_checks.py (one message format), under the
names the generators use, plus the pair and lattice checks only they need."""

import numpy as np

from .._checks import _fail, check_choice, check_float, check_int

__all__ = ["_fail", "_check_real", "_check_int", "_check_choice", "_check_pair", "_check_generators"]


def _check_real(value, name, caller, *, lo=None, hi=None, lo_open=False):
    return check_float(value, name, caller, min=lo, max=hi, min_exclusive=lo_open)


def _check_int(value, name, caller, *, lo=None, hi=None):
    return check_int(value, name, caller, min=lo, max=hi)


def _check_choice(value, name, caller, choices):
    return check_choice(value, name, caller, choices)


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
