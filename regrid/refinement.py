"""Local refinement of a phased grid (paper section 3.3, "Refinement").

The generators from the autocorrelation are approximate, and the surface is
only near-isometric, so the nodes of the flattened grid follow a slightly
deformed lattice. :func:`refine_grid` re-locates every node by local
correlation with the consensus element on the twice-finer descriptor image,
fits the lattice to the located nodes (globally, then locally), and drops the
nodes and connections that do not correspond to a structural element.
"""


import numpy as np
from scipy import fft, ndimage
from scipy.spatial import cKDTree

from ._checks import check_float, check_int
from ._progress import as_progress
from .grid_geometry import (
    bilinear,
    check_grid,
    check_descriptor_image,
    deep_holes,
    element_signal,
    element_evidence,
    nanmedian0,
    normalized_blur,
    quadratic_peak,
    sample_image,
    lattice_spacing,
    local_generators,
    node_generators,
    unit_edges,
)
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
    (see :func:`regrid.grid_geometry.element_signal`); the lattice fit and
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
    matcher = _Matcher(image_2x, z, observed, R, r)
    frac = matcher.domain_fraction(uv0)
    usable = frac >= min_domain_fraction
    if not np.any(usable):
        usable = frac >= frac.max()

    def threshold(C, at, cells=G):
        """Keep threshold: above the null (off-lattice) correlations of the same map."""
        null = matcher.null(at, C, cells)
        if len(null) < 8:
            return max(min_correlation, 0.5), null
        return max(min_correlation, float(np.quantile(null, null_quantile))), null

    if reliable:
        # the nodes are refined elements already (a validated grid): its own
        # consensus and lattice, and on to the tracking
        pos, good = uv0.copy(), usable.copy()
        far = border = np.zeros(n, bool)
        C = matcher.ncc_map(matcher.consensus(pos[good] if good.sum() >= 3 else pos))
        thr, _ = threshold(C, pos[usable], node_generators(ij, uv0, G)[usable])
        A = _fit_affine(ij, uv0, np.ones(n))
        dev_max = max_deviation * short
    else:
        # --- stage A: global affine lattice on growing rings of nodes -------------
        # The rings grow around the node whose 5 x 5 neighbourhood has the highest
        # summed phase score, i.e. inside the patterned part of the domain.
        prior = np.clip(np.nan_to_num(np.asarray(grid.score, float), nan=0.0), 0.0, None) * usable
        if len(prior) != n:
            prior = usable.astype(float)
        near = _box_sum(ij, prior, 2)
        centre = ij[int(np.argmax(near))]
        ring = np.max(np.abs(ij - centre), axis=1)
        A = _fit_affine(ij, uv0, np.ones(n))
        pos = uv0.copy()
        trusted = usable & (prior >= np.median(prior[usable]))
        radius = 2.0
        stage = 0
        while True:
            sel = usable & (ring <= radius)
            if sel.sum() < 3:
                sel = usable
            pred = _apply_affine(A, ij)
            ref = sel & trusted
            T = matcher.consensus(pos[ref] if ref.sum() >= 3 else pred[sel])
            C = matcher.ncc_map(T)
            q, c, border = matcher.search(pred[sel], C)
            thr, _ = threshold(C, q)
            w = np.clip(c, 0.0, None) * (~border) * (c >= thr)
            A = _robust_affine(ij[sel], q, w, r * px)
            idx = np.nonzero(sel)[0]
            pos[idx] = q
            trusted[idx] = (c >= thr) & ~border
            stage += 1
            progress(0.5 * min(stage / 4.0, 1.0), "refinement: global lattice")
            if radius >= ring.max():
                break
            radius *= 2.0

        # --- stage B: consensus, local search, local lattice fit ------------------
        pos = np.where(trusted[:, None], pos, _apply_affine(A, ij))
        good = trusted.copy()
        dev_max = max_deviation * short
        for it in range(n_iterations):
            T = matcher.consensus(pos[good] if good.sum() >= 3 else pos[usable])
            C = matcher.ncc_map(T)
            q, c, border = matcher.search(pos, C)
            thr, _ = threshold(C, q[usable])
            w = np.clip(c, 0.0, None) * (~border) * usable * (c >= thr)
            pred = _local_affine(ij, q, w, A)
            d = q - pred
            far = np.linalg.norm(d, axis=1) > dev_max
            pos = np.where(far[:, None], pred, q)
            good = usable & (c >= thr) & ~far
            A = _robust_affine(ij[usable], q[usable], w[usable] * (~far[usable]), r * px)
            progress(0.5 + 0.45 * (it + 1) / n_iterations, "refinement: local lattice")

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
        ij, pos, good, usable = _track(matcher, C, thr, ij, pos, good, retry, short, dev_max, min_domain_fraction)
        if len(ij) > n_before and good.sum() >= 3:
            A = _fit_affine(ij[good], pos[good], np.ones(int(good.sum())))
        progress(0.95, "refinement: tracking")

    # the reliable nodes' last positions: searched once more on the element
    # signal less its mean over the lattice cell, which (unlike the Gaussian
    # window) does not push the nodes of a grid's last row outwards
    # (the consensus and the common offset below are read at the input's
    # reliable nodes: tracked nodes at the surface's border see part of
    # their element and would shift every node)
    ref = good & (np.arange(len(ij)) < n_before)
    ref = ref if ref.sum() >= 3 else (good if good.sum() >= 3 else usable)
    cell = _Matcher(image_2x, element_signal(image_2x, short, G, local_mean="cell"), observed, R, r)
    for _ in range(n_iterations):
        q, _, border = cell.search(pos, cell.ncc_map(cell.consensus(pos[ref])))
        pos = np.where((good & ~border)[:, None], q, pos)

    # re-centre: the correlation aligns the nodes with each other, not with the
    # elements, so a common offset left by the phase (with approximate
    # generators) survives it; shift all nodes by the common offset that
    # maximises the phase criterion (local variation) at the reliable nodes.
    pos = pos + _common_offset(image_2x, z, observed, pos[ref], short, r)

    # correlation at the final positions (nodes put back at the prediction included)
    T = matcher.consensus(pos[ref])
    C = matcher.ncc_map(T)
    corr = matcher.correlation_at(pos, C)
    frac = matcher.domain_fraction(pos)
    inside = frac >= min_domain_fraction
    # off-lattice points of each node's own cell: a tracked lattice turns
    # and stretches, and the input lattice's cells would fall on elements
    own = node_generators(ij[good], pos[good], G)
    near = cKDTree(pos[good]).query(pos)[1] if good.sum() >= 3 else np.zeros(len(pos), np.int64)
    thr, null = threshold(C, pos[inside], own[near][inside] if good.sum() >= 3 else G)
    kept = (corr >= thr) & inside

    # the input's rows first, then the nodes the tracking added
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
    res = np.linalg.norm(uv_k - _apply_affine(A, ij_k), axis=1) if len(ij_k) else np.zeros(0)
    residual = float(np.sqrt(np.mean(res**2)) / short) if len(res) else float("nan")
    progress(1.0, "refinement done")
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


