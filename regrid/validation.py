"""Greedy growth with validation of the structural elements (paper section 3.3).

Around each grid node the element region is grown from the node over the
pixels whose element signal agrees with the consensus element (the per-offset
median over the nodes) within a tolerance from the robust spread across the
nodes. The region never leaves the node's lattice Voronoi cell nor the pixels
nearest to it, so elements are disjoint. A node is validated when its region
covers enough of the consensus element and resembles it.
"""


from dataclasses import dataclass

import numpy as np
from scipy import fft, ndimage
from scipy.spatial import cKDTree

from ._checks import check_float, check_int
from ._progress import as_progress
from .element_signal import element_evidence, element_signal
from .grid_checks import check_descriptor_image, check_grid
from .grid_geometry import lattice_index, lattice_spacing, local_lattice, node_generators, unit_edges
from .image_sampling import local_maxima_at, nanmedian_first_axis, patch_pixels
from .result import ValidatedElements

__all__ = ["validate_elements", "element_matches", "close_seams", "MIN_ELEMENTS", "MIN_DEGREE", "MIN_LATTICE_SHARE",
           "null_threshold"]

#: Fewest validated structural elements for a grid to count as detected. A
#: 2 x 2 block is the smallest arrangement that shows two independent
#: repetitions; fewer is indistinguishable from chance coincidences.
MIN_ELEMENTS = 4

# Relative noise floor of the tolerance and minimum relief of the consensus
# element, as fractions of the strongest element signal (99th percentile).
_FLOOR = 0.1
_MIN_RELIEF = 0.2
#: Least mean number of validated lattice neighbours of a validated node,
#: between chance clusters that fail it (irregular bonds and noise: up to
#: 1.50-1.69, bond_family seeds 0-19 at 30K vertices and plain + noise at
#: 50K; some bond draws still pass it, see docs/algorithm.md, section 7) and
#: lattices (2.0 and more: a 2 x 2 block has 2; the 41 grids of
#: benchmarks/accuracy.py at 50K 2.08-3.81).
#: Calibrated on: bond_family seeds 0-19 (30K), plain + noise seeds 0-2 (50K), the calibration split's grids;
#: held out: ``benchmarks/accuracy.py --split heldout`` (docs/heldout.md).
MIN_DEGREE = 1.75
#: Least share of the grid's element matches around its nodes that sit on
#: its lattice (see :func:`element_matches`). A lattice explains the elements
#: around it: 0.96-1.0 on every grid of benchmarks/accuracy.py (50K vertices,
#: named shapes and families, seeds 0-2), against 0.74-0.79 on the chance
#: clusters that irregular bonds (bond_family seeds 9, 11 and 12) pass
#: validation with; the threshold lies between the two.
#: Calibrated on: bond_family seeds 9, 11, 12 (50K) against the calibration split (seeds 0-2);
#: held out: ``benchmarks/accuracy.py --split heldout`` (docs/heldout.md).
MIN_LATTICE_SHARE = 0.875
# A consensus offset is support when it differs from the background by this
# many standard errors of the median over the nodes.
_SIGNIFICANCE = 4.0
# Least fraction of the support a node's element must show (not missing data),
# and the quantile of the off-lattice (null) correlations a score must exceed.
_MIN_OBSERVED = 0.5
_NULL_QUANTILE = 0.95


