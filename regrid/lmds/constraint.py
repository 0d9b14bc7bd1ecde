"""Topological constraint: landmark pairs whose geodesic runs along the boundary.

The pairs are dropped from the stress, the topologically constrained MDS of
Rosman et al. (paper ref. [38]), which removes the distortion of sheets with
bites out of their edge; the remaining pairs are fitted by weighted SMACOF.
"""

import numpy as np
from numba import njit, prange

from .._threads import prefer_threading_layer


@njit(parallel=True, cache=True, nogil=True)
def _touching_pairs(Db, DL, radius, eps):
    """(m, m) bool: pairs (i, j) with a boundary vertex p, farther than `radius` from both,
    such that ``Db[i, p] + Db[j, p] <= DL[i, j] (1 + eps)``."""
    m, b = Db.shape
    out = np.zeros((m, m), np.bool_)
    for i in prange(m):
        for j in range(i + 1, m):
            limit = DL[i, j] * (1.0 + eps)
            for p in range(b):
                a = Db[i, p]
                c = Db[j, p]
                if a > radius and c > radius and a + c <= limit:
                    out[i, j] = True
                    break
    return out


def kept_pairs(Db, DL, radius, eps):
    """(m, m) bool, symmetric: landmark pairs kept by the topological constraint.

    Pair (i, j) is dropped when its geodesic touches the boundary away from
    its end points: some boundary vertex p with ``d(i, p), d(j, p) > radius``
    has ``d(i, p) + d(p, j) <= d(i, j) (1 + eps)``.
    """
    prefer_threading_layer()
    touching = _touching_pairs(np.ascontiguousarray(Db, dtype=np.float64), DL, float(radius), float(eps))
    touching |= touching.T
    keep = ~touching
    np.fill_diagonal(keep, False)
    return keep