def _common_offset(image, z, observed, uv, short, r):
    """uv offset within ``r`` pixels maximising the summed local variation at ``uv + offset``."""
    px = float(image.pixel_size)
    window = max(0.15 * short / px, 0.75)
    variation, _ = normalized_blur(np.abs(z), observed, window)
    coeffs = ndimage.spline_filter(np.where(observed, variation, 0.0), order=3, mode="constant")
    o = np.arange(-r, r + 0.5, 0.5)
    dr, dc = np.meshgrid(o, o, indexing="ij")
    rc = image.uv_to_pixel(uv)
    pts = rc[None, None] + np.stack([dr, dc], -1)[:, :, None, :]
    vals = ndimage.map_coordinates(coeffs, pts.reshape(-1, 2).T, order=3, mode="constant", prefilter=False)
    f = vals.reshape(pts.shape[:-1]).sum(axis=-1)
    i, j = np.unravel_index(np.argmax(f), f.shape)
    if 0 < i < len(o) - 1 and 0 < j < len(o) - 1:
        fi, fj = quadratic_peak(f[i - 1:i + 2, j - 1:j + 2])
    else:
        fi = fj = 0.0
    return px * np.array([o[j] + 0.5 * fj, o[i] + 0.5 * fi])


class _Matcher:
    """Masked normalised cross-correlation of a template over the whole image.

    The image's FFTs and the windowed sums of the image are computed once;
    each template then costs two forward and three inverse FFTs of the image
    size, and every node's search reads the correlation map in its window.
    Unobserved pixels (outside the domain, missing data) are left out of the
    correlation (masked NCC), so a node next to a missing part is compared
    on what remains of it.
    """

    def __init__(self, image, z, observed, R, r):
        self.image = image
        self.z = z
        self.m = observed.astype(float)
        self.R = R
        self.r = r
        H, W = z.shape
        self.shape = (H, W)
        self.N = (fft.next_fast_len(H + 2 * R + 1, real=True), fft.next_fast_len(W + 2 * R + 1, real=True))
        p = 2 * R + 1
        self.npx = p * p
        f = z * self.m
        # single precision FFTs: the correlations need ~1e-4, float32 gives ~1e-6
        self.Ff = fft.rfft2(f.astype(np.float32), s=self.N)
        self.Fm = fft.rfft2(self.m.astype(np.float32), s=self.N)
        box = lambda a: ndimage.uniform_filter(a, size=p, mode="constant") * self.npx  # noqa: E731
        self.box_m = box(self.m)
        self.box_f = box(f)
        self.box_f2 = box(f * z)
        o = np.arange(-R, R + 1)
        self.off = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).astype(float)  # (p, p, 2)
        o = np.arange(-r, r + 1)
        self.win = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1)  # (w, w, 2) int
        self.fraction = self.box_m / self.npx
        self._null_min = 0.25  # least observed fraction of a patch for a correlation

    def domain_fraction(self, uv):
        """Observed fraction of the patch around each node (bilinear)."""
        return sample_image(self.fraction, self.image.uv_to_pixel(uv))

    def consensus(self, uv, limit=256):
        """Per-offset median of the observed patch pixels over the nodes at ``uv``
        (at most `limit` of them, evenly spread over the list: a median over
        more hardly changes)."""
        uv = uv[:: max(1, int(np.ceil(len(uv) / limit)))]
        rc = self.image.uv_to_pixel(uv)[:, None, None, :] + self.off[None]
        P, D = bilinear((self.z, self.m), rc)
        D = D >= 0.5
        T = nanmedian0(np.where(D, P, np.nan))
        return np.where(np.isfinite(T), T, 0.0)

    def ncc_map(self, T):
        """(H, W) masked NCC of template ``T`` centred on each pixel; 0 where undefined."""
        H, W = self.shape
        R = self.R
        o = np.arange(-R, R + 1)
        K = np.zeros(self.N, np.float32)
        idx = np.ix_(o % self.N[0], o % self.N[1])
        K[idx] = T
        FK = np.conj(fft.rfft2(K))
        K[idx] = T * T
        FK2 = np.conj(fft.rfft2(K))
        back = lambda X: fft.irfft2(X, s=self.N)[:H, :W].astype(float)  # noqa: E731
        c_ft = back(self.Ff * FK)
        c_mt = back(self.Fm * FK)
        c_mt2 = back(self.Fm * FK2)
        bm = np.maximum(self.box_m, 1e-9)
        num = c_ft - self.box_f * c_mt / bm
        vf = np.maximum(self.box_f2 - self.box_f**2 / bm, 0.0)
        vt = np.maximum(c_mt2 - c_mt**2 / bm, 0.0)
        den = np.sqrt(vf * vt)
        scale = max(float(np.sum(T * T)), 1e-300)
        ok = (self.box_m >= self._null_min * self.npx) & (den > 1e-9 * scale)
        return np.where(ok, np.clip(num / np.where(ok, den, 1.0), -1.0, 1.0), 0.0)

    def search(self, uv, C):
        """Best position of each node in its search window of the map ``C``: (uv', ncc, on_border)."""
        H, W = self.shape
        rc = self.image.uv_to_pixel(uv)
        a = np.rint(rc).astype(np.int64)
        pix = a[:, None, None, :] + self.win[None]
        inside = (pix[..., 0] >= 0) & (pix[..., 0] < H) & (pix[..., 1] >= 0) & (pix[..., 1] < W)
        vals = np.where(inside, C[np.clip(pix[..., 0], 0, H - 1), np.clip(pix[..., 1], 0, W - 1)], -2.0)
        k, m, _ = vals.shape
        flat = vals.reshape(k, -1)
        best = np.argmax(flat, axis=1)
        br, bc = np.unravel_index(best, (m, m))
        peak = flat[np.arange(k), best]
        border = (br == 0) | (bc == 0) | (br == m - 1) | (bc == m - 1)
        i = np.arange(k)
        brc, bcc = np.clip(br, 1, m - 2), np.clip(bc, 1, m - 2)
        dr = _parabolic_batch(vals[i, brc - 1, bc], peak, vals[i, brc + 1, bc]) * ((br > 0) & (br < m - 1))
        dc = _parabolic_batch(vals[i, br, bcc - 1], peak, vals[i, br, bcc + 1]) * ((bc > 0) & (bc < m - 1))
        new_rc = a + np.stack([br + dr - self.r, bc + dc - self.r], axis=1)
        return self.image.pixel_to_uv(new_rc), np.maximum(peak, -1.0), border

    def correlation_at(self, uv, C):
        """The map ``C`` at ``uv`` (bilinear)."""
        return sample_image(C, self.image.uv_to_pixel(uv))

    def null(self, uv, C, G):
        """Null sample of the node correlations: the best correlation in a search
        window centred on each of the two lattice Voronoi vertices next to the
        nodes (the points farthest from the lattice), where the patch is
        mostly observed.
        """
        step = max(1, int(np.ceil(len(uv) / 128)))  # a null sample of <= 256 windows
        uv = uv[::step]
        G = np.asarray(G, float)
        holes = deep_holes(G)[:, None, :] if G.ndim == 2 else deep_holes(G[::step])  # (2, 1 or k, 2)
        mids = np.concatenate(list(uv[None] + holes))
        ok = self.domain_fraction(mids) >= 0.5
        if not np.any(ok):
            return np.zeros(0)
        _, c, _ = self.search(mids[ok], C)
        return c