def validate_elements(
    image_2x,
    grid,
    *,
    tolerance=3.0,
    min_coverage=0.5,
    min_score=0.2,
    min_nodes=MIN_ELEMENTS,
    min_fraction=0.1,
    progress=None,
):
    """Grow and validate the structural element around each grid node.

    Parameters
    ----------
    image_2x : DescriptorImage
        The descriptor image the grid was refined on (paper: twice the
        detection resolution).
    grid : Grid
        Refined grid (:func:`regrid.refine_grid`).
    tolerance : float, default=3.0
        A pixel joins an element while its element signal differs from the
        consensus at the same offset by at most ``tolerance`` robust standard
        deviations (MAD across the nodes, with a floor of 10% of the strongest
        signal), ``tolerance > 0``.
    min_coverage : float, default=0.5
        Fraction of the observed part of the consensus element's support a
        node's region must cover to be validated, ``0 <= min_coverage <= 1``.
    min_score : float, default=0.2
        Absolute floor of the score threshold, ``-1 <= min_score <= 1``: a node
        is validated when the normalised correlation of its cell with the
        consensus element exceeds both this and the 95th percentile of the
        same correlation at off-lattice positions (half a cell from the
        nodes), which follows the noise level of the data.
    min_nodes : int, default=4
        Fewest validated nodes for a grid, ``min_nodes >= 1``.
    min_fraction : float, default=0.1
        Least fraction of the grid's nodes that must validate,
        ``0 <= min_fraction <= 1``.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    ValidatedElements
        ``label_image`` over `image_2x` (0 no element, k the k-th validated
        node in row order), ``validated``, ``node_label``, ``score`` (the
        correlation of each node's cell with the consensus, higher is better),
        ``template`` (the consensus element on the pixel offsets around a node,
        NaN outside the lattice Voronoi cell), ``detected`` and ``reason``.
        ``info``: ``n_validated`` (nodes passing the per-node tests, before
        the grid rule), ``n_nodes``, ``n_required``, ``mean_degree``, ``coverage`` (k,) per node,
        ``observed`` (k,) observed fraction of the support per node,
        ``score_threshold``, ``null_score`` (the off-lattice sample), ``support``
        (h, w) bool consensus element support, ``tolerance_map`` (h, w),
        ``rule`` (text of the grid rule).

    Raises
    ------
    InvalidParameterError
        If `image_2x` or `grid` is of the wrong type or an option is out of range.

    Notes
    -----
    Section 3.3 ("Validation") and Figure 10 of Mitra, Bronstein & Bronstein
    (2010). Rules:

    - The consensus element is the per-offset median, over reference nodes, of
      the element signal (descriptor minus its local mean, with holes as an
      extreme value) and of the hole channel; the reference nodes are at first
      those with a grid score at least the median, then the validated nodes
      (two passes).
    - Missing data is not evidence: pixels outside the domain and holes
      larger than a lattice cell (a hole feature of one element fits in its
      cell) are unobserved; the consensus, tolerances and scores use the
      observed pixels only.
    - Its support is the set of offsets of the cell whose consensus differs
      from the cell's median background by more than 4 standard errors of
      the median (1.25 MAD / sqrt(nodes)) and by at least 20% of the
      strongest signal, or that are holes.
    - A node's region is the set of its matching (or unobserved) pixels
      4-connected to the pixels within ``max(1.5 px, 5% of the spacing)`` of
      the node, among the pixels of its lattice Voronoi cell that are in the
      domain and nearer to it than to any other node. A node is validated when
      at least half of the support is observed around it, its region covers at
      least `min_coverage` of the observed support and its score exceeds the
      threshold (see `min_score`). Labels are given to observed pixels only.
    - "No grid is an answer": ``detected`` is False (and no node is labelled)
      when the consensus element has no support (fewer than 4 pixels: the
      nodes share no element, as on a random pattern) or when fewer than
      ``max(min_nodes, ceil(min_fraction * n_nodes))`` nodes validate, or when
      the validated nodes have on average fewer than 1.75 validated lattice
      neighbours (ij differing by one in i or j; 4 inside a patterned
      region, 2 for a 2 x 2 block, 2 - 2 / n for a single row of n):
      validated nodes scattered over a lattice forced onto an irregular
      pattern, where refinement lets isolated nodes snap onto random
      features, or chance alignments along the courses of an irregular
      bond.
    """
    caller = "validate_elements"
    check_descriptor_image(image_2x, "image_2x", caller)
    G, ij, uv = check_grid(grid, "grid", caller)
    tolerance = check_float(tolerance, "tolerance", caller, min=0.0, min_exclusive=True)
    min_coverage = check_float(min_coverage, "min_coverage", caller, min=0.0, max=1.0)
    min_score = check_float(min_score, "min_score", caller, min=-1.0, max=1.0)
    min_nodes = check_int(min_nodes, "min_nodes", caller, min=1)
    min_fraction = check_float(min_fraction, "min_fraction", caller, min=0.0, max=1.0)
    progress = as_progress(progress)
    progress(0.0, "validation")

    n = len(ij)
    shape = np.shape(image_2x.values)
    need = max(min_nodes, int(np.ceil(min_fraction * n)))
    rule = (f"detected iff the consensus element has support, at least max(min_nodes={min_nodes}, "
            f"ceil(min_fraction={min_fraction:g} * n_nodes)) = {need} nodes validate, and they have on "
            f"average at least {MIN_DEGREE} validated lattice neighbours")
    px = float(image_2x.pixel_size)
    short, _ = lattice_spacing(G)
    off, cell = _cell_offsets(G, px)
    if n == 0:
        return _empty(shape, cell, "the grid has no nodes", rule, need)

    z = element_signal(image_2x, short, G)
    domain = np.asarray(image_2x.domain, bool)
    observed_img, hole = element_evidence(image_2x, G)
    g = float(np.percentile(np.abs(z[observed_img]), 99.0)) if np.any(observed_img) else 0.0
    if not g > 0:
        return _empty(shape, cell, "the descriptor image is constant", rule, need, n)

    rc, pix, P, Hk, valid, obs = _node_patches(image_2x, uv, off, cell, z, observed_img, hole, domain)
    progress(0.3, "validation: consensus")

    seed = np.hypot(off[..., 0], off[..., 1]) <= max(1.5, 0.05 * short / px)
    score_prior = np.nan_to_num(np.asarray(grid.score, float), nan=0.0)
    ref = score_prior >= np.median(score_prior) if len(score_prior) == n else np.ones(n, bool)
    validated = np.zeros(n, bool)
    null_P, null_M = _null_patches(z, observed_img, _null_positions(rc, node_generators(ij, uv, G), px), off, cell)
    for step in range(2):
        if step == 1:
            if validated.sum() < 3:
                break
            ref = validated
        consensus = _Consensus.at(P, Hk, obs, ref, cell, g, tolerance)
        if consensus.support.sum() < 4:
            if step == 0:
                return _empty(shape, cell, "the consensus element is flat: the nodes share no element",
                              rule, need, n, template=consensus.T)
            break
        growth = _grow_elements(consensus, P, Hk, obs, valid, seed, null_P, null_M, cell, min_score)
        validated = (growth.coverage >= min_coverage) & (growth.observed >= _MIN_OBSERVED) & (
            growth.score >= growth.score_min)
        progress(0.4 + 0.3 * (step + 1), "validation: growth")

    n_passed = int(validated.sum())
    degree = _mean_degree(ij, validated)
    info = {"n_validated": n_passed, "n_nodes": n, "mean_degree": degree, "coverage": growth.coverage,
            "observed": growth.observed, "score_threshold": growth.score_min, "null_score": growth.null,
            "support": consensus.support, "tolerance_map": np.where(cell, consensus.tol, np.nan), "rule": rule,
            "n_required": need}
    template = np.where(consensus.defined, consensus.T, np.nan)
    if n_passed < need or degree < MIN_DEGREE:
        if n_passed < need:
            info["reason"] = f"only {n_passed} of {n} nodes validated; {need} needed"
        else:
            info["reason"] = (f"the validated nodes are scattered: they have {degree:.2f} validated "
                              f"lattice neighbours on average; {MIN_DEGREE} needed")
        return ValidatedElements(label_image=np.zeros(shape, np.int32), validated=np.zeros(n, bool),
                        node_label=np.zeros(n, np.int32), score=growth.score, template=template,
                        info=info, detected=False, reason=info["reason"], score_threshold=growth.score_min)

    label_image, node_label = _label_elements(image_2x, uv, pix, growth.region & obs, validated, observed_img & domain)
    progress(1.0, "validation done")
    return ValidatedElements(label_image=label_image, validated=validated, node_label=node_label,
                             score=growth.score, template=template, info=info, detected=True, reason="",
                             score_threshold=growth.score_min)


