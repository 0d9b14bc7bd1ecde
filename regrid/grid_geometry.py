"""Lattice geometry on the descriptor image, shared by the phase, refinement and validation stages.

Input checks of the grid stages (:func:`check_descriptor_image`,
:func:`check_grid`), the element signal and evidence the three stages score
(:func:`element_signal`, :func:`element_evidence`), lattice helpers
(:func:`deep_holes`, :func:`lattice_spacing`, :func:`unit_edges`,
:func:`local_lattice`) and image
sampling (:func:`bilinear`, :func:`sample_image`, :func:`normalized_blur`,
:func:`quadratic_peak`).
"""

import numpy as np
from scipy import fft, ndimage
from scipy.spatial import cKDTree

from ._checks import _fail
from .lattice import reduce_basis
from .result import DescriptorImage, Grid

__all__ = [
    "CLIP", "HOLE_VALUE", "check_descriptor_image", "check_vectors", "check_grid", "deep_holes", "lattice_spacing",
    "gaussian_blur", "normalized_blur", "cell_mean", "element_evidence", "element_signal", "unit_edges",
    "local_lattice", "lattice_drift", "local_generators", "node_generators", "lattice_index",
    "generator_spread", "nanmedian0",
    "bilinear", "sample_image", "quadratic_peak", "parabolic_peak",
]

# Value the element signal takes on hole pixels: at the clip limit, i.e. at
# least as extreme as any descriptor value, so that a hole is a feature.
CLIP = 1.5
HOLE_VALUE = CLIP


# ---------------------------------------------------------------------------
# input checks shared by the grid stages


def check_descriptor_image(image, name, caller):
    """`image` if it is a usable :class:`~regrid.result.DescriptorImage`; raises InvalidParameterError otherwise."""
    if not isinstance(image, DescriptorImage):
        _fail(name, caller, "a DescriptorImage", type(image).__name__)
    values = np.asarray(image.values)
    if values.ndim != 2 or values.shape[0] < 2 or values.shape[1] < 2:
        _fail(name, caller, "a DescriptorImage with a 2-D image of at least 2 x 2 pixels", values.shape)
    for attr in ("covered", "domain", "hole"):
        if np.shape(getattr(image, attr)) != values.shape:
            _fail(name, caller, f"a DescriptorImage whose '{attr}' has the shape of 'values'",
                  np.shape(getattr(image, attr)))
    if not (np.isfinite(image.pixel_size) and image.pixel_size > 0):
        _fail(name, caller, "a DescriptorImage with a positive pixel_size", image.pixel_size)
    if not np.any(image.domain):
        _fail(name, caller, "a DescriptorImage with a non-empty domain", "an empty domain")
    return image


def check_vectors(vectors, name, caller):
    """(2, 2) float64 array of two finite, linearly independent generators; raises InvalidParameterError otherwise."""
    G = np.asarray(vectors, dtype=float)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)):
        _fail(name, caller, "finite (2, 2) generator vectors", G.tolist() if G.size <= 4 else G.shape)
    det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    if abs(det) <= 1e-12 * max(np.sum(G * G), 1e-300):
        _fail(name, caller, "two linearly independent generator vectors", G.tolist())
    return G


def check_grid(grid, name, caller):
    """``(G, ij, uv)`` of a usable :class:`~regrid.result.Grid`; raises InvalidParameterError otherwise."""
    if not isinstance(grid, Grid):
        _fail(name, caller, "a Grid", type(grid).__name__)
    G = check_vectors(grid.generators, name, caller)
    ij = np.asarray(grid.ij)
    uv = np.asarray(grid.uv, dtype=float)
    if ij.ndim != 2 or ij.shape[1] != 2 or uv.shape != ij.shape:
        _fail(name, caller, "a Grid with (k, 2) 'ij' and 'uv' of equal shape", (ij.shape, uv.shape))
    if not np.all(np.isfinite(uv)):
        _fail(name, caller, "a Grid with finite node positions", "non-finite uv")
    return G, ij.astype(np.int64), uv


# ---------------------------------------------------------------------------
# shared signal and lattice helpers


