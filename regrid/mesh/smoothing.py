"""Smoothing a mesh's vertex data: umbrella and Taubin steps, Chebyshev series of many steps, clustering,
and the base surface of the base/detail split (:func:`base_offset`).

Inputs are validated meshes, as in :mod:`regrid.mesh.topology`.
"""

import numpy as np
import scipy.sparse as sp
from numba import njit, prange
from scipy.sparse.csgraph import connected_components as _cc
from scipy.special import gammaln

from .._threads import prefer_threading_layer
from .topology import (
    SMOOTHING_FRACTION,
    adjacency_csr,
    edges,
    face_areas,
    mean_edge_length,
    sorted_unique,
    unique_edges,
    vertex_adjacency,
    vertex_normals,
)

__all__ = [
    "umbrella_smooth", "taubin_smooth", "smoothing_steps", "umbrella_power", "PARALLEL_SWEEP", "EDGES_PER_RADIUS",
    "smoothing_radius", "cluster_vertices", "cluster_transfer", "base_offset",
]


def _umbrella_operator(F, n_vertices):
    A = vertex_adjacency(F, n_vertices)
    valence = np.asarray(A.sum(axis=1)).ravel()
    inv = np.where(valence > 0, 1.0 / np.maximum(valence, 1), 0.0)
    return sp.diags(inv) @ A, valence > 0


def umbrella_smooth(V, F, n_steps, *, weight=1.0):
    """``n_steps`` of the umbrella (valence-normalised) Laplacian, paper eq. 4.

    Each step moves every vertex by ``weight`` towards the mean of its
    neighbours; ``weight=1`` replaces it by that mean, as eq. 4 does.
    Isolated vertices stay in place.
    """
    M, has = _umbrella_operator(F, len(V))
    X = np.array(V, dtype=float)
    every = bool(has.all())
    for _ in range(int(n_steps)):
        if every:
            X += weight * (M @ X - X)
        else:
            X[has] += weight * (M @ X - X)[has]
    return X


def taubin_smooth(V, F, n_steps, *, lam=0.5, mu=-0.53):
    """Taubin lambda/mu smoothing: removes noise with little shrinkage."""
    M, has = _umbrella_operator(F, len(V))
    X = np.array(V, dtype=float)
    for _ in range(int(n_steps)):
        X[has] += lam * (M @ X - X)[has]
        X[has] += mu * (M @ X - X)[has]
    return X


def smoothing_steps(V, F, *, fraction=SMOOTHING_FRACTION):
    """Umbrella steps whose smoothing radius is ``fraction * sqrt(area)``.

    Returns ``round(2 * (fraction * sqrt(area) / h) ** 2)`` with ``h`` the
    mean edge length, clipped to ``[4, 2000]``.

    One umbrella step (paper eq. 4) replaces a vertex by the mean of its
    neighbours: a step of a random walk on the edge graph, whose displacement
    has per-axis variance ``~ h**2 / 2`` in the tangent plane. ``s`` steps
    therefore act as a Gaussian filter of standard deviation
    ``r = h * sqrt(s / 2)`` (a diffusion), hence ``s = 2 (r / h)**2``. The
    radius is a fixed fraction of the surface size, so the count does not
    depend on the mesh resolution: a 50K-vertex sheet of side ``L`` has
    ``L / h ~ 210`` and gets ``r = 0.04 L`` (8.4 edges, ~140 steps); the same
    sheet at 12K vertices gets the same ``r`` with ~35 steps.
    """
    area = float(face_areas(V, F).sum())
    h = mean_edge_length(V, F)
    if not (area > 0 and h > 0):
        return 4
    r = fraction * np.sqrt(area)
    return int(np.clip(np.round(2.0 * (r / h) ** 2), 4, 2000))


# --------------------------------------------------------------------------
# Umbrella powers as Chebyshev series (the fine-mesh low-pass)
# --------------------------------------------------------------------------


