"""Centres of rotational repetition: where rings of the descriptor image repeat after a turn of 2 pi / n.

The descriptor image is resampled in polar coordinates ``(r, theta)`` about
a candidate centre: one ring per radius (one pixel apart),
:data:`N_ANGLES` samples per ring. A ring through ``n`` equal elements at
equal angles has its energy (the ring's samples less their mean) in the
angular harmonics ``n, 2n, 3n, ...``; any other ring spreads it. The score
of an order ``n`` at a centre is the share of the non-constant energy of
all its rings (rings wholly on the free surface only) that falls on the
multiples of ``n``, less the share a flat spectrum would put there
(:func:`order_scores`); of two orders one a multiple of the other, the
comb of the smaller also collects the larger's energy, so an order counts
only where its own harmonic holds at least a tenth of the strongest of
its multiples (a divisor of the true order has none).

A centre's harmonic falls off within about ``r / n`` of the true centre
(the arc spacing of the elements over 2 pi): :func:`find_centres` scores a
coarse grid of centres at most a fifth of the shortest arc spacing it
resolves apart, then refines the best few on finer grids.
"""

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

from .element_signal import normalized_blur
from .image_sampling import bilinear, local_maxima

__all__ = ["ORDERS", "N_ANGLES", "Centre", "find_centres", "order_scores", "PolarSampler", "ring_spectra"]

#: Orders of rotational repetition searched (elements per ring).
ORDERS = (5, 64)

#: Angular samples per ring (harmonics up to half of it).
N_ANGLES = 256

_COVER = 0.97  # least share of a ring's samples on the free surface
_MIN_WAVE = 2.0  # pixels (of the search): shortest arc wavelength 2 pi r / n an order is counted at
_MIN_RADIUS = 2.0  # pixels (of the search): innermost ring
_SHARE = 0.1  # an order's own harmonic against the strongest of its multiples
_COARSE = 2.0  # pixels (of the search) between coarse centres
_MAX_COARSE = 3000  # most coarse centres (the step grows on large images)
_N_REFINED = 4  # coarse centres refined
_BATCH = 64  # centres sampled at once
_HIGH_PASS = 4.0  # pixels (of the search): width of the local mean taken off the values


@dataclass(frozen=True)
class Centre:
    """A candidate centre of rotational repetition (:func:`find_centres`).

    rc : (2,) float, the centre in (row, col) pixels of the image searched.
    order : int, the best order there.
    score : float, its excess energy share (:func:`order_scores`).
    """

    rc: np.ndarray
    order: int
    score: float


class PolarSampler:
    """Bilinear ring samples of values `f` and weight `w` (one complex gather), zero beyond the image.

    :meth:`rings` gives the values (C, R, M) and the share of each ring on
    `w` (C, R) about centres (C, 2) in (row, col) pixels, ring sample ``m``
    at angle ``2 pi m / M`` in uv (``+col`` is ``+u``, ``+row`` is ``+v``).
    Centres on whole pixels share one set of offsets and weights.
    """

    def __init__(self, f, w, reach):
        self.pad = int(np.ceil(reach)) + 2
        self.re = np.pad(np.asarray(f, float), self.pad).ravel().astype(np.float32)
        self.im = np.pad(np.asarray(w, float), self.pad).ravel().astype(np.float32)
        self.width = np.shape(f)[1] + 2 * self.pad

    def rings(self, centres, radii, n_angles=N_ANGLES):
        theta = 2.0 * np.pi * np.arange(n_angles) / n_angles
        off = np.asarray(radii, float)[:, None, None] * np.stack([np.sin(theta), np.cos(theta)], axis=-1)
        centres = np.asarray(centres, float).reshape(-1, 2)
        whole = np.rint(centres)
        on_pixels = bool(np.all(whole == centres))
        base = whole.astype(np.int64) if on_pixels else np.zeros((len(centres), 2), np.int64)
        re, im = _ring_samples(self.re, self.im, self.width, self.pad, np.ascontiguousarray(off),
                               np.ascontiguousarray(centres), base, on_pixels)
        return re.astype(float), im.mean(axis=-1, dtype=float)