def _cell_offsets(G, px):
    """(p, p, 2) integer pixel offsets (row, col) around a node and the (p, p) mask of its lattice Voronoi cell.

    The square of offsets is cropped to the cell plus a one-pixel margin.
    """
    half = int(np.ceil(0.5 * (np.linalg.norm(G[0]) + np.linalg.norm(G[1])) / px)) + 1
    o = np.arange(-half, half + 1)
    off = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1)  # (p, p, 2) integer (row, col)
    duv = px * off[..., ::-1].astype(float)
    cell = np.ones(off.shape[:2], bool)
    for v in (G[0], G[1], G[0] + G[1], G[0] - G[1]):
        for s in (1.0, -1.0):
            cell &= 2.0 * (duv @ (s * v)) <= v @ v + 1e-9
    # crop the square of offsets to the cell (plus a one-pixel NaN margin)
    keep_half = int(np.max(np.abs(off[cell]))) + 1 if np.any(cell) else half
    if keep_half < half:
        sl = slice(half - keep_half, half + keep_half + 1)
        off, cell = off[sl, sl], cell[sl, sl]
    return off, cell


def _node_patches(image_2x, uv, off, cell, z, observed_img, hole, domain):
    """Per node: the patch of the element signal, the hole channel and which pixels are valid and evidence.

    Returns the nodes' (row, col), the (n, p, p, 2) labelled pixels, the
    signal `P`, the hole channel `Hk`, `valid` (in the image, the domain, the
    cell, and nearer to the node than to any other) and `obs` (valid and
    evidence, not missing data).
    """
    rc = image_2x.uv_to_pixel(uv)
    at = patch_pixels(rc, off, np.shape(image_2x.values))
    pix, inside, pr, pc = at.pix, at.inside, at.rows, at.cols  # pix: (n, p, p) labelled pixels
    valid = inside & domain[pr, pc] & cell[None]
    P = np.where(inside, z[pr, pc], 0.0)
    Hk = hole[pr, pc]
    obs = valid & observed_img[pr, pc]  # pixels that are evidence (not missing data)
    valid &= _owned(uv, pix, valid, image_2x)
    obs &= valid
    return rc, pix, P, Hk, valid, obs


