"""Landmark-MDS interpolation of every vertex, refined by local stress steps (paper, after eq. 3).

Every other vertex is placed by the landmark-MDS interpolation formula of
de Silva & Tenenbaum, optionally refined by a few local stress-majorisation
steps against its nearest landmarks.
"""

import numpy as np
from numba import njit, prange

from .._checks import check_bool, check_int, raise_parameter_error
from .._threads import prefer_threading_layer
from .mds import check_square

__all__ = ["interpolate"]


def interpolate(landmark_distances, landmark_uv, distances, *, refine=True, n_neighbors=16, n_steps=20):
    """Place points in the plane from their distances to embedded landmarks.

    Parameters
    ----------
    landmark_distances : (m, m) float ndarray
        Geodesic distances between the landmarks.
    landmark_uv : (m, 2) float ndarray
        Planar positions of the landmarks (classical scaling or SMACOF).
    distances : (m, k) float ndarray
        Geodesic distances from each landmark to each of the ``k`` points to
        place (e.g. columns of the landmark-to-vertex matrix; float32 is
        fine). Read in place, never copied.
    refine : bool, default=True
        Refine each position by `n_steps` weighted stress-majorisation steps
        against its `n_neighbors` geodesically nearest landmarks.
    n_neighbors : int, default=16
        Landmarks used by the refinement, ``1 <= n_neighbors``; capped at m.
    n_steps : int, default=20
        Refinement steps, ``>= 0``.

    Returns
    -------
    (k, 2) float64 ndarray
        Planar positions.

    Raises
    ------
    InvalidParameterError
        For inconsistent shapes or out-of-range options.

    Notes
    -----
    The start is the landmark-MDS formula of section 3.1,
    ``u_j = -1/2 U^+ (delta_j - delta_bar)`` with the centred landmark
    coordinates ``U`` and squared distances ``delta``; it is exact for
    classical-scaling coordinates of a flat configuration, but biased for
    SMACOF coordinates when the distances are not Euclidean. The refinement
    minimises ``sum_k w_k (d_k - |u - u_k|)^2`` over the nearest landmarks
    with ``w_k = 1 / max(d_k, s/10)^2`` (``s`` the median nearest-landmark
    spacing), by the single-point Guttman update
    ``u <- sum_k w_k (u_k + d_k (u - u_k)/|u - u_k|) / sum_k w_k``, which never
    increases that local stress. The weights make a point at a landmark land
    on that landmark, and keep far landmarks (whose geodesics may bend around
    holes) from pulling it.

    Examples
    --------
    >>> import numpy as np
    >>> from regrid.lmds import classical_scaling
    >>> P = np.random.default_rng(1).random((30, 2))
    >>> D = np.linalg.norm(P[:, None] - P[None], axis=2)
    >>> U = classical_scaling(D)
    >>> bool(np.allclose(interpolate(D, U, D), U, atol=1e-6))
    True
    """
    caller = "interpolate"
    U = np.asarray(landmark_uv, dtype=np.float64)
    if U.ndim != 2 or U.shape[1] != 2 or not np.all(np.isfinite(U)):
        raise_parameter_error("landmark_uv", caller, "a finite (m, 2) array", f"array of shape {U.shape}")
    m = U.shape[0]
    DL = check_square(landmark_distances, "landmark_distances", caller)
    if DL.shape[0] != m:
        raise_parameter_error("landmark_distances", caller, f"an ({m}, {m}) array", f"array of shape {DL.shape}")
    Dk = np.asarray(distances)
    if Dk.ndim != 2 or Dk.shape[0] != m:
        raise_parameter_error("distances", caller, f"an ({m}, k) array", f"array of shape {Dk.shape}")
    refine = check_bool(refine, "refine", caller)
    n_neighbors = min(check_int(n_neighbors, "n_neighbors", caller, min=1), m)
    n_steps = check_int(n_steps, "n_steps", caller, min=0)

    centre = U.mean(axis=0)
    P = np.ascontiguousarray(np.linalg.pinv(U - centre))  # (2, m)
    delta_bar = (DL * DL).mean(axis=0)
    off = DL + np.diag(np.full(m, np.inf))
    spacing = float(np.median(off.min(axis=1))) if m > 1 else 1.0
    floor = max(spacing / 10.0, np.finfo(float).tiny)
    if Dk.dtype not in (np.float32, np.float64):
        Dk = Dk.astype(np.float64)
    out = np.empty((Dk.shape[1], 2))
    no_seed_d = np.empty((0, n_neighbors), np.float32)
    no_seed_i = np.empty((0, n_neighbors), np.int32)
    prefer_threading_layer()
    interpolate_kernel(Dk, P, delta_bar, centre, U, np.arange(m), no_seed_d, no_seed_i, n_neighbors,
                       n_steps if refine else 0, floor, out)
    return out