@numba.njit(cache=True, nogil=True)
def _ring_samples(re, im, width, pad, off, centres, base, on_pixels):
    """Bilinear samples (C, R, M), real and imaginary parts in float32, of the padded flat image about
    `centres` at the offsets `off` (R, M, 2): on whole pixels the offsets alone give the weights.

    One pass per sample in the arithmetic of the complex64 gather it
    replaces (float64 positions, float32 weights and sums, the corners
    added in the order (0, 0), (0, 1), (1, 0), (1, 1)): the same values.
    """
    C, R, M = centres.shape[0], off.shape[0], off.shape[1]
    out_re = np.empty((C, R, M), np.float32)
    out_im = np.empty((C, R, M), np.float32)
    one = np.float32(1.0)
    for c in range(C):
        shift = base[c, 0] * width + base[c, 1]
        for r in range(R):
            for m in range(M):
                p0 = off[r, m, 0]
                p1 = off[r, m, 1]
                if not on_pixels:
                    p0 = centres[c, 0] + p0
                    p1 = centres[c, 1] + p1
                l0 = np.floor(p0)
                l1 = np.floor(p1)
                a = np.float32(p0 - l0)
                b = np.float32(p1 - l1)
                i = (np.int64(l0) + pad) * width + np.int64(l1) + pad + shift
                w00 = (one - a) * (one - b)
                w01 = (one - a) * b
                w10 = a * (one - b)
                w11 = a * b
                out_re[c, r, m] = re[i] * w00 + re[i + 1] * w01 + re[i + width] * w10 + re[i + width + 1] * w11
                out_im[c, r, m] = im[i] * w00 + im[i + 1] * w01 + im[i + width] * w10 + im[i + width + 1] * w11
    return out_re, out_im


def ring_spectra(vals, cover, radii):
    """Power (C, R, M/2 + 1) of each ring's angular harmonics, 0 on rings off the surface or unresolved.

    A harmonic ``m`` is resolved on a ring of radius ``r`` when its arc
    wavelength ``2 pi r / m`` is at least :data:`_MIN_WAVE` pixels.
    """
    F = np.fft.rfft(vals - vals.mean(axis=-1, keepdims=True), axis=-1)
    P = F.real ** 2 + F.imag ** 2
    m = np.arange(P.shape[-1])
    resolved = m[None, :] <= 2.0 * np.pi * np.asarray(radii, float)[:, None] / _MIN_WAVE
    ok = (cover >= _COVER)[..., None] & resolved[None]
    P[..., 0] = 0.0
    return np.where(ok, P, 0.0)


def order_scores(P, orders=ORDERS):
    """Excess energy share (C, n_orders) of each order's harmonic comb, summed over the rings.

    For order ``n``: ``sum_k (S[k n] - 1 / K)`` over the multiples within
    the spectrum, where ``S[m]`` is harmonic ``m``'s share of the rings'
    energy and ``K`` the number of harmonics; ``-inf`` where the order's
    own harmonic holds less than :data:`_SHARE` of its strongest multiple.
    """
    total = P.sum(axis=(1, 2))
    S = P.sum(axis=1) / np.maximum(total, 1e-300)[:, None]  # (C, K)
    K = S.shape[1] - 1
    out = np.full((len(S), orders[1] - orders[0] + 1), -np.inf)
    for a, n in enumerate(range(orders[0], orders[1] + 1)):
        comb = S[:, n::n]
        if comb.shape[1] == 0:
            continue
        ok = comb[:, 0] >= _SHARE * comb.max(axis=1)
        out[ok, a] = (comb - 1.0 / K).sum(axis=1)[ok]
    out[total <= 0] = -np.inf
    return out


def _score(sampler, centres, reach, n_angles=N_ANGLES, ring_step=1.0):
    """Best order and its score at each centre (rings out to each centre's `reach` pixels).

    Centres are sampled in batches of similar reach, each out to its
    largest: rings beyond a centre's reach leave the free surface and count
    for nothing.
    """
    reach = np.broadcast_to(np.asarray(reach, float), (len(centres),))
    best = np.full(len(centres), -np.inf)
    order = np.zeros(len(centres), int)
    by_reach = np.argsort(reach, kind="stable")
    for s in range(0, len(centres), _BATCH):
        rows = by_reach[s:s + _BATCH]
        radii = np.arange(_MIN_RADIUS, max(float(reach[rows].max()), _MIN_RADIUS + 1.0), ring_step)
        vals, cover = sampler.rings(centres[rows], radii, n_angles)
        H = order_scores(ring_spectra(vals, cover, radii))
        a = np.argmax(H, axis=1)
        best[rows] = H[np.arange(len(rows)), a]
        order[rows] = ORDERS[0] + a
    return best, order


