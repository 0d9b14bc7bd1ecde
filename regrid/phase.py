"""Phase selection of a detected grid (paper section 3.2, "Phase selection").

The generators found by the autocorrelation fix the lattice only up to a
shift (its *phase*). :func:`select_phase` shifts the lattice so that its nodes
sit where the descriptor varies most, i.e. on the centres of the structural
elements, then enumerates the nodes that fall in the surface's domain.

The private helpers here (element signal, lattice enumeration, edges, input
checks) are shared by the later stages :mod:`regrid.refinement` and
:mod:`regrid.validation`.
"""

import numpy as np
from scipy import fft, ndimage

from ._checks import _fail, check_float
from ._progress import as_progress
from .lattice import reduce_basis
from .result import DescriptorImage, Grid, GridGenerators

__all__ = ["select_phase"]

# Value the element signal takes on hole pixels: at the clip limit, i.e. at
# least as extreme as any descriptor value, so that a hole is a feature.
_CLIP = 1.5
_HOLE_VALUE = _CLIP


# ---------------------------------------------------------------------------
# input checks shared by the grid stages


def _check_image(image, name, caller):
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


def _check_vectors(vectors, name, caller):
    G = np.asarray(vectors, dtype=float)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)):
        _fail(name, caller, "finite (2, 2) generator vectors", G.tolist() if G.size <= 4 else G.shape)
    det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    if abs(det) <= 1e-12 * max(np.sum(G * G), 1e-300):
        _fail(name, caller, "two linearly independent generator vectors", G.tolist())
    return G


def _check_grid(grid, name, caller):
    if not isinstance(grid, Grid):
        _fail(name, caller, "a Grid", type(grid).__name__)
    G = _check_vectors(grid.generators, name, caller)
    ij = np.asarray(grid.ij)
    uv = np.asarray(grid.uv, dtype=float)
    if ij.ndim != 2 or ij.shape[1] != 2 or uv.shape != ij.shape:
        _fail(name, caller, "a Grid with (k, 2) 'ij' and 'uv' of equal shape", (ij.shape, uv.shape))
    if not np.all(np.isfinite(uv)):
        _fail(name, caller, "a Grid with finite node positions", "non-finite uv")
    return G, ij.astype(np.int64), uv


# ---------------------------------------------------------------------------
# shared signal and lattice helpers


def _deep_holes(G):
    """(2, 2) uv offsets from a node of the two Voronoi vertices of the lattice per cell.

    They are the points farthest from every node (the circumcentres of the
    two triangles of the cell), where an off-lattice (null) sample is least
    influenced by the elements. ``G`` is a reduced basis.
    """
    t1, t2 = np.asarray(G[0], float), np.asarray(G[1], float)
    if t1 @ t2 < 0:
        t2 = -t2  # an acute pair of the reduced basis spans the Delaunay triangles

    def circumcentre(a, b):  # of the triangle (0, a, b)
        M = 2.0 * np.array([a, b])
        return np.linalg.solve(M, np.array([a @ a, b @ b]))

    return np.stack([circumcentre(t1, t2), t1 + t2 - circumcentre(t1, t2)])


def _spacing(G):
    """(shortest, longest) generator length."""
    n = np.linalg.norm(G, axis=1)
    return float(n.min()), float(n.max())


def _gaussian(a, sigma):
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


def _normalized_blur(data, weight, sigma):
    """Gaussian blur of ``data`` restricted to ``weight`` (normalised convolution)."""
    num = _gaussian(data * weight, sigma)
    den = _gaussian(np.asarray(weight, float), sigma)
    return num / np.maximum(den, 1e-12), den


def _evidence(image, G=None):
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


