"""Local refinement of a phased grid (paper section 3.3, "Refinement").

The generators from the autocorrelation are approximate, and the surface is
only near-isometric, so the nodes of the flattened grid follow a slightly
deformed lattice. :func:`refine_grid` re-locates every node by local
correlation with the consensus element on the twice-finer descriptor image,
fits the lattice to the located nodes (globally, then locally), and drops the
nodes and connections that do not correspond to a structural element.
"""


import numpy as np
from scipy.spatial import cKDTree

from ._checks import check_float, check_int
from ._progress import as_progress
from .element_signal import element_evidence, element_signal
from .grid_checks import check_descriptor_image, check_grid
from .grid_geometry import lattice_spacing, node_generators, unit_edges
from .lattice_tracking import apply_affine, box_sum, fit_affine, local_affine, robust_affine, track_lattice
from .node_matching import NodeMatcher, common_offset
from .result import Grid

__all__ = ["refine_grid"]


def refine_grid(
    image_2x,
    grid,
    *,
    search_radius=0.25,
    max_deviation=0.15,
    n_iterations=3,
    min_correlation=0.2,
    null_quantile=0.9,
    min_domain_fraction=0.5,
    track=True,
    reliable=False,
    progress=None,
):
    """Re-fit the grid nodes by local correlation with the consensus element.

    Parameters
    ----------
    image_2x : DescriptorImage
        Descriptor image over the same uv domain as the one the grid was
        phased on, at twice its resolution (paper: maximum dimension 256).
    grid : Grid
        Phased grid (:func:`regrid.select_phase`).
    search_radius : float, default=0.25
        How far a node may move in one correlation search, as a fraction of
        the shortest generator length, ``0 < search_radius <= 0.5``.
    max_deviation : float, default=0.15
        Largest distance of a node from the position predicted by the lattice
        fitted to its neighbours, as a fraction of the shortest generator
        length, ``0 <= max_deviation <= 0.5``; a node found farther away is
        put back at the prediction.
    n_iterations : int, default=3
        Rounds of (consensus element, local search, local lattice fit) after
        the global fit, ``1 <= n_iterations <= 20``.
    min_correlation : float, default=0.2
        Absolute floor of the keep threshold on a node's normalised
        correlation with the consensus element, ``-1 <= min_correlation <= 1``.
    null_quantile : float, default=0.9
        The keep threshold is the larger of `min_correlation` and this
        quantile of the null correlations: the best correlation in a search
        window centred on the lattice Voronoi vertices (off the lattice), on
        the same correlation map, ``0 <= null_quantile <= 1``. Noise lowers
        every correlation, on and off the lattice, so the threshold follows it.
    min_domain_fraction : float, default=0.5
        Nodes whose patch is observed over less than this fraction are
        dropped, ``0 <= min_domain_fraction <= 1``; observed pixels are the
        covered ones and the holes smaller than a lattice cell (element
        features), not the pixels outside the domain nor larger holes
        (missing data).
    track : bool, default=True
        Follow the lattice node by node beyond the nodes the affine fits
        reach (see Notes): a near-regular pattern, whose spacing and angle
        drift smoothly, becomes one grid. False keeps the input's nodes only.
    reliable : bool, default=False
        The input's nodes are elements already located (a validated grid's):
        the affine stages are skipped and the tracking starts from them.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    Grid
        The kept nodes (rows of the input grid in their order, then the
        nodes added by tracking) with refined
        ``uv``; ``score`` their correlation with the consensus element,
        clipped to [0, 1]; ``edges`` unit steps between kept nodes whose
        length is within 30% of the refined generator; ``generators`` and
        ``origin`` from the robust affine fit ``uv = origin + ij @ generators``;
        ``lattice_residual`` the RMS distance of kept nodes to the affine
        lattice, in units of the shortest generator, lower is better.
        ``info``: ``kept`` (k_in,) bool per input node, ``tracked`` (k,)
        bool per output node (added by the tracking), ``correlation``
        (k_in,) per input node, ``domain_fraction`` (k_in,) observed fraction
        of each patch, ``threshold`` the keep threshold used,
        ``null_correlation`` the null sample it came from,
        ``patch_radius_px`` and ``search_radius_px``.

    Raises
    ------
    InvalidParameterError
        If `image_2x` or `grid` is of the wrong type or an option is out of range.

    Notes
    -----
    Section 3.3 ("Refinement") of Mitra, Bronstein & Bronstein (2010). The
    consensus element is the per-pixel median of the observed pixels of the
    patches (one spacing across) of the element signal around the reliable
    nodes; a median ignores single-pixel outliers (spikes). The search is a
    masked normalised cross-correlation (unobserved pixels left out) of the
    consensus with the whole image, by FFT once per consensus, read in each
    node's window, with a parabolic sub-pixel peak. Reliability is decided
    against a null distribution measured on the same map (see
    `null_quantile`), so it adapts to the noise level of the data. The affine lattice is first fitted on growing
    rings of nodes around the centre of the grid (so that an error of a few
    percent in the generators, which grows with the distance from the origin,
    never exceeds the search radius), with weights from the correlation and
    rejection of outliers; the per-node predictions of the final rounds come
    from a lattice fitted to each node's neighbours (Gaussian weights over
    about two cells, leaving the node out), which follows a smooth deformation.
    A near-regular pattern drifts by more than the search radius over a few
    cells, so the lattice is then *tracked* (deformed-lattice tracking, in
    the spirit of Hays, Leordeanu, Efros & Liu, ECCV 2006, and Park et al.,
    PAMI 2009): every lattice neighbour of the reliable nodes, within the
    input grid or beyond it, is predicted one step of the local generators
    from each of its reliable lattice neighbours, searched there, and
    becomes reliable when its correlation passes the same null threshold,
    it stays within `max_deviation` of the prediction and farther than half
    a spacing from every reliable node; the front advances until no node is
    added.
    The reliable nodes are then searched once more (as many rounds) on the
    element signal less its mean over the lattice cell rather than over a
    Gaussian window, which pushes the nodes of a grid's last row outwards
    (see :func:`regrid.element_signal.element_signal`); the lattice fit and
    the keep decisions stay those of the Gaussian signal.
    Correlation aligns nodes with each other only, so a common offset left by
    the phase is finally removed by shifting all nodes (within the search
    radius) to maximise the phase criterion of :func:`regrid.select_phase` at
    the reliable nodes.
    """
    caller = "refine_grid"
    check_descriptor_image(image_2x, "image_2x", caller)
    G, ij, uv0 = check_grid(grid, "grid", caller)
    search_radius = check_float(search_radius, "search_radius", caller, min=0.0, max=0.5, min_exclusive=True)
    max_deviation = check_float(max_deviation, "max_deviation", caller, min=0.0, max=0.5)
    n_iterations = check_int(n_iterations, "n_iterations", caller, min=1, max=20)
    min_correlation = check_float(min_correlation, "min_correlation", caller, min=-1.0, max=1.0)
    null_quantile = check_float(null_quantile, "null_quantile", caller, min=0.0, max=1.0)
    min_domain_fraction = check_float(min_domain_fraction, "min_domain_fraction", caller, min=0.0, max=1.0)
    progress = as_progress(progress)
    progress(0.0, "refinement")

    n = len(ij)
    if n == 0:
        return Grid(generators=G, origin=np.asarray(grid.origin, float), ij=ij, uv=uv0, score=np.zeros(0),
                    edges=np.zeros((0, 2), np.int64), confidence=float(grid.confidence),
                    info={"kept": np.zeros(0, bool), "correlation": np.zeros(0),
                          "domain_fraction": np.zeros(0)})

    px = float(image_2x.pixel_size)
    short, _ = lattice_spacing(G)
    z = element_signal(image_2x, short, G)
    observed, _ = element_evidence(image_2x, G)
    R = max(int(np.ceil(0.5 * short / px)), 2)
    r = max(int(np.ceil(search_radius * short / px)), 1)
    matcher = NodeMatcher(image_2x, z, observed, R, r)
    frac = matcher.domain_fraction(uv0)
    usable = frac >= min_domain_fraction
    if not np.any(usable):
        usable = frac >= frac.max()
    threshold = _KeepThreshold(matcher, G, min_correlation, null_quantile)
    dev_max = max_deviation * short

    if reliable:
        # the nodes are refined elements already (a validated grid): its own
        # consensus and lattice, and on to the tracking
        pos, good = uv0.copy(), usable.copy()
        C = matcher.ncc_map(matcher.consensus(pos[good] if good.sum() >= 3 else pos))
        thr, _ = threshold(C, pos[usable], node_generators(ij, uv0, G)[usable])
        A = fit_affine(ij, uv0, np.ones(n))
    else:
        A, pos, trusted = _global_lattice(matcher, threshold, grid, ij, uv0, usable, r * px, progress)
        A, pos, good, C, thr = _local_lattice(matcher, threshold, ij, A, pos, trusted, usable, dev_max, r * px,
                                              n_iterations, progress)

    # --- stage C: track the lattice node by node beyond the affine fit -------
    # a near-regular pattern drifts away from any one affine lattice; each
    # node next to the reliable ones is predicted from its reliable
    # neighbours alone and searched there, until no node is added
    n_before = len(ij)
    if track:
        # an input node is searched again only where the affine lattice put
        # it off the surface: one it searched on the surface keeps the affine
        # prediction (on a noisy lattice more accurate than a step from
        # noisy neighbours)
        retry = ~good & ~usable
        ij, pos, good, usable = track_lattice(matcher, C, thr, ij, pos, good, retry, short, dev_max, min_domain_fraction)
        if len(ij) > n_before and good.sum() >= 3:
            A = fit_affine(ij[good], pos[good], np.ones(int(good.sum())))
        progress(0.95, "refinement: tracking")

    # (the consensus and the common offset below are read at the input's
    # reliable nodes: tracked nodes at the surface's border see part of
    # their element and would shift every node)
    ref = _at_least_three(good & (np.arange(len(ij)) < n_before), _at_least_three(good, usable))
    cell = NodeMatcher(image_2x, element_signal(image_2x, short, G, local_mean="cell"), observed, R, r,
                       like=matcher)
    pos = _cell_search(cell, pos, good, ref, n_iterations)

    # re-centre: the correlation aligns the nodes with each other, not with the
    # elements, so a common offset left by the phase (with approximate
    # generators) survives it; shift all nodes by the common offset that
    # maximises the phase criterion (local variation) at the reliable nodes.
    pos = pos + common_offset(image_2x, z, observed, pos[ref], short, r)

    corr, frac, kept, thr, null = _final_keep(matcher, threshold, ij, pos, good, ref, min_domain_fraction)
    refined = _refined_grid(grid, A, ij, pos, corr, frac, kept, thr, null, short, R, r)
    progress(1.0, "refinement done")
    return refined


