"""Accumulation image A(w): how many patches repeat after a displacement w (paper eq. 5).

``A(w) = sum_z exp(-d(z, z + w) / (2 sigma^2))`` with ``d = 1 - NCC`` the
distance of two normalised, Gaussian-windowed, masked two-channel patches
(descriptor and hole indicator). The sum runs over a strided set of reference
patches ``z``; for each, the similarity to the patch at every pixel ``z'`` is
one masked normalised cross-correlation computed by FFT, and it is added to
``A`` at ``w = z' - z``.
"""

import numpy as np
import scipy.fft as sfft
from scipy import ndimage

from ._checks import check_float, check_int, raise_parameter_error
from ._progress import as_progress
from .result import Accumulation, DescriptorImage

__all__ = ["accumulation_image", "patch_similarity", "accumulate_references"]


def _gauss_window(patch):
    h = patch // 2
    s = patch / 4.0  # window std: the 21-pixel patch has its 2-sigma circle inside
    y = np.arange(-h, h + 1)
    g = np.exp(-0.5 * (y / s) ** 2)
    return np.outer(g, g)


def _highpass(x, m, sigma):
    """``x`` minus its masked Gaussian mean (normalised convolution over ``m``), 0 off the mask."""
    if not sigma > 0:
        return np.where(m, x, 0.0)
    mf = m.astype(np.float64)
    num = ndimage.gaussian_filter(np.where(m, x, 0.0), sigma, mode="constant", truncate=3.0)
    den = ndimage.gaussian_filter(mf, sigma, mode="constant", truncate=3.0)
    return np.where(m, x - num / np.maximum(den, 1e-9), 0.0)


def _texture_2d(channels, window_sigma):
    """Smallest eigenvalue of the windowed structure tensor summed over the channels, (H, W).

    Large where a patch varies in every direction (bumps, holes, noise);
    ~0 for flat patches and for 1D ones (ramps, stripes, straight edges),
    which match their own translates along a line and would draw a ridge
    through the accumulation image. Gradients are central differences
    between two in-mask pixels only.
    """
    J = None
    for x, m in channels:
        m = m > 0
        gy = np.zeros_like(x)
        gx = np.zeros_like(x)
        okr = m[2:, :] & m[:-2, :]
        gy[1:-1][okr] = 0.5 * (x[2:] - x[:-2])[okr]
        okc = m[:, 2:] & m[:, :-2]
        gx[:, 1:-1][okc] = 0.5 * (x[:, 2:] - x[:, :-2])[okc]
        t = np.stack([gx * gx, gx * gy, gy * gy])
        J = t if J is None else J + t
    J = ndimage.gaussian_filter(J, (0, window_sigma, window_sigma), mode="constant", truncate=3.0)
    tr = J[0] + J[2]
    d = np.sqrt((J[0] - J[2]) ** 2 + 4.0 * J[1] ** 2)
    return np.maximum(0.5 * (tr - d), 0.0)


def _channels(image, hole_weight, highpass=None):
    """Globally standardised channels ``(values, mask)``; constant channels are dropped.

    The descriptor channel is first high-passed (its masked Gaussian mean of
    std `highpass` pixels removed), the hole indicator is kept as is.
    """
    out = []
    names = []
    for name, x, m, w in (("descriptor", image.values, image.covered, 1.0),
                          ("hole", image.hole, image.domain, hole_weight)):
        if w <= 0 or m.sum() < 4:
            continue
        if name == "descriptor" and highpass:
            x = _highpass(x, m, highpass)
        v = x[m]
        s = v.std()
        if not s > 1e-12 * (1.0 + np.abs(v).mean()):
            continue
        out.append((np.where(m, (x - v.mean()) / s * np.sqrt(w), 0.0), m.astype(np.float64)))
        names.append(name)
    return out, tuple(names)