def deep_holes(G):
    """(2, 2) uv offsets from a node of the two Voronoi vertices of the lattice per cell.

    They are the points farthest from every node (the circumcentres of the
    two triangles of the cell), where an off-lattice (null) sample is least
    influenced by the elements. ``G`` is a reduced basis, or (k, 2, 2) one
    per node (then (2, k, 2)).
    """
    G = np.asarray(G, float)
    t1, t2 = G[..., 0, :], G[..., 1, :]
    # an acute pair of the reduced basis spans the Delaunay triangles
    t2 = np.where(((t1 * t2).sum(-1) < 0)[..., None], -t2, t2)
    # circumcentre c of the triangle (0, t1, t2): 2 [t1; t2] c = [|t1|^2, |t2|^2]
    M = 2.0 * np.stack([t1, t2], axis=-2)
    c = np.linalg.solve(M, np.stack([(t1 * t1).sum(-1), (t2 * t2).sum(-1)], axis=-1)[..., None])[..., 0]
    return np.stack([c, t1 + t2 - c])


def node_generators(ij, uv, G):
    """Each node's own generators (k, 2, 2): its local lattice, or `G` where it has none.

    The local lattice of :func:`local_generators`, kept where it spans at
    least half the area of `G`'s cell and no generator is more than half
    again as long as `G`'s (a node among few neighbours is fitted poorly);
    a lattice that drifts (a near-regular pattern) has its cells, and so its
    off-lattice points, turned and stretched node by node.
    """
    G = np.asarray(G, float)
    k = len(ij)
    out = np.broadcast_to(G, (k, 2, 2)).copy()
    if k < 3:
        return out
    B = local_generators(ij, uv)
    long = np.linalg.norm(B, axis=2).max(axis=1) if k else np.zeros(0)
    ok = (np.all(np.isfinite(B), axis=(1, 2)) & (_span(B) >= 0.5 * abs(np.linalg.det(G)))
          & (long <= 1.5 * np.linalg.norm(G, axis=1).max()))
    out[ok] = B[ok]
    return out


def lattice_index(points, ij, nodes, G):
    """Lattice indices (p, 2) of `points` read off the local lattice of their nearest node.

    ``ij``, ``nodes``: a grid's nodes; each point takes its nearest node's
    index plus the rounded steps of that node's own generators
    (:func:`node_generators`) to it, so the indices of a lattice that
    drifts stay those of its nodes where one affine lattice would slip by a
    row far from its origin.
    """
    points = np.asarray(points, float).reshape(-1, 2)
    ij = np.asarray(ij, np.int64).reshape(-1, 2)
    nodes = np.asarray(nodes, float).reshape(-1, 2)
    if len(points) == 0 or len(nodes) == 0:
        return np.zeros((len(points), 2), np.int64)
    k = cKDTree(nodes).query(points)[1]
    B = node_generators(ij, nodes, G)
    step = np.linalg.solve(np.transpose(B[k], (0, 2, 1)), (points - nodes[k])[..., None])[..., 0]
    return ij[k] + np.rint(step).astype(np.int64)


def lattice_spacing(G):
    """(shortest, longest) generator length."""
    n = np.linalg.norm(G, axis=1)
    return float(n.min()), float(n.max())


def gaussian_blur(a, sigma):
    """Gaussian blur with zero padding; by FFT (Gaussian transfer function) for wide kernels."""
    a = np.asarray(a, float)
    if sigma <= 6.0:
        return ndimage.gaussian_filter(a, sigma, mode="constant")
    pad = int(np.ceil(4.0 * sigma))
    N = tuple(fft.next_fast_len(n + pad, real=True) for n in a.shape)
    fr = fft.fftfreq(N[0])[:, None]
    fc = fft.rfftfreq(N[1])[None, :]
    gain = np.exp(-2.0 * np.pi**2 * sigma**2 * (fr * fr + fc * fc))
    return fft.irfft2(fft.rfft2(a, s=N) * gain, s=N)[: a.shape[0], : a.shape[1]]


def normalized_blur(data, weight, sigma):
    """Gaussian blur of ``data`` restricted to ``weight`` (normalised convolution)."""
    num = gaussian_blur(data * weight, sigma)
    den = gaussian_blur(np.asarray(weight, float), sigma)
    return num / np.maximum(den, 1e-12), den


