"""Structural elements back on the surface (paper section 3.3, last step).

Per-vertex element labels from the element label image, which grid labels a
vertex, lattice node positions mapped back to the surface, and the label
colour map (unstructured parts in blue, as in the paper's Figure 4).
"""

import numpy as np
from numba import njit

from ._checks import raise_parameter_error, check_float, check_mesh
from .result import DescriptorImage, ValidatedElements

__all__ = ["labels_per_vertex", "grid_per_vertex", "node_positions", "label_colors"]

_BLUE = (0, 0, 255, 255)
# Hue band kept free for the unstructured (blue) label, in turns (180..290 deg).
_BLUE_BAND = (0.5, 0.8056)
_GOLDEN = 0.6180339887498949


def _as_uv(uv, name, caller):
    uv = np.asarray(uv, dtype=float)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise_parameter_error(name, caller, "an (n, 2) float array", f"shape {uv.shape}")
    return uv


def labels_per_vertex(uv, image, elements, *, flattened=None):
    """Element label of each vertex, read from the element label image.

    Parameters
    ----------
    uv : (n, 2) float ndarray
        Flattened vertex coordinates; NaN rows are vertices not flattened.
    image : DescriptorImage
        The image the elements were grown on (its grid gives the pixels of
        ``elements.label_image``).
    elements : ValidatedElements
        Validated elements (:func:`regrid.validate_elements`).
    flattened : (n,) bool ndarray, default=None
        Vertices that received uv; None means the rows of `uv` that are finite.

    Returns
    -------
    (n,) int32 ndarray
        0 unstructured (outside every element, outside the image, not
        flattened, or the grid was not detected), k >= 1 the k-th element.

    Raises
    ------
    InvalidParameterError
        If an argument has the wrong type or shape, or the label image and the
        image do not have the same shape.

    Notes
    -----
    Each vertex takes the label of the pixel whose centre is nearest to its uv.
    """
    caller = "labels_per_vertex"
    uv = _as_uv(uv, "uv", caller)
    if not isinstance(image, DescriptorImage):
        raise_parameter_error("image", caller, "a DescriptorImage", type(image).__name__)
    if not isinstance(elements, ValidatedElements):
        raise_parameter_error("elements", caller, "a ValidatedElements", type(elements).__name__)
    L = np.asarray(elements.label_image)
    if L.shape != np.shape(image.values):
        raise_parameter_error("elements", caller,
                              f"ValidatedElements grown on an image of shape {np.shape(image.values)}",
                              f"a label image of shape {L.shape}")
    ok = np.all(np.isfinite(uv), axis=1)
    if flattened is not None:
        flattened = np.asarray(flattened)
        if flattened.shape != (len(uv),) or flattened.dtype != bool:
            raise_parameter_error("flattened", caller, f"a ({len(uv)},) bool array",
                                  f"{flattened.dtype} {flattened.shape}")
        ok &= flattened
    out = np.zeros(len(uv), np.int32)
    if not getattr(elements, "detected", True) or not np.any(ok):
        return out
    rc = np.rint(image.uv_to_pixel(uv[ok])).astype(np.int64)
    H, W = L.shape
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < H) & (rc[:, 1] >= 0) & (rc[:, 1] < W)
    idx = np.nonzero(ok)[0][inside]
    out[idx] = L[rc[inside, 0], rc[inside, 1]]
    return out


def grid_per_vertex(labels_per_grid):
    """Which grid labels each vertex.

    Parameters
    ----------
    labels_per_grid : sequence of (n,) int ndarray, or (g, n) int ndarray
        Per-vertex labels of each grid (:func:`labels_per_vertex`), in grid
        order; a single (n,) array is one grid.

    Returns
    -------
    (n,) int32 ndarray
        -1 where no grid labels the vertex (label 0 in every grid), else the
        index of the first grid giving it a label >= 1.

    Raises
    ------
    InvalidParameterError
        If the labels are not integers of one length, or negative.
    """
    caller = "grid_per_vertex"
    L = np.asarray(labels_per_grid)
    if L.ndim == 1:
        L = L[None]
    if L.ndim != 2 or not (np.issubdtype(L.dtype, np.integer) or L.size == 0):
        raise_parameter_error("labels_per_grid", caller, "a sequence of (n,) int arrays of one length",
                              f"shape {L.shape}")
    if L.size and L.min() < 0:
        raise_parameter_error("labels_per_grid", caller, "labels >= 0", int(L.min()))
    out = np.full(L.shape[1], -1, np.int32)
    hit = L > 0
    any_hit = hit.any(axis=0)
    out[any_hit] = np.argmax(hit[:, any_hit], axis=0)
    return out