def _power_chebyshev(s, *, eps=1e-9):
    """Chebyshev coefficients ``c`` with ``x^s = sum_k c_k T_k(x)`` on [-1, 1], tail below `eps` dropped.

    ``x^s = 2^(1-s) sum' binom(s, (s-k)/2) T_k(x)`` over ``k = s, s-2, ...``
    (the ``k = 0`` term halved): the coefficients are the distribution of
    ``|walk position|`` after ``s`` +-1 steps, so they concentrate on
    ``k <~ sqrt(s)`` and a degree ``~ sqrt(2 s ln(1/eps))`` series is exact to
    `eps` (sum of the dropped ``|c_k|``, and ``|T_k| <= 1``).
    """
    k = np.arange(s + 1)
    c = np.zeros(s + 1)
    par = (s - k) % 2 == 0
    j = (s - k[par]) // 2
    c[par] = np.exp(gammaln(s + 1) - gammaln(j + 1) - gammaln(s - j + 1) + (1 - s) * np.log(2.0))
    c[0] *= 0.5
    tail = np.cumsum(c[::-1])[::-1]  # tail[k] = sum_{q >= k} c_q
    keep = np.flatnonzero(tail > eps)
    c = c[: (keep[-1] + 1 if len(keep) else 1)]
    return c / c.sum()  # T_k(1) = 1: constants (translations) pass exactly, as through x^s


@njit(parallel=True, cache=True, nogil=True)
def _walk_times(indptr, indices, data, inv, X, out):
    """``out = M X`` for the umbrella operator ``M = diag(inv) A``; rows with ``inv == 0`` keep X."""
    n, p = X.shape
    for v in prange(n):
        if inv[v] == 0.0:
            for c in range(p):
                out[v, c] = X[v, c]
            continue
        for c in range(p):
            t = 0.0
            for q in range(indptr[v], indptr[v + 1]):
                t += data[q] * X[indices[q], c]
            out[v, c] = inv[v] * t


def _chebyshev_step_py(indptr, indices, data, unit, inv, T1, T0, Y, coef):
    """``T0 <- 2 M T1 - T0`` (the next Chebyshev term, in place) and ``Y += coef * T0``; (n, 3) arrays."""
    n = T1.shape[0]
    for v in prange(n):
        w = inv[v]
        if w == 0.0:
            m0, m1, m2 = T1[v, 0], T1[v, 1], T1[v, 2]
        else:
            m0 = 0.0
            m1 = 0.0
            m2 = 0.0
            if unit:  # adjacency of ones: skip reading the weights (the sweep is memory bound)
                for q in range(indptr[v], indptr[v + 1]):
                    j = indices[q]
                    m0 += T1[j, 0]
                    m1 += T1[j, 1]
                    m2 += T1[j, 2]
            else:
                for q in range(indptr[v], indptr[v + 1]):
                    j = indices[q]
                    a = data[q]
                    m0 += a * T1[j, 0]
                    m1 += a * T1[j, 1]
                    m2 += a * T1[j, 2]
            m0 *= w
            m1 *= w
            m2 *= w
        t = 2.0 * m0 - T0[v, 0]
        T0[v, 0] = t
        Y[v, 0] += coef * t
        t = 2.0 * m1 - T0[v, 1]
        T0[v, 1] = t
        Y[v, 1] += coef * t
        t = 2.0 * m2 - T0[v, 2]
        T0[v, 2] = t
        Y[v, 2] += coef * t


# fine-grained (one mesh sweep per call): serial below ~100K vertices, where a
# parallel region's wake-up costs more than the sweep on a busy machine
_chebyshev_step = njit(cache=True, nogil=True)(_chebyshev_step_py)
_chebyshev_step_parallel = njit(parallel=True, cache=True, nogil=True)(_chebyshev_step_py)
PARALLEL_SWEEP = 100_000


def _walk_polynomial(A, inv, X, coef):
    """``sum_k coef[k] T_k(M) X`` for the umbrella operator ``M = diag(inv) A`` (compiled recurrence)."""
    A = A.tocsr()
    indptr, indices = A.indptr, A.indices
    data = np.asarray(A.data, np.float64)
    T0 = np.array(X, dtype=np.float64)
    if T0.ndim != 2 or T0.shape[1] != 3:  # the compiled step is written for (n, 3) positions
        return np.stack([_walk_polynomial(A, inv, np.tile(T0[:, [c]], (1, 3)), coef)[:, 0]
                         for c in range(T0.reshape(len(T0), -1).shape[1])], axis=1)
    Y = coef[0] * T0
    if len(coef) == 1:
        return Y
    T1 = np.empty_like(T0)
    prefer_threading_layer()
    _walk_times(indptr, indices, data, inv, T0, T1)
    Y += coef[1] * T1
    prefer_threading_layer()
    step = _chebyshev_step_parallel if len(T0) >= PARALLEL_SWEEP else _chebyshev_step
    unit = bool(np.all(data == 1.0))
    for k in range(2, len(coef)):
        step(indptr, indices, data, unit, inv, T1, T0, Y, coef[k])
        T0, T1 = T1, T0
    return Y


