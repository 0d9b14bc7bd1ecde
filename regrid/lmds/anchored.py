"""Large meshes: full distance rows for anchor landmarks, bounded fronts for the rest.

See :func:`regrid.lmds.flatten`, Notes ("Large meshes").
"""

import numpy as np
from numba import njit, prange


# Full distance rows cost n x m vertex updates; above this product the
# flattening switches to anchors + bounded fronts (see `flatten`, Notes).
# 64 anchors already pin the embedding as well as 500 full rows do (the
# flat RMS of the test sheets is unchanged to 1e-5 of the diameter).
_FULL_ROWS_BUDGET = 5.0e6
_MIN_ANCHORS = 64
# Bounded fronts reach this many landmark covering radii (99 % of the
# vertices have their 16 nearest landmarks within 4 radii on an FPS sample).
BOUND_RADII = 4.0


def auto_anchors(n_vertices, n_landmarks):
    """Landmarks that get full rows: all of them up to the budget, else at least 64."""
    if n_vertices * n_landmarks <= _FULL_ROWS_BUDGET:
        return n_landmarks
    return int(min(n_landmarks, max(_MIN_ANCHORS, _FULL_ROWS_BUDGET // n_vertices)))


def sparse_landmark_matrix(Da, landmarks, indptr, verts, dists, n_graph):
    """(m, m) landmark distances from anchor rows and bounded fronts; NaN where unknown.

    Rows ``0..na-1`` are the anchors (full rows ``Da``), bounded front ``r``
    belongs to landmark ``na + r``; a pair known both ways gets the mean.
    """
    na = Da.shape[0]
    m = len(landmarks)
    DL = np.full((m, m), np.nan)
    DL[:na] = Da[:, landmarks]
    lm_of = np.full(n_graph, -1, np.int64)
    lm_of[landmarks] = np.arange(m)
    rows = np.repeat(np.arange(na, m), np.diff(indptr))
    j = lm_of[verts]
    sel = j >= 0
    DL[rows[sel], j[sel]] = dists[sel]
    T = DL.T
    a, b = np.isfinite(DL), np.isfinite(T)
    DL = np.where(a & b, 0.5 * (DL + T), np.where(a, DL, T))
    np.fill_diagonal(DL, 0.0)
    return DL


@njit(parallel=True, cache=True, nogil=True)
def boundary_rows_estimate(Al, Ab, Dab, bidx, indptr, verts, dists, floor, out):
    """Distances landmark -> boundary vertex for the constraint test, (m, b).

    Anchor rows are exact (``Dab``); another landmark's entry is exact where
    its bounded front reached the boundary vertex, else the anchor lower
    bound ``max_a |d(a, i) - d(a, p)|`` (``Al`` (m, na) and ``Ab`` (b, na):
    anchor distances of the landmarks and of the boundary vertices), at
    least the front radius `floor`. Lower bounds can only add "touching"
    pairs, i.e. drop a pair more, never keep a wrapping one.
    """
    m, na = Al.shape
    b = Ab.shape[0]
    for i in prange(m):
        if i < na:
            for p in range(b):
                out[i, p] = Dab[i, p]
            continue
        for p in range(b):
            lb = floor
            for a in range(na):
                x = abs(Al[i, a] - Ab[p, a])
                if x > lb:
                    lb = x
            out[i, p] = lb
        r = i - na
        for t in range(indptr[r], indptr[r + 1]):
            p = bidx[verts[t]]
            if p >= 0:
                out[i, p] = dists[t]


@njit(parallel=True, cache=True, nogil=True)
def seed_nearest_landmarks(indptr, verts, dists, first_row, nc, k):
    """Per vertex (< nc), the k nearest landmarks seen by the bounded fronts (ascending, inf-padded).

    Front ``r`` belongs to landmark ``first_row + r``. Each thread owns a
    range of vertices and scans all entries (a sequential read), so the
    scattered insertions need no locks.
    """
    best_d = np.full((nc, k), np.inf, np.float32)
    best_i = np.zeros((nc, k), np.int32)
    n_parts = 8
    for part in prange(n_parts):
        vlo = part * nc // n_parts
        vhi = (part + 1) * nc // n_parts
        for r in range(indptr.shape[0] - 1):
            lid = first_row + r
            for t in range(indptr[r], indptr[r + 1]):
                v = verts[t]
                if v < vlo or v >= vhi:
                    continue
                d = dists[t]
                if d < best_d[v, k - 1]:
                    q = k - 1
                    while q > 0 and best_d[v, q - 1] > d:
                        best_d[v, q] = best_d[v, q - 1]
                        best_i[v, q] = best_i[v, q - 1]
                        q -= 1
                    best_d[v, q] = d
                    best_i[v, q] = lid
    return best_d, best_i
