"""Mesh utilities shared by the stages: adjacency, normals, components, boundaries, cleaning.

All functions take ``V`` (n, 3) float and ``F`` (m, 3) int arrays that have
been validated (see :func:`regrid._checks.check_mesh`) and never modify them.
"""

import numpy as np
import scipy.sparse as sp
from numba import njit, prange
from scipy.special import gammaln
from scipy.sparse.csgraph import connected_components as _cc

from ._checks import mesh_problem
from ._threads import prefer_threading_layer

__all__ = [
    "mesh_problem",
    "edges",
    "unique_edges",
    "vertex_adjacency",
    "face_normals",
    "face_areas",
    "vertex_normals",
    "mean_edge_length",
    "connected_components",
    "largest_component",
    "largest_submesh",
    "boundary_edges",
    "boundary_loops",
    "merge_duplicate_vertices",
    "remove_degenerate_faces",
    "submesh",
    "umbrella_smooth",
    "taubin_smooth",
    "SMOOTHING_FRACTION",
    "smoothing_steps",
    "smoothing_radius",
    "cluster_vertices",
    "base_offset",
]

#: Default smoothing radius of the base/detail split, relative to the square
#: root of the surface area (see :func:`smoothing_steps`).
SMOOTHING_FRACTION = 0.04


def edges(F):
    """(3m, 2) directed half-edges ``(F[:, k], F[:, k+1])`` in face order."""
    F = np.asarray(F)
    return np.concatenate([F[:, :2], F[:, 1:], F[:, ::-2]], axis=0)  # slices: (0 1), (1 2), (2 0)


def _edge_keys(E, n):
    """One int64 key per undirected edge (``lo * n + hi``); fast to sort and compare."""
    lo = np.minimum(E[:, 0], E[:, 1]).astype(np.int64)
    hi = np.maximum(E[:, 0], E[:, 1]).astype(np.int64)
    return lo * n + hi


def _sorted_unique(keys):
    """Sorted distinct values of an int array (sort + neighbour compare; faster than ``np.unique``)."""
    keys = np.sort(keys)
    if len(keys) == 0:
        return keys
    return keys[np.r_[True, keys[1:] != keys[:-1]]]


def unique_edges(F):
    """(e, 2) undirected edges, each once, with ``e[:, 0] < e[:, 1]``, sorted."""
    F = np.asarray(F)
    if F.size == 0:
        return np.empty((0, 2), np.int64)
    n = int(F.max()) + 1
    if F.min() < 0 or n > 2**31:  # outside the compiled path's index range: sort int64 keys
        G = F[:, [1, 2, 0]]
        lo = np.minimum(F, G).astype(np.int64).ravel()
        hi = np.maximum(F, G).astype(np.int64).ravel()
        keys = _sorted_unique(((lo << 32) | hi)[lo != hi])  # orders like (lo, hi)
        return np.stack([keys >> 32, keys & 0xFFFFFFFF], axis=1)
    return _unique_edges_kernel(np.ascontiguousarray(F, dtype=np.int64), n)


@njit(cache=True, nogil=True)
def _unique_edges_kernel(F, n):
    """Sorted unique undirected edges: bucket the half-edges by smaller end (counting sort),
    then insertion-sort and deduplicate each small bucket by larger end; O(m)."""
    m = F.shape[0]
    count = np.zeros(n + 1, np.int64)
    for f in range(m):
        for k in range(3):
            a = F[f, k]
            b = F[f, (k + 1) % 3]
            if a != b:
                count[min(a, b) + 1] += 1
    for v in range(n):
        count[v + 1] += count[v]
    fill = count[:-1].copy()
    other = np.empty(count[n], np.int32)  # n <= 2**31 (checked by the caller): half the traffic
    for f in range(m):
        for k in range(3):
            a = F[f, k]
            b = F[f, (k + 1) % 3]
            if a != b:
                lo = min(a, b)
                other[fill[lo]] = max(a, b)
                fill[lo] += 1
    out = np.empty((count[n], 2), np.int64)
    e = 0
    for v in range(n):
        s0 = count[v]
        s1 = count[v + 1]
        for i in range(s0 + 1, s1):
            x = other[i]
            j = i - 1
            while j >= s0 and other[j] > x:
                other[j + 1] = other[j]
                j -= 1
            other[j + 1] = x
        for i in range(s0, s1):
            if i == s0 or other[i] != other[i - 1]:
                out[e, 0] = v
                out[e, 1] = other[i]
                e += 1
    return out[:e].copy()