def _twicing_lowpass(A, inv, X, n_steps):
    """``2 S(X) - S(S(X))`` with ``S`` = `n_steps` umbrella steps, as one Chebyshev series.

    Equal to ``2 M^s X - M^(2s) X`` (rows with ``inv == 0`` fixed) to ~1e-9
    relative, at degree ``~ sqrt(4 s ln 1e9)`` instead of ``3 s`` steps
    (``M`` is similar to a symmetric matrix with spectrum in [-1, 1]).
    """
    c1 = _power_chebyshev(n_steps)
    c2 = _power_chebyshev(2 * n_steps)
    coef = -c2.copy()
    coef[: len(c1)] += 2.0 * c1
    return _walk_polynomial(A, inv, X, coef)


def umbrella_power(V, F, n_steps, *, A=None):
    """``n_steps`` umbrella steps (as :func:`umbrella_smooth`), evaluated as one Chebyshev series.

    Equal to ``n_steps`` sweeps to ~1e-9 relative at ``~9 sqrt(n_steps)``
    sweeps (see ``_power_chebyshev``); `A` is the vertex adjacency if known.
    """
    A = vertex_adjacency(F, len(V)) if A is None else A
    valence = np.asarray(A.sum(axis=1)).ravel()
    inv = np.where(valence > 0, 1.0 / np.maximum(valence, 1), 0.0)
    return _walk_polynomial(A, inv, np.asarray(V, dtype=np.float64), _power_chebyshev(int(n_steps)))


# --------------------------------------------------------------------------
# The base surface: low-pass at a radius, on a clustered copy when the mesh is fine
# --------------------------------------------------------------------------

#: Edges per smoothing radius on the clustered copy. The umbrella walk is a
#: Gaussian of std ``h sqrt(s / 2)`` once the radius spans several edges; the
#: 50K-vertex synthetic sheets run the fine path at ~8 edges per radius with
#: stamp/plain AUC 1.0 (:func:`regrid.descriptor.compute_descriptor`), so the
#: copy keeps that many, and a mesh is clustered only when it has at least
#: twice as many (the copy then has at most a quarter of its vertices).
EDGES_PER_RADIUS = 8.0


def smoothing_radius(V, F, *, fraction=SMOOTHING_FRACTION):
    """The base/detail smoothing radius ``fraction * sqrt(area)`` (std of the Gaussian it acts as)."""
    return fraction * float(np.sqrt(face_areas(V, F).sum()))


def cluster_vertices(V, F, cell, *, edges=None):
    """Coarse copy by vertex clustering: cubes of side `cell`, each split into connected pieces.

    Parameters
    ----------
    V : (n, 3) float ndarray
    F : (m, 3) int ndarray
    cell : float
        Side of the cubic cells (mesh units), > 0.
    edges : (e, 2) int ndarray, default=None
        ``unique_edges(F)`` when the caller has it.

    Returns
    -------
    Vk : (k, 3) float64 ndarray
        Centroid of every cluster.
    Fk : (mk, 3) int64 ndarray
        Faces of `F` mapped to clusters, degenerate ones dropped, each
        triangle once (the first face's orientation kept).
    cluster : (n,) int64 ndarray
        Cluster of every vertex.
    Ek : (e, 2) int64 ndarray
        Sorted unique cluster pairs joined by an edge of `F` (the adjacency
        of the copy; it also joins clusters whose faces all collapsed).

    Notes
    -----
    A cell's vertices form one cluster per connected piece of the edges
    inside the cell, so two sheets (or the two banks of a slot) crossing one
    cell never merge. The cells are axis-aligned: the copy, unlike the
    input, depends on the mesh's placement, by less than a cell.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    g = np.floor((V - V.min(axis=0)) / float(cell)).astype(np.int64)
    dims = g.max(axis=0) + 1
    key = g[:, 0] + dims[0] * (g[:, 1] + dims[1] * g[:, 2])
    E = unique_edges(F) if edges is None else edges
    inside = key[E[:, 0]] == key[E[:, 1]]
    Ei = E[inside]
    G = sp.csr_matrix((np.ones(len(Ei)), (Ei[:, 0], Ei[:, 1])), shape=(n, n))
    k, cluster = _cc(G, directed=False)
    cluster = cluster.astype(np.int64)
    count = np.bincount(cluster, minlength=k).astype(np.float64)
    Vk = np.stack([np.bincount(cluster, weights=V[:, a], minlength=k) for a in range(3)], axis=1) / count[:, None]
    Fk = cluster[F]
    Fk = Fk[(Fk[:, 0] != Fk[:, 1]) & (Fk[:, 1] != Fk[:, 2]) & (Fk[:, 2] != Fk[:, 0])]
    if len(Fk):
        S = np.sort(Fk, axis=1)
        tri = (S[:, 0] * k + S[:, 1]) * k + S[:, 2]
        _, first = np.unique(tri, return_index=True)
        Fk = Fk[np.sort(first)]
    Ec = cluster[E[~inside]]
    Ec = Ec[Ec[:, 0] != Ec[:, 1]]
    lo, hi = np.minimum(Ec[:, 0], Ec[:, 1]), np.maximum(Ec[:, 0], Ec[:, 1])
    pairs = sorted_unique(lo * k + hi)
    Ek = np.stack([pairs // k, pairs % k], axis=1)
    return Vk, Fk, cluster, Ek


@njit(cache=True, nogil=True)
def _transfer_rows(X, cluster, Xk, kptr, kind, inv_two_var, indptr, indices, weights):
    """Gaussian partition-of-unity weights of every vertex over its cluster and the cluster's neighbours."""
    for i in range(X.shape[0]):
        c = cluster[i]
        q = indptr[i]
        total = 0.0
        for t in range(-1, kptr[c + 1] - kptr[c]):
            j = c if t < 0 else kind[kptr[c] + t]
            d2 = 0.0
            for a in range(3):
                d = X[i, a] - Xk[j, a]
                d2 += d * d
            w = np.exp(-d2 * inv_two_var)
            indices[q] = j
            weights[q] = w
            total += w
            q += 1
        if total > 0.0:
            for p in range(indptr[i], q):
                weights[p] /= total
        else:  # farther than ~25 std from every candidate: the own cluster alone
            for p in range(indptr[i], q):
                weights[p] = 0.0
            weights[indptr[i]] = 1.0