@dataclass(frozen=True)
class _Consensus:
    """The consensus element over reference nodes: per-pixel median, hole channel, tolerance and support."""

    T: np.ndarray
    Hc: np.ndarray
    defined: np.ndarray
    tol: np.ndarray
    support: np.ndarray
    bg: float

    @classmethod
    def at(cls, P, Hk, obs, ref, cell, g, tolerance):
        """The consensus of the patches `P` (hole channel `Hk`, evidence `obs`) of the nodes `ref`."""
        Pv = np.where(obs[ref], P[ref], np.nan)
        T = nanmedian_first_axis(Pv)
        Hc = nanmedian_first_axis(np.where(obs[ref], Hk[ref].astype(float), np.nan)) >= 0.5
        mad = 1.4826 * nanmedian_first_axis(np.abs(Pv - T[None]))
        count = np.sum(obs[ref], axis=0)
        defined = cell & np.isfinite(T)
        T = np.where(defined, T, np.nan)
        mad = np.where(np.isfinite(mad), mad, 0.0)
        tol = tolerance * np.sqrt(mad**2 + (_FLOOR * g) ** 2)
        # the consensus is a median over `count` nodes: its own noise is the
        # standard error of a median, ~1.25 mad / sqrt(count)
        se = 1.2533 * mad / np.sqrt(np.maximum(count, 1))
        bg = float(np.nanmedian(T[defined])) if np.any(defined) else 0.0
        support = defined & ((np.abs(T - bg) > np.maximum(_SIGNIFICANCE * se, _MIN_RELIEF * g)) | Hc)
        return cls(T=T, Hc=Hc, defined=defined, tol=tol, support=support, bg=bg)


@dataclass(frozen=True)
class _Growth:
    """Each node's element grown against a consensus: region, observed share, coverage and score."""

    region: np.ndarray
    observed: np.ndarray
    coverage: np.ndarray
    score: np.ndarray
    null: np.ndarray
    score_min: float


