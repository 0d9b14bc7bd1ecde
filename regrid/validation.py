"""Greedy growth with validation of the structural elements (paper section 3.3).

Around each grid node the element region is grown from the node over the
pixels whose element signal agrees with the consensus element (the per-offset
median over the nodes) within a tolerance from the robust spread across the
nodes. The region never leaves the node's lattice Voronoi cell nor the pixels
nearest to it, so elements are disjoint. A node is validated when its region
covers enough of the consensus element and resembles it.
"""

import warnings

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ._checks import check_float, check_int
from ._progress import as_progress
from .phase import _check_grid, _check_image, _element_signal, _sample, _spacing, _unit_edges
from .result import Elements

__all__ = ["validate_elements"]

# Relative noise floor of the tolerance and minimum relief of the consensus
# element, as fractions of the strongest element signal (99th percentile).
_FLOOR = 0.1
_MIN_RELIEF = 0.2
# Least mean number of validated lattice neighbours of a validated node.
_MIN_DEGREE = 1.5


def validate_elements(
    image_2x,
    grid,
    *,
    tolerance=3.0,
    min_coverage=0.5,
    min_score=0.5,
    min_nodes=4,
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
        Fraction of the consensus element's support a node's region must
        cover to be validated, ``0 <= min_coverage <= 1``.
    min_score : float, default=0.5
        Least normalised correlation of a node's cell with the consensus
        element for it to be validated, ``-1 <= min_score <= 1``.
    min_nodes : int, default=4
        Fewest validated nodes for a grid, ``min_nodes >= 1``.
    min_fraction : float, default=0.1
        Least fraction of the grid's nodes that must validate,
        ``0 <= min_fraction <= 1``.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    Elements
        ``label_image`` over `image_2x` (0 no element, k the k-th validated
        node in row order), ``validated``, ``node_label``, ``score`` (the
        correlation of each node's cell with the consensus, higher is better),
        ``template`` (the consensus element on the pixel offsets around a node,
        NaN outside the lattice Voronoi cell), ``detected`` and ``reason``.
        ``info``: ``n_validated`` (nodes passing the per-node tests, before
        the grid rule), ``n_nodes``, ``n_required``, ``mean_degree``, ``coverage`` (k,) per node, ``support``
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
    - Its support is the set of offsets of the cell whose consensus differs
      from the cell's median background by more than the tolerance and by at
      least 20% of the strongest signal, or that are holes.
    - A node's region is the set of its matching pixels 4-connected to the
      pixels within ``max(1.5 px, 5% of the spacing)`` of the node, among the
      pixels of its lattice Voronoi cell that are in the domain and nearer to
      it than to any other node. A node is validated when its region covers at
      least `min_coverage` of the support and its score is at least `min_score`.
    - "No grid is an answer": ``detected`` is False (and no node is labelled)
      when the consensus element has no support (fewer than 4 pixels: the
      nodes share no element, as on a random pattern) or when fewer than
      ``max(min_nodes, ceil(min_fraction * n_nodes))`` nodes validate, or when
      the validated nodes have on average fewer than 1.5 validated lattice
      neighbours (ij differing by one in i or j; 4 inside a patterned
      region, 1.5 for a single row of 4): validated nodes scattered over a
      lattice forced onto an irregular pattern, where refinement lets
      isolated nodes snap onto random features.
    """
    caller = "validate_elements"
    _check_image(image_2x, "image_2x", caller)
    G, ij, uv = _check_grid(grid, "grid", caller)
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
            f"average at least {_MIN_DEGREE} validated lattice neighbours")
    px = float(image_2x.pixel_size)
    short, _ = _spacing(G)
    half = int(np.ceil(0.5 * (np.linalg.norm(G[0]) + np.linalg.norm(G[1])) / px)) + 1
    o = np.arange(-half, half + 1)
    off = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1)  # (p, p, 2) integer (row, col)
    duv = px * off[..., ::-1].astype(float)
    cell = np.ones(off.shape[:2], bool)
    for v in (G[0], G[1], G[0] + G[1], G[0] - G[1]):
        for s in (1.0, -1.0):
            cell &= 2.0 * (duv @ (s * v)) <= v @ v + 1e-9
    if n == 0:
        return _empty(shape, cell, "the grid has no nodes", rule, need)

    z = _element_signal(image_2x, short)
    domain = np.asarray(image_2x.domain, bool)
    hole = (np.asarray(image_2x.hole, float) > 0.5) & domain
    g = float(np.percentile(np.abs(z[domain]), 99.0))
    if not g > 0:
        return _empty(shape, cell, "the descriptor image is constant", rule, need, n)

    # per node: patch of the element signal, hole channel and validity
    rc = image_2x.uv_to_pixel(uv)
    anchor = np.rint(rc).astype(np.int64)
    pix = anchor[:, None, None, :] + off[None]  # (n, p, p, 2) labelled pixels
    H, W = shape
    inside = (pix[..., 0] >= 0) & (pix[..., 0] < H) & (pix[..., 1] >= 0) & (pix[..., 1] < W)
    pr = np.clip(pix[..., 0], 0, H - 1)
    pc = np.clip(pix[..., 1], 0, W - 1)
    valid = inside & domain[pr, pc] & cell[None]
    P = _sample(z, rc[:, None, None, :] + off[None].astype(float))
    Hk = hole[pr, pc]
    # ownership: the pixel must be nearer to this node than to any other node
    tree = cKDTree(uv)
    cand = np.nonzero(valid)
    puv = image_2x.pixel_to_uv(pix[cand].astype(float))
    _, nearest = tree.query(puv)
    valid[cand] = nearest == cand[0]
    progress(0.3, "validation: consensus")

    seed = np.hypot(off[..., 0], off[..., 1]) <= max(1.5, 0.05 * short / px)
    structure = np.zeros((3, 3, 3), bool)
    structure[1] = ndimage.generate_binary_structure(2, 1)
    score_prior = np.nan_to_num(np.asarray(grid.score, float), nan=0.0)
    ref = score_prior >= np.median(score_prior) if len(score_prior) == n else np.ones(n, bool)
    validated = np.zeros(n, bool)
    for step in range(2):
        if step == 1:
            if validated.sum() < 3:
                break
            ref = validated
        Pv = np.where(valid[ref], P[ref], np.nan)
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN offsets outside every cell
            T = np.nanmedian(Pv, axis=0)
            Hc = np.nanmedian(np.where(valid[ref], Hk[ref].astype(float), np.nan), axis=0) >= 0.5
            mad = 1.4826 * np.nanmedian(np.abs(Pv - T[None]), axis=0)
        defined = cell & np.isfinite(T)
        T = np.where(defined, T, np.nan)
        mad = np.where(np.isfinite(mad), mad, 0.0)
        tol = tolerance * np.sqrt(mad**2 + (_FLOOR * g) ** 2)
        bg = float(np.nanmedian(T[defined])) if np.any(defined) else 0.0
        support = defined & ((np.abs(T - bg) > np.maximum(tol, _MIN_RELIEF * g)) | Hc)
        if support.sum() < 4:
            if step == 0:
                return _empty(shape, cell, "the consensus element is flat: the nodes share no element",
                              rule, need, n, template=T)
            break
        Tf = np.where(defined, T, bg)
        match = valid & (np.abs(P - Tf[None]) <= tol[None]) & (Hk == Hc[None])
        lab, _ = ndimage.label(match, structure=structure)
        ids = np.unique(lab[:, seed])
        ids = ids[ids > 0]
        region = np.isin(lab, ids)
        coverage = (region & support[None]).sum(axis=(1, 2)) / support.sum()
        score = _cell_correlation(np.where(valid, P, bg), Tf, defined)
        validated = (coverage >= min_coverage) & (score >= min_score)
        progress(0.4 + 0.3 * (step + 1), "validation: growth")

    n_passed = int(validated.sum())
    degree = _mean_degree(ij, validated)
    info = {"n_validated": n_passed, "n_nodes": n, "mean_degree": degree, "coverage": coverage,
            "support": support, "tolerance_map": np.where(cell, tol, np.nan), "rule": rule,
            "n_required": need}
    template = np.where(defined, T, np.nan)
    if n_passed < need or degree < _MIN_DEGREE:
        if n_passed < need:
            info["reason"] = f"only {n_passed} of {n} nodes validated; {need} needed"
        else:
            info["reason"] = (f"the validated nodes are scattered: they have {degree:.2f} validated "
                              f"lattice neighbours on average; {_MIN_DEGREE} needed")
        return Elements(label_image=np.zeros(shape, np.int32), validated=np.zeros(n, bool),
                        node_label=np.zeros(n, np.int32), score=score, template=template,
                        info=info, detected=False, reason=info["reason"])

    node_label = np.zeros(n, np.int32)
    node_label[validated] = np.arange(1, n_passed + 1, dtype=np.int32)
    label_image = np.zeros(shape, np.int32)
    keep = region & validated[:, None, None]
    k_idx = np.nonzero(keep)
    label_image[pix[k_idx][:, 0], pix[k_idx][:, 1]] = node_label[k_idx[0]]
    progress(1.0, "validation done")
    return Elements(label_image=label_image, validated=validated, node_label=node_label, score=score,
                    template=template, info=info, detected=True, reason="")


def _mean_degree(ij, mask):
    """Mean number of ``mask`` lattice neighbours (unit steps in i or j) of the ``mask`` nodes."""
    k = int(np.count_nonzero(mask))
    return 2.0 * len(_unit_edges(ij[mask])) / k if k else 0.0


def _cell_correlation(P, T, mask):
    """Normalised correlation of each node's patch with the template over ``mask``."""
    t = T[mask]
    p = P[:, mask]
    tc = t - t.mean()
    pc = p - p.mean(axis=1, keepdims=True)
    den = np.sqrt((tc**2).sum() * (pc**2).sum(axis=1))
    return np.where(den > 1e-12, (pc @ tc) / np.maximum(den, 1e-300), 0.0)


def _empty(shape, cell, reason, rule, need, n=0, template=None):
    if template is None:
        template = np.full(cell.shape, np.nan)
    info = {"n_validated": 0, "n_nodes": n, "coverage": np.zeros(n), "support": np.zeros(cell.shape, bool),
            "tolerance_map": np.full(cell.shape, np.nan), "rule": rule, "n_required": need, "reason": reason}
    return Elements(label_image=np.zeros(shape, np.int32), validated=np.zeros(n, bool),
                    node_label=np.zeros(n, np.int32), score=np.zeros(n),
                    template=np.where(cell, template, np.nan), info=info, detected=False, reason=reason)