def cluster_transfer(X, cluster, Xk, Ek, sigma):
    """(n, k) CSR partition of unity: each vertex's Gaussian weights (std `sigma`) over its
    cluster and that cluster's neighbours; rows sum to 1, so ``W @ f`` blends coarse values."""
    k = len(Xk)
    kptr, kind = adjacency_csr(Ek[:, 0], Ek[:, 1], k)
    kptr = kptr.astype(np.int64)
    per = kptr[1:] - kptr[:-1] + 1
    indptr = np.zeros(len(X) + 1, np.int64)
    np.cumsum(per[cluster], out=indptr[1:])
    indices = np.empty(indptr[-1], np.int64)
    weights = np.empty(indptr[-1])
    _transfer_rows(np.ascontiguousarray(X, dtype=np.float64), cluster, np.ascontiguousarray(Xk), kptr,
                   kind.astype(np.int64), 0.5 / float(sigma) ** 2, indptr, indices, weights)
    return sp.csr_matrix((weights, indices, indptr), shape=(len(X), k))


def base_offset(X, F, *, radius=None, n_steps=None, measure=None, twiced=False):
    """Height of every vertex over the *base surface*: the surface low-passed by umbrella diffusion.

    Parameters
    ----------
    X : (n, 3) float ndarray
        Vertex positions that are low-passed.
    F : (m, 3) int ndarray
        Triangles.
    radius : float, default=None
        Smoothing radius: the std of the Gaussian the diffusion acts as
        (mesh units). Exactly one of `radius` and `n_steps` is given.
    n_steps : int, default=None
        The radius as a number of umbrella steps on this mesh,
        ``radius = h sqrt(n_steps / 2)`` (``h`` the mean edge length).
    measure : (n, 3) float ndarray, default=None
        Points whose height is returned (`X` if None), one per vertex.
    twiced : bool, default=False
        Low-pass ``2 S - S S`` instead of ``S`` (``S`` the diffusion): its
        shrinkage of curved surfaces cancels to first order.

    Returns
    -------
    c : (n,) float64 ndarray
        ``<y_i - p_i, n_i>``: signed height of `measure` over the base
        surface along its normal (0 on a plane, whatever its placement).
    N : (n, 3) float64 ndarray
        Unit normal of the base surface at every vertex (zero where none).

    Notes
    -----
    While the radius spans at most ``2 * EDGES_PER_RADIUS`` mean edges the
    diffusion runs on the mesh itself: ``s = round(2 (radius / h)**2)``
    umbrella steps (at least 4; `n_steps` as given), evaluated as one
    Chebyshev series, ``p_i`` the smoothed vertex and ``n_i`` the normal of
    the smoothed mesh, as in the paper's eq. 4. That costs ``~9 sqrt(s)``
    sweeps, bounded here by 200.

    On a finer mesh (a fixed physical radius spans more edges as the
    resolution grows, and ``s`` steps would cost ``n s ~ n^2``), the
    surface is clustered with cells of ``radius / EDGES_PER_RADIUS``
    (:func:`cluster_vertices`), the copy is diffused to the same radius,
    ``s = round(2 radius**2 / v)`` steps, ``v`` the walk's mean spread of
    one step (the scatter of a vertex's neighbours about their mean,
    weighted by valence as the walk visits; per axis ``v / 2``). On a jittered
    sheet the measured damping of a sinusoid then matches the mesh's own
    diffusion to 0.2 % and a Gaussian of std ``0.98 radius``
    (``tests/regrid/test_mesh.py``). Every vertex takes the blend, by
    Gaussian partition-of-unity weights of std ``sqrt(v)`` over its cluster
    and the neighbouring ones
    (:func:`cluster_transfer`), of its height over each one's tangent plane
    of the base surface, ``c_i = sum_j w_ij <y_i - P_j, N_j>``. A plane
    stays exactly a plane; on a curved base the tangent planes are off by
    ``d**2 / (2 R)`` at a distance ``d`` of about a coarse edge, smooth and
    far below the detail the radius separates. The copy has
    ``~(EDGES_PER_RADIUS sqrt(area) / radius)**2`` vertices whatever the
    resolution, so the cost is linear in ``n``.
    """
    X = np.asarray(X, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    Y = X if measure is None else np.asarray(measure, dtype=np.float64)
    n = len(X)
    E = unique_edges(F)
    h = mean_edge_length(X, F, edges=E)
    if (radius is None) == (n_steps is None):
        raise ValueError("base_offset: give exactly one of radius and n_steps")
    if radius is None:
        radius = h * np.sqrt(0.5 * float(n_steps))
    radius = float(radius)
    lowpass = _twicing_lowpass if twiced else (lambda A, inv, P, s: _walk_polynomial(A, inv, P, _power_chebyshev(s)))

    def operator(E, k):
        indptr, indices = adjacency_csr(E[:, 0], E[:, 1], k)
        A = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(k, k))
        valence = np.diff(indptr)
        return A, np.where(valence > 0, 1.0 / np.maximum(valence, 1), 0.0)

    if not (h > 0) or radius <= 2.0 * EDGES_PER_RADIUS * h:
        s = int(n_steps) if n_steps is not None else max(4, int(round(2.0 * (radius / max(h, 1e-300)) ** 2)))
        A, inv = operator(E, n)
        P = lowpass(A, inv, X, s)
        N = vertex_normals(P, F)
        return np.einsum("ij,ij->i", Y - P, N), N
    Xk, Fk, cluster, Ek = cluster_vertices(X, F, radius / EDGES_PER_RADIUS, edges=E)
    k = len(Xk)
    A, inv = operator(Ek, k)
    valence = np.asarray(A.sum(axis=1)).ravel()
    # one step's spread: the neighbours' scatter about their mean, weighted as the walk visits (by valence)
    spread = inv * (A @ np.einsum("ij,ij->i", Xk, Xk)) - np.einsum("ij,ij->i", inv[:, None] * (A @ Xk),
                                                                   inv[:, None] * (A @ Xk))
    var = float(valence @ spread / valence.sum()) if valence.sum() > 0 else h * h
    s = max(4, int(round(2.0 * radius**2 / var)))
    # a walk on k clusters has mixed long before k^2 steps (a path's mixing
    # time); a mesh of a few vertices collapses to clusters whose spread is
    # ~0 and asked for 10^16 steps
    s = min(s, max(4, 2 * k * k))
    P = lowpass(A, inv, Xk, s)
    Nk = vertex_normals(P, Fk)
    lost = ~np.any(Nk != 0, axis=1)  # clusters whose faces all collapsed: their neighbours' normal
    if lost.any():
        Nk[lost] = (A @ Nk)[lost]
        Nk[lost] /= np.maximum(np.linalg.norm(Nk[lost], axis=1, keepdims=True), 1e-300)
    W = cluster_transfer(X, cluster, Xk, Ek, np.sqrt(var))
    WN = W @ Nk
    c = np.einsum("ij,ij->i", Y, WN) - W @ np.einsum("ij,ij->i", P, Nk)
    length = np.linalg.norm(WN, axis=1, keepdims=True)
    return c, WN / np.where(length > 0, length, 1.0)