@njit(cache=True, nogil=True)
def adjacency_csr(lo, hi, n):
    """CSR pattern of the symmetric adjacency of sorted unique edges (lo < hi), rows sorted."""
    indptr = np.zeros(n + 1, np.int64)
    for k in range(lo.shape[0]):
        indptr[lo[k] + 1] += 1
        indptr[hi[k] + 1] += 1
    for v in range(n):
        indptr[v + 1] += indptr[v]
    fill = indptr[:-1].copy()
    indices = np.empty(indptr[n], np.int32)
    # row h first gets its smaller neighbours (ascending, edges are sorted by lo) ...
    for k in range(lo.shape[0]):
        indices[fill[hi[k]]] = lo[k]
        fill[hi[k]] += 1
    # ... then its larger ones (ascending within each lo)
    for k in range(lo.shape[0]):
        indices[fill[lo[k]]] = hi[k]
        fill[lo[k]] += 1
    return indptr, indices


def vertex_adjacency(F, n_vertices):
    """Symmetric (n, n) CSR matrix with 1 where two vertices share an edge."""
    E = unique_edges(F)
    indptr, indices = adjacency_csr(E[:, 0], E[:, 1], int(n_vertices))
    return sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n_vertices, n_vertices))


def face_normals(V, F, *, normalize=True):
    """(m, 3) face normals; with ``normalize=False`` their length is twice the area."""
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    N = np.empty((len(F), 3))
    prefer_threading_layer()
    _face_normals_kernel(V, F, bool(normalize), N, np.empty(0))
    return N


def face_areas(V, F):
    """(m,) triangle areas."""
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    area = np.empty(len(F))
    prefer_threading_layer()
    _face_normals_kernel(V, F, False, np.empty((0, 3)), area)
    return area


@njit(parallel=True, cache=True, nogil=True)
def _face_normals_kernel(V, F, normalize, N, area):
    """Cross products ``(V[b] - V[a]) x (V[c] - V[a])`` into ``N`` (unit if `normalize`) and/or half
    their lengths into ``area``; the same operations in the same order as ``np.cross`` and
    ``np.linalg.norm`` (bit-identical results, no temporaries)."""
    for f in prange(F.shape[0]):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        u0 = V[b, 0] - V[a, 0]
        u1 = V[b, 1] - V[a, 1]
        u2 = V[b, 2] - V[a, 2]
        w0 = V[c, 0] - V[a, 0]
        w1 = V[c, 1] - V[a, 1]
        w2 = V[c, 2] - V[a, 2]
        n0 = u1 * w2 - u2 * w1
        n1 = u2 * w0 - u0 * w2
        n2 = u0 * w1 - u1 * w0
        if area.shape[0]:
            area[f] = 0.5 * np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if N.shape[0]:
            if normalize:
                length = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
                if length > 0:
                    n0 /= length
                    n1 /= length
                    n2 /= length
            N[f, 0] = n0
            N[f, 1] = n1
            N[f, 2] = n2


def vertex_normals(V, F):
    """(n, 3) area-weighted unit vertex normals (zero for unreferenced vertices)."""
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    N = np.zeros_like(V)
    _corner_sums(F, face_normals(V, F, normalize=False), N)
    length = np.linalg.norm(N, axis=1, keepdims=True)
    return N / np.where(length > 0, length, 1.0)


@njit(cache=True, nogil=True)
def _corner_sums(F, Nf, N):
    """``N[F[f, k]] += Nf[f]`` corner by corner, faces in order (the order of ``np.add.at``)."""
    for k in range(3):
        for f in range(F.shape[0]):
            v = F[f, k]
            for a in range(3):
                N[v, a] += Nf[f, a]


def mean_edge_length(V, F, *, edges=None):
    """Mean length of the undirected edges (`edges`: ``unique_edges(F)`` when already at hand)."""
    E = unique_edges(F) if edges is None else edges
    prefer_threading_layer()
    return float(_edge_lengths(np.ascontiguousarray(V, dtype=np.float64), E).mean())


@njit(parallel=True, cache=True, nogil=True)
def _edge_lengths(V, E):
    out = np.empty(E.shape[0])
    for e in prange(E.shape[0]):
        d0 = V[E[e, 0], 0] - V[E[e, 1], 0]
        d1 = V[E[e, 0], 1] - V[E[e, 1], 1]
        d2 = V[E[e, 0], 2] - V[E[e, 1], 2]
        out[e] = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    return out