def _grow_elements(consensus, P, Hk, obs, valid, seed, null_P, null_M, cell, min_score):
    """Grow each node's region of matching pixels from its seed and score it against the consensus.

    A pixel matches when it is missing data (no evidence against the
    element) or agrees with the consensus; coverage counts evidence only.
    The score threshold is the larger of `min_score` and a high quantile of
    the off-lattice (null) scores.
    """
    defined, support, Hc = consensus.defined, consensus.support, consensus.Hc
    Tf = np.where(defined, consensus.T, consensus.bg)
    agree = obs & (np.abs(P - Tf[None]) <= consensus.tol[None]) & (Hk == Hc[None])
    match = valid & (agree | ~obs)
    structure = np.zeros((3, 3, 3), bool)
    structure[1] = ndimage.generate_binary_structure(2, 1)
    lab, _ = ndimage.label(match, structure=structure)
    ids = np.unique(lab[:, seed])
    ids = ids[ids > 0]
    region = np.isin(lab, ids)
    seen = (obs & support[None]).sum(axis=(1, 2))
    observed = seen / support.sum()
    coverage = (region & agree & support[None]).sum(axis=(1, 2)) / np.maximum(seen, 1)
    score = masked_correlation(P[:, cell], (obs & defined[None])[:, cell], Tf[cell])
    null = masked_correlation(null_P, null_M & defined[cell][None], Tf[cell])
    score_min = null_threshold(null, min_score)
    return _Growth(region=region, observed=observed, coverage=coverage, score=score, null=null, score_min=score_min)


def null_threshold(null, min_score):
    """The least correlation of an element with its consensus: `min_score`, and above the
    :data:`_NULL_QUANTILE` of the correlations at the null places (off the lattice, between or beside
    a row's or a ring's elements) when there are eight of them (else at least 0.5)."""
    null = np.asarray(null, float)
    return max(min_score, float(np.quantile(null, _NULL_QUANTILE))) if len(null) >= 8 else max(min_score, 0.5)


def _label_elements(image_2x, uv, pix, labelled, validated, allowed):
    """Label image of the validated nodes' regions (missing data never labelled), seams closed; and node labels."""
    n_passed = int(validated.sum())
    node_label = np.zeros(len(uv), np.int32)
    node_label[validated] = np.arange(1, n_passed + 1, dtype=np.int32)
    label_image = np.zeros(np.shape(image_2x.values), np.int32)
    keep = labelled & validated[:, None, None]  # missing data is never labelled
    k_idx = np.nonzero(keep)
    label_image[pix[k_idx][:, 0], pix[k_idx][:, 1]] = node_label[k_idx[0]]

    def owner(r, c):  # called only when there are seams
        return node_label[cKDTree(uv).query(image_2x.pixel_to_uv(np.stack([r, c], 1).astype(float)))[1]]

    return close_seams(label_image, allowed, owner), node_label


def element_matches(image_2x, grid, elements, *, exclude=None):
    """Where the grid's consensus element recurs within one cell of its validated nodes.

    The normalised correlation of the element signal with the consensus
    element (:attr:`ValidatedElements.template`, over its lattice cell) is computed at
    every pixel; its local maxima (at least 0.4 of the shortest generator
    apart) within the longest generator of a validated node that reach the
    midpoint between the validation's score threshold and the 10th
    percentile of the validated nodes' scores are the *matches*: places that
    look like the element as much as a typical element does, not merely
    more than noise. A match is on the lattice when it lies within 0.25 of
    the shortest generator of a lattice point.

    On a lattice the element recurs at the lattice points only, so nearly
    every match is on it; a cluster of elements that happens to line up
    within an irregular pattern has the pattern's other elements around it,
    off the lattice.

    Parameters
    ----------
    image_2x : DescriptorImage
        The image `elements` were validated on.
    grid : Grid
        The validated grid.
    elements : ValidatedElements
        Its elements (``detected``).
    exclude : (H, W) bool ndarray, default=None
        Pixels whose matches do not count (another grid's elements).

    Returns
    -------
    uv : (m, 2) float64
        The matches' positions.
    on_lattice : (m,) bool
        Whether each lies on the grid's lattice.
    """
    G = np.asarray(grid.generators, dtype=float)
    short, _ = lattice_spacing(G)
    long = float(np.linalg.norm(G, axis=1).max())
    T = np.asarray(elements.template, dtype=float)
    nodes = np.asarray(grid.uv, dtype=float)[elements.validated]
    if len(nodes) == 0 or not np.any(np.isfinite(T)):
        return np.zeros((0, 2)), np.zeros(0, bool)
    z = element_signal(image_2x, short, G)
    C = _template_correlation(z, T)
    px = float(image_2x.pixel_size)
    scores = np.asarray(elements.score, dtype=float)[elements.validated]
    level = 0.5 * (float(elements.score_threshold) + float(np.quantile(scores, 0.1)))
    r = max(1, int(0.4 * short / px))
    o = np.arange(-r, r + 1)
    disc = np.hypot(*np.meshgrid(o, o, indexing="ij")) <= r
    candidate = (C >= level) & np.asarray(image_2x.domain, bool)
    if exclude is not None:
        candidate &= ~np.asarray(exclude, bool)
    peak = local_maxima_at(C, candidate, disc)
    rc = np.argwhere(peak)
    uv = image_2x.pixel_to_uv(rc.astype(float))
    near = cKDTree(nodes).query(uv)[0] <= long if len(uv) else np.zeros(0, bool)
    uv = uv[near]
    return uv, _near_lattice_point(uv, np.asarray(grid.ij)[elements.validated], nodes, G, 0.25 * short)


