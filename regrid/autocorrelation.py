"""Grid generators from the autocorrelation of the accumulation image (paper section 3.2).

The accumulation image ``A`` has peaks at the displacements that map the
pattern onto itself, i.e. at the lattice vectors. Its autocorrelation
reinforces that structure (every pair of peaks adds to the lattice vector
between them). Peaks of the autocorrelation give candidate generators; the
candidate basis that explains the peak set best is kept (ties: the denser
grid), Lagrange-Gauss reduced and finally fitted by least squares to the
sub-pixel peaks of ``A`` at all lattice points in range. That whole-image
search is then run again per lattice hypothesis on the references that
support it (:mod:`regrid.regional`).
"""

from functools import partial

import numpy as np
import scipy.fft as sfft
from scipy import ndimage

from ._checks import check_bool, check_float, check_int, raise_parameter_error
from ._progress import as_progress
from .lattice import lattice_points, reduce_basis
from .regional import regional_search
from .repeats import MIN_SUPPORTERS, subpixel_peak
from .result import Accumulation, GridGenerators

__all__ = ["find_generators", "reduce_basis", "polar_resample"]


def polar_resample(R, *, n_radii=None, n_angles=180):
    """Sample a centred image on a (radius, angle) grid, angles in ``[0, pi)``.

    Parameters
    ----------
    R : (S, S) float ndarray
        Image with its origin at the centre pixel.
    n_radii : int, default=None
        Radii ``0 .. S // 2`` in ``n_radii`` steps; None gives one per pixel.
    n_angles : int, default=180
        Angles ``k pi / n_angles`` (the autocorrelation is symmetric).

    Returns
    -------
    (n_radii, n_angles) float64 ndarray
        Bilinear samples; angle measured from the +col axis towards +row.
    """
    S = R.shape[0]
    c = S // 2
    n_radii = c + 1 if n_radii is None else n_radii
    r = np.linspace(0, c, n_radii)[:, None]
    t = (np.arange(n_angles) * np.pi / n_angles)[None, :]
    rows = c + r * np.sin(t)
    cols = c + r * np.cos(t)
    return ndimage.map_coordinates(R, [rows, cols], order=1, mode="nearest")


def _log_excess(acc):
    """``log A - median(log A)`` over displacements with pairs, 0 elsewhere; and that mask."""
    A = np.asarray(acc.image, dtype=float)
    valid = A > 0 if acc.pairs is None else (np.asarray(acc.pairs) > 0) & (A > 0)
    L = np.zeros_like(A)
    if valid.sum() < 9:
        return L, valid, 0.0, 1.0
    L[valid] = np.log(A[valid])
    med = float(np.median(L[valid]))
    mad = float(np.median(np.abs(L[valid] - med))) * 1.4826
    L[valid] -= med
    return L, valid, med, max(mad, 1e-9)


def _autocorrelation(B, valid):
    """Mean-removed, overlap-normalised autocorrelation (S, S), centre = zero shift."""
    S = B.shape[0]
    m = valid.astype(float)
    X = np.where(valid, B - B[valid].mean(), 0.0)
    n = sfft.next_fast_len(2 * S, real=True)
    FX = sfft.rfft2(X, s=(n, n))
    FM = sfft.rfft2(m, s=(n, n))
    num = sfft.irfft2(FX * np.conj(FX), s=(n, n))
    cnt = sfft.irfft2(FM * np.conj(FM), s=(n, n))
    c = S // 2
    idx = (np.arange(-c, c + 1)) % n
    num = num[np.ix_(idx, idx)]
    cnt = cnt[np.ix_(idx, idx)]
    R = np.where(cnt > 0.25 * cnt[c, c], num / np.maximum(cnt, 1e-9), 0.0)
    if R[c, c] > 0:
        R = R / R[c, c]
    return R


def _ray_min(R, u, c):
    """Minimum of R along the segment from the centre to displacement u."""
    n = int(np.ceil(np.hypot(*u))) * 2 + 2
    t = np.linspace(0.15, 0.85, n)
    pts = c + t[:, None] * np.asarray(u)[None, :]
    return float(ndimage.map_coordinates(R, pts.T, order=1).min())


