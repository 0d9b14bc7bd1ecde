"""Sampling a descriptor image: patches around pixels, bilinear samples, sub-pixel peaks, medians of patches.

Shared by the grid stages (phase, refinement, validation, friezes).
"""

from dataclasses import dataclass

import numba
import numpy as np
from scipy import ndimage

__all__ = ["PatchPixels", "patch_pixels", "local_maxima", "local_maxima_at", "bilinear", "sample_image",
           "quadratic_peak", "parabolic_peak", "nanmedian_first_axis"]


# Not skimage.feature.peak_local_max: called as near as it allows
# (footprint, min_distance=1, exclude_border=False) it finds the same peaks on
# smooth, clipped and tied maps, but it drops the pixels at the map's minimum
# (a strict threshold), extends the map by "nearest" (not the -inf border the
# stages use under a disc footprint), and it is not faster on these maps:
# benchmarks/peaks.py prints both, time and agreement.
def local_maxima(image, *, size=None, footprint=None, mode="constant", cval=-np.inf):
    """Mask of the pixels equal to the largest value of their neighbourhood (every pixel of a plateau).

    Parameters
    ----------
    image : ndarray
        The map (any dimension; NaN is never a maximum).
    size, footprint
        The neighbourhood, as for :func:`scipy.ndimage.maximum_filter`.
    mode : str, default="constant"
        How the neighbourhood extends past the border, as for
        :func:`scipy.ndimage.maximum_filter`.
    cval : float, default=-inf
        The value past the border for ``mode="constant"``: -inf lets a
        border pixel be a maximum of the part of its neighbourhood inside.

    Returns
    -------
    bool ndarray of the shape of `image`

    Notes
    -----
    A 2-D `footprint` whose rows are each one run centred on its middle
    column (a disc) is taken row by row: the maximum over each run width
    along the rows, then over the rows' shifts, the same maxima as
    :func:`scipy.ndimage.maximum_filter` (a maximum does not depend on the
    order it is taken in) at a cost that grows with the footprint's radius,
    not its area. A map holding NaN, whose maximum does depend on that
    order, takes the filter itself.
    """
    widths = _centred_runs(footprint) if footprint is not None and mode == "constant" else None
    image = np.asarray(image)
    if (widths is not None and image.ndim == 2 and np.issubdtype(image.dtype, np.floating)
            and not np.isnan(image).any()):
        return image >= _maximum_by_rows(image, widths, cval)
    return image >= ndimage.maximum_filter(image, size=size, footprint=footprint, mode=mode, cval=cval)