@njit(parallel=True, cache=True, nogil=True)
def interpolate_kernel(D, P, delta_bar, centre, U, row_ids, seed_d, seed_i, k, n_steps, floor, out):
    """Landmark-MDS formula plus weighted single-point Guttman steps, per column of D.

    Row ``i`` of ``D`` (and column ``i`` of ``P``, entry ``i`` of
    ``delta_bar``) belongs to landmark ``row_ids[i]`` of ``U``. The nearest
    landmark lists of the refinement start from ``seed_d, seed_i`` (per
    column, ascending, inf-padded: landmarks known only from bounded fronts)
    when these have a row per column, else empty. Columns are processed in
    blocks of 64 so that each landmark row is read in contiguous runs (D is
    (m, n) row-major); the k nearest landmarks of a column are kept by
    insertion into a sorted list.
    """
    m, n = D.shape
    seeded = seed_d.shape[0] == n
    width = 64
    n_blocks = (n + width - 1) // width
    for blk in prange(n_blocks):
        lo = blk * width
        c = min(lo + width, n) - lo
        acc = np.zeros((c, 2))
        best_d = np.full((c, k), np.inf)
        best_i = np.zeros((c, k), np.int64)
        if seeded:
            for jj in range(c):
                for t in range(k):
                    best_d[jj, t] = seed_d[lo + jj, t]
                    best_i[jj, t] = seed_i[lo + jj, t]
        for i in range(m):
            p0 = P[0, i]
            p1 = P[1, i]
            db = delta_bar[i]
            lid = row_ids[i]
            for jj in range(c):
                d = np.float64(D[i, lo + jj])
                v = d * d - db
                acc[jj, 0] += p0 * v
                acc[jj, 1] += p1 * v
                if d < best_d[jj, k - 1]:
                    t = k - 1
                    while t > 0 and best_d[jj, t - 1] > d:
                        best_d[jj, t] = best_d[jj, t - 1]
                        best_i[jj, t] = best_i[jj, t - 1]
                        t -= 1
                    best_d[jj, t] = d
                    best_i[jj, t] = lid
        w = np.empty(k)
        for jj in range(c):
            x = -0.5 * acc[jj, 0] + centre[0]
            y = -0.5 * acc[jj, 1] + centre[1]
            if n_steps > 0:
                wsum = 0.0
                for t in range(k):
                    d = best_d[jj, t]
                    if d < np.inf:
                        w[t] = 1.0 / max(d, floor) ** 2
                    else:
                        w[t] = 0.0
                    wsum += w[t]
                if wsum > 0:
                    for t in range(k):
                        w[t] /= wsum
                    for _ in range(n_steps):
                        nx = 0.0
                        ny = 0.0
                        for t in range(k):
                            if w[t] == 0.0:
                                continue
                            ux = U[best_i[jj, t], 0]
                            uy = U[best_i[jj, t], 1]
                            dx = x - ux
                            dy = y - uy
                            r = np.sqrt(dx * dx + dy * dy)
                            f = w[t] * best_d[jj, t] / r if r > 0 else 0.0
                            nx += w[t] * ux + f * dx
                            ny += w[t] * uy + f * dy
                        x = nx
                        y = ny
            out[lo + jj, 0] = x
            out[lo + jj, 1] = y
