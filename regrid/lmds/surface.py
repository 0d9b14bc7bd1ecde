"""The prepared surface the geodesics run on: cleaning, denoising and hole closing.

Distances are computed on a *denoised copy* of the surface (outlier spikes
replaced, a few Taubin steps, the relief removed), so that measurement noise
does not inflate geodesic lengths; interior holes are closed by virtual
triangles (rings shrunk towards the hole's centre) used only for the
distances, so geodesics cross windows instead of bending around them.
"""

import numpy as np
import scipy.sparse as sp
from numba import njit, prange
from scipy.sparse.csgraph import connected_components

from .. import mesh as _mesh
from .._threads import prefer_threading_layer


def edge_adjacency(E, n):
    """CSR vertex adjacency (as :func:`regrid.mesh.vertex_adjacency`) from sorted unique edges ``E``."""
    indptr, indices = _mesh.adjacency_csr(E[:, 0], E[:, 1], n)
    return sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))


def _row_median(A, values):
    """Median of ``values`` over the column pattern of each row of CSR ``A`` (NaN for empty rows)."""
    A = A.tocsr()
    prefer_threading_layer()
    return _row_median_kernel(A.indptr, A.indices, np.asarray(values, np.float64))


@njit(parallel=True, cache=True, nogil=True)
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


@njit(parallel=True, cache=True, nogil=True)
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


_umbrella_kernel = njit(cache=True, nogil=True)(_umbrella_kernel_py)
_umbrella_kernel_parallel = njit(parallel=True, cache=True, nogil=True)(_umbrella_kernel_py)


@njit(cache=True, nogil=True)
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
        prefer_threading_layer()
        kernel = _umbrella_kernel_parallel if len(X) >= _mesh.PARALLEL_SWEEP else _umbrella_kernel
        kernel(self.indptr, self.indices, self.data, self.inv, X, float(weight), out)
        return out

    def __matmul__(self, X):
        """``M X`` (rows without neighbours are 0, as the sparse product gives)."""
        return self.blend(X, 1.0) * (self.inv > 0)[:, None]


def denoised_copy(V, F, A, h, *, max_steps, relief_radius=0.0, spike_factor=4.0, block=5, min_gain=0.05):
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
        prefer_threading_layer()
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


#: Spacing of the rings that fill a closed hole, in mean rim edges (see :func:`_ring_fill`).
FILL_SPACING = 2.0


def close_holes_virtually(V, F, loops, *, spacing=FILL_SPACING):
    """Fill every inner loop with virtual triangles, used only for the geodesics.

    ``loops`` are the boundary loops; the outer one is the loop of the
    largest 3D length, together with every loop that shares a vertex with it
    (directly or through other loops): a boundary pinched at a non-manifold
    boundary vertex is walked as several loops, and filling a piece of the
    outer boundary would add a shortcut outside the surface. Each inner loop
    gets a :func:`_ring_fill` (rings `spacing` rim edges apart). Returns
    ``(V_closed, F_closed, outer_loops, n_closed)`` with the virtual
    vertices appended after the real ones.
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
    added_V, added_F = [], []
    n = len(V)
    for lp in inner:
        Vf, Ff = _ring_fill(V, np.asarray(lp, np.int64), n, spacing)
        added_V.append(Vf)
        added_F.append(Ff)
        n += len(Vf)
    Vc = np.concatenate([V, *added_V])
    Fc = np.concatenate([F, *added_F]).astype(np.int64)
    others = [lp for i, lp in enumerate(loops) if is_outer[i] or len(lp) < 3]
    return Vc, Fc, others, len(inner)


def _ring_fill(V, loop, first, spacing):
    """Virtual vertices and faces that close one hole: rings shrunk towards the rim's centroid.

    Ring ``k`` of ``K`` (about ``rim radius / (spacing h)``, ``h`` the mean
    rim edge) is the rim scaled by ``k / K`` about its centroid, resampled at
    about ``spacing h`` by arc length; consecutive rings are zipped into
    triangles by arc-length fraction, and the innermost is fanned to the
    centroid. The fill is a disc glued to the rim edge by edge, oriented as
    the mesh (a rim half-edge ``a -> b`` of the mesh gets the fill face on
    its other side), with triangles near the rim's size wherever the rim is
    star-shaped about its centroid. A fan of the rim to the centroid alone
    has long thin triangles, over which first-order fast marching
    overestimates crossings by up to 20 % (99th percentile 4.6 %); over the
    rings they are within 0.3 % (99th percentile 0.1 %): landmark pairs
    whose flat segment crosses a filled hole, against the true flat
    distance, on ``holes_family`` seed 55 (50K vertices).

    ``first`` is the index the first virtual vertex gets. Returns
    ``(Vf, Ff)``.
    """
    R = V[loop]
    c = R.mean(axis=0)
    step = np.linalg.norm(R - np.roll(R, -1, axis=0), axis=1)
    h = float(step.mean())
    total = float(step.sum())
    radius = float(np.linalg.norm(R - c, axis=1).max())
    n_rings = int(np.ceil(radius / (spacing * h))) if h > 0 else 1
    # arc-length fraction of each rim vertex (the rim is a closed polyline)
    frac = np.r_[0.0, np.cumsum(step)[:-1]] / max(total, 1e-300)
    rings = [(loop, frac)]
    pts = []
    nxt = first
    for k in range(n_rings - 1, 0, -1):
        t = k / n_rings
        count = int(np.ceil(t * total / (spacing * h)))
        if count < 6:
            break
        f = np.arange(count) / count
        # rim point at each fraction (linear along the closed polyline), scaled towards c
        P = np.stack([np.interp(f, np.r_[frac, 1.0], np.r_[R[:, d], R[0, d]]) for d in range(3)], axis=1)
        pts.append(c + t * (P - c))
        rings.append((np.arange(nxt, nxt + count), f))
        nxt += count
    centre = nxt
    pts.append(c[None])
    faces = [_zip_rings(*rings[i], *rings[i + 1]) for i in range(len(rings) - 1)]
    inner = rings[-1][0]
    faces.append(np.c_[np.roll(inner, -1), inner, np.full(len(inner), centre)])
    return np.concatenate(pts), np.concatenate(faces).astype(np.int64)


def _zip_rings(outer, f_out, inner, f_in):
    """Triangles between two closed rings (vertex ids, ascending arc-length fractions from 0): walk
    both by fraction, each step advancing the ring whose next vertex comes first. Orientation as a
    fan ``(b, a, centre)`` of an outer edge ``a -> b``."""
    a, b = len(outer), len(inner)
    i = j = 0
    tri = []
    while i < a or j < b:
        next_out = f_out[i + 1] if i + 1 < a else 1.0
        next_in = f_in[j + 1] if j + 1 < b else 1.0
        if j == b or (i < a and next_out <= next_in):
            tri.append((outer[(i + 1) % a], outer[i], inner[j % b]))
            i += 1
        else:
            tri.append((outer[i % a], inner[j], inner[(j + 1) % b]))
            j += 1
    return np.array(tri, np.int64)