def local_maxima_at(image, where, footprint):
    """``where & local_maxima(image, footprint=footprint)`` for a finite 2-D `image`, looked at `where` only.

    Parameters
    ----------
    image : (H, W) float ndarray
        The map, finite.
    where : (H, W) bool ndarray
        The pixels to test (a few of the map's: those above a level).
    footprint : (h, w) bool ndarray
        The neighbourhood, odd sides, centred; pixels past the border are
        left out (the -inf border of :func:`local_maxima`).

    Returns
    -------
    (H, W) bool ndarray
    """
    image = np.ascontiguousarray(image, dtype=float)
    rows, cols = np.nonzero(where)
    di, dj = np.nonzero(footprint)
    h, w = np.shape(footprint)
    out = np.zeros(image.shape, bool)
    out[rows, cols] = _no_greater_neighbour(image, rows, cols, di - h // 2, dj - w // 2)
    return out


@numba.njit(cache=True, nogil=True)
def _no_greater_neighbour(image, rows, cols, di, dj):
    """Per pixel (rows[k], cols[k]): no pixel at an offset (di, dj) inside the image is greater."""
    H, W = image.shape
    out = np.ones(len(rows), np.bool_)
    for k in range(len(rows)):
        v = image[rows[k], cols[k]]
        for t in range(len(di)):
            r = rows[k] + di[t]
            c = cols[k] + dj[t]
            if 0 <= r < H and 0 <= c < W and image[r, c] > v:
                out[k] = False
                break
    return out


def _centred_runs(footprint):
    """Per row of a 2-D odd-sided `footprint`, the half-width of its one run centred on the middle column;
    None unless every row is such a run (or empty: -1)."""
    fp = np.asarray(footprint, bool)
    if fp.ndim != 2 or fp.shape[0] % 2 == 0 or fp.shape[1] % 2 == 0:
        return None
    c = fp.shape[1] // 2
    widths = []
    for row in fp:
        on = np.flatnonzero(row)
        w = -1 if len(on) == 0 else c - int(on[0])
        if len(on) != max(2 * w + 1, 0) or (len(on) and on[-1] != c + w):
            return None
        widths.append(w)
    return widths if max(widths) >= 0 else None


def _maximum_by_rows(image, widths, cval):
    """``maximum_filter(image, footprint, mode="constant", cval=cval)`` for a footprint of centred row runs of
    half-widths `widths` (row ``k`` at row offset ``k - len(widths) // 2``), `image` without NaN."""
    H = image.shape[0]
    h = len(widths) // 2
    # run maxima along the rows, then padded by h rows of cval: output row r of footprint row k reads row r + k
    runs = {w: np.pad(ndimage.maximum_filter1d(image, 2 * w + 1, axis=1, mode="constant", cval=cval), ((h, h), (0, 0)),
                      constant_values=cval)
            for w in set(widths) if w >= 0}
    out = None
    for k, w in enumerate(widths):
        if w >= 0:
            out = runs[w][k: k + H].copy() if out is None else np.maximum(out, runs[w][k: k + H], out=out)
    return out


@dataclass(frozen=True)
class PatchPixels:
    """The pixels of patches around centres: ``pix`` (k, ..., 2) integer (row, col), possibly outside the image;
    ``rows`` and ``cols`` the same clamped to the image (safe indices); ``inside`` whether each pixel is in it."""

    pix: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    inside: np.ndarray


def patch_pixels(rc, offsets, shape):
    """The pixels ``round(rc) + offsets`` of a patch around each centre, for gathering from an image of `shape`.

    Parameters
    ----------
    rc : (k, 2) float ndarray
        Patch centres, fractional (row, col); each is rounded to its pixel.
    offsets : (..., 2) int ndarray
        The patch's pixel offsets (a square ``(p, p, 2)`` or a list ``(m, 2)``).
    shape : (int, int)
        ``(H, W)`` of the image.

    Returns
    -------
    PatchPixels
        ``image[out.rows, out.cols]`` gathers the patches, ``(k, ...)``;
        ``out.inside`` masks the pixels outside the image.
    """
    H, W = shape
    centre = np.rint(rc).astype(np.int64)
    pix = centre.reshape((len(centre),) + (1,) * (np.ndim(offsets) - 1) + (2,)) + offsets[None]
    inside = (pix[..., 0] >= 0) & (pix[..., 0] < H) & (pix[..., 1] >= 0) & (pix[..., 1] < W)
    return PatchPixels(pix=pix, rows=np.clip(pix[..., 0], 0, H - 1), cols=np.clip(pix[..., 1], 0, W - 1),
                       inside=inside)


def nanmedian_first_axis(P):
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
    weights (one pass over the points, faster than ``map_coordinates`` for many points).
    """
    rc = np.asarray(rc, float)
    flat = np.ascontiguousarray(rc.reshape(-1, 2))
    H, W = np.shape(images[0])
    return [_bilinear_kernel(np.ascontiguousarray(img, dtype=float).reshape(H, W), flat).reshape(rc.shape[:-1])
            for img in images]


@numba.njit(cache=True, nogil=True)
def _bilinear_kernel(img, rc):
    """Bilinear samples of ``img`` (H, W) at the rows (row, col) of ``rc`` (k, 2); a corner outside weighs 0.

    The four corners are added in the order (0, 0), (0, 1), (1, 0), (1, 1),
    an outside corner as ``0 * img[0, 0]``.
    """
    H, W = img.shape
    out = np.zeros(rc.shape[0])
    for k in range(rc.shape[0]):
        fr0 = np.floor(rc[k, 0])
        fc0 = np.floor(rc[k, 1])
        fr = rc[k, 0] - fr0
        fc = rc[k, 1] - fc0
        near = -1.0 <= fr0 <= H and -1.0 <= fc0 <= W  # else (NaN too) every corner is outside
        r0 = np.int64(fr0) if near else -2
        c0 = np.int64(fc0) if near else -2
        acc = 0.0
        for corner in range(4):
            dr = corner // 2
            dc = corner % 2
            wr = fr if dr else 1 - fr
            wc = fc if dc else 1 - fc
            r = r0 + dr
            c = c0 + dc
            if 0 <= r < H and 0 <= c < W:
                acc += (wr * wc) * img[r, c]
            else:
                acc += 0.0 * img[0, 0]
        out[k] = acc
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