def _parabolic_batch(fm, f0, fp):
    """Vectorised :func:`regrid.grid_geometry.parabolic_peak`: vertex offsets in [-0.5, 0.5]."""
    den = fm - 2.0 * f0 + fp
    ok = den < 0
    return np.where(ok, np.clip(0.5 * (fm - fp) / np.where(ok, den, -1.0), -0.5, 0.5), 0.0)


def _box_sum(ij, values, half):
    """Sum of ``values`` over the nodes within ``half`` lattice steps (Chebyshev) of each node."""
    lo = ij.min(axis=0)
    shape = ij.max(axis=0) - lo + 1
    acc = np.zeros(shape)
    np.add.at(acc, (ij[:, 0] - lo[0], ij[:, 1] - lo[1]), values)
    box = ndimage.uniform_filter(acc, size=2 * half + 1, mode="constant") * (2 * half + 1) ** 2
    return box[ij[:, 0] - lo[0], ij[:, 1] - lo[1]]


def _fit_affine(ij, uv, w):
    """Weighted least squares uv = a + ij @ B; returns (3, 2) rows a, B[0], B[1]."""
    X = np.column_stack([np.ones(len(ij)), ij.astype(float)])
    sw = np.sqrt(np.clip(w, 0.0, None))[:, None]
    sol, *_ = np.linalg.lstsq(X * sw, uv * sw, rcond=None)
    return sol