class _Correlator:
    """Masked, windowed patch correlation of reference patches against a whole image."""

    def __init__(self, channels, patch, domain):
        self.h = patch // 2
        self.p = patch
        self.g = _gauss_window(patch)
        H, W = channels[0][0].shape
        self.H, self.W = H, W
        self.shape = (sfft.next_fast_len(H + 2 * self.h, real=True),
                      sfft.next_fast_len(W + 2 * self.h, real=True))
        self.padded = []
        self.spec = []
        g = self.g
        Sw = 0.0
        var = 0.0
        self.means = []
        for x, m in channels:
            xp = np.pad(x, self.h)
            mp = np.pad(m, self.h)
            self.padded.append((xp, mp))
            Fx = sfft.rfft2(xp * mp, s=self.shape, workers=-1)
            Fm = sfft.rfft2(mp, s=self.shape, workers=-1)
            Fx2 = sfft.rfft2(xp * xp * mp, s=self.shape, workers=-1)
            # per-reference correlations run in single precision (2x faster;
            # NCC errors ~1e-6, far below the kernel width 2 sigma^2 ~ 1e-2)
            self.spec.append((Fx.astype(np.complex64), Fm.astype(np.complex64)))
            Gf = np.conj(sfft.rfft2(g, s=self.shape, workers=-1))
            sw = self._crop(sfft.irfft2(Gf * Fm, s=self.shape, workers=-1))
            sx = self._crop(sfft.irfft2(Gf * Fx, s=self.shape, workers=-1))
            sx2 = self._crop(sfft.irfft2(Gf * Fx2, s=self.shape, workers=-1))
            mu = np.where(sw > 1e-9, sx / np.maximum(sw, 1e-9), 0.0)
            self.means.append(mu)
            var = var + np.maximum(sx2 - mu * sx, 0.0)
            Sw = Sw + sw
        self.norm2 = var  # joint windowed energy of the centred patch at every pixel
        self.dom = np.pad(domain.astype(np.float64), self.h)
        Fd = sfft.rfft2(self.dom, s=self.shape, workers=-1)
        self.Fd = Fd.astype(np.complex64)
        self.dom_weight = self._crop(sfft.irfft2(Gf * Fd, s=self.shape, workers=-1))
        self.weight = Sw / len(channels)  # windowed mask mass (mean over channels)

    def _crop(self, a):
        return a[: self.H, : self.W]

    def references(self, rows, cols):
        """Centred reference patches ``(K, C, p, p)`` with the window folded in, and their energies."""
        K = len(rows)
        C = len(self.padded)
        T = np.zeros((K, C, self.p, self.p))
        norm2 = np.zeros(K)
        for c, (xp, mp) in enumerate(self.padded):
            for k, (r, q) in enumerate(zip(rows, cols)):
                P = xp[r: r + self.p, q: q + self.p]
                gm = self.g * mp[r: r + self.p, q: q + self.p]
                sw = gm.sum()
                mu = (gm * P).sum() / sw if sw > 0 else 0.0
                T[k, c] = gm * (P - mu)
                norm2[k] += (T[k, c] * (P - mu)).sum()
        return T, norm2

    def overlap(self, rows, cols):
        """(K, H, W) windowed domain overlap of each reference with every patch, in [0, 1].

        ``sum g m_z m_z' / sqrt(sum g m_z * sum g m_z')``: 1 for two patches
        fully inside the domain, small when they share few domain pixels.
        """
        D = np.stack([self.dom[r: r + self.p, q: q + self.p] for r, q in zip(rows, cols)])
        Wk = self.g[None] * D
        own = Wk.sum(axis=(1, 2))
        out = np.empty((len(D), self.H, self.W))
        # a reference window entirely in the domain overlaps patch z' by the
        # windowed domain mass there (no FFT needed)
        inside = np.all(D > 0, axis=(1, 2))
        if inside.any():
            out[inside] = np.sqrt(np.clip(self.dom_weight / self.g.sum(), 0.0, 1.0))[None]
        part = np.flatnonzero(~inside)
        if len(part):
            Fw = np.conj(sfft.rfft2(Wk[part].astype(np.float32), s=self.shape, axes=(-2, -1), workers=-1))
            ov = sfft.irfft2(Fw * self.Fd, s=self.shape, axes=(-2, -1), workers=-1)[:, : self.H, : self.W]
            den = np.sqrt(np.maximum(own[part, None, None] * self.dom_weight[None], 1e-12))
            out[part] = np.clip(ov / den, 0.0, 1.0)
        return out

    def ncc(self, T, tnorm, floor):
        """(K, H, W) NCC of each reference patch with the patch at every pixel."""
        S = np.sqrt(np.maximum(self.norm2, floor))
        Ft = np.conj(sfft.rfft2(T.astype(np.float32), s=self.shape, axes=(-2, -1), workers=-1))
        num_spec = sum(Ft[:, c] * Fx for c, (Fx, _) in enumerate(self.spec))
        num = sfft.irfft2(num_spec, s=self.shape, axes=(-2, -1), workers=-1)[:, : self.H, : self.W]
        mean_spec = np.stack([Ft[:, c] * Fm for c, (_, Fm) in enumerate(self.spec)], axis=1)
        mt = sfft.irfft2(mean_spec, s=self.shape, axes=(-2, -1), workers=-1)[:, :, : self.H, : self.W]
        for c in range(len(self.spec)):
            num -= self.means[c] * mt[:, c]
        tn = np.sqrt(np.maximum(tnorm, floor))
        return num / (S[None] * tn[:, None, None])


