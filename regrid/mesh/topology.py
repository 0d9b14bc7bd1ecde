"""Mesh topology and geometry: edges, adjacency, normals and areas, components, boundaries, cleaning.

All functions take ``V`` (n, 3) float and ``F`` (m, 3) int arrays that have
been validated (see :func:`regrid._checks.check_mesh`) and never modify them.
"""

import numpy as np
import scipy.sparse as sp
from numba import njit, prange
from scipy.sparse.csgraph import connected_components as _cc

from .._checks import mesh_problem
from .._threads import prefer_threading_layer

__all__ = [
    "mesh_problem", "edges", "unique_edges", "sorted_unique", "adjacency_csr", "vertex_adjacency", "face_normals",
    "face_areas", "vertex_normals", "mean_edge_length", "connected_components", "largest_component",
    "largest_submesh", "boundary_edges", "boundary_loops", "merge_duplicate_vertices", "remove_degenerate_faces",
    "submesh", "SMOOTHING_FRACTION",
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


def sorted_unique(keys):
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
        keys = sorted_unique(((lo << 32) | hi)[lo != hi])  # orders like (lo, hi)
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
    """(n,) bool mask of the vertices of the largest edge-connected component (none when there is no face)."""
    referenced = np.zeros(n_vertices, bool)
    referenced[np.asarray(F, dtype=np.int64).ravel()] = True
    if not referenced.any():
        return referenced
    _, labels = connected_components(F, n_vertices)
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