def _autocorr_peaks(R, *, min_length, max_length, min_height):
    """Half-plane peaks of the autocorrelation: (k, 2) (row, col) offsets and heights."""
    S = R.shape[0]
    c = S // 2
    loc = (R >= ndimage.maximum_filter(R, size=5, mode="constant", cval=-np.inf)) & (R >= min_height)
    rr, cc = np.nonzero(loc)
    dr, dc = rr - c, cc - c
    d = np.hypot(dr, dc)
    half = (dr > 0) | ((dr == 0) & (dc > 0))
    keep = half & (d >= min_length) & (d <= max_length)
    rr, cc = rr[keep], cc[keep]
    peaks, heights = [], []
    for r, q in zip(rr, cc):
        rs, cs = subpixel_peak(R, r, q)
        u = np.array([rs - c, cs - c])
        h = float(R[r, q])
        # prominence along the ray: the peak must be separated from the centre lobe
        if h - _ray_min(R, u, c) < 0.5 * min_height:
            continue
        peaks.append(u)
        heights.append(h)
    if not peaks:
        return np.zeros((0, 2)), np.zeros(0)
    peaks = np.array(peaks)
    heights = np.array(heights)
    order = np.argsort(-heights)
    return peaks[order], heights[order]


def _score_basis(basis, peaks, heights, radius, tol_frac, defined=None):
    """(hit fraction of predicted points, explained fraction of peak height).

    `defined`: (S, S) bool or None; predicted points where it is False are
    not counted.
    """
    ij, P = lattice_points(basis, radius)
    if defined is not None and len(P):
        P = P[_defined(defined, P)]
    # symmetric peak set: use both +u and -u
    allp = np.r_[peaks, -peaks]
    allh = np.r_[heights, heights]
    tol = tol_frac * np.hypot(*basis[0])
    if len(P) == 0 or len(allp) == 0:
        return 0.0, 0.0
    d = np.hypot(*(P[:, None, :] - allp[None, :, :]).transpose(2, 0, 1))
    hit = (d.min(axis=1) <= tol).mean()
    expl = (allh * (d.min(axis=0) <= tol)).sum() / allh.sum()
    return float(hit), float(expl)