def _near_lattice_point(points, ij, nodes, G, radius):
    """Whether each point lies within `radius` of a lattice point of the nodes ``(ij, nodes)``.

    The lattice point is read off the local lattice of the nearest node
    (:func:`regrid.grid_geometry.local_lattice`; `G` where it has none), so a near-regular
    lattice, whose spacing and angle drift, is followed where one affine
    lattice would leave its far nodes off it.
    """
    if len(points) == 0:
        return np.zeros(0, bool)
    at, _ = local_lattice(lattice_index(points, ij, nodes, G), ij, nodes)
    return np.linalg.norm(points - at, axis=1) <= radius


def _template_correlation(z, T):
    """Normalised correlation of `z` with template `T` (NaN outside its support) centred at every pixel."""
    m = np.isfinite(T)
    k = float(m.sum())
    t = np.where(m, T - (T[m].mean() if k else 0.0), 0.0)
    norm_t = float(np.sqrt(np.sum(t * t)))
    H, W = z.shape
    h, w = T.shape
    shape = (H + h - 1, W + w - 1)

    def correlate(fa, fb):  # transforms of the map and the flipped template: sum over the template's offsets
        return fft.irfft2(fa * fb, shape)[h // 2:h // 2 + H, w // 2:w // 2 + W]

    def flipped(b):
        return fft.rfft2(b[::-1, ::-1], shape)

    fz, fm = fft.rfft2(z, shape), flipped(m.astype(float))  # each used twice
    s1, s2 = correlate(fz, fm), correlate(fft.rfft2(z * z, shape), fm)
    var = np.maximum(s2 - s1 * s1 / max(k, 1.0), 0.0)
    ok = var > 1e-12 * max(k, 1.0)
    return np.where(ok, correlate(fz, flipped(t)) / (np.sqrt(np.where(ok, var, 1.0)) * max(norm_t, 1e-300)), 0.0)


def _mean_degree(ij, mask):
    """Mean number of ``mask`` lattice neighbours (unit steps in i or j) of the ``mask`` nodes."""
    k = int(np.count_nonzero(mask))
    return 2.0 * len(unit_edges(ij[mask])) / k if k else 0.0


def masked_correlation(P, M, T):
    """Normalised correlation of each row ``P[k]`` (k, m) with ``T`` (m,) over its own mask ``M[k]``.

    Rows with fewer than 4 mask pixels or no variance get 0. Shared with the
    multi-grid arbitration of :mod:`regrid.pipeline`.
    """
    M = M.astype(float)
    cnt = M.sum(axis=1)
    c = np.maximum(cnt, 1.0)
    Pm = np.where(M > 0, P, 0.0)
    st, sp = M @ T / c, Pm.sum(axis=1) / c
    stt, spp, stp = M @ (T * T) / c, (Pm * Pm).sum(axis=1) / c, Pm @ T / c
    num = stp - st * sp
    den = np.sqrt(np.maximum(stt - st * st, 0.0) * np.maximum(spp - sp * sp, 0.0))
    ok = (den > 1e-12) & (cnt >= 4)
    return np.where(ok, num / np.where(ok, den, 1.0), 0.0)


def close_seams(labels, allowed, owner):
    """`labels` (an element label image) with its one-pixel seams closed.

    Each node's pixels are its cell's offsets from its rounded pixel, cut
    where another node is nearer: two neighbouring cells, rounded apart,
    can leave a line of one pixel between them that no cell holds. Such a
    pixel (unlabelled, `allowed`, between two labelled pixels on a row or a
    column) takes the label of its owner, ``owner(rows, cols)``: the label
    of the node nearest to it (0 keeps it unlabelled). Wider gaps, the
    plain surround of an element, stay unlabelled.

    Examples
    --------
    >>> L = np.array([[1, 0, 2], [1, 0, 2], [0, 0, 0]])
    >>> close_seams(L, np.ones((3, 3), bool), lambda r, c: np.where(r == 0, 1, 2))
    array([[1, 1, 2],
           [1, 2, 2],
           [0, 0, 0]])
    """
    L = np.asarray(labels)
    P = np.pad(L, 1)
    up, down, left, right = P[:-2, 1:-1], P[2:, 1:-1], P[1:-1, :-2], P[1:-1, 2:]
    seam = (L == 0) & np.asarray(allowed, bool) & (((up > 0) & (down > 0)) | ((left > 0) & (right > 0)))
    out = L.copy()
    r, c = np.nonzero(seam)
    if len(r):
        out[r, c] = owner(r, c)
    return out


def _owned(uv, pix, valid, image):
    """(n, p, p) bool: the pixel is nearer to its node than to any other node.

    Pixels within half the distance to the node's nearest neighbour are owned
    for sure; only the others are looked up in a k-d tree.
    """
    n = len(uv)
    own = valid.copy()
    if n < 2:
        return own
    tree = cKDTree(uv)
    dnn = tree.query(uv, k=2)[0][:, 1] / float(image.pixel_size)  # in pixels
    rc = image.uv_to_pixel(uv)
    d = np.hypot(pix[..., 0] - rc[:, 0, None, None], pix[..., 1] - rc[:, 1, None, None])
    far = valid & (d >= 0.5 * dnn[:, None, None] * (1 - 1e-9))
    cand = np.nonzero(far)
    if len(cand[0]):
        _, nearest = tree.query(image.pixel_to_uv(pix[cand].astype(float)))
        own[cand] = nearest == cand[0]
    return own


def _null_positions(rc, B, px, limit=64):
    """Off-lattice (row, col) positions, half a cell from (at most `limit`) nodes, for a null sample.

    `B` (k, 2, 2): each node's own generators (a drifting lattice turns its cells).
    """
    step = max(1, int(np.ceil(len(rc) / limit)))
    base, B = rc[::step], B[::step]
    halves = [0.5 * v[:, ::-1] / px for v in (B[:, 0], B[:, 1], B[:, 0] + B[:, 1], B[:, 0] - B[:, 1])]
    return np.concatenate([base + h for h in halves])


def _null_patches(z, observed, rc, off, cell):
    """Cell pixels (k, m) of the element signal and their evidence mask at off-lattice positions,
    keeping the positions whose cell is mostly observed."""
    at = patch_pixels(rc, off[cell], z.shape)
    M = at.inside & observed[at.rows, at.cols]
    ok = M.mean(axis=1) >= 0.5
    return np.where(at.inside, z[at.rows, at.cols], 0.0)[ok], M[ok]


def _empty(shape, cell, reason, rule, need, n=0, template=None):
    if template is None:
        template = np.full(cell.shape, np.nan)
    info = {"n_validated": 0, "n_nodes": n, "coverage": np.zeros(n), "support": np.zeros(cell.shape, bool),
            "tolerance_map": np.full(cell.shape, np.nan), "rule": rule, "n_required": need, "reason": reason}
    return ValidatedElements(label_image=np.zeros(shape, np.int32), validated=np.zeros(n, bool),
                    node_label=np.zeros(n, np.int32), score=np.zeros(n),
                    template=np.where(cell, template, np.nan), info=info, detected=False, reason=reason)