def element_evidence(image, G=None):
    """Masks of the pixels that carry evidence about the elements.

    Returns ``(observed, feature_hole)``: ``feature_hole`` are the hole pixels
    of the domain (``domain & ~covered``) that can be an element feature, i.e.
    whose 8-connected hole component is smaller than one lattice cell
    ``|det G|`` (a window, a perforation: surrounded by web within its cell);
    a larger hole cannot be one element's feature and is missing data.
    ``observed`` is ``covered | feature_hole`` (within the domain). Without
    `G` every hole is a feature.
    """
    domain = np.asarray(image.domain, bool)
    covered = np.asarray(image.covered, bool) & domain
    hole = (np.asarray(image.hole, float) > 0.5) & domain & ~covered
    if G is not None and np.any(hole):
        px = float(image.pixel_size)
        cell = abs(float(G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0])) / (px * px)
        lab, n = ndimage.label(hole, structure=np.ones((3, 3), bool))
        area = np.bincount(lab.ravel(), minlength=n + 1)
        small = area <= cell
        small[0] = False
        hole = small[lab]
    return covered | hole, hole


def cell_mean(data, weight, G, pixel_size):
    """Mean of ``data`` over the lattice cell centred on each pixel, restricted to ``weight``.

    The cell is the parallelogram ``a t1 + b t2`` (``|a|, |b| <= 1/2``) of the
    reduced basis of the uv generators `G` (rows), rasterised with 4 x 4
    sub-samples per pixel; normalised convolution, like :func:`normalized_blur`.

    A cell is a fundamental domain of the lattice, so a lattice-periodic
    signal has the same mean over every cell, wherever it is centred; and
    the mean over the cell about a node is flat while the node's element
    stays inside the cell (the element moves within it, no neighbour enters),
    whatever lies beyond: it has no gradient at the nodes of a grid's last
    row, as a Gaussian window has (see :func:`element_signal`).
    """
    Gp = reduce_basis(np.asarray(G, float))[:, ::-1] / float(pixel_size)  # (row, col) pixel vectors
    ext = int(np.ceil(0.5 * np.abs(Gp).sum(axis=0).max())) + 1
    r, c = np.meshgrid(np.arange(-ext, ext + 1.0), np.arange(-ext, ext + 1.0), indexing="ij")
    to_cell = np.linalg.inv(Gp.T)
    sub = (np.arange(4) + 0.5) / 4.0 - 0.5
    K = np.zeros(r.shape)
    for dr in sub:
        for dc in sub:
            ab = np.stack([r + dr, c + dc], axis=-1) @ to_cell.T
            K += np.all(np.abs(ab) <= 0.5, axis=-1)
    K /= K.sum()
    w = np.asarray(weight, float)
    num, den = _convolve_same(np.stack([np.asarray(data, float) * w, w]), K)
    return num / np.maximum(den, 1e-12)


def _convolve_same(stack, K):
    """Each image of ``stack`` (k, h, w) convolved with ``K`` (odd sides), cropped to (h, w) about its
    centre, by one real FFT (``scipy.fft``: importing ``scipy.signal`` for this would cost a detect
    process ~0.5 s)."""
    h, w = stack.shape[1:]
    full = (h + K.shape[0] - 1, w + K.shape[1] - 1)
    shape = tuple(fft.next_fast_len(n, real=True) for n in full)
    out = fft.irfft2(fft.rfft2(stack, shape) * fft.rfft2(K, shape), shape)
    r0, c0 = (K.shape[0] - 1) // 2, (K.shape[1] - 1) // 2
    return out[:, r0:r0 + h, c0:c0 + w]


def element_signal(image, spacing, G=None, *, local_mean="gaussian"):
    """Normalised element signal ``z`` on the image grid, 0 outside the domain.

    The descriptor minus its local mean (over covered pixels), divided by
    the 99th percentile of its magnitude and clipped to ``[-1.5, 1.5]``;
    hole pixels of the domain take the clip value 1.5, so a hole (a window,
    a perforation) is an element feature as strong as the strongest
    descriptor relief. With the generators `G`, holes larger than a lattice
    cell are missing data (see :func:`element_evidence`) and take 0, like
    the pixels outside the domain.

    `local_mean`: ``"gaussian"``, a Gaussian window of half a lattice
    spacing; ``"cell"`` (needs `G`), the mean over the lattice cell about
    each pixel (:func:`cell_mean`), for locating nodes. A Gaussian window
    about a node of a grid's last row holds the neighbouring row on one side
    only, so its mean rises inwards and the node's element, less that mean,
    peaks outwards: on a tyre's tread (2-3 rows) the refined nodes of the two
    edge rows lie 1.65 % of the generator across the band too far apart
    with the Gaussian window, 0.43 % with a last search on the signal less
    its cell mean (:func:`regrid.refine_grid`; median over the windows,
    against the true nodes in each window's uv; tyre_family seed 0, 30K). The cell mean is unbiased
    only while an element fits in its cell: Gaussian bumps of std 0.15
    spacing in a band of two rows, rows 0.1 % too far apart (1.1-1.2 % with the
    Gaussian window); of std 0.25 (overlapping), 4.6 % (5.8 %).
    """
    px = float(image.pixel_size)
    domain = np.asarray(image.domain, bool)
    covered = np.asarray(image.covered, bool) & domain
    _, hole = element_evidence(image, G)
    d = np.where(covered, np.asarray(image.values, float), 0.0)
    d = np.where(np.isfinite(d), d, 0.0)
    z = np.zeros(d.shape)
    if np.any(covered):
        if local_mean == "cell" and G is not None:
            local = cell_mean(d, covered, G, px)
        else:
            local, _ = normalized_blur(d, covered, max(0.5 * spacing / px, 1.0))
        r = np.where(covered, d - local, 0.0)
        scale = np.percentile(np.abs(r[covered]), 99.0)
        if not scale > 0:
            scale = np.max(np.abs(r[covered]))
        if scale > 0:
            z = np.clip(r / scale, -CLIP, CLIP)
    z[hole] = HOLE_VALUE
    z[~domain] = 0.0
    return z


