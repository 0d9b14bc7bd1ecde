"""Tests of regrid.accumulation (paper eq. 5, the accumulation image)."""

import numpy as np
import pytest
from scipy import ndimage

from regrid.accumulation import accumulation_image, patch_similarity
from regrid.errors import InvalidParameterError
from regrid.result import DescriptorImage

SEED = 20100726


def _lattice_points(t1, t2, shape, origin, margin=8.0):
    t1, t2 = np.asarray(t1, float), np.asarray(t2, float)
    k = int(2 * max(shape) / min(np.hypot(*t1), np.hypot(*t2))) + 2
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    P = np.asarray(origin) + i.reshape(-1, 1) * t1 + j.reshape(-1, 1) * t2
    keep = np.all((P > -margin) & (P < np.asarray(shape) + margin), axis=1)
    return P[keep]


def _lattice_image(shape, t1, t2, origin=(3.3, 4.1), s=1.8):
    """Sum of Gaussian bumps (std s px) at lattice nodes; (row, col) pixel vectors."""
    rr, cc = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    img = np.zeros(shape)
    for p in _lattice_points(t1, t2, shape, origin):
        img += np.exp(-((rr - p[0]) ** 2 + (cc - p[1]) ** 2) / (2 * s * s))
    return img


def _image(values, covered=None, domain=None, pixel_size=1.0, origin=(0.0, 0.0)):
    H, W = values.shape
    covered = np.ones((H, W), bool) if covered is None else covered
    domain = covered.copy() if domain is None else domain
    return DescriptorImage(values=np.where(covered, values, 0.0), covered=covered, domain=domain,
                           hole=(domain & ~covered).astype(float), face=np.where(covered, 0, -1),
                           bary=np.zeros((H, W, 3)), origin=np.asarray(origin, float),
                           pixel_size=pixel_size)


def _log_peaks(acc, threshold):
    """Displacements (row, col) of 3x3 local maxima of log A above median + threshold."""
    A = acc.image
    L = np.log(np.maximum(A, 1e-300))
    ok = acc.pairs > 0
    med = np.median(L[ok])
    loc = (L >= ndimage.maximum_filter(L, 3)) & (L > med + threshold) & ok
    loc[:2] = loc[-2:] = loc[:, :2] = loc[:, -2:] = False  # truncated peaks at the border
    c = A.shape[0] // 2
    return np.argwhere(loc) - c, L - med


T1, T2 = np.array([0.0, 12.5]), np.array([11.0, 6.0])  # oblique lattice, (row, col) pixels


def _near_lattice(w, t1, t2, tol):
    B = np.array([t1, t2])
    ij = np.rint(np.asarray(w, float) @ np.linalg.inv(B))
    return np.hypot(*(w - ij @ B).T) <= tol


def test_lattice_gives_peaks_at_lattice_vectors():
    acc = accumulation_image(_image(_lattice_image((160, 160), T1, T2)))
    assert acc.image.shape == (257, 257)
    c = 128
    _, Lx = _log_peaks(acc, 0.0)
    for w in (T1, -T1, T2, -T2, T1 + T2, -(T1 + T2), T2 - T1, 2 * T1 + T2):
        # the 3x3 neighbourhood of the lattice vector holds a local maximum
        r, q = int(round(c + w[0])), int(round(c + w[1]))
        sub = Lx[r - 1:r + 2, q - 1:q + 2]
        assert sub.max() >= Lx[r - 2:r + 3, q - 2:q + 3].max() - 1e-9
        # and it is far above the half-lattice displacement (log units of d / 2 sigma^2)
        h = c + 0.5 * w
        assert sub.max() - Lx[int(round(h[0])), int(round(h[1]))] > 20.0
    peaks, _ = _log_peaks(acc, 20.0)
    assert len(peaks) > 20
    assert _near_lattice(peaks, T1, T2, 1.5).all()  # no peak off the lattice


def test_displacement_range_follows_small_images():
    acc = accumulation_image(_image(_lattice_image((40, 60), T1, T2)))
    assert acc.image.shape == (119, 119)  # 2 * max(H, W) - 1 < 257


def test_masked_region_creates_no_artefacts():
    values = _lattice_image((160, 160), T1, T2)
    covered = np.ones(values.shape, bool)
    covered[:, 90:] = False  # a large uncovered region (outside the domain)
    covered[20:70, 20:45] = False  # and an uncovered window inside, outside the domain too
    values = values + np.where(covered, 0.0, 50.0)  # garbage under the mask must not matter
    acc = accumulation_image(_image(values, covered=covered, domain=covered))
    _, Lx = _log_peaks(acc, 0.0)
    c = 128
    level = min(Lx[int(round(c + w[0])) - 1:int(round(c + w[0])) + 2,
                   int(round(c + w[1])) - 1:int(round(c + w[1])) + 2].max() for w in (T1, T2, T1 + T2))
    peaks, _ = _log_peaks(acc, 0.5 * level)
    assert len(peaks) > 10
    # zero-filling would make the straight mask edges (and the garbage) match along their
    # own direction; masked statistics leave only lattice peaks at half the lattice level
    # (weak off-lattice maxima remain only at |w| ~ 80-120 px, where a few patches cut
    # by opposite mask edges overlap partly)
    assert _near_lattice(peaks, T1, T2, 1.5).all()
    # no ridge along the vertical mask edges: vertical shifts off the lattice stay low
    col = Lx[c - 100:c + 101, c]
    rows = np.arange(-100, 101)
    off = ~_near_lattice(np.c_[rows, np.zeros_like(rows)], T1, T2, 2.5)
    assert col[off].max() < 0.5 * level