def connected_components(F, n_vertices):
    """``(count, labels)``: edge-connected components; isolated vertices are their own."""
    return _cc(vertex_adjacency(F, n_vertices), directed=False)


def largest_component(F, n_vertices):
    """(n,) bool mask of the vertices of the largest edge-connected component."""
    _, labels = connected_components(F, n_vertices)
    referenced = np.zeros(n_vertices, bool)
    referenced[np.asarray(F).ravel()] = True
    counts = np.bincount(labels[referenced], minlength=labels.max() + 1)
    return (labels == int(np.argmax(counts))) & referenced


def largest_submesh(V, F):
    """The largest edge-connected component as a mesh: ``(V_sub, F_sub, old_index)`` (see :func:`submesh`)."""
    return submesh(V, F, largest_component(F, len(V)))


def boundary_edges(F):
    """(b, 2) directed boundary half-edges: undirected edges used by exactly one face, in face order.

    Face order is that of :func:`edges`: half-edge ``k * m + f`` is
    ``(F[f, k], F[f, (k + 1) % 3])``.
    """
    F = np.ascontiguousarray(F, dtype=np.int64)
    if F.size == 0:
        return np.empty((0, 2), np.int64)
    m, n = len(F), int(F.max()) + 1
    if F.min() < 0 or 3 * m >= 2**31 or n > 2**31:  # outside the compiled path's index range
        ids = _single_half_edge_ids_by_sorting(F, n)
    else:
        ids = _single_half_edge_ids(F, n)
    f, k = ids % m, ids // m
    return np.stack([F[f, k], F[f, (k + 1) % 3]], axis=1)


def _single_half_edge_ids_by_sorting(F, n):
    """:func:`_single_half_edge_ids` by sorting int64 keys (any index range)."""
    _, inverse, uses = np.unique(_edge_keys(edges(F), n), return_inverse=True, return_counts=True)
    return np.flatnonzero(uses[inverse] == 1)


@njit(cache=True, nogil=True)
def _single_half_edge_ids(F, n):
    """Ascending ids ``k * m + f`` of the half-edges whose undirected edge occurs once: bucketed
    by smaller end (counting sort), each small bucket sorted by larger end; O(m). Reads the faces
    directly (no half-edge array); 32-bit buckets, as ``3 m`` and ``n`` fit (``unique_edges``)."""
    m = F.shape[0]
    count = np.zeros(n + 1, np.int64)
    for f in range(m):
        for k in range(3):
            count[min(F[f, k], F[f, (k + 1) % 3]) + 1] += 1
    for v in range(n):
        count[v + 1] += count[v]
    fill = count[:-1].copy()
    far = np.empty(3 * m, np.int32)  # larger end and half-edge id, bucketed by the smaller end
    eid = np.empty(3 * m, np.int32)
    for f in range(m):
        for k in range(3):
            a, b = F[f, k], F[f, (k + 1) % 3]
            lo = min(a, b)
            far[fill[lo]] = max(a, b)
            eid[fill[lo]] = k * m + f
            fill[lo] += 1
    out = np.empty(3 * m, np.int64)
    nb = 0
    for v in range(n):
        s0, s1 = count[v], count[v + 1]
        for i in range(s0 + 1, s1):  # insertion sort by larger end (a bucket holds a valence's worth)
            x, y = far[i], eid[i]
            j = i - 1
            while j >= s0 and far[j] > x:
                far[j + 1] = far[j]
                eid[j + 1] = eid[j]
                j -= 1
            far[j + 1] = x
            eid[j + 1] = y
        for i in range(s0, s1):
            if (i == s0 or far[i] != far[i - 1]) and (i + 1 == s1 or far[i] != far[i + 1]):
                out[nb] = eid[i]
                nb += 1
    return np.sort(out[:nb])