def node_positions(V, F, uv, node_uv, *, image=None, radius=None):
    """Map lattice node positions from the uv plane back onto the surface.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles.
    uv : (n, 2) float ndarray
        Flattened vertex coordinates, NaN for vertices not flattened.
    node_uv : (k, 2) float ndarray
        Node positions in uv (``Grid.uv``).
    image : DescriptorImage, default=None
        Descriptor image over the same uv (its ``face`` map gives the
        triangle under each node directly); None searches the triangles.
    radius : float, default=None
        Radius in uv of the neighbourhood fitted for a node in a hole; None
        means twice the distance from the node to its nearest flattened
        vertex, and at least three median uv edge lengths (the median over
        at most ~100K evenly strided faces).

    Returns
    -------
    xyz : (k, 3) float ndarray
        Surface point of each node: barycentric interpolation in the flattened
        triangle containing it (the one `image` shows at the node's pixel,
        else one around its 8 nearest vertices), or, for a node in a hole or outside the
        flattened triangles (a window centre), the value at the node of a
        least-squares quadratic map uv -> xyz fitted to the flattened vertices
        within `radius` (affine when too few). NaN when no vertex is flattened.
    vertex : (k,) int64 ndarray
        Nearest flattened vertex in uv (-1 when none).

    Raises
    ------
    InvalidMeshError
        If `V`, `F` are not a valid triangle mesh.
    InvalidParameterError
        If `uv` or `node_uv` has the wrong shape, or `radius` is not positive.
    """
    caller = "node_positions"
    V, F = check_mesh(V, F, caller)
    uv = _as_uv(uv, "uv", caller)
    if len(uv) != len(V):
        raise_parameter_error("uv", caller, f"an ({len(V)}, 2) array (one row per vertex)", f"shape {uv.shape}")
    node_uv = _as_uv(node_uv, "node_uv", caller)
    if image is not None and not isinstance(image, DescriptorImage):
        raise_parameter_error("image", caller, "a DescriptorImage or None", type(image).__name__)
    if radius is not None:
        radius = check_float(radius, "radius", caller, min=0.0, min_exclusive=True)
    k = len(node_uv)
    xyz = np.full((k, 3), np.nan)
    vertex = np.full(k, -1, np.int64)
    flat = np.all(np.isfinite(uv), axis=1)
    if k == 0 or not np.any(flat):
        return xyz, vertex
    fin = np.all(np.isfinite(node_uv), axis=1)
    vids = np.nonzero(flat)[0]
    vgrid = _PlaneGrid(uv[vids])
    dist, near = vgrid.nearest_many(node_uv[fin])
    vertex[fin] = vids[near[:, 0]]
    dist_all = np.full(k, np.inf)
    dist_all[fin] = dist[:, 0]

    face_of = np.full(k, -1, np.int64)
    bary = np.zeros((k, 3))
    todo = np.nonzero(fin)[0]
    if image is not None and len(todo):
        rc = np.rint(image.uv_to_pixel(node_uv[todo])).astype(np.int64)
        H, W = np.shape(image.values)
        ins = (rc[:, 0] >= 0) & (rc[:, 0] < H) & (rc[:, 1] >= 0) & (rc[:, 1] < W)
        cand = np.full(len(todo), -1, np.int64)
        cand[ins] = np.asarray(image.face)[rc[ins, 0], rc[ins, 1]]
        okc = (cand >= 0) & (cand < len(F))
        if np.any(okc):
            b = _barycentric(uv[F[cand[okc]]], node_uv[todo[okc]])
            hit = np.all(b >= -1e-9, axis=1) & np.all(flat[F[cand[okc]]], axis=1)
            rows = todo[okc][hit]
            face_of[rows] = cand[okc][hit]
            bary[rows] = b[hit]
        todo = todo[face_of[todo] < 0]
    if len(todo):  # nodes the image did not place (faces finer than its pixels): the faces around
        # their 8 nearest vertices (a face holding a point has one of them as a corner)
        near8 = vids[vgrid.nearest_many(node_uv[todo], k=8)[1]]
        mark = np.zeros(len(V), bool)
        mark[near8.ravel()] = True
        faces = F[mark[F].any(axis=1) & np.all(flat[F], axis=1)]
        node, face, b = _faces_around(faces, near8, uv, node_uv[todo])
        first = np.flatnonzero(np.all(b >= -1e-9, axis=1))
        nodes_in, at = np.unique(node[first], return_index=True)  # each node's first face holding it
        for r, j in zip(nodes_in.tolist(), first[at].tolist()):
            t = todo[r]
            face_of[t] = -2  # marks: found around the nearest vertices
            bary[t] = b[j]
            xyz[t] = bary[t] @ V[faces[face[j]]]
        found = np.zeros(len(todo), bool)
        found[nodes_in] = True
        todo = todo[~found]
    direct = face_of >= 0
    if np.any(direct):
        xyz[direct] = np.einsum("ka,kad->kd", bary[direct], V[F[face_of[direct]]])

    if len(todo):
        Fs = F[:: max(1, len(F) // 100_000)]  # the median edge, from at most ~100K evenly strided faces
        e = np.concatenate([Fs[:, [0, 1]], Fs[:, [1, 2]], Fs[:, [2, 0]]])
        e = e[flat[e[:, 0]] & flat[e[:, 1]]]
        h = float(np.median(np.linalg.norm(uv[e[:, 0]] - uv[e[:, 1]], axis=1))) if len(e) else 0.0
        # nodes in holes: each a small fit (one per window, or one per element of a perforated surface)
        rad = np.full(len(todo), radius) if radius is not None else np.maximum(2.0 * dist_all[todo], 3.0 * h)
        within = vgrid.within_many(node_uv[todo], rad)
        few = [r for r, idx in enumerate(within) if len(idx) < 12]
        if few:
            nearest12 = vgrid.nearest_many(node_uv[todo[few]], k=12)[1]
            for r, idx in zip(few, nearest12):
                within[r] = idx
        for t, idx in zip(todo, within):
            xyz[t] = _local_fit(uv[vids[idx]] - node_uv[t], V[vids[idx]])
    return xyz, vertex


def _faces_around(faces, corners, uv, points):
    """The faces having one of each point's `corners` as a vertex, and the point's barycentric coordinates in each.

    Returns ``(point, face, bary)``: row indices into `points` and `faces`,
    sorted by point and, for one point, by face; ``bary`` (m, 3).
    """
    if len(faces) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3))
    order = np.argsort(faces.ravel(), kind="stable")
    fv = faces.ravel()[order]
    lo = np.searchsorted(fv, corners.ravel(), side="left")
    hi = np.searchsorted(fv, corners.ravel(), side="right")
    count = hi - lo
    point_of = np.repeat(np.repeat(np.arange(len(points)), corners.shape[1]), count)
    pos = np.repeat(lo - np.cumsum(count) + count, count) + np.arange(int(count.sum()))
    key = np.unique(point_of * len(faces) + order[pos] // 3)
    point, face = key // len(faces), key % len(faces)
    return point, face, _barycentric(uv[faces[face]], points[point])


@njit(cache=True, nogil=True)
def _bucket(key, n_cells):
    """Counting sort of cell keys: (start (n_cells + 1,), order (n,)), points of cell c at order[start[c]:start[c + 1]]."""
    start = np.zeros(n_cells + 1, np.int64)
    for k in key:
        start[k + 1] += 1
    for c in range(n_cells):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(len(key), np.int64)
    for i in range(len(key)):
        order[fill[key[i]]] = i
        fill[key[i]] += 1
    return start, order


class _PlaneGrid:
    """Points of the plane bucketed on a uniform grid (~4 a cell): exact nearest and radius
    queries for a few points at O(n) set-up, where a k-d tree costs O(n log n)."""

    def __init__(self, P):
        self.P = np.asarray(P, np.float64)
        self.lo = self.P.min(axis=0)
        span = np.maximum(self.P.max(axis=0) - self.lo, 1e-300)
        self.cell = float(max(np.sqrt(4.0 * span[0] * span[1] / len(self.P)), span.max() / 4096, 1e-300))
        self.shape = (np.floor(span / self.cell).astype(np.int64) + 1).tolist()
        ij = np.minimum(np.floor((self.P - self.lo) / self.cell).astype(np.int64), np.array(self.shape) - 1)
        self.start, self.order = _bucket(ij[:, 0] * self.shape[1] + ij[:, 1], self.shape[0] * self.shape[1])

    def nearest_many(self, Q, k=1):
        """(distances (q, k), indices (q, k)) of the k points nearest each row of `Q` (k at most the
        number of points), nearest first; ties in the order of the cells, then of the points."""
        Q = np.ascontiguousarray(Q, np.float64).reshape(-1, 2)
        return _nearest_kernel(self.P, self.lo, self.cell, self.shape[0], self.shape[1], self.start, self.order,
                               Q, min(k, len(self.P)))

    def within_many(self, Q, r):
        """Per row of `Q`, the indices of the points within distance ``r[i]`` of it, in the order of the cells."""
        Q = np.ascontiguousarray(Q, np.float64).reshape(-1, 2)
        r = np.broadcast_to(np.asarray(r, np.float64), len(Q)).copy()
        ptr, idx = _within_kernel(self.P, self.lo, self.cell, self.shape[0], self.shape[1], self.start,
                                  self.order, Q, r)
        return [idx[ptr[i]:ptr[i + 1]] for i in range(len(Q))]

    def within(self, q, r):
        """Indices of the points within distance r of q."""
        return self.within_many(q, r)[0]

    def nearest(self, q, k=1):
        """(distances, indices) of the k points nearest q (fewer when there are fewer), nearest first."""
        d, i = self.nearest_many(q, k)
        return d[0], i[0]


@njit(cache=True, nogil=True)
def _box(lo, cell, n0, n1, start, order, q0, q1, r, buf):
    """Fill `buf` with the points of the cells meeting the square of half-side r around (q0, q1),
    row of cells by row of cells; returns their number."""
    a0 = min(max(np.int64(np.floor((q0 - r - lo[0]) / cell)), 0), n0 - 1)
    a1 = min(max(np.int64(np.floor((q1 - r - lo[1]) / cell)), 0), n1 - 1)
    b0 = min(max(np.int64(np.floor((q0 + r - lo[0]) / cell)), 0), n0 - 1)
    b1 = min(max(np.int64(np.floor((q1 + r - lo[1]) / cell)), 0), n1 - 1)
    m = 0
    for i in range(a0, b0 + 1):
        for t in range(start[i * n1 + a1], start[i * n1 + b1 + 1]):
            buf[m] = order[t]
            m += 1
    return m


@njit(cache=True, nogil=True)
def _nearest_kernel(P, lo, cell, n0, n1, start, order, Q, k):
    """k nearest points of each query: the box of half-side r (from one cell, doubling) until it holds
    k points within r (every point within r lies in the box, so these are exact); stable by distance."""
    dist = np.empty((len(Q), k))
    idx = np.empty((len(Q), k), np.int64)
    buf = np.empty(len(P), np.int64)
    d = np.empty(len(P))
    for j in range(len(Q)):
        r = cell
        while True:
            m = _box(lo, cell, n0, n1, start, order, Q[j, 0], Q[j, 1], r, buf)
            inside = 0
            for t in range(m):
                dx = P[buf[t], 0] - Q[j, 0]
                dy = P[buf[t], 1] - Q[j, 1]
                d[t] = np.sqrt(dx * dx + dy * dy)
                if d[t] <= r:
                    inside += 1
            if inside >= k:
                best = np.argsort(d[:m], kind="mergesort")[:k]
                for s in range(k):
                    dist[j, s] = d[best[s]]
                    idx[j, s] = buf[best[s]]
                break
            r *= 2.0
    return dist, idx


@njit(cache=True, nogil=True)
def _within_kernel(P, lo, cell, n0, n1, start, order, Q, r):
    """Points within r[j] of each query Q[j], in box order: (ptr (q + 1,), indices)."""
    ptr = np.zeros(len(Q) + 1, np.int64)
    buf = np.empty(len(P), np.int64)
    out = np.empty(len(P), np.int64)
    n = 0
    for j in range(len(Q)):
        m = _box(lo, cell, n0, n1, start, order, Q[j, 0], Q[j, 1], r[j], buf)
        for t in range(m):
            dx = P[buf[t], 0] - Q[j, 0]
            dy = P[buf[t], 1] - Q[j, 1]
            if dx * dx + dy * dy <= r[j] * r[j]:
                if n == len(out):
                    grown = np.empty(2 * len(out), np.int64)
                    grown[:n] = out
                    out = grown
                out[n] = buf[t]
                n += 1
        ptr[j + 1] = n
    return ptr, out[:n]


def _barycentric(tri, p):
    """Barycentric coordinates of points p (t, 2) in triangles tri (t, 3, 2)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v0, v1, v2 = b - a, c - a, p - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    den = np.where(np.abs(den) > 1e-300, den, np.nan)
    l1 = (v2[:, 0] * v1[:, 1] - v1[:, 0] * v2[:, 1]) / den
    l2 = (v0[:, 0] * v2[:, 1] - v2[:, 0] * v0[:, 1]) / den
    out = np.stack([1.0 - l1 - l2, l1, l2], axis=1)
    return np.where(np.isfinite(out), out, -1.0)


def _local_fit(d, X):
    """Value at d = 0 of a least-squares quadratic (else affine, else mean) map d -> X."""
    s = np.sqrt(np.mean(np.sum(d * d, axis=1))) or 1.0
    u, v = d[:, 0] / s, d[:, 1] / s
    designs = [np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v]),
               np.column_stack([np.ones_like(u), u, v])]
    for A in designs:
        if len(d) >= A.shape[1] + 3 and np.linalg.matrix_rank(A) == A.shape[1]:
            coef, *_ = np.linalg.lstsq(A, X, rcond=None)
            return coef[0]
    return X.mean(axis=0)


#: Base hue (turns) of each grid's colour family: red, green, magenta, yellow,
#: teal, orange, lime, pink (none in the blue band of label 0).
GRID_HUES = (0.0, 0.33, 0.86, 0.15, 0.45, 0.07, 0.25, 0.93)
#: Half-width of a family's hue band (turns).
_FAMILY_SPREAD = 0.035


def label_colors(labels, grid=None):
    """RGBA colour of each label: blue for 0, distinct non-blue colours for k >= 1.

    Parameters
    ----------
    labels : (n,) int ndarray
        Labels >= 0 (:func:`labels_per_vertex`).
    grid : (n,) int ndarray, default=None
        Grid index of each entry (-1 none, :func:`grid_per_vertex`). When
        given, each grid's labels share one colour family (hues within
        +-0.035 turns of the grid's base hue, brightness and saturation
        varying per label), so several grids stay apart at a glance.

    Returns
    -------
    (n, 4) uint8 ndarray
        (0, 0, 255, 255) for label 0; for k >= 1 a deterministic colour whose
        hue steps by the golden ratio (so consecutive labels are far apart),
        skipping the blue hues 180-290 degrees, with two alternating
        brightness levels.

    Raises
    ------
    InvalidParameterError
        If `labels` is not an integer array of labels >= 0, or `grid` does
        not match it.

    Examples
    --------
    >>> label_colors(np.array([0, 1]))[0].tolist()
    [0, 0, 255, 255]
    >>> c = label_colors(np.array([1, 2, 3]), grid=np.array([0, 0, 1]))
    >>> bool(c[0, 0] > c[0, 2]), bool(c[2, 1] > c[2, 0])  # grid 0 reddish, grid 1 greenish
    (True, True)
    """
    caller = "label_colors"
    L = np.asarray(labels)
    if L.ndim != 1 or not (np.issubdtype(L.dtype, np.integer) or L.size == 0):
        raise_parameter_error("labels", caller, "an (n,) int array", f"{L.dtype} {L.shape}")
    L = L.astype(np.int64)
    if L.size and L.min() < 0:
        raise_parameter_error("labels", caller, "labels >= 0", int(L.min()))
    if grid is not None:
        grid = np.asarray(grid)
        if grid.shape != L.shape or not (np.issubdtype(grid.dtype, np.integer) or grid.size == 0):
            raise_parameter_error("grid", caller, f"None or an int array of shape {L.shape}",
                                  f"{grid.dtype} {grid.shape}")
    out = np.empty((len(L), 4), np.uint8)
    out[:] = _BLUE
    on = L > 0
    k = L[on]
    if len(k) == 0:
        return out
    t = np.mod(k * _GOLDEN, 1.0)
    sat = np.where((k // 2) % 2 == 0, 0.85, 0.6)
    val = np.where(k % 2 == 0, 0.95, 0.7)
    if grid is None:
        lo, hi = _BLUE_BAND
        hue = np.where(t < lo / (1 - (hi - lo)), t * (1 - (hi - lo)), t * (1 - (hi - lo)) + (hi - lo))
        hue = np.mod(hue, 1.0)
    else:
        g = np.maximum(grid[on].astype(np.int64), 0) % len(GRID_HUES)
        hue = np.mod(np.asarray(GRID_HUES)[g] + _FAMILY_SPREAD * (2 * t - 1), 1.0)
        sat = np.where((k // 2) % 3 == 0, 0.95, np.where((k // 2) % 3 == 1, 0.7, 0.5))
        val = np.where(k % 2 == 0, 0.95, 0.72)
    out[on, :3] = np.rint(255 * hsv_to_rgb(hue, sat, val)).astype(np.uint8)
    out[on, 3] = 255
    return out


def hsv_to_rgb(h, s, v):
    """(k, 3) RGB in [0, 1] of hue, saturation and value arrays (k,), each in [0, 1]."""
    i = np.floor(h * 6.0).astype(int) % 6
    f = h * 6.0 - np.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    table = np.stack([
        np.stack([v, t, p], -1), np.stack([q, v, p], -1), np.stack([p, v, t], -1),
        np.stack([p, q, v], -1), np.stack([t, p, v], -1), np.stack([v, p, q], -1),
    ])  # (6, n, 3)
    return table[i, np.arange(len(h))]