def find_generators(accumulation, *, image_shape=None, n_candidates=10, min_length=2.5, min_peaks=6,
                    min_prominence=3.0, min_confidence=0.3, clip_to_overlap=False, progress=None):
    """Two grid generators from the polar autocorrelation of the accumulation image.

    Parameters
    ----------
    accumulation : Accumulation
        Output of :func:`regrid.accumulation_image`.
    image_shape : (2,) int tuple, default=None
        Shape of the descriptor image the accumulation came from (for the
        regional search); None takes the extent of the reference patches.
    n_candidates : int, default=10
        Strongest autocorrelation peaks from which candidate bases are paired.
    min_length : float, default=2.5
        Shortest generator in pixels (Nyquist: shorter periods are not
        resolved by the image).
    min_peaks : int, default=6
        Least number of lattice points of ``A`` (besides ``w = 0``) that must
        show a prominent peak.
    min_prominence : float, default=3.0
        A lattice point counts as a peak when ``log A`` there exceeds the
        median of ``log A`` by this many robust standard deviations (MAD).
    min_confidence : float, default=0.3
        Detection threshold on the confidence. Measured on the 50K-vertex
        synthetic shapes (LMDS flattenings): lattices 0.71-1.0, with
        vertex noise of 0.7 x the bump height 0.83-0.85, with 1 % spikes
        0.77-0.80, partially patterned 0.71-0.76; random bumps and plain
        sheets 0.0 (they never reach the fit: 0-1 prominent points).
        Calibrated on the named shapes, seeds 0-2; held out:
        ``benchmarks/accuracy.py --split heldout`` (docs/heldout.md).
    clip_to_overlap : bool, default=False
        Count predicted lattice points (the hit fraction of Note 3 and the
        found fraction of Note 5) only at displacements the image can show:
        where the autocorrelation has its overlap, respectively where the
        accumulation image has pairs. An image narrower than half the
        accumulation's radius in one direction (a chart of a narrow tread
        band) otherwise counts the lattice points beyond its extent as
        misses. False counts every lattice point in range (the global path).
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    GridGenerators
        ``vectors`` rows ``t1, t2`` in uv units (a reduced basis, see
        :func:`reduce_basis`); ``autocorrelation`` the polar autocorrelation
        (radius in pixels x 180 angles over ``[0, pi)``); ``vectors_px``
        the basis in (row, col) pixels and ``bases`` the candidate bases.
        The regional search (:mod:`regrid.regional`) sets ``support``,
        ``supporters``, ``region``, ``full_support``, ``split``, ``local``
        and ``crowded`` (see :class:`regrid.result.GridGenerators`).
        ``info`` (diagnostics): ``n_peaks`` lattice peaks used in the fit,
        ``fit_rms_px`` their residual, ``hit_fraction``,
        ``explained_fraction``, ``found_fraction``, ``prominence`` (median
        robust z-score of the lattice peaks), ``autocorrelation_cartesian``,
        ``peaks_px``.

    Raises
    ------
    InvalidParameterError
        For out-of-range options or a non-Accumulation.

    Notes
    -----
    1. ``B = log A - median(log A)``: ``A`` is a sum of sharp kernels whose
       values span hundreds of orders of magnitude; its logarithm is a
       soft-min of patch distances in units of ``1 / (2 sigma^2)``.
    2. ``R`` = mean-removed autocorrelation of ``B``, normalised by the overlap
       count and by ``R(0)``, kept in polar form (paper: "represented in polar
       coordinates"). Peaks: local maxima of ``R`` in 5x5, height >= 0.05,
       length >= `min_length`, within ``S / 3``, and separated from the
       central lobe (``R`` dips between the centre and the peak).
    3. Every non-collinear pair among the `n_candidates` strongest peaks is
       reduced and scored by ``hit x explained``: the fraction of predicted
       lattice points (within the peak search radius) that carry a peak, times
       the fraction of peak height lying on the lattice (tolerance 0.2
       ``|t1|``). A superlattice (too dense) misses predicted points, a
       sublattice (too sparse) leaves peaks unexplained; among scores within
       5 % of the best the smallest cell area wins (paper: prefer shorter
       generators, a denser grid).
    4. The basis is fitted to the sub-pixel maxima of ``log A`` near every
       lattice point within ``A``'s range that is prominent (z >=
       `min_prominence`): integer indices by rounding, then linear least
       squares, twice. With tens of peaks the generator error is a small
       fraction of a pixel.
    5. Decision rule: detected iff a basis exists, at least `min_peaks`
       lattice points are prominent, and ``confidence >= min_confidence``,
       where ``confidence = found x explained x (1 - exp(-z / 4))`` with
       ``found`` the fraction of lattice points of ``A`` within half its
       radius that are prominent, ``explained`` as in 3 and ``z`` the median
       prominence of the fitted peaks. ``reason`` names the failed condition.
       Prominence is measured against the windowed maxima of ``B`` at the
       half-lattice points (a null with the same max-bias), so a denser
       false lattice fails ``found`` and a sparser one (whose half points are
       real peaks) fails the prominence.
    6. Regional search: each hypothesis (the best bases of 3, then those the
       references agree on) is searched again on the accumulation of the
       references that support it (:func:`reference_support`), within
       their region. A hypothesis that is not confident, and finally the
       winner, has its supporters grouped by their own fitted bases
       (:func:`split_supporters`): two neighbouring lattices of similar
       spacing support each other within a few cells, and each group is
       searched on its own.
    """
    caller = "find_generators"
    if not isinstance(accumulation, Accumulation):
        raise_parameter_error("accumulation", caller, "an Accumulation", type(accumulation).__name__)
    n_candidates = check_int(n_candidates, "n_candidates", caller, min=2)
    min_length = check_float(min_length, "min_length", caller, min=1.0)
    min_peaks = check_int(min_peaks, "min_peaks", caller, min=2)
    min_prominence = check_float(min_prominence, "min_prominence", caller, min=0.0)
    min_confidence = check_float(min_confidence, "min_confidence", caller, min=0.0, max=1.0)
    clip_to_overlap = check_bool(clip_to_overlap, "clip_to_overlap", caller)
    progress = as_progress(progress)
    options = dict(n_candidates=n_candidates, min_length=min_length, min_peaks=min_peaks,
                   min_prominence=min_prominence, min_confidence=min_confidence, clip_to_overlap=clip_to_overlap)
    progress(0.05, "autocorrelation")
    best = _search(accumulation, **options)
    sim = accumulation.similarity
    if sim is None or len(sim) < MIN_SUPPORTERS:
        progress(1.0, "generators done")
        return best
    progress(0.5, "regional search")
    best = regional_search(accumulation, best, image_shape, partial(_search, **options), min_length=min_length)
    progress(1.0, "generators done")
    return best