def _check_image(image, caller):
    if not isinstance(image, DescriptorImage):
        raise_parameter_error("image", caller, "a DescriptorImage", type(image).__name__)


def patch_similarity(image, rc, *, patch=21, hole_weight=1.0):
    """NCC of the patch centred at pixel ``rc`` with the patch at every pixel.

    Parameters
    ----------
    image : DescriptorImage
        Descriptor image.
    rc : (2,) int
        ``(row, col)`` of the reference patch centre.
    patch : int, default=21
        Odd patch side in pixels.
    hole_weight : float, default=1.0
        Weight of the hole channel against the descriptor channel.

    Returns
    -------
    (H, W) float64 ndarray
        Masked normalised cross-correlation in [-1, 1] (see
        :func:`accumulation_image`); 0 everywhere for a featureless image.
    """
    caller = "patch_similarity"
    _check_image(image, caller)
    patch = check_int(patch, "patch", caller, min=3)
    if patch % 2 == 0:
        raise_parameter_error("patch", caller, "an odd int >= 3", patch)
    channels, _ = _channels(image, hole_weight, 0.5 * patch)
    if not channels:
        return np.zeros(image.values.shape)
    cor = _Correlator(channels, patch, image.domain)
    floor = _energy_floor(cor)
    r, c = np.array([int(rc[0])]), np.array([int(rc[1])])
    T, tn = cor.references(r, c)
    return (cor.ncc(T, tn, floor) * cor.overlap(r, c))[0]


def _energy_floor(cor):
    full = cor.g.sum() * len(cor.padded)
    # A patch with less than 1 % of the energy of a unit-variance patch is flat:
    # its NCC would only amplify noise.
    return 0.01 * full


#: Reference patches of an accumulation image of a whole surface (default).
N_REFERENCES = 96