def _at_least_three(mask, fallback):
    """`mask` where it selects three nodes or more (enough for a consensus or a fit), else `fallback`."""
    return mask if mask.sum() >= 3 else fallback


class _KeepThreshold:
    """Keep threshold on a correlation map: above the null (off-lattice) correlations of the same map."""

    def __init__(self, matcher, G, min_correlation, null_quantile):
        self.matcher, self.G = matcher, G
        self.min_correlation, self.null_quantile = min_correlation, null_quantile

    def __call__(self, C, at, cells=None):
        """(threshold, null sample) of map `C` around the nodes `at` with lattice cells `cells` (default the grid's)."""
        null = self.matcher.null(at, C, self.G if cells is None else cells)
        if len(null) < 8:
            return max(self.min_correlation, 0.5), null
        return max(self.min_correlation, float(np.quantile(null, self.null_quantile))), null


def _global_lattice(matcher, threshold, grid, ij, uv0, usable, scale, progress):
    """Stage A: the global affine lattice fitted on growing rings of nodes.

    The rings grow around the node whose 5 x 5 neighbourhood has the highest
    summed phase score, i.e. inside the patterned part of the domain.
    Returns the affine fit ``A``, the searched positions and the trusted mask.
    """
    n = len(ij)
    prior = np.clip(np.nan_to_num(np.asarray(grid.score, float), nan=0.0), 0.0, None) * usable
    if len(prior) != n:
        prior = usable.astype(float)
    near = box_sum(ij, prior, 2)
    centre = ij[int(np.argmax(near))]
    ring = np.max(np.abs(ij - centre), axis=1)
    A = fit_affine(ij, uv0, np.ones(n))
    pos = uv0.copy()
    trusted = usable & (prior >= np.median(prior[usable]))
    radius = 2.0
    stage = 0
    while True:
        sel = _at_least_three(usable & (ring <= radius), usable)
        pred = apply_affine(A, ij)
        ref = sel & trusted
        T = matcher.consensus(pos[ref] if ref.sum() >= 3 else pred[sel])
        C = matcher.ncc_map(T)
        q, c, border = matcher.search(pred[sel], C)
        thr, _ = threshold(C, q)
        w = np.clip(c, 0.0, None) * (~border) * (c >= thr)
        A = robust_affine(ij[sel], q, w, scale)
        idx = np.nonzero(sel)[0]
        pos[idx] = q
        trusted[idx] = (c >= thr) & ~border
        stage += 1
        progress(0.5 * min(stage / 4.0, 1.0), "refinement: global lattice")
        if radius >= ring.max():
            break
        radius *= 2.0
    return A, pos, trusted