def _element_signal(image, spacing, G=None):
    """Normalised element signal ``z`` on the image grid, 0 outside the domain.

    The descriptor minus its local mean (Gaussian window of half a lattice
    spacing over covered pixels), divided by the 99th percentile of its
    magnitude and clipped to ``[-1.5, 1.5]``; hole pixels of the domain take
    the clip value 1.5, so a hole (a window, a perforation) is an element
    feature as strong as the strongest descriptor relief. With the generators
    `G`, holes larger than a lattice cell are missing data (see
    :func:`_evidence`) and take 0, like the pixels outside the domain.
    """
    px = float(image.pixel_size)
    domain = np.asarray(image.domain, bool)
    covered = np.asarray(image.covered, bool) & domain
    _, hole = _evidence(image, G)
    d = np.where(covered, np.asarray(image.values, float), 0.0)
    d = np.where(np.isfinite(d), d, 0.0)
    z = np.zeros(d.shape)
    if np.any(covered):
        local_mean, _ = _normalized_blur(d, covered, max(0.5 * spacing / px, 1.0))
        r = np.where(covered, d - local_mean, 0.0)
        scale = np.percentile(np.abs(r[covered]), 99.0)
        if not scale > 0:
            scale = np.max(np.abs(r[covered]))
        if scale > 0:
            z = np.clip(r / scale, -_CLIP, _CLIP)
    z[hole] = _HOLE_VALUE
    z[~domain] = 0.0
    return z


def _domain_at(domain, rc):
    """Domain flag at the nearest pixel of fractional (row, col) positions (False outside)."""
    r = np.rint(rc[:, 0]).astype(np.int64)
    c = np.rint(rc[:, 1]).astype(np.int64)
    H, W = domain.shape
    inside = (r >= 0) & (r < H) & (c >= 0) & (c < W)
    out = np.zeros(len(rc), bool)
    out[inside] = domain[r[inside], c[inside]]
    return out


def _ij_range(image, origin, G, pad=1):
    """Integer (i, j) ranges covering the image rectangle for the lattice origin + ij @ G."""
    H, W = np.shape(image.values)
    corners = image.pixel_to_uv(np.array([[0, 0], [0, W - 1], [H - 1, 0], [H - 1, W - 1]], float))
    coef = np.linalg.solve(G.T, (corners - origin).T).T  # (4, 2) fractional ij
    lo = np.floor(coef.min(axis=0)).astype(int) - pad
    hi = np.ceil(coef.max(axis=0)).astype(int) + pad
    return lo, hi


def _lattice_ij(lo, hi):
    i, j = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
    return np.stack([i.ravel(), j.ravel()], axis=1).astype(np.int64)


def _unit_edges(ij):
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


def _nanmedian0(P):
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