def boundary_loops(F):
    """Boundary loops as a list of vertex-index arrays, longest first.

    Each loop follows the boundary half-edges in face orientation. At a
    non-manifold boundary vertex (several outgoing boundary edges) the walk
    takes the first unused edge, so every boundary edge ends up in one loop.
    """
    B = boundary_edges(F)
    if len(B) == 0:
        return []
    order = np.argsort(B[:, 0], kind="stable")
    src, dst = B[order, 0], B[order, 1]
    n = int(max(src.max(), dst.max())) + 1
    starts = np.searchsorted(src, np.arange(n))
    ends = np.searchsorted(src, np.arange(n), side="right")
    next_free = starts.copy()
    used = np.zeros(len(src), bool)
    loops = []
    # A Python walk over boundary edges only: O(sqrt(m)) of them on a scan,
    # and the walk is inherently sequential.
    for e0 in range(len(src)):
        if used[e0]:
            continue
        loop = []
        e = e0
        while e >= 0 and not used[e]:
            used[e] = True
            loop.append(int(src[e]))
            v = int(dst[e])
            k = next_free[v]
            while k < ends[v] and used[k]:
                k += 1
            next_free[v] = k
            e = k if k < ends[v] else -1
        loops.append(np.asarray(loop, dtype=np.int64))
    loops.sort(key=len, reverse=True)
    return loops


def merge_duplicate_vertices(V, F, *, tol=0.0):
    """Merge vertices closer than ``tol`` (exact duplicates for 0).

    Returns ``(V_new, F_new, index)`` where ``index[i]`` is the new index of
    old vertex ``i``; new vertices keep the order of their first occurrence
    and faces that became degenerate are removed. Without duplicates the
    input arrays come back unchanged (one lexsort, no copies).
    """
    V = np.asarray(V, dtype=float)
    F = np.asarray(F)
    n = len(V)
    key = np.round(V / tol) if tol > 0 else V
    if not _has_equal_rows(np.ascontiguousarray(key, dtype=np.float64)):
        return V, remove_degenerate_faces(F), np.arange(n)
    order = np.lexsort(key.T[::-1])
    sorted_key = key[order]
    new_group = np.r_[True, np.any(sorted_key[1:] != sorted_key[:-1], axis=1)]
    if new_group.all():
        return V, remove_degenerate_faces(F), np.arange(n)
    group = np.cumsum(new_group) - 1
    first = np.full(int(group[-1]) + 1, n, np.int64)
    np.minimum.at(first, group, order)
    rank = np.empty(len(first), np.int64)  # number the groups by first occurrence
    rank[np.argsort(first)] = np.arange(len(first))
    index = np.empty(n, np.int64)
    index[order] = rank[group]
    return V[np.sort(first)], remove_degenerate_faces(index[F]), index


@njit(cache=True, nogil=True)
def _has_equal_rows(K):
    """Whether two rows of ``K`` are equal (``==``, so 0.0 equals -0.0): one pass of an
    open-addressing hash table of row indices; O(n)."""
    n = K.shape[0]
    size = 1
    while size < 2 * n:
        size *= 2
    table = np.full(size, -1, np.int64)
    for i in range(n):
        h = np.uint64(1469598103934665603)
        for a in range(K.shape[1]):
            x = K[i, a] + 0.0  # -0.0 hashes as 0.0
            h = (h ^ np.uint64(np.int64(np.float64(x).view(np.int64)))) * np.uint64(1099511628211)
            h ^= h >> np.uint64(29)
        slot = np.int64(h & np.uint64(size - 1))
        while table[slot] >= 0:
            j = table[slot]
            same = True
            for a in range(K.shape[1]):
                if K[i, a] != K[j, a]:
                    same = False
                    break
            if same:
                return True
            slot = (slot + 1) & (size - 1)
        table[slot] = i
    return False


def remove_degenerate_faces(F, V=None, *, min_area=0.0):
    """Drop faces with repeated vertex indices (and, given ``V``, area <= min_area)."""
    F = np.asarray(F)
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])
    if V is not None:
        keep &= face_areas(V, F) > min_area
    return F[keep]


def submesh(V, F, vertex_mask):
    """Restrict to the vertices in ``vertex_mask`` (faces with all corners kept).

    Returns ``(V_sub, F_sub, old_index)``; ``old_index[j]`` is the original
    index of sub-vertex ``j``.
    """
    vertex_mask = np.asarray(vertex_mask, bool)
    old_index = np.flatnonzero(vertex_mask)
    new_index = np.full(len(vertex_mask), -1, dtype=np.int64)
    new_index[old_index] = np.arange(len(old_index))
    F = np.asarray(F)
    keep = vertex_mask[F].all(axis=1)
    return np.asarray(V)[old_index], new_index[F[keep]], old_index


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
    for _ in range(int(n_steps)):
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
    pairs = _sorted_unique(lo * k + hi)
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