def unit_edges(ij):
    """(e, 2) row pairs of nodes whose ij differ by (1, 0) or (0, 1), sorted."""
    ij = np.asarray(ij, np.int64)
    if len(ij) == 0:
        return np.zeros((0, 2), np.int64)
    lo = ij.min(axis=0) - 1
    span = ij.max(axis=0) - lo + 2
    key = (ij[:, 0] - lo[0]) * span[1] + (ij[:, 1] - lo[1])
    order = np.argsort(key)
    skey = key[order]
    pairs = []
    for step in ((1, 0), (0, 1)):
        nkey = key + step[0] * span[1] + step[1]
        pos = np.searchsorted(skey, nkey)
        pos = np.minimum(pos, len(skey) - 1)
        hit = skey[pos] == nkey
        pairs.append(np.stack([np.nonzero(hit)[0], order[pos[hit]]], axis=1))
    E = np.concatenate(pairs).astype(np.int64)
    E = np.sort(E, axis=1)
    if len(E):
        E = E[np.lexsort((E[:, 1], E[:, 0]))]
    return E


def local_lattice(query, ij, uv, *, sigma=1.5, reach=3, ridge=1e-6):
    """The lattice of the nodes ``(ij, uv)`` around each index of `query`: ``(uv, generators)``.

    A weighted affine fit ``uv = a + (ij - query) @ B`` per query index
    (`uv` may have any number of columns: node positions on the surface give
    its generators in 3-D),
    Gaussian weights over `sigma` cells and nodes beyond `reach` cells
    (Chebyshev) left out, so the fit follows a lattice whose spacing and
    angle drift smoothly. Returns the predicted position ``a`` (q, 2) and
    the local generators ``B`` (q, 2, d) (rows: the steps of i and j). A
    query whose neighbours lie on one line is extended along it (the tiny
    `ridge`, relative to the summed weights, keeps the fit defined); one
    with no neighbour gets NaN.

    Examples
    --------
    >>> ij = np.array([(i, j) for i in range(4) for j in range(4)])
    >>> uv, B = local_lattice([[4, 0]], ij, ij @ np.array([[2.0, 0.0], [0.0, 3.0]]))
    >>> bool(np.allclose(uv, [[8.0, 0.0]], atol=1e-4)), bool(np.allclose(B[0], [[2.0, 0.0], [0.0, 3.0]], atol=1e-4))
    (True, True)
    """
    q = np.asarray(query, float).reshape(-1, 2)
    ijf = np.asarray(ij, float).reshape(-1, 2)
    uv = np.asarray(uv, float).reshape(len(ijf), -1)
    out = np.full((len(q), 3, uv.shape[1]), np.nan)
    if len(ijf) == 0 or len(q) == 0:
        return out[:, 0], out[:, 1:]
    # each query's nodes within `reach` (Chebyshev), padded to one width
    near = cKDTree(ijf).query_ball_point(q, r=reach + 1e-9, p=np.inf)
    width = max(1, max(len(x) for x in near))
    idx = np.zeros((len(q), width), np.int64)
    have = np.zeros((len(q), width), bool)
    for t, x in enumerate(near):
        idx[t, :len(x)] = x
        have[t, :len(x)] = True
    rel = ijf[idx] - q[:, None, :]
    W = np.exp(-(rel**2).sum(-1) / (2 * sigma * sigma)) * have
    X = np.concatenate([np.ones(rel.shape[:2] + (1,)), rel], axis=-1)
    total = W.sum(axis=1)
    M = np.einsum("kl,kla,klb->kab", W, X, X) + ridge * total[:, None, None] * np.eye(3)[None]
    M[total <= 0] = np.eye(3)
    rhs = np.einsum("kl,kla,klc->kac", W, X, uv[idx])
    out = np.linalg.solve(M, rhs)
    out[total <= 0] = np.nan
    return out[:, 0], out[:, 1:]