def _local_lattice(matcher, threshold, ij, A, pos, trusted, usable, dev_max, scale, n_iterations, progress):
    """Stage B: rounds of consensus, local search and local lattice fit.

    A node found farther than `dev_max` from the prediction of its
    neighbours' lattice is put back at the prediction. Returns the affine fit,
    the positions, the reliable mask, the last correlation map and its keep threshold.
    """
    pos = np.where(trusted[:, None], pos, apply_affine(A, ij))
    good = trusted.copy()
    for it in range(n_iterations):
        T = matcher.consensus(pos[_at_least_three(good, usable)])
        C = matcher.ncc_map(T)
        q, c, border = matcher.search(pos, C)
        thr, _ = threshold(C, q[usable])
        w = np.clip(c, 0.0, None) * (~border) * usable * (c >= thr)
        pred = local_affine(ij, q, w, A)
        d = q - pred
        far = np.linalg.norm(d, axis=1) > dev_max
        pos = np.where(far[:, None], pred, q)
        good = usable & (c >= thr) & ~far
        A = robust_affine(ij[usable], q[usable], w[usable] * (~far[usable]), scale)
        progress(0.5 + 0.45 * (it + 1) / n_iterations, "refinement: local lattice")
    return A, pos, good, C, thr


def _cell_search(cell, pos, good, ref, n_iterations):
    """The reliable nodes' last positions, searched on the element signal less its mean over the lattice cell.

    Unlike the Gaussian window, the cell mean does not push the nodes of a
    grid's last row outwards; the other nodes stay where they are.
    """
    for _ in range(n_iterations):
        q, _, border = cell.search(pos, cell.ncc_map(cell.consensus(pos[ref])))
        pos = np.where((good & ~border)[:, None], q, pos)
    return pos


