"""The element signal and evidence that the phase, refinement and validation stages score.

:func:`element_signal` is the descriptor less its local mean (Gaussian or
lattice cell), holes at :data:`HOLE_VALUE`; :func:`element_evidence` says
which pixels are evidence about the elements; the blurs are normalised
convolutions that leave unobserved pixels out.
"""

import numpy as np
from scipy import fft, ndimage

from .lattice import reduce_basis

__all__ = ["CLIP", "HOLE_VALUE", "gaussian_blur", "normalized_blur", "cell_mean", "element_evidence", "element_signal"]

# Value the element signal takes on hole pixels: at the clip limit, i.e. at
# least as extreme as any descriptor value, so that a hole is a feature.
CLIP = 1.5
HOLE_VALUE = CLIP


def gaussian_blur(a, sigma):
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


def normalized_blur(data, weight, sigma):
    """Gaussian blur of ``data`` restricted to ``weight`` (normalised convolution)."""
    num = gaussian_blur(data * weight, sigma)
    den = gaussian_blur(np.asarray(weight, float), sigma)
    return num / np.maximum(den, 1e-12), den


def element_evidence(image, G=None):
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


def cell_mean(data, weight, G, pixel_size):
    """Mean of ``data`` over the lattice cell centred on each pixel, restricted to ``weight``.

    The cell is the parallelogram ``a t1 + b t2`` (``|a|, |b| <= 1/2``) of the
    reduced basis of the uv generators `G` (rows), rasterised with 4 x 4
    sub-samples per pixel; normalised convolution, like :func:`normalized_blur`.

    A cell is a fundamental domain of the lattice, so a lattice-periodic
    signal has the same mean over every cell, wherever it is centred; and
    the mean over the cell about a node is flat while the node's element
    stays inside the cell (the element moves within it, no neighbour enters),
    whatever lies beyond: it has no gradient at the nodes of a grid's last
    row, as a Gaussian window has (see :func:`element_signal`).
    """
    Gp = reduce_basis(np.asarray(G, float))[:, ::-1] / float(pixel_size)  # (row, col) pixel vectors
    ext = int(np.ceil(0.5 * np.abs(Gp).sum(axis=0).max())) + 1
    r, c = np.meshgrid(np.arange(-ext, ext + 1.0), np.arange(-ext, ext + 1.0), indexing="ij")
    to_cell = np.linalg.inv(Gp.T)
    sub = (np.arange(4) + 0.5) / 4.0 - 0.5
    K = np.zeros(r.shape)
    for dr in sub:
        for dc in sub:
            ab = np.stack([r + dr, c + dc], axis=-1) @ to_cell.T
            K += np.all(np.abs(ab) <= 0.5, axis=-1)
    K /= K.sum()
    w = np.asarray(weight, float)
    num, den = _convolve_same(np.stack([np.asarray(data, float) * w, w]), K)
    return num / np.maximum(den, 1e-12)


def _convolve_same(stack, K):
    """Each image of ``stack`` (k, h, w) convolved with ``K`` (odd sides), cropped to (h, w) about its
    centre, by one real FFT (``scipy.fft``: importing ``scipy.signal`` for this would cost a detect
    process ~0.5 s)."""
    h, w = stack.shape[1:]
    full = (h + K.shape[0] - 1, w + K.shape[1] - 1)
    shape = tuple(fft.next_fast_len(n, real=True) for n in full)
    out = fft.irfft2(fft.rfft2(stack, shape) * fft.rfft2(K, shape), shape)
    r0, c0 = (K.shape[0] - 1) // 2, (K.shape[1] - 1) // 2
    return out[:, r0:r0 + h, c0:c0 + w]


def element_signal(image, spacing, G=None, *, local_mean="gaussian"):
    """Normalised element signal ``z`` on the image grid, 0 outside the domain.

    The descriptor minus its local mean (over covered pixels), divided by
    the 99th percentile of its magnitude and clipped to ``[-1.5, 1.5]``;
    hole pixels of the domain take the clip value 1.5, so a hole (a window,
    a perforation) is an element feature as strong as the strongest
    descriptor relief. With the generators `G`, holes larger than a lattice
    cell are missing data (see :func:`element_evidence`) and take 0, like
    the pixels outside the domain.

    `local_mean`: ``"gaussian"``, a Gaussian window of half a lattice
    spacing; ``"cell"`` (needs `G`), the mean over the lattice cell about
    each pixel (:func:`cell_mean`), for locating nodes. A Gaussian window
    about a node of a grid's last row holds the neighbouring row on one side
    only, so its mean rises inwards and the node's element, less that mean,
    peaks outwards: on a tyre's tread (2-3 rows) the refined nodes of the two
    edge rows lie 1.65 % of the generator across the band too far apart
    with the Gaussian window, 0.43 % with a last search on the signal less
    its cell mean (:func:`regrid.refine_grid`; median over the windows,
    against the true nodes in each window's uv; tyre_family seed 0, 30K). The cell mean is unbiased
    only while an element fits in its cell: Gaussian bumps of std 0.15
    spacing in a band of two rows, rows 0.1 % too far apart (1.1-1.2 % with the
    Gaussian window); of std 0.25 (overlapping), 4.6 % (5.8 %).
    """
    px = float(image.pixel_size)
    domain = np.asarray(image.domain, bool)
    covered = np.asarray(image.covered, bool) & domain
    _, hole = element_evidence(image, G)
    d = np.where(covered, np.asarray(image.values, float), 0.0)
    d = np.where(np.isfinite(d), d, 0.0)
    z = np.zeros(d.shape)
    if np.any(covered):
        if local_mean == "cell" and G is not None:
            local = cell_mean(d, covered, G, px)
        else:
            local, _ = normalized_blur(d, covered, max(0.5 * spacing / px, 1.0))
        r = np.where(covered, d - local, 0.0)
        scale = np.percentile(np.abs(r[covered]), 99.0)
        if not scale > 0:
            scale = np.max(np.abs(r[covered]))
        if scale > 0:
            z = np.clip(r / scale, -CLIP, CLIP)
    z[hole] = HOLE_VALUE
    z[~domain] = 0.0
    return z