def _apply_affine(A, ij):
    return A[0] + ij.astype(float) @ A[1:]


def _robust_affine(ij, uv, w, scale):
    """Affine fit with the correlation weights and rejection of residuals > ``scale``."""
    w = np.asarray(w, float)
    if np.count_nonzero(w > 0) < 3 or np.linalg.matrix_rank(
            np.column_stack([np.ones(np.count_nonzero(w > 0)), ij[w > 0]])) < 3:
        w = np.ones(len(ij))
    A = _fit_affine(ij, uv, w)
    for _ in range(3):
        res = np.linalg.norm(uv - _apply_affine(A, ij), axis=1)
        cut = max(scale, 2.5 * 1.4826 * np.median(res[w > 0])) if np.any(w > 0) else scale
        wi = w * (res <= cut)
        if np.count_nonzero(wi > 0) < 3:
            break
        X = np.column_stack([np.ones(np.count_nonzero(wi > 0)), ij[wi > 0]])
        if np.linalg.matrix_rank(X) < 3:
            break
        A = _fit_affine(ij, uv, wi)
    return A


def _local_affine(ij, q, w, A, sigma=2.0, ridge=0.5):
    """Per-node prediction from an affine lattice fitted to its neighbours.

    Gaussian weights over ``sigma`` cells in ij times the reliability ``w``,
    the node itself left out; the linear part is pulled towards the global
    fit ``A`` with weight ``ridge`` so that a node with neighbours on one
    side only stays well determined.
    """
    ijf = ij.astype(float)
    out = np.empty((len(ij), 2))
    glob = _apply_affine(A, ij)
    reg = np.diag([1e-9, ridge, ridge])
    for s in range(0, len(ij), 256):  # chunks of nodes bound the (chunk, k, 3, 3) memory
        sl = slice(s, min(s + 256, len(ij)))
        rel = ijf[None, :, :] - ijf[sl, None, :]  # (c, l, 2), design centred on each node
        W = np.exp(-(rel**2).sum(-1) / (2 * sigma * sigma)) * w[None, :]
        W[np.arange(sl.stop - sl.start), np.arange(sl.start, sl.stop)] = 0.0  # leave the node out
        X = np.concatenate([np.ones(rel.shape[:2] + (1,)), rel], axis=-1)  # (c, l, 3)
        M = np.einsum("kl,kla,klb->kab", W, X, X) + reg[None]
        rhs = np.einsum("kl,kla,lc->kac", W, X, q)
        # prior: the global lattice (linear part with weight ridge, intercept negligibly)
        rhs[:, 1:, :] += ridge * A[1:][None]
        rhs[:, 0, :] += 1e-9 * glob[sl]
        out[sl] = np.linalg.solve(M, rhs)[:, 0, :]
    return out