def _final_keep(matcher, threshold, ij, pos, good, ref, min_domain_fraction):
    """Correlation at the final positions and the keep decision: above the null threshold and observed enough.

    Returns the correlation, the observed fraction, the kept mask, the
    threshold and its null sample.
    """
    # correlation at the final positions (nodes put back at the prediction included)
    T = matcher.consensus(pos[ref])
    C = matcher.ncc_map(T)
    corr = matcher.correlation_at(pos, C)
    frac = matcher.domain_fraction(pos)
    inside = frac >= min_domain_fraction
    # off-lattice points of each node's own cell: a tracked lattice turns
    # and stretches, and the input lattice's cells would fall on elements
    own = node_generators(ij[good], pos[good], threshold.G)
    near = cKDTree(pos[good]).query(pos)[1] if good.sum() >= 3 else np.zeros(len(pos), np.int64)
    thr, null = threshold(C, pos[inside], own[near][inside] if good.sum() >= 3 else threshold.G)
    kept = (corr >= thr) & inside
    return corr, frac, kept, thr, null


def _refined_grid(grid, A, ij, pos, corr, frac, kept, thr, null, short, R, r):
    """The output :class:`Grid`: kept nodes (the input's rows first, then the tracked ones) and their unit edges.

    An edge is kept where its length is within 30% of the refined generator step.
    """
    n_in = len(grid.ij)
    G_new = np.asarray(A[1:], float)
    origin = np.asarray(A[0], float)
    ij_k, uv_k = ij[kept], pos[kept]
    E = unit_edges(ij_k)
    if len(E):
        step = ij_k[E[:, 1]] - ij_k[E[:, 0]]
        expected = np.linalg.norm(step @ G_new, axis=1)
        length = np.linalg.norm(uv_k[E[:, 1]] - uv_k[E[:, 0]], axis=1)
        # a degenerate fit (kept nodes on one line) has zero-length steps
        ok = expected > 0
        E = E[ok & (np.abs(length / np.where(ok, expected, 1.0) - 1.0) <= 0.3)]
    res = np.linalg.norm(uv_k - apply_affine(A, ij_k), axis=1) if len(ij_k) else np.zeros(0)
    residual = float(np.sqrt(np.mean(res**2)) / short) if len(res) else float("nan")
    return Grid(
        generators=G_new,
        origin=origin,
        ij=ij_k,
        uv=uv_k,
        score=np.clip(corr[kept], 0.0, 1.0),
        edges=E.astype(np.int64),
        confidence=float(grid.confidence),
        lattice_residual=float(residual),
        info={
            "kept": kept[:n_in],
            "correlation": corr[:n_in],
            "domain_fraction": frac[:n_in],
            "tracked": np.arange(len(ij_k)) >= int(kept[:n_in].sum()),
            "threshold": thr,
            "null_correlation": null,
            "patch_radius_px": R,
            "search_radius_px": r,
        },
    )