def accumulation_image(image, *, size=257, patch=21, sigma=0.075, n_references=N_REFERENCES,
                       reference_area=160 * 160, hole_weight=1.0, min_weight=0.5, min_texture=0.05,
                       region=None, progress=None):
    """Accumulation image of patch repetitions over displacements (paper eq. 5).

    Parameters
    ----------
    image : DescriptorImage
        Output of :func:`regrid.rasterize_descriptor`.
    size : int, default=257
        Side of the (odd) accumulation image; displacements span
        ``+-(size // 2)`` pixels, or less when the image is smaller (then
        ``2 * max(H, W) - 1``).
    patch : int, default=21
        Odd patch side in pixels (paper: 21).
    sigma : float, default=0.075
        Kernel width on the patch distance ``d = 1 - NCC`` (paper: 0.075).
    n_references : int, default=96
        Reference patches ``z`` (a regular stride over the domain).
    reference_area : int, default=25600
        Images of more pixels than this get proportionally fewer references,
        ``n_references * reference_area / (H W)`` but at least a third of
        `n_references`: each reference costs FFTs of the whole image, and a
        large image (a fine pattern, many periods) shows every lattice
        displacement from each reference many times over.
    hole_weight : float, default=1.0
        Weight of the hole channel relative to the descriptor channel, both
        standardised; 0 ignores holes.
    min_weight : float, default=0.5
        A patch (reference or target) is used only if this fraction of its
        window weight lies inside the domain.
    min_texture : float, default=0.05
        A reference patch must have at least this fraction of the 2D texture
        (smallest structure-tensor eigenvalue, see Notes) of the most
        textured patches (99th percentile); 0 keeps every non-flat patch.
    region : (H, W) bool ndarray, default=None
        Pixels the search may use: reference and target patches are centred
        only there (None: the whole domain). The multi-grid search passes the
        domain minus the grids already found.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    Accumulation
        ``image`` (S, S), centre pixel ``w = 0``, ``A[S//2 + dr, S//2 + dc]``
        for ``w = (dr, dc)`` in (row, col) pixels; ``pixel_size`` of `image`.
        ``pairs`` (S, S) number of reference pairs summed at each ``w``,
        ``references`` (K, 2) their (row, col), ``similarity`` (K, S, S)
        float32 NCC of each reference with its displacement ``w`` (NaN where
        no target patch), so that :func:`accumulate_references` can sum any
        subset of references. ``info``: ``references``,
        ``channels``, ``stride``, ``sigma``.

    Raises
    ------
    InvalidParameterError
        For out-of-range options or a non-DescriptorImage.

    Notes
    -----
    Paper eq. 5 prints ``exp(-<P(z), P(z+w)> / 2 sigma^2)``, which would give
    the largest weight to the most *dissimilar* (anti-correlated) patches;
    the text says peaks appear where patches are similar. We use the evident
    intent, a Gaussian kernel on the patch distance:
    ``A(w) = sum_z exp(-(1 - NCC(z, z + w)) / (2 sigma^2))``.

    Normalisation, under which ``sigma = 0.075`` is meaningful: a patch is
    the two channels (descriptor, hole indicator), each standardised over
    its mask; the patch is centred per channel over its own mask and scaled
    to unit Gaussian-windowed norm (window std = patch / 4). For unit-norm
    patches ``1 - NCC = ||P - Q||^2 / 2``, so ``d`` lies in [0, 2] and
    ``sigma`` is a width on half the squared distance: a pair with
    ``NCC = 0.984`` has weight 1/2, ``0.95`` weight 0.012, unrelated patches
    (``NCC ~ 0``) ``e^-89``. ``A`` thus behaves like a soft maximum of the
    similarity over ``z``, and ``log A`` is in units of ``d / 2 sigma^2``.

    Masks: the descriptor channel counts only ``covered`` pixels, the hole
    channel all ``domain`` pixels; pixels outside are excluded from the
    patch means and norms (masked NCC, never zero-filled), and the inner
    product runs over pixels inside both patches (Cauchy-Schwarz keeps
    ``|NCC| <= 1``), and the NCC is multiplied by the windowed domain overlap
    ``sum g m m' / sqrt(sum g m * sum g m')``, so two patches cut by
    opposite mask edges cannot match on a sliver of shared pixels. Patches
    (reference or target) with under `min_weight` of their window in the
    domain are skipped; patches with under 1 % of the windowed energy of a
    unit-variance patch (flat regions) have their norm floored there, so
    they cannot match by noise.

    Cost: the literal sum is ``O(N * S^2 * patch^2)``; here each reference
    patch costs one batched forward and 2 + C inverse single-precision FFTs
    of the padded image (C channels), ``O(K N log N)`` in all: 0.1-0.4 s for
    K = 96 on 128-310 px images on a loaded 2-core machine.
    Because ``A`` is a sum of sharp kernels, its lattice peaks come from
    every reference, so a strided subset keeps the peak pattern.
    """
    caller = "accumulation_image"
    _check_image(image, caller)
    size = check_int(size, "size", caller, min=3)
    if size % 2 == 0:
        raise_parameter_error("size", caller, "an odd int >= 3", size)
    patch = check_int(patch, "patch", caller, min=3)
    if patch % 2 == 0:
        raise_parameter_error("patch", caller, "an odd int >= 3", patch)
    sigma = check_float(sigma, "sigma", caller, min=0.0, min_exclusive=True)
    n_references = check_int(n_references, "n_references", caller, min=1)
    reference_area = check_int(reference_area, "reference_area", caller, min=1)
    hole_weight = check_float(hole_weight, "hole_weight", caller, min=0.0)
    min_weight = check_float(min_weight, "min_weight", caller, min=0.0, max=1.0)
    min_texture = check_float(min_texture, "min_texture", caller, min=0.0, max=1.0)
    H, W = image.values.shape
    if region is not None:
        region = np.asarray(region)
        if region.shape != (H, W) or region.dtype != bool:
            raise_parameter_error("region", caller, f"None or a bool array of shape {(H, W)}",
                                  getattr(region, "shape", region))
    progress = as_progress(progress)

    S = min(size, 2 * max(H, W) - 1)
    R = S // 2
    A = np.zeros((S, S))
    pairs = np.zeros((S, S))
    info = {"references": np.zeros((0, 2), np.int64), "channels": ()}

    def result(sim=None, kernel=None):
        sim = np.zeros((0, S, S), np.float32) if sim is None else sim
        kernel = np.zeros((0, S, S), np.float32) if kernel is None else kernel
        return Accumulation(image=A, pixel_size=float(image.pixel_size), info=info, pairs=pairs,
                            references=info["references"], similarity=sim, kernel=kernel, sigma=sigma)

    channels, names = _channels(image, hole_weight, 0.5 * patch)
    if not channels:
        info["reason"] = "descriptor and hole channels are both constant"
        return result()
    info["channels"] = names
    cor = _Correlator(channels, patch, image.domain)
    floor = _energy_floor(cor)
    progress(0.1, "patch statistics")

    full_w = cor.g.sum()
    ok = (cor.weight >= min_weight * full_w) & (cor.norm2 >= floor) & image.domain
    if region is not None:
        ok &= region
    textured = np.ones(ok.shape, bool)
    if min_texture > 0 and ok.any():
        tex = _texture_2d(channels, patch / 4.0)
        textured = tex >= min_texture * np.percentile(tex[ok], 99)
        ok &= textured
    if not ok.any():
        info["reason"] = "no textured patch lies inside the domain"
        return result()
    rr, cc, stride = _reference_pixels(ok, n_references, reference_area)
    info["references"] = np.c_[rr, cc].astype(np.int64)
    # target patches obey the same support rule as references: a patch mostly
    # outside the domain would be compared on a sliver of pixels
    valid = (cor.weight >= min_weight * full_w) & textured
    if region is not None:
        valid &= region
    sim, kernel = _accumulate(cor, floor, rr, cc, valid, sigma, A, pairs, progress)
    info["stride"] = stride
    info["sigma"] = sigma
    return result(sim, kernel)


