"""Surface flattening by landmark MDS (paper section 3.1).

The surface is sampled at ``m`` farthest-point landmarks, the ``m x n``
fast-marching distance matrix from them is computed once, the landmarks are
embedded in the plane by classical scaling followed by SMACOF (least-squares
MDS, eq. 2-3), and every other vertex is placed by the landmark-MDS
interpolation formula of de Silva & Tenenbaum (the paper's formula after
eq. 3), optionally refined by a few local stress-majorisation steps against
its nearest landmarks.

Extensions over the paper, all aimed at keeping the planar metric equal to the
intrinsic one on real scans:

* distances are computed on a *denoised copy* of the surface (outlier spikes
  replaced, a few Taubin steps), so that measurement noise does not inflate
  geodesic lengths; the coordinates returned are for the original vertices;
* interior holes are closed by virtual fan triangles used only for the
  distances, so geodesics cross windows instead of bending around them;
* landmark pairs whose geodesic runs along the (outer) boundary are dropped
  from the stress, the topologically constrained MDS of Rosman et al. (paper
  ref. [38]), which removes the distortion of sheets with bites out of their
  edge; the remaining pairs are fitted by weighted SMACOF.
"""

import time
import warnings

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from numba import njit, prange
from scipy.sparse.csgraph import connected_components

from . import mesh as _mesh
from ._checks import _fail, check_bool, check_float, check_int, check_mesh
from ._progress import as_progress, subprogress
from .errors import InvalidMeshError, RegridWarning
from .geodesics import GeodesicSolver
from .result import Flattening

__all__ = ["flatten", "classical_scaling", "smacof", "interpolate"]

# --------------------------------------------------------------------------
# MDS building blocks
# --------------------------------------------------------------------------


def classical_scaling(D, n_components=2):
    """Embed points given their pairwise distances by classical scaling.

    Parameters
    ----------
    D : (m, m) float ndarray
        Symmetric matrix of pairwise distances (zero diagonal).
    n_components : int, default=2
        Dimension of the embedding, ``1 <= n_components <= m``.

    Returns
    -------
    (m, n_components) float64 ndarray
        Centred coordinates ``X = V_k sqrt(Lambda_k)`` from the largest
        eigenpairs of ``B = -1/2 J D^2 J``; a column whose eigenvalue is not
        positive is zero.

    Raises
    ------
    InvalidParameterError
        If `D` is not a square finite matrix or `n_components` is out of range.

    Notes
    -----
    The algebraic MDS that initialises SMACOF in section 3.1 of Mitra,
    Bronstein & Bronstein (2010); it minimises the Frobenius norm of
    ``B - X X^T`` (Torgerson scaling). The eigenpairs come from a compiled
    subspace iteration (residual ``<= 1e-13 |B|``; dense LAPACK ``eigh`` for
    small matrices or when it does not converge); each column's sign makes
    its largest-magnitude entry positive.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.array([[0, 0], [3, 0], [0, 4]], float)
    >>> D = np.linalg.norm(P[:, None] - P[None], axis=2)
    >>> X = classical_scaling(D)
    >>> np.allclose(np.linalg.norm(X[:, None] - X[None], axis=2), D)
    True
    """
    D = _check_square(D, "D", "classical_scaling")
    m = D.shape[0]
    k = check_int(n_components, "n_components", "classical_scaling", min=1, max=m)
    D2 = D * D
    # B = -1/2 J D2 J without forming J
    row = D2.mean(axis=1)
    B = -0.5 * (D2 - row[:, None] - row[None, :] + row.mean())
    B = 0.5 * (B + B.T)
    found = _top_eigenpairs(B, k) if 8 * (k + 8) <= m else None
    if found is None:  # small or hard spectra: dense LAPACK
        w, Q = scipy.linalg.eigh(B, subset_by_index=[m - k, m - 1])
        w, Q = w[::-1], Q[:, ::-1]
    else:
        w, Q = found
    # deterministic signs: the largest-magnitude entry of each eigenvector is positive
    lead = Q[np.argmax(np.abs(Q), axis=0), np.arange(k)]
    Q = Q * np.where(lead < 0, -1.0, 1.0)[None, :]
    return Q * np.sqrt(np.maximum(w, 0.0))[None, :]


@njit(cache=True)
def _orthonormalise(Y, seed_col):
    """Modified Gram-Schmidt (twice) on the columns of Y in place; a column that vanishes is re-seeded."""
    m, p = Y.shape
    for j in range(p):
        for _ in range(2):
            for i in range(j):
                d = 0.0
                for r in range(m):
                    d += Y[r, i] * Y[r, j]
                for r in range(m):
                    Y[r, j] -= d * Y[r, i]
        nrm = np.sqrt((Y[:, j] ** 2).sum())
        if nrm < 1e-10:
            for r in range(m):
                Y[r, j] = np.sin(1.0 + r * (seed_col + j + 1.618))
            for _ in range(2):
                for i in range(j):
                    d = 0.0
                    for r in range(m):
                        d += Y[r, i] * Y[r, j]
                    for r in range(m):
                        Y[r, j] -= d * Y[r, i]
            nrm = np.sqrt((Y[:, j] ** 2).sum())
        for r in range(m):
            Y[r, j] /= nrm


@njit(cache=True)
def _sym_times(B, Q):
    """``B @ Q`` for symmetric dense B and thin Q (compiled, serial)."""
    m, p = Q.shape
    out = np.zeros((m, p))
    for i in range(m):
        for j in range(m):
            b = B[i, j]
            for c in range(p):
                out[i, c] += b * Q[j, c]
    return out


def _top_eigenpairs(B, k, *, extra=8, max_iter=300, rtol=1e-13):
    """The k algebraically largest eigenpairs of symmetric B by subspace iteration, or None.

    Block of ``k + extra`` vectors with Rayleigh-Ritz each step; converged
    when every wanted Ritz pair has residual ``|B q - w q| <= rtol * |B|``.
    None when it does not converge (the caller then uses LAPACK). Classical
    scaling needs two eigenpairs of a matrix of rank ~2 plus a small
    remainder, which this finds in a few compiled iterations; dense LAPACK
    ``eigh`` is as fast on an idle machine but its threads stall badly on a
    busy one.
    """
    m = B.shape[0]
    p = k + extra
    Q = np.cos(np.outer(np.arange(m) + 0.5, np.arange(1, p + 1)) * (np.pi / m)) + 1e-3 * np.sin(
        np.outer(np.arange(m), np.arange(p)) + 1.0
    )
    _orthonormalise(Q, 0)
    scale = float(np.abs(B).sum(axis=1).max())
    if scale == 0.0:
        return np.zeros(k), np.eye(m)[:, :k]
    for it in range(max_iter):
        Y = _sym_times(B, Q)
        T = Q.T @ Y
        w, S = np.linalg.eigh(0.5 * (T + T.T))
        order = np.argsort(w)[::-1]
        w, S = w[order], S[:, order]
        Q = Q @ S
        Y = Y @ S
        res = np.sqrt(((Y[:, :k] - Q[:, :k] * w[None, :k]) ** 2).sum(axis=0))
        if np.all(res <= rtol * scale):
            return w[:k], Q[:, :k].copy()
        _orthonormalise(Y, it + 1)
        Q = Y
    return None