def _track(matcher, C, thr, ij, pos, good, retry, short, dev_max, min_domain_fraction):
    """Grow the reliable nodes over their lattice neighbours; ``(ij, pos, good, usable)`` extended.

    Rows of the input come first, in their order; tracked nodes beyond the
    input's index set are appended; an input node that is not reliable is a
    candidate only where `retry` says so. A candidate is searched again whenever
    more of its lattice neighbours have become reliable since its last
    search (its prediction is then better determined). An input node that is
    not reliable keeps its position, a tracked one its first prediction.
    """
    ij = np.asarray(ij, np.int64)
    pos = np.asarray(pos, float).copy()
    good = np.asarray(good, bool).copy()
    if good.sum() < 3:
        return ij, pos, good, matcher.domain_fraction(pos) >= min_domain_fraction
    row = {tuple(x): k for k, x in enumerate(ij.tolist())}
    IJ, P, Gd = list(map(tuple, ij.tolist())), list(pos), list(good)
    # reliable neighbours at a candidate's last search (never again: 5)
    support_seen = [0 if r else 5 for r in np.asarray(retry, bool).tolist()]
    steps = ((1, 0), (-1, 0), (0, 1), (0, -1))
    front = {}
    for k in np.flatnonzero(good):
        for s in steps:
            key = (IJ[k][0] + s[0], IJ[k][1] + s[1])
            front[key] = front.get(key, 0) + 1
    while True:
        cand = [key for key, count in front.items()
                if not (key in row and Gd[row[key]]) and count > (support_seen[row[key]] if key in row else 0)]
        if not cand:
            break
        keys = np.array(cand, np.int64)
        ok_rows = np.flatnonzero(Gd)
        pred = _step_prediction(keys, np.array(IJ)[ok_rows], np.array(P)[ok_rows])
        frac = matcher.domain_fraction(pred)
        q, c, border = matcher.search(pred, C)
        far = np.linalg.norm(q - pred, axis=1) > dev_max
        d_near = _nearest_distance(np.array(P)[ok_rows], q)
        ok = (frac >= min_domain_fraction) & (c >= thr) & ~border & ~far & (d_near > 0.5 * short)
        # two candidates may find the same element: the better one is kept
        ok &= _first_of_close(q, np.where(ok, c, -np.inf), 0.5 * short)
        for t, key in enumerate(cand):
            r = row.get(key)
            if r is None:
                r = row[key] = len(IJ)
                IJ.append(key)
                P.append(q[t] if ok[t] else pred[t])
                Gd.append(False)
                support_seen.append(0)
            support_seen[r] = front[key]
            if ok[t]:
                P[r] = q[t]
                Gd[r] = True
                for s in steps:
                    nb = (key[0] + s[0], key[1] + s[1])
                    front[nb] = front.get(nb, 0) + 1
        if not np.any(ok):
            break
    IJ, P, Gd = np.array(IJ, np.int64), np.array(P, float), np.array(Gd, bool)
    return IJ, P, Gd, matcher.domain_fraction(P) >= min_domain_fraction