def _bilinear(images, rc):
    """Bilinear samples of several same-shape images at fractional (row, col) ``rc`` (..., 2); 0 outside.

    Equivalent to ``_sample(img, rc)`` for each image, sharing the indices and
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


def _sample(img, rc, order=1):
    """Bilinear samples of ``img`` at fractional (row, col) ``rc`` (..., 2); 0 outside."""
    rc = np.asarray(rc, float)
    flat = rc.reshape(-1, 2).T
    out = ndimage.map_coordinates(img, flat, order=order, mode="constant", cval=0.0)
    return out.reshape(rc.shape[:-1])


# ---------------------------------------------------------------------------


def select_phase(image, generators, *, smoothing=0.15, oversampling=2, progress=None):
    """Shift the lattice so that its nodes lock onto the structural elements.

    Parameters
    ----------
    image : DescriptorImage
        Descriptor image of the flattened surface (:func:`regrid.rasterize_descriptor`).
    generators : GridGenerators
        Detected generators (``detected`` True), rows t1, t2 in uv units.
    smoothing : float, default=0.15
        Width of the window over which the local variation is pooled, as a
        fraction of the shortest generator length, ``0 < smoothing <= 1``.
    oversampling : int, default=2
        Shifts tried per pixel along each generator, ``1 <= oversampling <= 8``
        (the fold costs about ``oversampling**2`` samples per image pixel).
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    Grid
        ``origin`` the selected phase (node ij = (0, 0), the node nearest the
        centroid of the domain); ``ij``/``uv`` the lattice nodes whose nearest
        pixel lies in ``image.domain`` (nodes in interior holes included);
        ``score`` the local variation at each node relative to its maximum
        over the domain, in [0, 1]; ``edges`` unit steps in i or j;
        ``confidence`` that of the generators. ``info`` holds
        ``phase_contrast`` (in [0, 1], higher is better: how much the best
        phase stands out among all phases) and the pooling window in pixels.

    Raises
    ------
    InvalidParameterError
        If `image` or `generators` is not of the right type, the generators
        are not detected or degenerate, or an option is out of range.

    Notes
    -----
    Section 3.2 ("Phase selection") of Mitra, Bronstein & Bronstein (2010).
    The local variation map is the magnitude of the element signal (the
    descriptor minus its local mean, normalised and clipped, with holes as
    extreme values so that windows and perforations, not the web between
    them, are the elements; holes larger than a lattice cell are missing
    data and left out), pooled by a Gaussian of ``smoothing`` times the
    spacing and centred on its mean over the domain. Its sum over the lattice
    nodes is evaluated for every shift of a dense grid of the fundamental
    parallelogram at once (a periodic fold of the map), sampling the map with
    cubic splines; the best shift is refined to sub-sample precision by a
    2-D quadratic fit.
    """
    caller = "select_phase"
    _check_image(image, "image", caller)
    if not isinstance(generators, GridGenerators):
        _fail("generators", caller, "a GridGenerators", type(generators).__name__)
    if not generators.detected:
        _fail("generators", caller, "detected generators (detected=True)", generators.reason or False)
    G = reduce_basis(_check_vectors(generators.vectors, "generators", caller))
    smoothing = check_float(smoothing, "smoothing", caller, min=0.0, max=1.0, min_exclusive=True)
    if isinstance(oversampling, bool) or not isinstance(oversampling, (int, np.integer)) or not 1 <= oversampling <= 8:
        _fail("oversampling", caller, "an int in the range [1, 8]", oversampling)
    progress = as_progress(progress)
    progress(0.0, "phase selection")

    px = float(image.pixel_size)
    short, _ = _spacing(G)
    domain = np.asarray(image.domain, bool)
    z = _element_signal(image, short, G)
    observed, _ = _evidence(image, G)
    if not np.any(observed):
        observed = domain
    window = max(smoothing * short / px, 0.75)
    variation, _ = _normalized_blur(np.abs(z), observed, window)
    variation[~observed] = 0.0
    centred = np.where(observed, variation - variation[observed].mean(), 0.0)
    progress(0.3, "phase selection: folding")

    # reference point: centroid of the domain; nodes = ref + shift + ij @ G.
    # Fold: the centred map summed over the nodes, for every shift of a
    # dense grid of the unit cell at once. The map is sampled with cubic
    # splines: linear interpolation underestimates a peak between pixel
    # centres and would pull the phase towards the pixel grid when the
    # lattice is commensurate with it.
    rows, cols = np.nonzero(domain)
    ref = image.pixel_to_uv(np.array([[rows.mean(), cols.mean()]]))[0]
    lo, hi = _ij_range(image, ref, G, pad=2)
    base = ref + _lattice_ij(lo, hi) @ G  # (N, 2) uv of the lattice through ref
    rc_base = image.uv_to_pixel(base)
    H, W = domain.shape
    reach = np.abs(G).sum(axis=0)[::-1] / px + 2.0  # (row, col) extent of one cell, in pixels
    near = np.all((rc_base > -reach) & (rc_base < np.array([H - 1, W - 1]) + reach), axis=1)
    # Nodes whose cell, shifted anywhere in the unit cell, stays well inside
    # the domain: a fixed set, so no node enters or leaves the fold with the
    # shift and no element cut by the border biases the phase. Small domains
    # (fewer than 4 such nodes) use every node near the image.
    inner = ndimage.distance_transform_edt(np.pad(domain, 1))[1:-1, 1:-1]
    margin = (np.linalg.norm(G[0]) + np.linalg.norm(G[1])) / px + 3.0 * window
    deep = _domain_at(inner >= margin, rc_base)
    rc_base = rc_base[deep] if np.count_nonzero(deep) >= 4 else rc_base[near]
    coeffs = ndimage.spline_filter(centred, order=3, mode="constant")
    na = max(int(np.ceil(oversampling * np.linalg.norm(G[0]) / px)), 2)
    nb = max(int(np.ceil(oversampling * np.linalg.norm(G[1]) / px)), 2)
    a = np.arange(na) / na
    b = np.arange(nb) / nb
    shifts = (a[:, None, None] * G[0] + b[None, :, None] * G[1])[..., ::-1] / px  # (na, nb, 2) in (row, col)
    fold = np.zeros((na, nb))
    chunk = max(1, int(2e6 // max(len(rc_base), 1) // nb))  # bound memory to ~ 2e6 samples
    for start in range(0, na, chunk):
        pos = rc_base[None, None] + shifts[start:start + chunk, :, None, :]
        vals = ndimage.map_coordinates(coeffs, pos.reshape(-1, 2).T, order=3, mode="constant",
                                       cval=0.0, prefilter=False)
        fold[start:start + chunk] = vals.reshape(pos.shape[:-1]).sum(axis=-1)
    ia, ib = np.unravel_index(np.argmax(fold), fold.shape)
    da, db = _quadratic_peak(fold[np.ix_((ia + np.arange(-1, 2)) % na, (ib + np.arange(-1, 2)) % nb)])
    best = ((ia + da) / na) * G[0] + ((ib + db) / nb) * G[1]
    spread = fold.max() - fold.min()
    contrast = float((fold.max() - np.median(fold)) / spread) if spread > 0 else 0.0
    progress(0.8, "phase selection: nodes")

    origin = ref + best
    lo, hi = _ij_range(image, origin, G, pad=1)
    ij = _lattice_ij(lo, hi)
    uv = origin + ij @ G
    inside = _domain_at(domain, image.uv_to_pixel(uv))
    ij, uv = ij[inside], uv[inside]
    peak = variation[observed].max()
    score = _sample(variation, image.uv_to_pixel(uv)) / peak if peak > 0 else np.zeros(len(uv))
    progress(1.0, "phase selection done")
    return Grid(
        generators=G,
        origin=origin,
        ij=ij,
        uv=uv,
        score=np.clip(score, 0.0, 1.0),
        edges=_unit_edges(ij),
        confidence=float(np.clip(generators.confidence, 0.0, 1.0)),
        info={"phase_contrast": contrast, "window_px": float(window), "n_shifts": int(na * nb)},
    )


def _quadratic_peak(f3):
    """Sub-sample offset (in [-1, 1]^2) of the maximum of a 2-D quadratic fitted to 3 x 3 samples.

    A full quadratic (with the cross term) is needed: along a sheared basis
    the two axes are coupled, and two separate 1-D parabolas are biased.
    """
    x, y = np.meshgrid([-1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], indexing="ij")
    A = np.column_stack([np.ones(9), x.ravel(), y.ravel(), x.ravel() ** 2, x.ravel() * y.ravel(), y.ravel() ** 2])
    c = np.linalg.lstsq(A, f3.ravel(), rcond=None)[0]
    Hm = np.array([[2 * c[3], c[4]], [c[4], 2 * c[5]]])
    if not np.all(np.isfinite(Hm)) or np.linalg.det(Hm) <= 0 or Hm[0, 0] >= 0:
        return (_parabolic(f3[0, 1], f3[1, 1], f3[2, 1]), _parabolic(f3[1, 0], f3[1, 1], f3[1, 2]))
    off = np.linalg.solve(Hm, -c[1:3])
    return tuple(np.clip(off, -1.0, 1.0))


def _parabolic(fm, f0, fp):
    """Offset in (-0.5, 0.5) of the vertex of the parabola through three samples."""
    den = fm - 2.0 * f0 + fp
    if den >= 0:
        return 0.0
    return float(np.clip(0.5 * (fm - fp) / den, -0.5, 0.5))
