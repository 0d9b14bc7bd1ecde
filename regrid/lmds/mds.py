"""MDS algebra: classical scaling (with a block eigen-solver) and (weighted) SMACOF.

The landmarks are embedded in the plane by classical scaling followed by
SMACOF (least-squares MDS, paper eq. 2-3).
"""

import numpy as np
import scipy.linalg
import scipy.sparse as sp
from numba import njit
from scipy.sparse.csgraph import connected_components

from .._checks import raise_parameter_error, check_float, check_int

__all__ = ["classical_scaling", "smacof"]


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
    D = check_square(D, "D", "classical_scaling")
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


def pairwise_distances(X):
    """(m, m) Euclidean distances between the rows of an (m, 2) array (no cancellation)."""
    diff = X[:, None, :] - X[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def _raw_stress(D, W, E):
    """Sum over pairs i<j of w_ij (d_ij - e_ij)^2."""
    R = D - E
    if W is None:
        return 0.5 * float(np.einsum("ij,ij->", R, R))
    return 0.5 * float(np.einsum("ij,ij,ij->", W, R, R))


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True)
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
        raise_parameter_error("X0", caller, "a finite (m, p) array", f"array of shape {X.shape}")
    m = X.shape[0]
    D = np.asarray(D, dtype=np.float64)
    if D.shape != (m, m):
        raise_parameter_error("D", caller, f"an ({m}, {m}) array matching X0", f"array of shape {D.shape}")
    W = None
    if weights is not None:
        W = np.asarray(weights, dtype=np.float64)
        if W.shape != (m, m) or not np.all(np.isfinite(W)) or W.min() < 0:
            raise_parameter_error("weights", caller, f"a finite non-negative ({m}, {m}) array",
                                  f"array of shape {W.shape}")
        W = 0.5 * (W + W.T)
        np.fill_diagonal(W, 0.0)
        if m > 1 and connected_components(sp.csr_matrix(W > 0), directed=False)[0] > 1:
            raise_parameter_error("weights", caller, "a connected pair graph", "disconnected weights")
        D = np.where(W > 0, D, 0.0)
    if not np.all(np.isfinite(D)):
        raise_parameter_error("D", caller, "finite where weights are positive", "non-finite distances")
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


def check_square(D, name, caller):
    D = np.asarray(D, dtype=np.float64)
    if D.ndim != 2 or D.shape[0] != D.shape[1] or D.shape[0] == 0 or not np.all(np.isfinite(D)):
        raise_parameter_error(name, caller, "a finite square (m, m) array", f"array of shape {D.shape}")
    return D
