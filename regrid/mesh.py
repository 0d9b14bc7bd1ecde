"""Mesh utilities shared by the stages: adjacency, normals, components, boundaries, cleaning.

All functions take ``V`` (n, 3) float and ``F`` (m, 3) int arrays that have
been validated (see :func:`regrid._checks.check_mesh`) and never modify them.
"""

import numpy as np
import scipy.sparse as sp
from numba import njit
from scipy.sparse.csgraph import connected_components as _cc

__all__ = [
    "edges",
    "unique_edges",
    "vertex_adjacency",
    "face_normals",
    "face_areas",
    "vertex_normals",
    "mean_edge_length",
    "connected_components",
    "largest_component",
    "boundary_edges",
    "boundary_loops",
    "merge_duplicate_vertices",
    "remove_degenerate_faces",
    "submesh",
    "umbrella_smooth",
    "taubin_smooth",
    "SMOOTHING_FRACTION",
    "smoothing_steps",
]

#: Default smoothing radius of the base/detail split, relative to the square
#: root of the surface area (see :func:`smoothing_steps`).
SMOOTHING_FRACTION = 0.04


def edges(F):
    """(3m, 2) directed half-edges ``(F[:, k], F[:, k+1])`` in face order."""
    F = np.asarray(F)
    return np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=0)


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


@njit(cache=True)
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
    other = np.empty(count[n], np.int64)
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


@njit(cache=True)
def _adjacency_csr(lo, hi, n):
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
    indptr, indices = _adjacency_csr(E[:, 0], E[:, 1], int(n_vertices))
    return sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n_vertices, n_vertices))


def face_normals(V, F, *, normalize=True):
    """(m, 3) face normals; with ``normalize=False`` their length is twice the area."""
    V = np.asarray(V, dtype=float)
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    if normalize:
        length = np.linalg.norm(N, axis=1, keepdims=True)
        N = N / np.where(length > 0, length, 1.0)
    return N


def face_areas(V, F):
    """(m,) triangle areas."""
    return 0.5 * np.linalg.norm(face_normals(V, F, normalize=False), axis=1)


def vertex_normals(V, F):
    """(n, 3) area-weighted unit vertex normals (zero for unreferenced vertices)."""
    V = np.asarray(V, dtype=float)
    Nf = face_normals(V, F, normalize=False)
    N = np.zeros_like(V)
    for k in range(3):
        np.add.at(N, F[:, k], Nf)
    length = np.linalg.norm(N, axis=1, keepdims=True)
    return N / np.where(length > 0, length, 1.0)


def mean_edge_length(V, F):
    """Mean length of the undirected edges."""
    E = unique_edges(F)
    return float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())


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


def boundary_edges(F):
    """(b, 2) directed boundary half-edges: undirected edges used by exactly one face."""
    H = edges(F)
    n = int(H.max()) + 1 if len(H) else 1
    keys = _edge_keys(H, n)
    order = np.argsort(keys, kind="stable")
    ks = keys[order]
    single = np.ones(len(ks), bool)  # key differs from both sorted neighbours
    if len(ks) > 1:
        same = ks[1:] == ks[:-1]
        single[1:] &= ~same
        single[:-1] &= ~same
    keep = np.zeros(len(H), bool)
    keep[order[single]] = True
    return H[keep]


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