def _reference_pixels(ok, n_references, reference_area):
    """Reference patch centres: a regular stride over the pixels `ok` (mostly inside the domain, not flat).

    The count follows `n_references` per `reference_area` pixels, between a
    third of `n_references` and `n_references`. Returns rows, columns and the stride.
    """
    H, W = ok.shape
    n_ok = int(ok.sum())
    n_references = int(max(np.ceil(n_references / 3),
                           min(n_references, np.round(n_references * reference_area / (H * W)))))
    stride = max(1, int(np.floor(np.sqrt(n_ok / n_references))))
    rr, cc = np.nonzero(ok)
    # grid of stride-spaced candidates, offset to the middle of a stride cell
    sel = ((rr - stride // 2) % stride == 0) & ((cc - stride // 2) % stride == 0)
    rr, cc = rr[sel], cc[sel]
    if len(rr) > n_references:
        pick = np.round(np.linspace(0, len(rr) - 1, n_references)).astype(int)
        rr, cc = rr[pick], cc[pick]
    return rr, cc, stride


def _accumulate(cor, floor, rr, cc, valid, sigma, A, pairs, progress):
    """Add each reference's similarity kernel over its (S, S) window of offsets to `A` and `pairs` (in place).

    Returns the per-reference similarity (NaN at invalid targets) and kernel, (K, S, S) float32.
    """
    H, W = valid.shape
    S = A.shape[0]
    R = S // 2
    inv2s2 = 1.0 / (2.0 * sigma ** 2)
    sim = np.full((len(rr), S, S), np.nan, dtype=np.float32)
    kernel = np.zeros((len(rr), S, S), dtype=np.float32)
    chunk = 16
    for start in range(0, len(rr), chunk):
        r_k, c_k = rr[start: start + chunk], cc[start: start + chunk]
        T, tn = cor.references(r_k, c_k)
        N = cor.ncc(T, tn, floor) * cor.overlap(r_k, c_k)
        E = np.where(valid, np.exp(-(1.0 - np.clip(N, -1.0, 1.0)) * inv2s2), 0.0)
        for k in range(len(r_k)):
            r0, c0 = int(r_k[k]), int(c_k[k])
            # z' rows r0 + dr for dr in [-R, R] clipped to the image
            a0, a1 = max(0, r0 - R), min(H, r0 + R + 1)
            b0, b1 = max(0, c0 - R), min(W, c0 + R + 1)
            win = (slice(a0 - r0 + R, a1 - r0 + R), slice(b0 - c0 + R, b1 - c0 + R))
            A[win] += E[k, a0:a1, b0:b1]
            pairs[win] += valid[a0:a1, b0:b1]
            sim[start + k][win] = np.where(valid[a0:a1, b0:b1], N[k, a0:a1, b0:b1], np.nan)
            kernel[start + k][win] = E[k, a0:a1, b0:b1]
        progress(0.1 + 0.9 * min(1.0, (start + chunk) / len(rr)), "accumulating")
    return sim, kernel


def accumulate_references(accumulation, keep, *, region=None):
    """The accumulation image of a subset of its reference patches.

    Parameters
    ----------
    accumulation : Accumulation
        Output of :func:`accumulation_image` (with its per-reference
        ``similarity``).
    keep : (K,) bool array_like
        Which references to sum.
    region : (H, W) bool ndarray, default=None
        Pixels of the descriptor image the targets may lie in (None: all),
        so that only pairs inside one patterned region are summed.

    Returns
    -------
    Accumulation
        The same kernel sum over the kept references only (``similarity`` and
        ``references`` restricted to them): the accumulation image of the
        region those references cover, without recomputing any correlation.
    """
    caller = "accumulate_references"
    if not isinstance(accumulation, Accumulation) or accumulation.similarity is None:
        raise_parameter_error("accumulation", caller, "an Accumulation from accumulation_image",
                              type(accumulation).__name__)
    keep = np.asarray(keep, dtype=bool).reshape(-1)
    if keep.shape != (len(accumulation.similarity),):
        raise_parameter_error("keep", caller, f"a bool array of shape ({len(accumulation.similarity)},)", keep.shape)
    sim = accumulation.similarity[keep]
    kernel = accumulation.kernel[keep] if accumulation.kernel is not None else None
    refs = accumulation.references[keep]
    if kernel is None or len(kernel) != len(sim):  # an Accumulation built without kernels
        inv2s2 = 1.0 / (2.0 * accumulation.sigma ** 2)
        kernel = np.exp((np.minimum(np.nan_to_num(sim, nan=-np.inf), 1.0) - 1.0) * inv2s2).astype(np.float32)
    ok = np.isfinite(sim)
    if region is not None:
        S = sim.shape[1]
        R = S // 2
        pad = np.pad(np.asarray(region, dtype=bool), R)
        # (`sim` is already a copy: boolean indexing copies)
        for k, (r0, c0) in enumerate(refs):
            ok[k] &= pad[r0: r0 + S, c0: c0 + S]
        sim[~ok] = np.nan
        kernel = np.where(ok, kernel, np.float32(0.0))
    A = kernel.sum(axis=0, dtype=np.float64)
    pairs = ok.sum(axis=0).astype(np.float64)
    info = dict(accumulation.info, references=refs)
    return Accumulation(image=A, pixel_size=accumulation.pixel_size, info=info, pairs=pairs,
                        references=refs, similarity=sim, kernel=kernel, sigma=accumulation.sigma)