def _span(B):
    """Area spanned by the two generator rows of each ``B`` (k, 2, d); 0 where undefined."""
    a, b = np.nan_to_num(B[:, 0]), np.nan_to_num(B[:, 1])
    return np.sqrt(np.maximum((a * a).sum(-1) * (b * b).sum(-1) - (a * b).sum(-1) ** 2, 0.0))


def local_generators(ij, points, rows=None):
    """Each node's generators (k, 2, d) from its 3 x 3 lattice neighbourhood.

    A node whose neighbourhood does not span two directions (half the area
    of the wider fit) takes the fit over the nodes within three cells
    (:func:`local_lattice`); NaN for a node without neighbours. `rows`:
    only those nodes' generators (all by default).
    """
    ij = np.asarray(ij, np.int64).reshape(-1, 2)
    at = ij if rows is None else ij[np.asarray(rows, np.int64)]
    _, near = local_lattice(at, ij, points, sigma=1.0, reach=1)
    _, wide = local_lattice(at, ij, points, sigma=1.5, reach=3)
    return np.where((_span(near) >= 0.5 * _span(wide))[:, None, None], near, wide)


def lattice_drift(ij, points):
    """How a lattice's local generators vary over its nodes: ``(local, median, drift)``.

    ``local`` (k, 2, d): each node's generators (:func:`local_generators`).
    ``median`` (2, d): their per-coordinate median. ``drift``: ``length``
    (2,) half the range of each generator's length relative to its median
    length (a spacing drifting by +-6 % reads 0.06); ``angle_deg`` half the
    range of the angle between the two generators; ``turn_deg`` the largest
    angle of a node's first generator from the median's; ``max_length_dev`` the
    largest relative deviation of a length from its median and
    ``max_angle_dev_deg`` of the angle; ``nodes`` the count measured on (the
    same definition as the synthetic truth,
    :func:`regrid.synthetic.lattice_drift`). For an exact lattice every
    value is 0.

    Examples
    --------
    >>> ij = np.array([(i, j) for i in range(5) for j in range(5)])
    >>> _, median, drift = lattice_drift(ij, ij @ np.array([[2.0, 0.0], [1.0, 2.0]]))
    >>> bool(np.allclose(median, [[2.0, 0.0], [1.0, 2.0]], atol=1e-4)), np.round(drift["length"], 4).tolist()
    (True, [0.0, 0.0])
    """
    ij = np.asarray(ij, np.int64).reshape(-1, 2)
    points = np.asarray(points, float).reshape(len(ij), -1)
    local = local_generators(ij, points)
    ok = np.all(np.isfinite(local), axis=(1, 2)) & (_span(local) > 0)
    d = points.shape[1]
    if ok.sum() < 2:
        nan = float("nan")
        return local, np.full((2, d), np.nan), {"length": [nan, nan], "angle_deg": nan, "turn_deg": nan,
                                                 "max_length_dev": nan, "max_angle_dev_deg": nan,
                                                 "nodes": int(ok.sum())}
    median = np.median(local[ok], axis=0)
    return local, median, {**generator_spread(local[ok]), "nodes": int(ok.sum())}


def generator_spread(local):
    """How far per-node generators (k, 2, d), all in one basis, spread: the drift of :func:`lattice_drift`.

    ``length`` (2,) half the range of each generator's length relative to
    its median length; ``angle_deg`` half the range of the angle between the
    two generators; ``turn_deg`` the largest angle of a node's first
    generator from the median's; ``max_length_dev`` and
    ``max_angle_dev_deg`` the largest deviations from the medians. The one
    definition of the detection's drift and the synthetic truth's.
    """
    B = np.asarray(local, float)
    median = np.median(B, axis=0)
    lengths = np.linalg.norm(B, axis=2)  # (k, 2)
    rel = lengths / np.median(lengths, axis=0)[None] - 1.0
    cos = (B[:, 0] * B[:, 1]).sum(-1) / np.maximum(lengths[:, 0] * lengths[:, 1], 1e-300)
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    m0 = median[0] / max(float(np.linalg.norm(median[0])), 1e-300)
    turn = np.degrees(np.arccos(np.clip(B[:, 0] @ m0 / np.maximum(lengths[:, 0], 1e-300), -1.0, 1.0)))
    half = lambda x: 0.5 * float(np.ptp(x))  # noqa: E731
    return {
        "length": [half(rel[:, 0]), half(rel[:, 1])],
        "angle_deg": half(angle),
        "turn_deg": float(turn.max()),
        "max_length_dev": float(np.abs(rel).max()),
        "max_angle_dev_deg": float(np.abs(angle - np.median(angle)).max()),
    }


