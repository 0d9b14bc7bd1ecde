"""Local refinement of a phased grid (paper section 3.3, "Refinement").

The generators from the autocorrelation are approximate, and the surface is
only near-isometric, so the nodes of the flattened grid follow a slightly
deformed lattice. :func:`refine_grid` re-locates every node by local
correlation with the consensus element on the twice-finer descriptor image,
fits the lattice to the located nodes (globally, then locally), and drops the
nodes and connections that do not correspond to a structural element.
"""

import warnings

import numpy as np
from scipy import fft, ndimage

from ._checks import _fail, check_float, check_int
from ._progress import as_progress
from .phase import (
    _check_grid,
    _check_image,
    _element_signal,
    _normalized_blur,
    _quadratic_peak,
    _sample,
    _spacing,
    _unit_edges,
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
    min_correlation=0.5,
    min_domain_fraction=0.5,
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
    min_correlation : float, default=0.5
        Nodes whose normalised correlation with the consensus element is
        below this are dropped, ``-1 <= min_correlation <= 1``.
    min_domain_fraction : float, default=0.5
        Nodes whose patch lies less than this fraction inside
        ``image_2x.domain`` are dropped, ``0 <= min_domain_fraction <= 1``.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    Grid
        The kept nodes (rows of the input grid in their order) with refined
        ``uv``; ``score`` their correlation with the consensus element,
        clipped to [0, 1]; ``edges`` unit steps between kept nodes whose
        length is within 30% of the refined generator; ``generators`` and
        ``origin`` from the robust affine fit ``uv = origin + ij @ generators``.
        ``info``: ``kept`` (k_in,) bool per input node, ``correlation``
        (k_in,) per input node, ``domain_fraction`` (k_in,),
        ``lattice_residual`` (RMS distance of kept nodes to the affine
        lattice, in units of the shortest generator, lower is better),
        ``patch_radius_px`` and ``search_radius_px``.

    Raises
    ------
    InvalidParameterError
        If `image_2x` or `grid` is of the wrong type or an option is out of range.

    Notes
    -----
    Section 3.3 ("Refinement") of Mitra, Bronstein & Bronstein (2010). The
    consensus element is the per-pixel median of the patches (half a spacing
    across) of the element signal around the nodes. The search is a
    normalised cross-correlation, evaluated for all nodes at once by FFT, with
    a parabolic sub-pixel peak. The affine lattice is first fitted on growing
    rings of nodes around the centre of the grid (so that an error of a few
    percent in the generators, which grows with the distance from the origin,
    never exceeds the search radius), with weights from the correlation and
    rejection of outliers; the per-node predictions of the final rounds come
    from a lattice fitted to each node's neighbours (Gaussian weights over
    about two cells, leaving the node out), which follows a smooth deformation.
    Correlation aligns nodes with each other only, so a common offset left by
    the phase is finally removed by shifting all nodes (within the search
    radius) to maximise the phase criterion of :func:`regrid.select_phase` at
    the reliable nodes.
    """
    caller = "refine_grid"
    _check_image(image_2x, "image_2x", caller)
    G, ij, uv0 = _check_grid(grid, "grid", caller)
    search_radius = check_float(search_radius, "search_radius", caller, min=0.0, max=0.5, min_exclusive=True)
    max_deviation = check_float(max_deviation, "max_deviation", caller, min=0.0, max=0.5)
    n_iterations = check_int(n_iterations, "n_iterations", caller, min=1, max=20)
    min_correlation = check_float(min_correlation, "min_correlation", caller, min=-1.0, max=1.0)
    min_domain_fraction = check_float(min_domain_fraction, "min_domain_fraction", caller, min=0.0, max=1.0)
    progress = as_progress(progress)
    progress(0.0, "refinement")

    n = len(ij)
    if n == 0:
        return Grid(generators=G, origin=np.asarray(grid.origin, float), ij=ij, uv=uv0, score=np.zeros(0),
                    edges=np.zeros((0, 2), np.int64), confidence=float(grid.confidence),
                    info={"kept": np.zeros(0, bool), "correlation": np.zeros(0),
                          "domain_fraction": np.zeros(0), "lattice_residual": float("nan")})

    px = float(image_2x.pixel_size)
    short, _ = _spacing(G)
    z = _element_signal(image_2x, short)
    domain = np.asarray(image_2x.domain, float)
    R = max(int(np.ceil(0.5 * short / px)), 2)
    r = max(int(np.ceil(search_radius * short / px)), 1)
    matcher = _Matcher(image_2x, z, domain, R, r)
    frac = matcher.domain_fraction(uv0)
    usable = frac >= min_domain_fraction
    if not np.any(usable):
        usable = frac >= frac.max()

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
        q, c, border = matcher.search(pred[sel], T)
        w = np.clip(c, 0.0, None) * (~border)
        A = _robust_affine(ij[sel], q, w, r * px)
        idx = np.nonzero(sel)[0]
        pos[idx] = q
        trusted[idx] = (c >= min_correlation) & ~border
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
        q, c, border = matcher.search(pos, T)
        w = np.clip(c, 0.0, None) * (~border) * usable
        pred = _local_affine(ij, q, w, A)
        d = q - pred
        far = np.linalg.norm(d, axis=1) > dev_max
        pos = np.where(far[:, None], pred, q)
        good = usable & (c >= min_correlation) & ~far
        A = _robust_affine(ij[usable], q[usable], w[usable] * (~far[usable]), r * px)
        progress(0.5 + 0.45 * (it + 1) / n_iterations, "refinement: local lattice")

    # re-centre: the correlation aligns the nodes with each other, not with the
    # elements, so a common offset left by the phase (with approximate
    # generators) survives it; shift all nodes by the common offset that
    # maximises the phase criterion (local variation) at the reliable nodes.
    pos = pos + _common_offset(image_2x, z, pos[good] if good.sum() >= 3 else pos[usable], short, r)

    # correlation at the final positions (nodes put back at the prediction included)
    T = matcher.consensus(pos[good] if good.sum() >= 3 else pos[usable])
    corr = matcher.correlation_at(pos, T)
    frac = matcher.domain_fraction(pos)
    kept = (corr >= min_correlation) & (frac >= min_domain_fraction)

    G_new = np.asarray(A[1:], float)
    origin = np.asarray(A[0], float)
    ij_k, uv_k = ij[kept], pos[kept]
    E = _unit_edges(ij_k)
    if len(E):
        step = ij_k[E[:, 1]] - ij_k[E[:, 0]]
        expected = np.linalg.norm(step @ G_new, axis=1)
        length = np.linalg.norm(uv_k[E[:, 1]] - uv_k[E[:, 0]], axis=1)
        E = E[np.abs(length / expected - 1.0) <= 0.3]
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
        info={
            "kept": kept,
            "correlation": corr,
            "domain_fraction": frac,
            "lattice_residual": residual,
            "patch_radius_px": R,
            "search_radius_px": r,
        },
    )


def _common_offset(image, z, uv, short, r):
    """uv offset within ``r`` pixels maximising the summed local variation at ``uv + offset``."""
    px = float(image.pixel_size)
    domain = np.asarray(image.domain, bool)
    window = max(0.15 * short / px, 0.75)
    variation, _ = _normalized_blur(np.abs(z), domain, window)
    coeffs = ndimage.spline_filter(np.where(domain, variation, 0.0), order=3, mode="constant")
    o = np.arange(-r, r + 0.5, 0.5)
    dr, dc = np.meshgrid(o, o, indexing="ij")
    rc = image.uv_to_pixel(uv)
    pts = rc[None, None] + np.stack([dr, dc], -1)[:, :, None, :]
    vals = ndimage.map_coordinates(coeffs, pts.reshape(-1, 2).T, order=3, mode="constant", prefilter=False)
    f = vals.reshape(pts.shape[:-1]).sum(axis=-1)
    i, j = np.unravel_index(np.argmax(f), f.shape)
    if 0 < i < len(o) - 1 and 0 < j < len(o) - 1:
        fi, fj = _quadratic_peak(f[i - 1:i + 2, j - 1:j + 2])
    else:
        fi = fj = 0.0
    return px * np.array([o[j] + 0.5 * fj, o[i] + 0.5 * fi])


class _Matcher:
    """Patch extraction and batched normalised cross-correlation on one image."""

    def __init__(self, image, z, domain, R, r):
        self.image = image
        self.z = z
        self.domain = domain
        self.R = R
        self.r = r
        o = np.arange(-R, R + 1)
        self.off = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).astype(float)  # (p, p, 2)
        o = np.arange(-(R + r), R + r + 1)
        self.off_big = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).astype(float)

    def _patches(self, img, uv, off):
        rc = self.image.uv_to_pixel(uv)
        return _sample(img, rc[:, None, None, :] + off[None])

    def domain_fraction(self, uv):
        return self._patches(self.domain, uv, self.off).mean(axis=(1, 2))

    def consensus(self, uv):
        P = self._patches(self.z, uv, self.off)
        D = self._patches(self.domain, uv, self.off) >= 0.5
        P = np.where(D, P, np.nan)
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore", RuntimeWarning)  # offsets outside every node's domain
            T = np.nanmedian(P, axis=0) if len(P) else np.zeros(self.off.shape[:2])
        return np.where(np.isfinite(T), T, 0.0)

    def search(self, uv, T):
        """Best displacement of each node within the search window: (uv', ncc, on_border)."""
        S = self._patches(self.z, uv, self.off_big)  # (k, b, b)
        ncc = _ncc_batch(S, T)  # (k, 2r+1, 2r+1)
        k, m, _ = ncc.shape
        flat = ncc.reshape(k, -1)
        best = np.argmax(flat, axis=1)
        br, bc = np.unravel_index(best, (m, m))
        peak = flat[np.arange(k), best]
        border = (br == 0) | (bc == 0) | (br == m - 1) | (bc == m - 1)
        i = np.arange(k)
        brc, bcc = np.clip(br, 1, m - 2), np.clip(bc, 1, m - 2)
        dr = _parabolic_batch(ncc[i, brc - 1, bc], peak, ncc[i, brc + 1, bc]) * ((br > 0) & (br < m - 1))
        dc = _parabolic_batch(ncc[i, br, bcc - 1], peak, ncc[i, br, bcc + 1]) * ((bc > 0) & (bc < m - 1))
        shift_rc = np.stack([br + dr - self.r, bc + dc - self.r], axis=1)
        px = float(self.image.pixel_size)
        return uv + px * shift_rc[:, ::-1], peak, border

    def correlation_at(self, uv, T):
        P = self._patches(self.z, uv, self.off)
        Tc = T - T.mean()
        Pc = P - P.mean(axis=(1, 2), keepdims=True)
        den = np.sqrt((Tc**2).sum() * (Pc**2).sum(axis=(1, 2)))
        num = (Pc * Tc).sum(axis=(1, 2))
        return np.where(den > 1e-12, num / np.maximum(den, 1e-300), 0.0)


def _parabolic_batch(fm, f0, fp):
    """Vectorised :func:`regrid.phase._parabolic`: vertex offsets in [-0.5, 0.5]."""
    den = fm - 2.0 * f0 + fp
    ok = den < 0
    return np.where(ok, np.clip(0.5 * (fm - fp) / np.where(ok, den, -1.0), -0.5, 0.5), 0.0)


def _valid_convolve(S, K):
    """'valid' 2-D convolution of each S[k] (b, b) with K (p, p): (k, b-p+1, b-p+1).

    The circular convolution of size b equals the linear one on the valid
    part, so one FFT of the patch size suffices.
    """
    b, p = S.shape[1], K.shape[0]
    out = fft.irfft2(fft.rfft2(S, axes=(1, 2)) * fft.rfft2(K, s=(b, b))[None], s=(b, b), axes=(1, 2))
    return out[:, p - 1:, p - 1:]


def _ncc_batch(S, T):
    """Normalised cross-correlation of template T over each search patch S[k] ('valid' part)."""
    Tc = T - T.mean()
    tn = np.sqrt((Tc**2).sum())
    npx = T.size
    num = _valid_convolve(S, Tc[::-1, ::-1])
    s1 = _valid_convolve(S, np.ones(T.shape))
    s2 = _valid_convolve(S * S, np.ones(T.shape))
    var = np.maximum(s2 - s1 * s1 / npx, 0.0)
    den = tn * np.sqrt(var)
    scale = max(tn * np.sqrt(npx) * max(np.abs(S).max(), 1e-12), 1e-300)
    ok = den > 1e-6 * scale
    return np.where(ok, num / np.where(ok, den, 1.0), 0.0)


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
