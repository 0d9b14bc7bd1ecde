"""Locating lattice nodes by masked normalised cross-correlation with a consensus element.

:class:`NodeMatcher` holds the FFTs of the element signal of one descriptor
image, builds the consensus element at a set of nodes, correlates it with the
whole image and reads each node's best match in its search window;
:func:`common_offset` finds the shift of all nodes that maximises the phase
criterion. Used by :func:`regrid.refine_grid`.
"""

import numba
import numpy as np
from scipy import fft, ndimage

from .element_signal import normalized_blur
from .grid_geometry import deep_holes
from .image_sampling import bilinear, nanmedian_first_axis, patch_pixels, quadratic_peak, sample_image

__all__ = ["NodeMatcher", "common_offset"]


def common_offset(image, z, observed, uv, short, r):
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


class NodeMatcher:
    """Masked normalised cross-correlation of a template over the whole image.

    The image's FFTs and the windowed sums of the image are computed once;
    each template then costs two forward and three inverse FFTs of the image
    size, and every node's search reads the correlation map in its window.
    Unobserved pixels (outside the domain, missing data) are left out of the
    correlation (masked NCC), so a node next to a missing part is compared
    on what remains of it.
    """

    def __init__(self, image, z, observed, R, r, *, like=None):
        """`like`: a NodeMatcher of the same image, `observed`, `R` and `r` (another signal `z`), whose
        terms of the mask alone are taken instead of computed again."""
        self.image = image
        self.z = z
        self.R = R
        self.r = r
        H, W = z.shape
        self.shape = (H, W)
        p = 2 * R + 1
        if like is None:
            self._mask_terms(observed)
        else:
            for name in ("m", "N", "npx", "Fm", "box_m", "off", "win", "fraction"):
                setattr(self, name, getattr(like, name))
        f = z * self.m
        # single precision FFTs: the correlations need ~1e-4, float32 gives ~1e-6
        self.Ff = fft.rfft2(f.astype(np.float32), s=self.N)
        box = lambda a: ndimage.uniform_filter(a, size=p, mode="constant") * self.npx  # noqa: E731
        self.box_f = box(f)
        self.box_f2 = box(f * z)
        self._null_min = 0.25  # least observed fraction of a patch for a correlation
        # the template-free terms of the NCC
        self.bm = np.maximum(self.box_m, 1e-9)
        self.vf = np.maximum(self.box_f2 - self.box_f**2 / self.bm, 0.0)
        self.enough = self.box_m >= self._null_min * self.npx

    def _mask_terms(self, observed):
        """The terms of the observed mask alone: its FFT, windowed sums and fraction, and the offsets."""
        H, W = self.shape
        R, r = self.R, self.r
        self.m = observed.astype(float)
        self.N = (fft.next_fast_len(H + 2 * R + 1, real=True), fft.next_fast_len(W + 2 * R + 1, real=True))
        p = 2 * R + 1
        self.npx = p * p
        self.Fm = fft.rfft2(self.m.astype(np.float32), s=self.N)
        self.box_m = ndimage.uniform_filter(self.m, size=p, mode="constant") * self.npx
        o = np.arange(-R, R + 1)
        self.off = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).astype(float)  # (p, p, 2)
        o = np.arange(-r, r + 1)
        self.win = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1)  # (w, w, 2) int
        self.fraction = self.box_m / self.npx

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
        T = nanmedian_first_axis(np.where(D, P, np.nan))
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
        back = lambda X: fft.irfft2(X, s=self.N)[:H, :W]  # noqa: E731
        scale = max(float(np.sum(T * T)), 1e-300)
        return _masked_ncc(back(self.Ff * FK), back(self.Fm * FK), back(self.Fm * FK2), self.box_f, self.bm,
                           self.vf, self.enough, 1e-9 * scale)

    def search(self, uv, C):
        """Best position of each node in its search window of the map ``C``: (uv', ncc, on_border)."""
        rc = self.image.uv_to_pixel(uv)
        a = np.rint(rc).astype(np.int64)
        at = patch_pixels(rc, self.win, self.shape)
        vals = np.where(at.inside, C[at.rows, at.cols], -2.0)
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


@numba.njit(cache=True, nogil=True)
def _masked_ncc(c_ft, c_mt, c_mt2, box_f, bm, vf, enough, min_den):
    """The masked NCC from its windowed sums, pixel by pixel; 0 where the patch is not observed
    `enough` or the spread is at most `min_den`.

    ``c_ft``, ``c_mt``, ``c_mt2``: the correlations (single precision) of
    the masked signal with the template, of the mask with the template and
    with its square; ``box_f`` the windowed sum of the masked signal,
    ``bm`` of the mask (at least 1e-9), ``vf`` the signal's windowed
    variance term. Evaluated in double precision, each term as
    ``num = c_ft - box_f * c_mt / bm``, ``vt = max(c_mt2 - c_mt**2 / bm, 0)``,
    ``ncc = clip(num / sqrt(vf * vt), -1, 1)``.
    """
    H, W = bm.shape
    out = np.zeros((H, W))
    for i in range(H):
        for j in range(W):
            ft = np.float64(c_ft[i, j])
            mt = np.float64(c_mt[i, j])
            mt2 = np.float64(c_mt2[i, j])
            num = ft - box_f[i, j] * mt / bm[i, j]
            vt = mt2 - mt * mt / bm[i, j]
            if not (vt >= 0.0 or vt != vt):  # numpy's maximum(vt, 0): NaN stays
                vt = 0.0
            den = np.sqrt(vf[i, j] * vt)
            if enough[i, j] and den > min_den:
                out[i, j] = min(max(num / den, -1.0), 1.0)
    return out


def _parabolic_batch(fm, f0, fp):
    """Vectorised :func:`regrid.grid_geometry.parabolic_peak`: vertex offsets in [-0.5, 0.5]."""
    den = fm - 2.0 * f0 + fp
    ok = den < 0
    return np.where(ok, np.clip(0.5 * (fm - fp) / np.where(ok, den, -1.0), -0.5, 0.5), 0.0)