def _search(accumulation, *, n_candidates, min_length, min_peaks, min_prominence, min_confidence,
            clip_to_overlap=False):
    """One generator search on an accumulation image (Notes 1-5 of :func:`find_generators`)."""
    ps = float(accumulation.pixel_size)
    S = accumulation.image.shape[0]
    nan = np.full((2, 2), np.nan)

    def fail(reason, conf=0.0, polar=None, info=None, **fitted):
        return GridGenerators(vectors=nan.copy(), confidence=float(conf), detected=False, reason=reason,
                              autocorrelation=polar, info=info or {}, **fitted)

    B, valid, _, mad = _log_excess(accumulation)
    if valid.sum() < 9 or not np.any(B[valid] != 0):
        return fail("the accumulation image is empty or constant")
    R = _autocorrelation(B, valid)
    polar = polar_resample(R)
    info = {"autocorrelation_cartesian": R}
    search = S / 3.0
    peaks, heights = _autocorr_peaks(R, min_length=min_length, max_length=search, min_height=0.05)
    info["peaks_px"] = peaks
    if len(peaks) < 2:
        return fail(f"fewer than two autocorrelation peaks ({len(peaks)}) beyond the central lobe",
                    polar=polar, info=info)
    # Candidate pool: peaks at least half as high as the highest, shortest
    # first (the paper prefers shorter generators).
    strong = heights >= 0.5 * heights.max()
    pool = peaks[strong]
    pool = pool[np.argsort(np.hypot(pool[:, 0], pool[:, 1]), kind="stable")]
    cand = pool[:n_candidates]
    best = None
    options = []
    for a in range(len(cand)):
        for b in range(a + 1, len(cand)):
            u, v = cand[a], cand[b]
            cross = abs(u[0] * v[1] - u[1] * v[0])
            if cross < np.sin(np.radians(15)) * np.hypot(*u) * np.hypot(*v):
                continue
            basis = reduce_basis([u, v])
            if np.hypot(*basis[0]) < min_length:
                continue
            hit, expl = _score_basis(basis, peaks, heights, search, 0.2,
                                     defined=R != 0 if clip_to_overlap else None)
            area = abs(basis[0, 0] * basis[1, 1] - basis[0, 1] * basis[1, 0])
            options.append((hit * expl, area, basis, hit, expl))
    if not options:
        return fail("the autocorrelation peaks are collinear", polar=polar, info=info)
    top = max(o[0] for o in options)
    close = [o for o in options if o[0] >= 0.95 * top]
    best = min(close, key=lambda o: o[1])
    basis, hit, expl = best[2], best[3], best[4]
    ranked = sorted(close, key=lambda o: o[1]) + sorted((o for o in options if o[0] < 0.95 * top),
                                                        key=lambda o: -o[0])
    info.update(hit_fraction=hit, explained_fraction=expl)
    fitted = dict(bases=tuple(o[2] for o in ranked))

    basis, n_fit, rms, z_med, found, found_near = _fit_to_accumulation(B, valid, basis, min_prominence,
                                                                       clip_to_overlap=clip_to_overlap)
    # canonical reduced basis in uv (u = col, v = row), then back to pixels
    vectors = reduce_basis(ps * basis[:, ::-1]) if n_fit >= 2 else ps * basis[:, ::-1]
    basis = vectors[:, ::-1] / ps
    info.update(n_peaks=n_fit, fit_rms_px=rms, prominence=z_med, found_fraction=found)
    conf = float(np.clip(found * expl * (1.0 - np.exp(-z_med / 4.0)), 0.0, 1.0)) if n_fit else 0.0
    fitted["vectors_px"] = basis
    if n_fit < min_peaks:
        return fail(f"only {n_fit} lattice points of the accumulation image are prominent peaks "
                    f"(need {min_peaks})", conf, polar, info, **fitted)
    along = [_between_ratio(B, valid, t) for t in basis]
    info["between_ratio"] = along
    if max(along) >= LINE_RATIO:
        k = int(np.argmax(along))
        return fail(f"the accumulation image is a ridge along generator {k + 1} ({ps * np.hypot(*basis[k]):.4g} "
                    f"long): from 0.3 to 0.7 of the way out to its peak it stays at {along[k]:.2f} of the peak's "
                    f"height or above (a continuous strip, not a period: a period dips under {LINE_RATIO:.2f})",
                    conf, polar, info, **fitted)
    if conf < min_confidence:
        near = float(np.clip(found_near * expl * (1.0 - np.exp(-z_med / 4.0)), 0.0, 1.0))
        info["found_near_fraction"] = found_near
        if near >= min_confidence and found_near >= NEAR_FOUND:
            return GridGenerators(vectors=vectors, confidence=near, detected=True, reason="",
                                  autocorrelation=polar, info=info, near_regular=True, **fitted)
        return fail(f"confidence {conf:.2f} below {min_confidence:.2f} (found {found:.2f}, "
                    f"explained {expl:.2f}, prominence {z_med:.1f})", conf, polar, info, **fitted)
    return GridGenerators(vectors=vectors, confidence=conf, detected=True, reason="",
                          autocorrelation=polar, info=info, **fitted)