def _step_prediction(query, ij, uv):
    """Each query index predicted one lattice step from its neighbours among the nodes ``(ij, uv)``.

    Every node's local generators come from its 3 x 3 neighbourhood, or a
    wider one where those neighbours do not span the plane
    (:func:`regrid.grid_geometry.local_generators`); a query is the mean of
    ``uv_n + step @ B_n`` over its 4-neighbours n. One step of the local
    lattice follows a lattice whose spacing drifts: an affine fit over several cells, extrapolated to a
    front, is off by its curvature (a quarter of a cell was measured on a
    warped sheet at +-10 % strain).
    """
    ij = np.asarray(ij, np.int64)
    row = {tuple(x): k for k, x in enumerate(ij.tolist())}
    steps = ((1, 0), (-1, 0), (0, 1), (0, -1))
    pairs = [(t, row[(a - da, b - db)], da, db) for t, (a, b) in enumerate(np.asarray(query, np.int64).tolist())
             for da, db in steps if (a - da, b - db) in row]
    out = np.zeros((len(query), 2))
    count = np.zeros(len(query))
    if not pairs:
        return out
    t, k, da, db = (np.array(x) for x in zip(*pairs))
    used, inverse = np.unique(k, return_inverse=True)  # only the front's neighbours need generators
    B = local_generators(ij, uv, rows=used)[inverse]
    np.add.at(out, t, uv[k] + da[:, None] * B[:, 0] + db[:, None] * B[:, 1])
    np.add.at(count, t, 1.0)
    return out / np.maximum(count, 1)[:, None]


def _nearest_distance(points, query):
    if len(points) == 0:
        return np.full(len(query), np.inf)
    return cKDTree(points).query(query)[0]


def _first_of_close(q, score, radius):
    """Mask of the points of `q` that no better-scoring point lies within `radius` of."""
    keep = np.isfinite(score)
    if keep.sum() < 2:
        return keep
    idx = np.flatnonzero(keep)
    order = idx[np.argsort(-score[idx])]
    tree = cKDTree(q[order])
    out = np.zeros(len(q), bool)
    taken = np.zeros(len(order), bool)
    for a in range(len(order)):
        if taken[a]:
            continue
        out[order[a]] = True
        for b in tree.query_ball_point(q[order[a]], radius):
            if b > a:
                taken[b] = True
    return out