def test_holes_only_lattice_gives_lattice_peaks():
    shape = (160, 160)
    rr, cc = np.mgrid[0:shape[0], 0:shape[1]]
    covered = np.ones(shape, bool)
    for p in _lattice_points(T1, T2, shape, (5.0, 5.0)):
        covered &= np.hypot(rr - p[0], cc - p[1]) > 3.0
    img = _image(np.full(shape, 2.0), covered=covered, domain=np.ones(shape, bool))
    acc = accumulation_image(img)
    assert acc.info["channels"] == ("hole",)
    peaks, _ = _log_peaks(acc, 20.0)
    assert len(peaks) > 20 and _near_lattice(peaks, T1, T2, 1.5).all()
    for w in (T1, T2, T1 + T2):
        assert _near_lattice(peaks, T1, T2, 1.5).any() and np.min(np.hypot(*(peaks - w).T)) < 1.5
    # ignoring the hole channel leaves nothing to correlate
    flat = accumulation_image(img, hole_weight=0.0)
    assert not flat.image.any() and "constant" in flat.info["reason"]


def test_noisy_lattice_still_peaks():
    rng = np.random.default_rng(SEED)
    values = _lattice_image((200, 200), T1, T2) + 0.7 * rng.standard_normal((200, 200))
    acc = accumulation_image(_image(values))
    _, Lx = _log_peaks(acc, 0.0)
    c = 128
    on = [Lx[int(round(c + w[0])) - 1:int(round(c + w[0])) + 2,
             int(round(c + w[1])) - 1:int(round(c + w[1])) + 2].max() for w in (T1, T2, T1 + T2, T2 - T1)]
    off = [Lx[int(round(c + w[0])) - 1:int(round(c + w[0])) + 2,
              int(round(c + w[1])) - 1:int(round(c + w[1])) + 2].max()
           for w in (0.5 * T1, 0.5 * T2, 0.5 * (T1 + T2), 0.5 * (T2 - T1))]
    # noise of 0.7 x bump height: lattice displacements still stand out of the
    # (equally windowed) half-lattice ones
    assert min(on) > max(off) + 3.0


def test_patch_similarity_is_a_masked_ncc():
    values = _lattice_image((80, 80), T1, T2)
    covered = np.ones(values.shape, bool)
    covered[:, 60:] = False
    img = _image(values, covered=covered)
    S = patch_similarity(img, (30, 30))
    assert S[30, 30] == pytest.approx(1.0, abs=1e-5)  # single-precision FFT
    assert np.all(np.abs(S) <= 1.0 + 1e-5)
    r, q = int(round(30 + T2[0])), int(round(30 + T2[1]))
    assert S[r, q] > 0.95  # the lattice translate (at an integer displacement)


def test_errors():
    img = _image(_lattice_image((40, 40), T1, T2))
    with pytest.raises(InvalidParameterError, match="'size'"):
        accumulation_image(img, size=256)
    with pytest.raises(InvalidParameterError, match="'patch'"):
        accumulation_image(img, patch=20)
    with pytest.raises(InvalidParameterError, match="'sigma'"):
        accumulation_image(img, sigma=0.0)
    with pytest.raises(InvalidParameterError, match="'image'"):
        accumulation_image(np.zeros((10, 10)))
    with pytest.raises(InvalidParameterError, match="'n_references'"):
        accumulation_image(img, n_references=0)


def test_reference_pixels_take_a_regular_stride_capped_at_the_requested_count():
    from regrid.accumulation import _reference_pixels

    ok = np.zeros((64, 64), bool)
    ok[8:56, 8:56] = True
    rr, cc, stride = _reference_pixels(ok, 100, 64 * 64)
    assert stride == int(np.floor(np.sqrt(ok.sum() / 100)))
    assert len(rr) <= 100 and ok[rr, cc].all()
    assert np.all((rr - stride // 2) % stride == 0) and np.all((cc - stride // 2) % stride == 0)
    # a small area asks for fewer references, never under a third
    rr_small, _, _ = _reference_pixels(ok, 90, 100)
    assert len(rr_small) <= 90 and len(rr_small) >= 1