#: A generator is no period when the accumulation all the way from 0.3 to 0.7 of the way out to its peak
#: stands at least this share of the peak's height: the descriptor is then constant along it (a rounded
#: edge or a groove running around a band), a ridge in the accumulation image on which noise makes peaks
#: anywhere. Measured (docs/algorithm.md, section 6): 0.60 at most on real lattices, 1.00 on such a band.
LINE_RATIO = 0.8


def _between_ratio(B, valid, t):
    """The least of `B` over 0.3-0.7 of the way from the centre to `t` (pixels), over its 3x3 maximum at `t`.

    0 (not judged) where `t` lies outside the image; infinite where `B` has no positive peak at `t`.
    """
    c = B.shape[0] // 2
    Z = np.where(valid, B, 0.0)
    pts = c + np.linspace(0.3, 0.7, 9)[:, None] * np.asarray(t, float)[None]
    mid = float(np.min(ndimage.map_coordinates(Z, pts.T, order=1)))
    r, q = np.rint(c + np.asarray(t, float)).astype(int)
    if not (1 <= r < B.shape[0] - 1 and 1 <= q < B.shape[1] - 1):
        return 0.0
    peak = float(Z[r - 1:r + 2, q - 1:q + 2].max())
    return mid / peak if peak > 0 else np.inf  # no peak at `t` at all: no period either


def _window_max(z, zmax, P, c):
    """Windowed maxima of z at displacements P (k, 2): values, (row, col), local-max flags.

    ``zmax`` is ``maximum_filter(z, 2 win + 1)``; the location is searched
    only for points whose value is needed.
    """
    S = z.shape[0]
    rc = np.rint(c + np.asarray(P, float)).astype(int)
    inside = np.all((rc >= 1) & (rc <= S - 2), axis=1)
    vals = np.full(len(rc), -np.inf)
    vals[inside] = zmax[rc[inside, 0], rc[inside, 1]]
    return vals, rc, inside


def _locate(z, rc, win):
    """(row, col) of the maximum of z in the window at rc, and whether it is a 3x3 local max."""
    S = z.shape[0]
    a0, a1 = max(1, rc[0] - win), min(S - 1, rc[0] + win + 1)
    b0, b1 = max(1, rc[1] - win), min(S - 1, rc[1] + win + 1)
    sub = z[a0:a1, b0:b1]
    k = np.unravel_index(np.argmax(sub), sub.shape)
    r, q = a0 + k[0], b0 + k[1]
    return (r, q), bool(z[r, q] >= z[r - 1:r + 2, q - 1:q + 2].max())


def _defined(mask, P):
    """Whether the centred (S, S) `mask` is True at the displacements P (k, 2) (False outside it)."""
    c = mask.shape[0] // 2
    rc = np.rint(c + np.asarray(P, float)).astype(int)
    inside = np.all((rc >= 0) & (rc < mask.shape[0]), axis=1)
    out = np.zeros(len(rc), bool)
    out[inside] = mask[rc[inside, 0], rc[inside, 1]]
    return out