def search_inputs(image, free):
    """The values and free-surface weight the centre search samples, at half the image's resolution, and
    the distance (in those pixels) of each pixel to the nearest pixel off the free surface.

    Pixel ``(R, C)`` of the half-resolution arrays is the mean of pixels
    ``(2R .. 2R + 1, 2C .. 2C + 1)``: its centre is ``(2R + 0.5, 2C + 0.5)``
    of the image; the values are less their local mean (a Gaussian of
    :data:`_HIGH_PASS` pixels over the surface).
    """
    w2 = (np.asarray(image.covered, bool) & np.asarray(free, bool)).astype(float)
    H, W = w2.shape
    H2, W2 = H + H % 2, W + W % 2
    pad = lambda a: np.pad(a, ((0, H2 - H), (0, W2 - W)))  # noqa: E731
    block = lambda a: pad(a).reshape(H2 // 2, 2, W2 // 2, 2).sum(axis=(1, 3))  # noqa: E731
    num, den = block(np.asarray(image.values, float) * w2), block(w2)
    w = (den >= 3).astype(float)
    f = np.where(w > 0, num / np.maximum(den, 1.0), 0.0)
    # less its local mean: a bent surface's descriptor changes slowly, and its rings' energy would
    # lie in the first harmonics and drown the elements'
    mean, _ = normalized_blur(f, w, _HIGH_PASS)
    f = np.where(w > 0, f - mean, 0.0)
    dist = ndimage.distance_transform_edt(np.pad(w > 0, 1))[1:-1, 1:-1]
    return f, w, dist


def find_centres(image, free, *, n_best=_N_REFINED):
    """Candidate centres of rotational repetition on the `free` pixels of `image`, best first.

    Parameters
    ----------
    image : DescriptorImage
        The (2x) descriptor image; the search runs at half its resolution
        (:func:`search_inputs`).
    free : (H, W) bool ndarray
        Pixels no other grid owns.
    n_best : int, default=4
        Coarse centres refined.

    Returns
    -------
    list of Centre
        At most `n_best`, by decreasing score, ``rc`` in pixels of `image`;
        empty when no ring of the surface can hold an order of :data:`ORDERS`.
    """
    f, w, dist = search_inputs(image, free)
    sampler = PolarSampler(f, w, float(dist.max()))
    # the smallest ring holding 5 elements resolvably: 2 pi r >= 5 _MIN_WAVE
    inside = dist > ORDERS[0] * _MIN_WAVE / (2.0 * np.pi) + _MIN_RADIUS
    if not inside.any():
        return []
    step = max(_COARSE, float(np.sqrt(inside.sum() / _MAX_COARSE)))
    H, W = inside.shape
    rr, cc = np.meshgrid(np.arange(0, H, step), np.arange(0, W, step), indexing="ij")
    grid = np.c_[rr.ravel(), cc.ravel()]
    at = lambda c: tuple(np.clip(np.rint(c).astype(int), 0, np.array([H, W]) - 1).T)  # noqa: E731
    keep = inside[at(grid)]
    coarse = np.full(rr.shape, -np.inf)
    coarse.ravel()[np.flatnonzero(keep)] = _score(sampler, grid[keep], dist[at(grid[keep])],
                                                   n_angles=N_ANGLES // 2, ring_step=2.0)[0]
    peaks = np.argwhere(local_maxima(coarse, size=3) & np.isfinite(coarse))
    peaks = peaks[np.argsort(-coarse[peaks[:, 0], peaks[:, 1]], kind="stable")][:n_best]
    o = np.arange(-2, 3)
    offsets = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).reshape(-1, 2).astype(float)
    out = []
    for p in peaks:
        c, best = grid[np.ravel_multi_index(tuple(p), rr.shape)], None
        for fine in (step / 2.0, step / 4.0, step / 8.0):
            cand = c + fine * offsets
            cand = cand[inside[at(cand)]]
            if not len(cand):
                break
            s, n = _score(sampler, cand, dist[at(cand)])
            k = int(np.argmax(s))
            c, best = cand[k], (float(s[k]), int(n[k]))
        if best is not None and np.isfinite(best[0]):
            out.append(Centre(rc=2.0 * c + 0.5, order=best[1], score=best[0]))
    return sorted(out, key=lambda x: -x.score)
