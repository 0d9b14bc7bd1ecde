"""Phase selection of a detected grid (paper section 3.2, "Phase selection").

The generators found by the autocorrelation fix the lattice only up to a
shift (its *phase*). :func:`select_phase` shifts the lattice so that its nodes
sit where the descriptor varies most, i.e. on the centres of the structural
elements, then enumerates the nodes that fall in the surface's domain.

The helpers it shares with the later stages :mod:`regrid.refinement` and
:mod:`regrid.validation` (element signal, edges, input checks) live in
:mod:`regrid.grid_geometry`.
"""

import numpy as np
from scipy import ndimage

from ._checks import raise_parameter_error, check_float
from ._progress import as_progress
from .element_signal import element_evidence, element_signal, normalized_blur
from .grid_checks import check_descriptor_image, check_vectors
from .grid_geometry import lattice_spacing, unit_edges
from .image_sampling import quadratic_peak, sample_image
from .lattice import lattice_coordinates, reduce_basis
from .result import Grid, GridGenerators

__all__ = ["select_phase"]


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
    coef = lattice_coordinates(corners, G, origin)  # (4, 2) fractional ij
    lo = np.floor(coef.min(axis=0)).astype(int) - pad
    hi = np.ceil(coef.max(axis=0)).astype(int) + pad
    return lo, hi

def _lattice_ij(lo, hi):
    i, j = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
    return np.stack([i.ravel(), j.ravel()], axis=1).astype(np.int64)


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
    check_descriptor_image(image, "image", caller)
    if not isinstance(generators, GridGenerators):
        raise_parameter_error("generators", caller, "a GridGenerators", type(generators).__name__)
    if not generators.detected:
        raise_parameter_error("generators", caller, "detected generators (detected=True)", generators.reason or False)
    G = reduce_basis(check_vectors(generators.vectors, "generators", caller))
    smoothing = check_float(smoothing, "smoothing", caller, min=0.0, max=1.0, min_exclusive=True)
    if isinstance(oversampling, bool) or not isinstance(oversampling, (int, np.integer)) or not 1 <= oversampling <= 8:
        raise_parameter_error("oversampling", caller, "an int in the range [1, 8]", oversampling)
    progress = as_progress(progress)
    progress(0.0, "phase selection")

    px = float(image.pixel_size)
    short, _ = lattice_spacing(G)
    domain = np.asarray(image.domain, bool)
    z = element_signal(image, short, G)
    observed, _ = element_evidence(image, G)
    if not np.any(observed):
        observed = domain
    window = max(smoothing * short / px, 0.75)
    variation, _ = normalized_blur(np.abs(z), observed, window)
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
    da, db = quadratic_peak(fold[np.ix_((ia + np.arange(-1, 2)) % na, (ib + np.arange(-1, 2)) % nb)])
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
    score = sample_image(variation, image.uv_to_pixel(uv)) / peak if peak > 0 else np.zeros(len(uv))
    progress(1.0, "phase selection done")
    return Grid(
        generators=G,
        origin=origin,
        ij=ij,
        uv=uv,
        score=np.clip(score, 0.0, 1.0),
        edges=unit_edges(ij),
        confidence=float(np.clip(generators.confidence, 0.0, 1.0)),
        info={"phase_contrast": contrast, "window_px": float(window), "n_shifts": int(na * nb)},
    )