def nanmedian0(P):
    """Median over axis 0 ignoring NaN (NaN where all are NaN); a sort, faster than nanmedian."""
    P = np.asarray(P, float)
    if len(P) == 0:
        return np.full(P.shape[1:], np.nan)
    S = np.sort(P, axis=0)  # NaN sort last
    cnt = np.sum(np.isfinite(P), axis=0)
    lo = np.clip((cnt - 1) // 2, 0, len(P) - 1)
    hi = np.clip(cnt // 2, 0, len(P) - 1)
    a = np.take_along_axis(S, lo[None], axis=0)[0]
    b = np.take_along_axis(S, hi[None], axis=0)[0]
    return np.where(cnt > 0, 0.5 * (a + b), np.nan)


def bilinear(images, rc):
    """Bilinear samples of several same-shape images at fractional (row, col) ``rc`` (..., 2); 0 outside.

    Equivalent to ``sample_image(img, rc)`` for each image, sharing the indices and
    weights (a gather, faster than ``map_coordinates`` for many points).
    """
    rc = np.asarray(rc, float)
    H, W = np.shape(images[0])
    r0 = np.floor(rc[..., 0])
    c0 = np.floor(rc[..., 1])
    fr, fc = rc[..., 0] - r0, rc[..., 1] - c0
    r0 = r0.astype(np.int64)
    c0 = c0.astype(np.int64)
    out = [np.zeros(rc.shape[:-1]) for _ in images]
    for dr, dc, w in ((0, 0, (1 - fr) * (1 - fc)), (0, 1, (1 - fr) * fc), (1, 0, fr * (1 - fc)), (1, 1, fr * fc)):
        r, c = r0 + dr, c0 + dc
        ok = (r >= 0) & (r < H) & (c >= 0) & (c < W)
        flat = np.where(ok, np.clip(r, 0, H - 1) * W + np.clip(c, 0, W - 1), 0)
        wk = np.where(ok, w, 0.0)
        for o, img in zip(out, images):
            o += wk * np.asarray(img, float).ravel()[flat]
    return out


def sample_image(img, rc, order=1):
    """Bilinear samples of ``img`` at fractional (row, col) ``rc`` (..., 2); 0 outside."""
    rc = np.asarray(rc, float)
    flat = rc.reshape(-1, 2).T
    out = ndimage.map_coordinates(img, flat, order=order, mode="constant", cval=0.0)
    return out.reshape(rc.shape[:-1])


def quadratic_peak(f3):
    """Sub-sample offset (in [-1, 1]^2) of the maximum of a 2-D quadratic fitted to 3 x 3 samples.

    A full quadratic (with the cross term) is needed: along a sheared basis
    the two axes are coupled, and two separate 1-D parabolas are biased.
    """
    x, y = np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], indexing="ij")
    A = np.column_stack([np.ones(9), x.ravel(), y.ravel(), x.ravel() ** 2, x.ravel() * y.ravel(), y.ravel() ** 2])
    c = np.linalg.lstsq(A, f3.ravel(), rcond=None)[0]
    Hm = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])
    if not np.all(np.isfinite(Hm)) or np.linalg.det(Hm) <= 0 or Hm[0, 0] >= 0:
        return (parabolic_peak(f3[0, 1], f3[1, 1], f3[2, 1]), parabolic_peak(f3[1, 0], f3[1, 1], f3[1, 2]))
    off = np.linalg.solve(Hm, -c[1:3])
    return tuple(np.clip(off, -1.0, 1.0))


def parabolic_peak(fm, f0, fp):
    """Offset in (-0.5, 0.5) of the vertex of the parabola through three samples."""
    den = fm - 2.0 * f0 + fp
    if den >= 0:
        return 0.0
    return float(np.clip(0.5 * (fm - fp) / den, -0.5, 0.5))
