"""Locating lattice nodes by masked normalised cross-correlation with a consensus element.

:class:`NodeMatcher` holds the FFTs of the element signal of one descriptor
image, builds the consensus element at a set of nodes, correlates it with the
whole image and reads each node's best match in its search window;
:func:`common_offset` finds the shift of all nodes that maximises the phase
criterion. Used by :func:`regrid.refine_grid`.
"""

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
        # the image's terms of every template's correlation
        self._bm = np.maximum(self.box_m, 1e-9)
        self._vf = np.maximum(self.box_f2 - self.box_f**2 / self._bm, 0.0)
        self._observed = self.box_m >= self._null_min * self.npx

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
        back = lambda X: fft.irfft2(X, s=self.N)[:H, :W].astype(float)  # noqa: E731
        c_ft = back(self.Ff * FK)
        c_mt = back(self.Fm * FK)
        c_mt2 = back(self.Fm * FK2)
        bm = self._bm
        num = c_ft - self.box_f * c_mt / bm
        vt = np.maximum(c_mt2 - c_mt**2 / bm, 0.0)
        den = np.sqrt(self._vf * vt)
        scale = max(float(np.sum(T * T)), 1e-300)
        ok = self._observed & (den > 1e-9 * scale)
        return np.where(ok, np.clip(num / np.where(ok, den, 1.0), -1.0, 1.0), 0.0)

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


def _parabolic_batch(fm, f0, fp):
    """Vectorised :func:`regrid.grid_geometry.parabolic_peak`: vertex offsets in [-0.5, 0.5]."""
    den = fm - 2.0 * f0 + fp
    ok = den < 0
    return np.where(ok, np.clip(0.5 * (fm - fp) / np.where(ok, den, -1.0), -0.5, 0.5), 0.0)