def _pairwise(X):
    """(m, m) Euclidean distances between the rows of an (m, 2) array (no cancellation)."""
    diff = X[:, None, :] - X[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def _raw_stress(D, W, E):
    """Sum over pairs i<j of w_ij (d_ij - e_ij)^2."""
    R = D - E
    if W is None:
        return 0.5 * float(np.einsum("ij,ij->", R, R))
    return 0.5 * float(np.einsum("ij,ij,ij->", W, R, R))


@njit(cache=True)
def _stress_and_guttman(D, W, X, BX):
    """Raw stress ``sum_{i<j} w (d - |x_i - x_j|)^2`` of X, and ``BX = B(X) X`` (written in place).

    ``b_ij = -w_ij d_ij / |x_i - x_j|`` (0 for coincident points), ``b_ii = -sum_j b_ij``;
    ``W`` empty means unit weights. One pass over all pairs, no (m, m) temporaries.
    """
    m, p = X.shape
    weighted = W.shape[0] == m
    part = np.zeros(m)
    for i in range(m):  # serial: ~2 ms at m = 500, less than a parallel region's wake-up on a busy machine
        acc = 0.0
        rsum = 0.0
        bx = np.zeros(p)
        for j in range(m):
            if j == i:
                continue
            w = W[i, j] if weighted else 1.0
            if w == 0.0:
                continue
            e2 = 0.0
            for c in range(p):
                t = X[i, c] - X[j, c]
                e2 += t * t
            e = np.sqrt(e2)
            r = D[i, j] - e
            acc += w * r * r
            if e > 0.0:
                q = w * D[i, j] / e
                rsum += q
                for c in range(p):
                    bx[c] -= q * X[j, c]
        for c in range(p):
            BX[i, c] = rsum * X[i, c] + bx[c]
        part[i] = acc
    return 0.5 * part.sum()


@njit(cache=True)
def _cholesky(A):
    """Lower Cholesky factor of a symmetric positive definite matrix (compiled, row-oriented)."""
    m = A.shape[0]
    L = np.zeros((m, m))
    for j in range(m):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        ljj = np.sqrt(d)
        L[j, j] = ljj
        for i in range(j + 1, m):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / ljj
    return L


@njit(cache=True)
def _pinv_apply(L, B):
    """``V^+ B`` with ``V^+ = (V + 11^T/m)^-1 - 11^T/m`` and ``L L^T = V + 11^T/m``."""
    m, p = B.shape
    Y = B.copy()
    for i in range(m):  # L y = b
        for c in range(p):
            t = Y[i, c]
            for k in range(i):
                t -= L[i, k] * Y[k, c]
            Y[i, c] = t / L[i, i]
    for i in range(m - 1, -1, -1):  # L^T x = y
        for c in range(p):
            t = Y[i, c]
            for k in range(i + 1, m):
                t -= L[k, i] * Y[k, c]
            Y[i, c] = t / L[i, i]
    for c in range(p):
        mean = B[:, c].sum() / m
        for i in range(m):
            Y[i, c] -= mean
    return Y


def smacof(D, X0, *, weights=None, tol=1e-5, max_iter=300):
    """Least-squares MDS by SMACOF (Guttman transform) iterations.

    Parameters
    ----------
    D : (m, m) float ndarray
        Symmetric target distances (zero diagonal). Entries with zero weight
        are ignored and may be ``inf``.
    X0 : (m, p) float ndarray
        Start configuration (e.g. :func:`classical_scaling`); not modified.
    weights : (m, m) float ndarray, default=None
        Symmetric non-negative pair weights (0/1 in :func:`flatten`); None
        means all pairs with weight 1. The pairs of positive weight must form
        a connected graph.
    tol : float, default=1e-5
        Stop when the relative stress decrease of one iteration falls below
        `tol`.
    max_iter : int, default=300
        Maximum number of iterations (0 returns `X0`).

    Returns
    -------
    X : (m, p) float64 ndarray
        Final configuration, centred.
    stress_history : (k + 1,) float64 ndarray
        Normalised stress ``sqrt(sum w (d - |x_i - x_j|)^2 / sum w d^2)``
        (Kruskal's stress-1, as ``sklearn.manifold.smacof`` with
        ``normalized_stress=True`` reports it) of `X0` and of each of the
        ``k`` iterations; non-increasing.

    Raises
    ------
    InvalidParameterError
        For badly shaped or non-finite inputs, negative weights, a
        disconnected weight graph, or out-of-range `tol` / `max_iter`.

    Notes
    -----
    Eq. (3) of Mitra, Bronstein & Bronstein (2010): unweighted,
    ``X <- B(X) X / m``; weighted, ``X <- V^+ B(X) X`` with ``V = diag(W 1) - W``
    and ``b_ij = -w_ij d_ij / |x_i - x_j|`` (de Leeuw's majorisation). Each
    step cannot increase the stress (de Leeuw 1988); an iteration whose
    stress rises by rounding is discarded and ends the loop, so the reported
    history is non-increasing exactly.

    Examples
    --------
    >>> import numpy as np
    >>> P = np.random.default_rng(0).random((20, 2))
    >>> D = np.linalg.norm(P[:, None] - P[None], axis=2)
    >>> X, s = smacof(D, classical_scaling(D) + 0.01)
    >>> bool(s[-1] < 1e-3) and bool(np.all(np.diff(s) <= 0))
    True
    """
    caller = "smacof"
    tol = check_float(tol, "tol", caller, min=0.0, min_exclusive=True)
    max_iter = check_int(max_iter, "max_iter", caller, min=0)
    X = np.array(X0, dtype=np.float64)
    if X.ndim != 2 or not np.all(np.isfinite(X)):
        _fail("X0", caller, "a finite (m, p) array", f"array of shape {X.shape}")
    m = X.shape[0]
    D = np.asarray(D, dtype=np.float64)
    if D.shape != (m, m):
        _fail("D", caller, f"an ({m}, {m}) array matching X0", f"array of shape {D.shape}")
    W = None
    if weights is not None:
        W = np.asarray(weights, dtype=np.float64)
        if W.shape != (m, m) or not np.all(np.isfinite(W)) or W.min() < 0:
            _fail("weights", caller, f"a finite non-negative ({m}, {m}) array", f"array of shape {W.shape}")
        W = 0.5 * (W + W.T)
        np.fill_diagonal(W, 0.0)
        if m > 1 and connected_components(sp.csr_matrix(W > 0), directed=False)[0] > 1:
            _fail("weights", caller, "a connected pair graph", "disconnected weights")
        D = np.where(W > 0, D, 0.0)
    if not np.all(np.isfinite(D)):
        _fail("D", caller, "finite where weights are positive", "non-finite distances")
    D = 0.5 * (D + D.T)
    np.fill_diagonal(D, 0.0)
    X -= X.mean(axis=0)
    norm = _raw_stress(D, W, 0.0)
    if norm <= 0:
        return X, np.zeros(1)
    if W is not None:
        # V^+ = (V + 11^T/m)^-1 - 11^T/m for a connected weight graph
        # factored once by a compiled Cholesky (LAPACK's threads stall on a busy machine)
        Vm = np.diag(W.sum(axis=1)) - W
        Lv = _cholesky(Vm + 1.0 / m)
    D = np.ascontiguousarray(D)
    Wk = np.ascontiguousarray(W) if W is not None else np.empty((0, 0))
    BX = np.empty_like(X)
    s = _stress_and_guttman(D, Wk, X, BX)  # stress of X and B(X) X in one pass over the pairs
    history = [s]
    BX_new = np.empty_like(X)
    for _ in range(max_iter):
        X_new = _pinv_apply(Lv, BX) if W is not None else BX / m
        s_new = _stress_and_guttman(D, Wk, X_new, BX_new)
        if s_new > s:  # rounding at convergence; the theory forbids a rise
            break
        X = X_new
        BX, BX_new = BX_new, BX
        history.append(s_new)
        decrease = (s - s_new) / s if s > 0 else 0.0
        s = s_new
        if decrease < tol:
            break
    return X, np.sqrt(np.asarray(history) / norm)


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
    >>> P = np.random.default_rng(1).random((30, 2))
    >>> D = np.linalg.norm(P[:, None] - P[None], axis=2)
    >>> U = classical_scaling(D)
    >>> bool(np.allclose(interpolate(D, U, D), U, atol=1e-6))
    True
    """
    caller = "interpolate"
    U = np.asarray(landmark_uv, dtype=np.float64)
    if U.ndim != 2 or U.shape[1] != 2 or not np.all(np.isfinite(U)):
        _fail("landmark_uv", caller, "a finite (m, 2) array", f"array of shape {U.shape}")
    m = U.shape[0]
    DL = _check_square(landmark_distances, "landmark_distances", caller)
    if DL.shape[0] != m:
        _fail("landmark_distances", caller, f"an ({m}, {m}) array", f"array of shape {DL.shape}")
    Dk = np.asarray(distances)
    if Dk.ndim != 2 or Dk.shape[0] != m:
        _fail("distances", caller, f"an ({m}, k) array", f"array of shape {Dk.shape}")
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
    _interpolate_kernel(Dk, P, delta_bar, centre, U, np.arange(m), no_seed_d, no_seed_i, n_neighbors,
                        n_steps if refine else 0, floor, out)
    return out


@njit(parallel=True, cache=True)
def _interpolate_kernel(D, P, delta_bar, centre, U, row_ids, seed_d, seed_i, k, n_steps, floor, out):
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


def _check_square(D, name, caller):
    D = np.asarray(D, dtype=np.float64)
    if D.ndim != 2 or D.shape[0] != D.shape[1] or D.shape[0] == 0 or not np.all(np.isfinite(D)):
        _fail(name, caller, "a finite square (m, m) array", f"array of shape {D.shape}")
    return D


# --------------------------------------------------------------------------
# Surface preparation: cleaning, denoising, hole closing
# --------------------------------------------------------------------------


def _adjacency(E, n):
    """CSR vertex adjacency (as :func:`regrid.mesh.vertex_adjacency`) from sorted unique edges ``E``."""
    indptr, indices = _mesh._adjacency_csr(E[:, 0], E[:, 1], n)
    return sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))


def _row_median(A, values):
    """Median of ``values`` over the column pattern of each row of CSR ``A`` (NaN for empty rows)."""
    A = A.tocsr()
    return _row_median_kernel(A.indptr, A.indices, np.asarray(values, np.float64))


@njit(parallel=True, cache=True)
def _row_median_kernel(indptr, indices, values):
    n = indptr.shape[0] - 1
    med = np.full(n, np.nan)
    for v in prange(n):
        a, b = indptr[v], indptr[v + 1]
        c = b - a
        if c == 0:
            continue
        buf = np.empty(c)
        for q in range(c):  # insertion sort: rows hold ~6 entries
            x = values[indices[a + q]]
            t = q
            while t > 0 and buf[t - 1] > x:
                buf[t] = buf[t - 1]
                t -= 1
            buf[t] = x
        med[v] = 0.5 * (buf[(c - 1) // 2] + buf[c // 2])
    return med


@njit(parallel=True, cache=True)
def _row_max_kernel(indptr, indices, data, values):
    """``max_j A_vj * values_j`` over the stored entries of each row (0 for empty rows), like
    ``A.multiply(values).max(axis=1)`` of a non-negative A."""
    n = indptr.shape[0] - 1
    out = np.zeros(n)
    for v in prange(n):
        best = 0.0
        first = True
        for q in range(indptr[v], indptr[v + 1]):
            x = data[q] * values[indices[q]]
            if first or x > best:
                best = x
                first = False
        out[v] = max(best, 0.0) if not first else 0.0
    return out


def _umbrella_kernel_py(indptr, indices, data, inv, X, weight, out):
    """``out = X + weight (M X - X)`` on rows with ``inv > 0`` (others copy X); ``M = diag(inv) A``; (n, 3)."""
    n = X.shape[0]
    for v in prange(n):
        w = inv[v]
        if w == 0.0:
            out[v, 0], out[v, 1], out[v, 2] = X[v, 0], X[v, 1], X[v, 2]
            continue
        m0 = 0.0
        m1 = 0.0
        m2 = 0.0
        for q in range(indptr[v], indptr[v + 1]):
            j = indices[q]
            a = data[q]
            m0 += a * X[j, 0]
            m1 += a * X[j, 1]
            m2 += a * X[j, 2]
        out[v, 0] = X[v, 0] + weight * (w * m0 - X[v, 0])
        out[v, 1] = X[v, 1] + weight * (w * m1 - X[v, 1])
        out[v, 2] = X[v, 2] + weight * (w * m2 - X[v, 2])


_umbrella_kernel = njit(cache=True)(_umbrella_kernel_py)
_umbrella_kernel_parallel = njit(parallel=True, cache=True)(_umbrella_kernel_py)


@njit(cache=True)
def _normal_sums(X, F, n):
    """Sum of the (area-weighted) face normals at every vertex."""
    N = np.zeros((n, 3))
    for f in range(F.shape[0]):
        i, j, k = F[f, 0], F[f, 1], F[f, 2]
        ax = X[j, 0] - X[i, 0]
        ay = X[j, 1] - X[i, 1]
        az = X[j, 2] - X[i, 2]
        bx = X[k, 0] - X[i, 0]
        by = X[k, 1] - X[i, 1]
        bz = X[k, 2] - X[i, 2]
        nx = ay * bz - az * by
        ny = az * bx - ax * bz
        nz = ax * by - ay * bx
        for v in (i, j, k):
            N[v, 0] += nx
            N[v, 1] += ny
            N[v, 2] += nz
    return N


class _Normals:
    """Area-weighted unit vertex normals of positions ``X`` on the faces ``F`` (compiled sum)."""

    def __init__(self, F, n):
        self.F = np.ascontiguousarray(F, dtype=np.int64)
        self.n = n

    def __call__(self, X):
        N = _normal_sums(np.ascontiguousarray(X, dtype=np.float64), self.F, self.n)
        length = np.linalg.norm(N, axis=1, keepdims=True)
        return N / np.where(length > 0, length, 1.0)


class _Umbrella:
    """The umbrella operator ``M = diag(1 / valence) A`` of CSR adjacency ``A``, applied compiled."""

    def __init__(self, A, inv):
        A = A.tocsr()
        self.A = A
        self.indptr, self.indices = A.indptr, A.indices
        self.data = np.asarray(A.data, np.float64)
        self.inv = inv

    def blend(self, X, weight):
        """``X + weight (M X - X)`` on vertices with neighbours (a new array)."""
        X = np.ascontiguousarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != 3:
            return X + weight * ((self.inv[:, None] * (self.A @ X)) - X) * (self.inv > 0)[:, None]
        out = np.empty_like(X)
        kernel = _umbrella_kernel_parallel if len(X) >= _mesh._PARALLEL_SWEEP else _umbrella_kernel
        kernel(self.indptr, self.indices, self.data, self.inv, X, float(weight), out)
        return out

    def __matmul__(self, X):
        """``M X`` (rows without neighbours are 0, as the sparse product gives)."""
        return self.blend(X, 1.0) * (self.inv > 0)[:, None]


def _denoise(V, F, A, h, *, max_steps, relief_radius=0.0, spike_factor=4.0, block=5, min_gain=0.05):
    """Copy of ``V`` with outlier spikes removed and up to `max_steps` Taubin steps.

    The offset of a vertex is its position minus the mean of its neighbours;
    its normal component ``a`` measures how far the vertex sticks out of the
    surface, and the *roughness* is the median ``|a|`` relative to the mean
    edge length. A vertex is a spike when ``|a|`` exceeds ``spike_factor``
    times a robust local scale: the median of ``|a|`` over its neighbours,
    capped at three times its median over the mesh (so that the inflated
    offsets of a spike's own neighbours cannot hide it). A spike loses its
    normal offset (it moves onto its neighbour mean along the normal).
    Normals come from an umbrella-smoothed copy, which spikes do not tilt.

    Taubin lambda/mu steps (lambda 0.5, mu -0.53) then run in blocks of
    `block` while a block lowers the roughness by at least `min_gain`
    (noise goes fast; curvature and real relief barely change, so a clean
    surface stops after one block). Finally the displacement of every vertex
    is projected onto the normal of the smoothed surface: Taubin's tangential
    drift (boundary shrinkage, vertices sliding inside the surface) would
    move vertices away from the surface point whose uv they receive.

    With ``relief_radius > 0`` the relief itself (stamps, and the noise the
    Taubin steps leave at longer wavelengths) is removed too, so geodesics
    follow the base surface the lattice lives on: every vertex moves along
    the base normal onto ``2 S(X) - S(S(X))``, ``S`` the umbrella diffusion
    of that radius, a low-pass whose shrinkage of curved surfaces cancels to
    first order ("twicing"); :func:`regrid.mesh.base_offset` evaluates it at
    linear cost (on a clustered copy when the radius spans many edges). Measured on the 50K-vertex
    synthetic sheets (10 mm lattice, 1 mm bumps, 300 landmarks), median
    scale error of uv against the true flat distances: clean "square" +0.58 %
    without, -0.08 % with; "gaussian_noise" (0.7 x bump height) +3.1 %
    without, +0.03 % with; "oblique" +0.48 % / +0.04 %.
    """
    n = len(V)
    valence = np.asarray(A.sum(axis=1)).ravel()
    has = valence > 0
    inv = np.where(has, 1.0 / np.maximum(valence, 1), 0.0)
    M = _Umbrella(A, inv)
    normals = _Normals(F, n)

    def normal_offset(X, N):
        return np.einsum("ij,ij->i", X - M @ X, N)

    N = normals(M @ (M @ (M @ V)))
    a = normal_offset(V, N)
    local = _row_median(A, np.abs(a))
    scale = np.minimum(np.where(np.isfinite(local), local, 0.0), 3.0 * float(np.median(np.abs(a[has]))))
    scale = np.maximum(scale, 1e-6 * h)
    X0 = np.array(V, dtype=np.float64)
    spike = np.zeros(n, bool)
    for _ in range(3):  # a spike inflates its neighbours' offsets: fix ring maxima, re-measure
        big = np.abs(a)
        ring_max = _row_max_kernel(M.indptr, M.indices, M.data, big)
        new = has & ~spike & (big > spike_factor * scale) & (big >= ring_max)
        if not new.any():
            break
        X0[new] -= a[new, None] * N[new]
        spike |= new
        a = normal_offset(X0, N)
    X = X0.copy()
    rough_before = float(np.median(np.abs(normal_offset(X, normals(X))[has]))) / h
    rough = rough_before
    steps = 0
    while steps < max_steps:
        for _ in range(min(block, max_steps - steps)):
            for weight in (0.5, -0.53):
                X = M.blend(X, weight)
            steps += 1
        N = normals(X)
        new = float(np.median(np.abs(normal_offset(X, N)[has]))) / h
        if new > (1.0 - min_gain) * rough:
            rough = new
            break
        rough = new
    if relief_radius > 0:
        c, N = _mesh.base_offset(X, F, radius=relief_radius, measure=X0, twiced=True)
        X = X0 - c[:, None] * N
    elif steps:
        N = normals(X)
        X = X0 + np.einsum("ij,ij->i", X - X0, N)[:, None] * N
    shift = np.linalg.norm(X - V, axis=1)
    stats = {
        "n_spikes": int(np.count_nonzero(spike)),
        "n_taubin_steps": int(steps),
        "relief_radius": float(relief_radius),
        "roughness_before": rough_before,
        "roughness_after": rough,
        "rms_shift": float(np.sqrt(np.mean(shift**2))),
        "max_shift": float(shift.max()) if n else 0.0,
    }
    return X, stats


def _close_holes(V, F, loops):
    """Fan every inner loop to a virtual centroid vertex.

    ``loops`` are the boundary loops; the outer one is the loop of the
    largest 3D length, together with every loop that shares a vertex with it
    (directly or through other loops): a boundary pinched at a non-manifold
    vertex is walked as several loops, and fanning a piece of the outer
    boundary would add a shortcut outside the surface. Returns
    ``(V_closed, F_closed, outer_loops, n_closed)`` with the virtual vertices
    appended after the real ones.
    """
    if len(loops) <= 1:
        return V, F, list(loops), 0
    lengths = [np.linalg.norm(V[lp] - V[np.roll(lp, -1)], axis=1).sum() for lp in loops]
    outer = int(np.argmax(lengths))
    # loops joined by shared vertices: components of the loop-vertex incidence graph
    q = len(loops)
    which = np.repeat(np.arange(q), [len(lp) for lp in loops])
    verts = np.concatenate(loops)
    G = sp.csr_matrix((np.ones(len(verts)), (which, q + verts)), shape=(q + len(V), q + len(V)))
    group = connected_components(G, directed=False)[1][:q]
    is_outer = group == group[outer]
    inner = [lp for i, lp in enumerate(loops) if not is_outer[i] and len(lp) >= 3]
    if not inner:
        return V, F, list(loops), 0
    n = len(V)
    centres = np.array([V[lp].mean(axis=0) for lp in inner])
    fans = []
    for i, lp in enumerate(inner):  # one short vectorised step per hole
        c = n + i
        # boundary half-edges run a -> b in face orientation; the fill face is (b, a, c)
        fans.append(np.c_[np.roll(lp, -1), lp, np.full(len(lp), c)])
    Vc = np.concatenate([V, centres])
    Fc = np.concatenate([F, np.concatenate(fans)]).astype(np.int64)
    others = [lp for i, lp in enumerate(loops) if is_outer[i] or len(lp) < 3]
    return Vc, Fc, others, len(inner)


@njit(parallel=True, cache=True)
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


def _kept_pairs(Db, DL, radius, eps):
    """(m, m) bool, symmetric: landmark pairs kept by the topological constraint.

    Pair (i, j) is dropped when its geodesic touches the boundary away from
    its end points: some boundary vertex p with ``d(i, p), d(j, p) > radius``
    has ``d(i, p) + d(p, j) <= d(i, j) (1 + eps)``.
    """
    touching = _touching_pairs(np.ascontiguousarray(Db, dtype=np.float64), DL, float(radius), float(eps))
    touching |= touching.T
    keep = ~touching
    np.fill_diagonal(keep, False)
    return keep


# --------------------------------------------------------------------------
# Large meshes: full rows for anchor landmarks, bounded fronts for the rest
# --------------------------------------------------------------------------

# Full distance rows cost n x m vertex updates; above this product the
# flattening switches to anchors + bounded fronts (see `flatten`, Notes).
# 64 anchors already pin the embedding as well as 500 full rows do (the
# flat RMS of the test sheets is unchanged to 1e-5 of the diameter).
_FULL_ROWS_BUDGET = 5.0e6
_MIN_ANCHORS = 64
# Bounded fronts reach this many landmark covering radii (99 % of the
# vertices have their 16 nearest landmarks within 4 radii on an FPS sample).
_BOUND_RADII = 4.0


#: Mean edges per landmark spacing on the copy the geodesics run on. The
#: 50K-vertex synthetic sheets with 500 landmarks have ~10 and flatten to
#: 0.04 % of their diameter (RMS), as the same sheets at 1M vertices do.
EDGES_PER_SPACING = 10.0


def _coarse_cell(V, F, n_landmarks, edge_length):
    """Cluster cell for the geodesic copy, or 0 when the mesh is not much finer than the landmarks need.

    ``spacing / EDGES_PER_SPACING`` with ``spacing = sqrt(2 area / (sqrt(3) m))``
    (the nearest-neighbour distance of ``m`` landmarks packed hexagonally);
    used when it is at least twice the mean edge length (the copy then has
    at most about a quarter of the vertices).
    """
    area = float(_mesh.face_areas(V, F).sum())
    spacing = np.sqrt(2.0 * area / (np.sqrt(3.0) * n_landmarks))
    cell = spacing / EDGES_PER_SPACING
    return float(cell) if edge_length > 0 and cell >= 2.0 * edge_length else 0.0


@njit(parallel=True, cache=True)
def _first_order_kernel(X, cluster, Xk, kptr, kind, inv_two_var, U, J, out):
    """``out_i = sum_j w_ij (U_j + J_j (x_i - X_j))`` over the cluster of ``i`` and its neighbours,
    Gaussian partition-of-unity weights ``w_ij``."""
    p = U.shape[1]
    for i in prange(X.shape[0]):
        c = cluster[i]
        total = 0.0
        acc = np.zeros(p)
        for t in range(-1, kptr[c + 1] - kptr[c]):
            j = c if t < 0 else kind[kptr[c] + t]
            d0 = X[i, 0] - Xk[j, 0]
            d1 = X[i, 1] - Xk[j, 1]
            d2 = X[i, 2] - Xk[j, 2]
            w = np.exp(-(d0 * d0 + d1 * d1 + d2 * d2) * inv_two_var)
            if t < 0:
                w = max(w, 1e-300)  # the own cluster always counts
            for a in range(p):
                acc[a] += w * (U[j, a] + J[j, a, 0] * d0 + J[j, a, 1] * d1 + J[j, a, 2] * d2)
            total += w
        for a in range(p):
            out[i, a] = acc[a] / total


class _CoarseCopy:
    """A clustered copy of a fine surface (:func:`regrid.mesh.cluster_vertices`), its largest
    component as a mesh (``V``, ``F``), and the map of values on it back to the fine vertices."""

    def __init__(self, V, F, cell):
        Xk, Fk, cluster, Ek = _mesh.cluster_vertices(V, F, cell)
        k = len(Xk)
        keep = _mesh.largest_component(Fk, k)
        self.V, self.F, self.kept = _mesh.submesh(Xk, Fk, keep)
        self.Xk, self.Ek, self.cluster, self.X = Xk, Ek, cluster, np.asarray(V, np.float64)
        d2 = ((self.X - Xk[cluster]) ** 2).sum(axis=1)
        order = np.lexsort((d2, cluster))
        first = order[np.r_[True, cluster[order][1:] != cluster[order][:-1]]]  # per cluster, in order
        self.representative = first[self.kept]  # fine vertex nearest each copy vertex's centroid
        indptr, indices = _mesh._adjacency_csr(Ek[:, 0], Ek[:, 1], k)
        self.kptr, self.kind = indptr.astype(np.int64), indices.astype(np.int64)
        self.A = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(k, k))
        N = _mesh.vertex_normals(Xk, Fk)
        lost = ~np.any(N != 0, axis=1)
        if lost.any():  # clusters whose faces all collapsed: their neighbours' normal
            N[lost] = (self.A @ N)[lost]
            N[lost] /= np.maximum(np.linalg.norm(N[lost], axis=1, keepdims=True), 1e-300)
        self.N = N
        e2 = np.sum((Xk[Ek[:, 0]] - Xk[Ek[:, 1]]) ** 2, axis=1)
        self.sigma = float(np.sqrt(e2.mean())) if len(e2) else float(cell)

    def loops(self, fine_loops):
        """Boundary loops of the fine mesh as loops of copy vertices (repeats in a row dropped)."""
        index = np.full(len(self.Xk), -1, np.int64)
        index[self.kept] = np.arange(len(self.kept))
        out = []
        for lp in fine_loops:
            c = index[self.cluster[lp]]
            c = c[c >= 0]
            if len(c):
                c = c[np.r_[True, c[1:] != c[:-1]]]
                if len(c) > 1 and c[0] == c[-1]:
                    c = c[:-1]
                out.append(c)
        return out

    def to_fine(self, values):
        """(ns, p) values on the copy's vertices -> (n, p) on the fine vertices, to first order.

        Every cluster gets a least-squares tangential gradient ``J_j`` of the
        values over its neighbours (clusters outside the copy, or whose
        neighbours hardly span the plane, their neighbours' mean gradient
        and, outside the copy, extrapolated value), and a fine vertex the partition-of-unity
        blend of the linear extrapolations ``U_j + J_j (x - X_j)``: exact for
        values linear along a plane, ``O(h**2)`` on a smooth map otherwise
        (``h`` the copy's edge), where a blend of the plain values would be
        off by ``O(h)``.
        """
        values = np.asarray(values, np.float64).reshape(len(self.kept), -1)
        k, p = len(self.Xk), values.shape[1]
        U = np.zeros((k, p))
        U[self.kept] = values
        measured = np.zeros(k, bool)
        measured[self.kept] = True
        i = np.r_[self.Ek[:, 0], self.Ek[:, 1]]
        j = np.r_[self.Ek[:, 1], self.Ek[:, 0]]
        both = measured[i] & measured[j]  # gradients from the values the copy computed
        i, j = i[both], j[both]
        dX = self.Xk[j] - self.Xk[i]
        dX -= np.einsum("ij,ij->i", dX, self.N[i])[:, None] * self.N[i]  # tangential part
        dU = U[j] - U[i]
        S = np.stack([np.bincount(i, weights=dX[:, a] * dX[:, b], minlength=k)
                      for a in range(3) for b in range(3)], axis=1).reshape(k, 3, 3)
        T = np.stack([np.bincount(i, weights=dU[:, a] * dX[:, b], minlength=k)
                      for a in range(p) for b in range(3)], axis=1).reshape(k, p, 3)
        # pseudo-inverse of the tangential second moment: the normal direction (eigenvalue ~0)
        # gets no gradient, nor a direction the neighbours hardly span (collinear at a corner)
        w, Q = np.linalg.eigh(S)
        inv = np.where(w > 0.05 * w[:, -1:], 1.0 / np.maximum(w, 1e-300), 0.0)
        J = np.einsum("ipa,iab,ib,icb->ipc", T, Q, inv, Q)
        # such clusters, and those outside the copy, take their neighbours' mean gradient
        # (repeated: a corner's neighbours may be such clusters too)
        good = (w[:, 1] >= 0.05 * w[:, 2]) & measured
        for _ in range(8):
            Jg = (self.A @ np.where(good[:, None], J.reshape(k, -1), 0.0)).reshape(k, p, 3)
            n_good = self.A @ good.astype(np.float64)
            fix = ~good & (n_good > 0)
            if not fix.any():
                break
            J[fix] = Jg[fix] / n_good[fix, None, None]
            good |= fix
        # clusters outside the copy: the mean of their known neighbours' linear extrapolations
        known = measured.copy()
        i_all = np.r_[self.Ek[:, 0], self.Ek[:, 1]]
        j_all = np.r_[self.Ek[:, 1], self.Ek[:, 0]]
        while not known.all():
            e = known[j_all] & ~known[i_all]
            if not e.any():  # cannot happen: the clusters of a connected surface are connected
                U[~known] = values.mean(axis=0)
                break
            a, b = i_all[e], j_all[e]
            ext = U[b] + np.einsum("ipc,ic->ip", J[b], self.Xk[a] - self.Xk[b])
            cnt = np.bincount(a, minlength=k)
            new = cnt > 0
            for q in range(p):
                U[new, q] = np.bincount(a, weights=ext[:, q], minlength=k)[new] / cnt[new]
            known |= new
        out = np.empty((len(self.X), p))
        _first_order_kernel(self.X, self.cluster, self.Xk, self.kptr, self.kind, 0.5 / self.sigma**2,
                            U, np.ascontiguousarray(J), out)
        return out


def _auto_anchors(n_vertices, n_landmarks):
    """Landmarks that get full rows: all of them up to the budget, else at least 64."""
    if n_vertices * n_landmarks <= _FULL_ROWS_BUDGET:
        return n_landmarks
    return int(min(n_landmarks, max(_MIN_ANCHORS, _FULL_ROWS_BUDGET // n_vertices)))


def _sparse_landmark_matrix(Da, landmarks, indptr, verts, dists, n_graph):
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


@njit(parallel=True, cache=True)
def _boundary_rows_estimate(Al, Ab, Dab, bidx, indptr, verts, dists, floor, out):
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


@njit(parallel=True, cache=True)
def _seed_nearest(indptr, verts, dists, first_row, nc, k):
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


# --------------------------------------------------------------------------
# flatten
# --------------------------------------------------------------------------


def flatten(
    V,
    F,
    *,
    n_landmarks=500,
    seed=0,
    close_holes=True,
    constrained=True,
    denoise=True,
    tol=1e-5,
    max_iter=300,
    refine_interpolation=True,
    n_denoise_steps=40,
    constraint_tol=0.01,
    n_neighbors=16,
    smooth_relief=True,
    geodesic_solver=None,
    n_anchors=None,
    coarse_to_fine=True,
    progress=None,
):
    """Flatten a surface into the plane by landmark MDS.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    n_landmarks : int, default=500
        Farthest-point landmarks, ``3 <= n_landmarks <=`` vertices of the
        flattened (largest) component. The paper uses 500.
    seed : int, default=0
        Seed of the random first landmark.
    close_holes : bool, default=True
        Close every inner boundary loop (all but the one of largest 3D
        length) with virtual fan triangles, used only for the geodesics, so
        that distances cross holes instead of bending around them.
    constrained : bool, default=True
        Drop landmark pairs whose geodesic runs along the boundary left open
        (topologically constrained MDS, Rosman et al.) and fit the rest by
        weighted SMACOF.
    denoise : bool, default=True
        Compute the geodesics on a denoised copy: spikes replaced by their
        neighbour mean along the normal, then Taubin steps (at most
        `n_denoise_steps`), displacements projected onto the normal.
    tol : float, default=1e-5
        SMACOF stops when the relative stress decrease of one iteration is
        below `tol`.
    max_iter : int, default=300
        Maximum SMACOF iterations (0: classical scaling only).
    refine_interpolation : bool, default=True
        Refine the interpolated vertices by local stress majorisation
        against their `n_neighbors` nearest landmarks (see
        :func:`interpolate`).
    n_denoise_steps : int, default=40
        Most Taubin lambda/mu steps of the denoised copy, ``>= 0``; they run
        in blocks of 5 while a block still lowers the roughness (median
        normal offset from the neighbour mean) by 5%, so a clean surface
        gets 5 steps and a noisy one up to this many.
    constraint_tol : float, default=0.01
        Relative slack ``eps`` of the boundary criterion
        ``d(i, bd) + d(j, bd) <= d(i, j) (1 + eps)``; it absorbs the first-order
        fast-marching error (about 1%).
    n_neighbors : int, default=16
        Landmarks used per vertex by the interpolation refinement.
    smooth_relief : bool, default=True
        With `denoise`, also remove the relief (stamps, long-wavelength
        noise) from the geodesic copy by a shrink-compensated umbrella
        low-pass of radius 4 % of ``sqrt(area)`` (see
        :func:`regrid.mesh.base_offset`), so distances are measured on
        the base surface; vertices move only along the normal.
    geodesic_solver : callable, default=None
        Alternative backend for the landmark distance rows:
        ``geodesic_solver(V, F)`` returns an object with
        ``.distances(sources, *, out_dtype, progress)`` like
        :class:`GeodesicSolver` (e.g. the pymeshlab filter in
        ``regrid.filters``). It is called on the prepared surface (merged,
        largest component, denoised, holes closed); landmarks are still chosen
        by fast marching. None uses fast marching for everything. A custom
        backend always computes full rows (`n_anchors` is ignored).
    n_anchors : int, default=None
        Landmarks (the first ones in FPS order) whose distance rows are
        computed over the whole surface, ``>= 3``; the others get fronts
        bounded to a few landmark spacings (see Notes). None: all landmarks
        while ``n_vertices * n_landmarks <= 5e6`` (e.g. 500 landmarks up to
        10K vertices), else ``max(64, 5e6 // n_vertices)`` (100 at 50K, 64
        from 80K vertices on).
    coarse_to_fine : bool, default=True
        When the mesh is much finer than the landmarks need (see Notes),
        compute the geodesics, landmarks, MDS and interpolation on a
        clustered copy of the prepared surface, then map the coordinates to
        every vertex to first order. False always flattens the mesh itself.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    Flattening
        ``uv`` (n, 2), NaN on vertices outside the largest component;
        ``landmarks``, ``landmark_uv``, ``stress`` (normalised, entry 0 the
        classical-scaling start), ``distortion`` (lower is better),
        ``flattened``, ``edge_length``; ``timings`` in seconds for
        ``prepare``, ``solver``, ``fps``, ``distances``, ``classical``,
        ``smacof``, ``interpolation`` and ``total``; ``info`` with ``n_pairs_dropped``,
        ``n_pairs``, ``n_holes_closed``, ``constraint_fallback`` (True when
        the kept pairs did not connect the landmarks), ``denoise`` (dict, empty when
        `denoise` is False: ``n_spikes``, ``n_taubin_steps``,
        ``roughness_before``, ``roughness_after`` (median normal offset / h),
        ``rms_shift``, ``max_shift``), ``iterations``,
        ``n_vertices_dropped``, ``n_duplicates_merged``, ``landmark_spacing``,
        ``interpolation_error`` (largest distance of an interpolated landmark
        from its SMACOF position, relative to ``landmark_spacing``),
        ``n_anchors`` (landmarks with full distance rows; ``n_landmarks``
        when all have them).

    Raises
    ------
    InvalidMeshError
        For unusable `V, F` (empty, non-finite, bad indices).
    InvalidParameterError
        For out-of-range options, e.g. more landmarks than vertices.

    Warns
    -----
    RegridWarning
        When vertices outside the largest component are left unflattened.

    Notes
    -----
    Section 3.1 of Mitra, Bronstein & Bronstein (2010): FPS landmarks
    (eq. 1), fast-marching distances, classical scaling, SMACOF (eq. 2-3),
    landmark interpolation.

    The topological constraint (Rosman et al.) drops a landmark pair when a
    path through the open boundary is as short as its geodesic, i.e. the
    geodesic touches the boundary. The usual test
    ``d(i, bd) + d(j, bd) <= d(i, j) (1 + eps)`` is only a lower bound of the
    length through the boundary: on a plain rectangle it drops about 75 % of
    the pairs (every pair of landmarks nearer the border than to each other),
    and every pair of a landmark lying on the boundary. Because the
    fast-marching rows ``d(i, p)`` from every landmark to every boundary vertex
    ``p`` are already in the distance matrix, the exact test
    ``min_p d(i, p) + d(p, j) <= d(i, j) (1 + eps)`` is used instead (a small
    compiled loop, ``m^2/2 x |bd|``), with ``p`` restricted to boundary
    vertices farther than the landmark covering radius (last FPS radius) from
    both ends, so a geodesic that merely starts or ends on the boundary is
    not "touching" it. These distances carry the same first-order
    fast-marching error as ``d(i, j)``, which ``constraint_tol`` absorbs; a
    multi-source edge Dijkstra for ``d(., bd)`` would overestimate by the 2-8 %
    of graph paths, more than the slack. On a convex sheet the test drops
    only pairs grazing a straight border (a few percent); on a sheet with a
    bite it drops the pairs whose geodesic wraps around the bite. If the kept
    pairs do not connect all landmarks the constraint is not applied.
    Classical scaling uses all pairs (a sane start even when many are
    dropped); SMACOF uses the kept ones.

    Large meshes (``n_vertices * n_landmarks > 5e6`` by default, see
    `n_anchors`): full rows cost ``n`` vertex updates per landmark, so only
    the first ``n_anchors`` landmarks of the FPS order (a coarser FPS sample
    themselves) get them; every other landmark's front stops at
    ``4 (1 + constraint_tol)`` covering radii (99 % of the vertices have their
    16 nearest landmarks that close; the values are the full march's,
    unchanged). The known pairs are then anchor-to-landmark and
    landmark-to-landmark within that radius: the anchors are placed by
    classical scaling, the other landmarks by the landmark-MDS formula from
    their anchor distances, and weighted SMACOF fits the known (and kept)
    pairs. The constraint test uses exact boundary distances where a front
    reached the boundary vertex, else the anchor lower bound
    ``max_a |d(a, i) - d(a, p)|`` (it can only drop a pair more). Vertices
    start from the formula over the anchors and are refined against their
    nearest landmarks from the bounded fronts and the anchor rows. The cost
    drops from ``m n`` to about ``(n_anchors + 30) n`` vertex updates and the
    matrix from ``m x n`` to ``n_anchors x n`` float32 (1M vertices, 500
    landmarks: 64 anchors, 0.26 GB instead of 2 GB); on the test sheets
    (bent, holes, bite, windows) the flat RMS is unchanged to 1e-5 of the
    diameter.

    Coarse to fine (`coarse_to_fine`): the landmark spacing ``sqrt(2 area /
    (sqrt(3) m))`` needs about ``EDGES_PER_SPACING`` (10) edges, what the
    50K-vertex sheets have at 500 landmarks. When a cell of a tenth of the
    spacing is at least two mean edges, the prepared (denoised,
    relief-removed) surface is clustered with that cell
    (:func:`regrid.mesh.cluster_vertices`, its largest component kept) and
    everything from the boundary loops to the interpolation runs on the
    copy; each vertex then takes the partition-of-unity blend of the copy's
    coordinates extrapolated along their least-squares gradients
    (``_CoarseCopy.to_fine``), exact for a map linear on a plane and
    ``O(h_copy**2 / R)`` on a surface bent to radius ``R``. The copy has
    about ``100 m`` vertices whatever the resolution, so above ~200K
    vertices (500 landmarks) the geodesics cost a constant and the rest is
    linear. `landmarks` are then the vertices nearest the copy's landmark
    clusters; ``info["n_coarse_vertices"]`` and ``info["coarse_cell"]``
    report the copy (0 when the mesh itself was flattened).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial import Delaunay
    >>> P = np.random.default_rng(0).random((400, 2))
    >>> V = np.c_[P, np.zeros(len(P))]
    >>> res = flatten(V, Delaunay(P).simplices, n_landmarks=40)
    >>> res.uv.shape, bool(res.distortion < 0.02)
    ((400, 2), True)
    """
    caller = "flatten"
    t_start = time.perf_counter()
    V, F = check_mesh(V, F, caller)
    n_landmarks = check_int(n_landmarks, "n_landmarks", caller, min=3)
    seed = check_int(seed, "seed", caller, min=0)
    close_holes = check_bool(close_holes, "close_holes", caller)
    constrained = check_bool(constrained, "constrained", caller)
    denoise = check_bool(denoise, "denoise", caller)
    tol = check_float(tol, "tol", caller, min=0.0, min_exclusive=True)
    max_iter = check_int(max_iter, "max_iter", caller, min=0)
    refine_interpolation = check_bool(refine_interpolation, "refine_interpolation", caller)
    n_denoise_steps = check_int(n_denoise_steps, "n_denoise_steps", caller, min=0)
    constraint_tol = check_float(constraint_tol, "constraint_tol", caller, min=0.0)
    n_neighbors = check_int(n_neighbors, "n_neighbors", caller, min=1)
    smooth_relief = check_bool(smooth_relief, "smooth_relief", caller)
    if n_anchors is not None:
        n_anchors = check_int(n_anchors, "n_anchors", caller, min=3)
    coarse_to_fine = check_bool(coarse_to_fine, "coarse_to_fine", caller)
    if geodesic_solver is not None and not callable(geodesic_solver):
        _fail("geodesic_solver", caller, "a callable (V, F) -> solver, or None", geodesic_solver)
    report = as_progress(progress)
    timings = {}
    n = V.shape[0]

    # -- cleaning: merge exact duplicates, keep the largest component --------
    Vm, Fm, merged_of = _mesh.merge_duplicate_vertices(V, F)
    n_merged = n - len(Vm)
    if len(Fm) == 0:
        raise InvalidMeshError(f"{caller}: every face has a repeated vertex (after merging duplicates).")
    Em = _mesh.unique_edges(Fm)
    Am = _adjacency(Em, len(Vm))  # one edge list and adjacency for components, denoising
    _, labels = connected_components(Am, directed=False)
    counts = np.bincount(labels[Fm[:, 0]], minlength=labels.max() + 1)
    comp = labels == int(np.argmax(counts))
    if comp.all():  # one component (the usual case): nothing to cut out
        Vc, Fc, comp_to_merged = Vm, Fm, np.arange(len(Vm))
    else:
        Vc, Fc, comp_to_merged = _mesh.submesh(Vm, Fm, comp)
    nc = len(Vc)
    n_landmarks = check_int(n_landmarks, "n_landmarks", caller, min=3, max=nc)
    index_in_comp = np.full(len(Vm), -1, np.int64)
    index_in_comp[comp_to_merged] = np.arange(nc)
    comp_of = index_in_comp[merged_of]  # original vertex -> component vertex or -1
    flattened = comp_of >= 0
    n_dropped = int(n - np.count_nonzero(flattened))
    if n_dropped:
        warnings.warn(
            f"flatten: {n_dropped} of {n} vertices lie outside the largest connected component "
            "and are not flattened (their uv is NaN).",
            RegridWarning,
            stacklevel=2,
        )
    Ec = index_in_comp[Em[comp[Em[:, 0]]]]  # still sorted and unique (monotone renumbering)
    edge_length = float(np.linalg.norm(Vc[Ec[:, 0]] - Vc[Ec[:, 1]], axis=1).mean())
    Ac = Am if nc == len(Vm) else _adjacency(Ec, nc)

    # -- denoised copy and closed holes (geodesics only) ---------------------
    if denoise:
        Vd, denoise_stats = _denoise(
            Vc, Fc, Ac, edge_length, max_steps=n_denoise_steps,
            relief_radius=_mesh.smoothing_radius(Vc, Fc) if smooth_relief else 0.0,
        )
    else:
        Vd, denoise_stats = Vc, {}
    # -- coarse-to-fine: geodesics on a clustered copy of a much finer mesh ---
    t = time.perf_counter()
    cell = _coarse_cell(Vd, Fc, n_landmarks, edge_length) if coarse_to_fine and geodesic_solver is None else 0.0
    coarse = _CoarseCopy(Vd, Fc, cell) if cell > 0 else None
    if coarse is not None and len(coarse.V) < 4 * n_landmarks:
        coarse = None  # not enough vertices to carry the landmarks: flatten the mesh itself
    Vs, Fs = (Vd, Fc) if coarse is None else (coarse.V, coarse.F)
    ns = len(Vs)
    t_coarsen = time.perf_counter() - t
    # the copy's own boundary has clustering defects (pinches, slivers): its holes
    # and outer boundary are the mesh's loops, mapped to clusters
    loops = _mesh.boundary_loops(Fc) if coarse is None else coarse.loops(_mesh.boundary_loops(Fc))
    if close_holes:
        Vg, Fg, open_loops, n_closed = _close_holes(Vs, Fs, loops)
    else:
        Vg, Fg, open_loops, n_closed = Vs, Fs, loops, 0
    timings["prepare"] = time.perf_counter() - t_start - t_coarsen
    timings["coarsen"] = t_coarsen
    report(0.02, "flatten: surface prepared")

    # -- landmarks and the one distance matrix -------------------------------
    t = time.perf_counter()
    solver = GeodesicSolver(Vg, Fg)
    timings["solver"] = time.perf_counter() - t
    report(0.08, "flatten: geodesic solver built")
    t = time.perf_counter()
    # virtual hole centres must not become landmarks: sample a few extra and skip them
    n_ask = min(n_landmarks + n_closed, len(Vg))
    fps = solver.farthest_point_sampling(n_ask, seed=seed, progress=subprogress(progress, 0.08, 0.12))
    real = fps.indices < ns
    landmarks = fps.indices[real][:n_landmarks].astype(np.int64)
    radius = fps.radius[real][:n_landmarks]
    timings["fps"] = time.perf_counter() - t
    t = time.perf_counter()
    m = n_landmarks
    n_rows = m if geodesic_solver is not None else min(m, _auto_anchors(ns, m) if n_anchors is None else n_anchors)
    sparse_rows = n_rows < m
    if not sparse_rows:
        rows = solver if geodesic_solver is None else geodesic_solver(Vg, Fg)
        D = rows.distances(landmarks, out_dtype=np.float32, progress=subprogress(progress, 0.12, 0.8))
        Dv = D[:, :ns]  # a view: virtual vertices are the last columns
        DL = np.asarray(Dv[:, landmarks], dtype=np.float64)
        DL = 0.5 * (DL + DL.T)
        np.fill_diagonal(DL, 0.0)
        if not np.all(np.isfinite(DL)):  # cannot happen on one component; guard the algebra
            DL = np.where(np.isfinite(DL), DL, np.nanmax(DL[np.isfinite(DL)]))
        known = None
    else:
        # anchors: the first n_rows landmarks (an FPS prefix, itself well spread) get full rows
        D = solver.distances(landmarks[:n_rows], out_dtype=np.float32, progress=subprogress(progress, 0.12, 0.6))
        Dv = D[:, :ns]
        bound = _BOUND_RADII * float(radius[-1]) * (1.0 + constraint_tol)
        indptr, verts, dists = solver.bounded_distances(
            landmarks[n_rows:], bound, progress=subprogress(progress, 0.6, 0.8)
        )
        DL_nan = _sparse_landmark_matrix(Dv, landmarks, indptr, verts, dists, len(Vg))
        known = np.isfinite(DL_nan)
        np.fill_diagonal(known, False)
        DL = np.where(known, DL_nan, 0.0)
    timings["distances"] = time.perf_counter() - t

    # -- classical scaling, topological constraint, SMACOF -------------------
    t = time.perf_counter()
    if not sparse_rows:
        X0 = classical_scaling(DL, 2)
    else:  # anchors by classical scaling, the other landmarks by the landmark-MDS formula
        Xa = classical_scaling(DL[:n_rows, :n_rows], 2)
        X0 = interpolate(DL[:n_rows, :n_rows], Xa, DL[:n_rows], refine=False)
    timings["classical"] = time.perf_counter() - t
    t = time.perf_counter()
    weights = None if known is None else known.astype(np.float64)
    n_pairs = m * (m - 1) // 2
    n_pairs_dropped = 0
    constraint_fallback = False
    DL_inf = np.where(np.eye(m, dtype=bool) | (False if known is None else ~known), np.inf, DL)
    spacing = float(np.median(DL_inf.min(axis=1)))
    boundary = np.unique(np.concatenate(open_loops)) if open_loops else np.empty(0, np.int64)
    if constrained and len(boundary):
        if not sparse_rows:
            Db = Dv[:, boundary]
        else:
            bidx = np.full(len(Vg), -1, np.int64)
            bidx[boundary] = np.arange(len(boundary))
            Al = np.ascontiguousarray(Dv[:, landmarks].T, dtype=np.float64)
            Ab = np.ascontiguousarray(Dv[:, boundary].T, dtype=np.float64)
            Db = np.empty((m, len(boundary)))
            _boundary_rows_estimate(Al, Ab, np.ascontiguousarray(Dv[:, boundary], dtype=np.float64), bidx,
                                    indptr, verts, dists, bound, Db)
        keep = _kept_pairs(Db, DL, float(radius[-1]), constraint_tol)
        if known is not None:
            keep &= known
        n_known = n_pairs if known is None else int(np.count_nonzero(np.triu(known, 1)))
        n_pairs_dropped = n_known - int(np.count_nonzero(np.triu(keep, 1)))
        if n_pairs_dropped:
            if connected_components(sp.csr_matrix(keep), directed=False)[0] == 1:
                weights = keep.astype(np.float64)
            else:  # the kept pairs split the landmarks: constraint unusable
                n_pairs_dropped = 0
                constraint_fallback = True
    U, stress = smacof(DL, X0, weights=weights, tol=tol, max_iter=max_iter)
    timings["smacof"] = time.perf_counter() - t
    report(0.85, "flatten: landmarks embedded")

    # -- interpolation of every vertex ---------------------------------------
    t = time.perf_counter()
    if not sparse_rows:
        uv_comp = interpolate(DL, U, Dv, refine=refine_interpolation, n_neighbors=n_neighbors)
    else:
        k = min(n_neighbors, m)
        seed_d, seed_i = _seed_nearest(indptr, verts, dists, n_rows, ns, k)
        Ua = U[:n_rows]
        centre = Ua.mean(axis=0)
        P = np.ascontiguousarray(np.linalg.pinv(Ua - centre))
        Daa = DL[:n_rows, :n_rows]
        uv_comp = np.empty((ns, 2))
        _interpolate_kernel(Dv, P, (Daa * Daa).mean(axis=0), centre, U, np.arange(n_rows), seed_d, seed_i, k,
                            20 if refine_interpolation else 0, max(spacing / 10.0, np.finfo(float).tiny),
                            uv_comp)
    check = uv_comp[landmarks]
    interp_err = float(np.linalg.norm(check - U, axis=1).max() / spacing) if spacing > 0 else 0.0
    uv_comp[landmarks] = U
    timings["interpolation"] = time.perf_counter() - t
    if coarse is not None:  # every vertex of the component from the copy's map, to first order
        t = time.perf_counter()
        uv_comp = coarse.to_fine(uv_comp)
        landmarks = coarse.representative[landmarks]
        uv_comp[landmarks] = U  # a landmark's vertex keeps its SMACOF position, as on the mesh itself
        timings["transfer"] = time.perf_counter() - t
    idx = np.flatnonzero(flattened)
    orig_of_comp = np.full(nc, n, np.int64)
    np.minimum.at(orig_of_comp, comp_of[idx], idx)  # first original vertex of each merged one
    uv = np.full((n, 2), np.nan)
    uv[flattened] = uv_comp[comp_of[flattened]]

    E = _pairwise(U)
    W = weights if weights is not None else 1.0 - np.eye(m)
    distortion = float(np.sqrt(np.sum(W * (E - DL) ** 2) / max(np.sum(W * DL**2), np.finfo(float).tiny)))
    timings["total"] = time.perf_counter() - t_start
    report(1.0, "flatten: done")
    info = {
        "n_pairs": n_pairs,
        "n_pairs_dropped": int(n_pairs_dropped),
        "n_holes_closed": int(n_closed),
        "constraint_fallback": constraint_fallback,
        "denoise": denoise_stats,
        "iterations": int(len(stress) - 1),
        "n_vertices_dropped": n_dropped,
        "n_duplicates_merged": int(n_merged),
        "landmark_spacing": spacing,
        "interpolation_error": interp_err,
        "n_anchors": int(n_rows),
        "n_coarse_vertices": int(ns) if coarse is not None else 0,
        "coarse_cell": float(cell) if coarse is not None else 0.0,
    }
    return Flattening(
        uv=uv,
        landmarks=orig_of_comp[landmarks],
        landmark_uv=U,
        stress=stress,
        distortion=distortion,
        flattened=flattened,
        edge_length=edge_length,
        timings=timings,
        info=info,
    )