#: A lattice whose accumulation peaks smear beyond the first rings (its spacing and angle drift) is
#: near-regular when at least NEAR_FOUND of the lattice points within NEAR_PERIODS shortest generators of
#: the centre are prominent peaks. Set on a real scan (a 60-degree sector of the Threshold bead bowl's wall:
#: 1.0 within two periods, 0.75 within three); see tests/regrid/test_nearregular.py.
NEAR_PERIODS = 3.0
NEAR_FOUND = 0.7


def _fit_to_accumulation(B, valid, basis, min_prominence, *, clip_to_overlap=False):
    """Least-squares lattice fit to the prominent sub-pixel maxima of B near lattice points.

    With `clip_to_overlap`, the found fraction counts only the lattice points
    where the accumulation is defined (`valid`).

    Prominence of a lattice point: its windowed maximum of B compared with the
    windowed maxima at the half-lattice points (cell centres and edge
    midpoints, which carry no peak for the right lattice): ``z = (value -
    median_null) / (1.4826 MAD_null)``. Both use the same window, so the
    upward bias of taking a maximum cancels.
    """
    S = B.shape[0]
    c = S // 2
    radius = c - 2.0
    Z = np.where(valid, B, -np.inf)
    Zs = np.where(valid, B, np.min(B[valid]) - 1.0)
    n_fit, rms, z_med, found, found_near = 0, np.nan, 0.0, 0.0, 0.0
    for _ in range(2):
        ij, P = lattice_points(basis, radius)
        if len(P) == 0:
            break
        win = 1  # 3x3: the basis from the autocorrelation peaks is sub-pixel accurate
        zmax = ndimage.maximum_filter(Z, size=2 * win + 1, mode="constant", cval=-np.inf)
        half = np.array([[0.5, 0.5], [0.5, 0.0], [0.0, 0.5], [0.5, -0.5]])
        Q = ((ij[:, None, :] + half[None]).reshape(-1, 2)) @ basis
        Q = Q[np.hypot(Q[:, 0], Q[:, 1]) <= radius]
        null, _, _ = _window_max(Z, zmax, Q, c)
        null = null[np.isfinite(null)]
        if len(null) < 4:
            break
        med = float(np.median(null))
        spread = max(1.4826 * float(np.median(np.abs(null - med))), 1e-3 * (float(np.abs(B[valid]).max()) + 1e-12))
        vals, rc, inside = _window_max(Z, zmax, P, c)
        zval = (vals - med) / spread
        obs, idx, zs = [], [], []
        for k in np.flatnonzero(inside & np.isfinite(zval) & (zval >= min_prominence)):
            rq, is_max = _locate(Z, rc[k], win)
            if not is_max:
                continue
            rs, qs = subpixel_peak(Zs, *rq)
            obs.append([rs - c, qs - c])
            idx.append(ij[k])
            zs.append(zval[k])
        near = np.hypot(P[:, 0], P[:, 1]) <= 0.5 * radius
        if clip_to_overlap:
            near &= _defined(valid, P)
        n_near = max(int(near.sum()), 1)
        n_fit = len(obs)
        if n_fit < 2:
            found = found_near = 0.0
            break
        obs = np.array(obs)
        idx = np.array(idx, dtype=float)
        if np.linalg.matrix_rank(idx) < 2:
            break
        sol, *_ = np.linalg.lstsq(idx, obs, rcond=None)
        res = obs - idx @ sol
        rms = float(np.sqrt((res ** 2).sum(axis=1).mean()))
        z_med = float(np.median(zs))
        found_pts = {tuple(x) for x in idx.astype(int).tolist()}
        found = sum(tuple(x) in found_pts for x in ij[near].tolist()) / n_near
        dist = np.hypot(P[:, 0], P[:, 1])  # of the lattice points P of `basis`; `sol` is its refit
        # 5 % slack: the points exactly NEAR_PERIODS generators out are counted whatever the refit's rounding
        close = (dist > 0) & (dist <= NEAR_PERIODS * float(np.linalg.norm(sol, axis=1).min()) * 1.05)
        found_near = sum(tuple(x) in found_pts for x in ij[close].tolist()) / max(int(close.sum()), 1)
        basis = sol
    return basis, n_fit, rms, z_med, float(found), float(found_near)
