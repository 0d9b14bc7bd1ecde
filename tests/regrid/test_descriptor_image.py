"""Tests of regrid.descriptor_image (paper section 3.2, the descriptor image)."""

import numpy as np
import pytest
from scipy.spatial import Delaunay, cKDTree

from regrid.descriptor_image import choose_pixel_size, estimate_period, rasterize_descriptor
from regrid.errors import InvalidParameterError

SEED = 20100726


def _sheet(size, n, seed=SEED):
    rng = np.random.default_rng(seed)
    h = size / np.sqrt(n)
    k = int(round(size / h)) + 1
    x, y = np.meshgrid(np.linspace(0, size, k), np.linspace(0, size, k))
    P = np.c_[x.ravel(), y.ravel()]
    inner = np.all((P > 0) & (P < size), axis=1)
    P[inner] += rng.uniform(-0.35, 0.35, (inner.sum(), 2)) * h
    return P, Delaunay(P).simplices


def _square_nodes(pitch, size):
    g = np.arange(pitch / 2, size, pitch)
    return np.array(np.meshgrid(g, g)).reshape(2, -1).T


def _pixel_centres(img):
    H, W = img.values.shape
    rr, cc = np.mgrid[0:H, 0:W]
    return img.pixel_to_uv(np.stack([rr, cc], -1).reshape(-1, 2)).reshape(H, W, 2)


def test_linear_descriptor_reproduced_exactly():
    P, F = _sheet(40.0, 3000)
    uv = P + np.array([-13.0, 7.5])  # non-zero origin
    d = 0.3 * uv[:, 0] - 1.7 * uv[:, 1] + 2.0
    img = rasterize_descriptor(F, uv, d, pixel_size=0.37)
    X = _pixel_centres(img)
    expect = 0.3 * X[..., 0] - 1.7 * X[..., 1] + 2.0
    # barycentric interpolation is exact for linear functions (to rounding)
    np.testing.assert_allclose(img.values[img.covered], expect[img.covered], atol=1e-9)
    assert np.all(img.values[~img.covered] == 0.0)
    # the convex square is covered everywhere but the 1-pixel margin
    assert img.covered[1:-1, 1:-1].mean() > 0.97 and not img.covered[0].any()
    # face/bary are consistent: the barycentric point is the pixel centre
    f = img.face[img.covered]
    rec = np.einsum("ij,ijk->ik", img.bary[img.covered], uv[F[f]])
    np.testing.assert_allclose(rec, X[img.covered], atol=1e-9)
    np.testing.assert_allclose(img.uv_to_pixel(img.pixel_to_uv([[3, 5]])), [[3, 5]])


def test_interior_hole_is_domain_and_outer_bite_is_not():
    P, F = _sheet(60.0, 6000)
    cent = P[F].mean(axis=1)
    hole = np.hypot(*(cent - [20.0, 30.0]).T) < 6.0  # interior hole, radius 6
    bite = np.hypot(*(cent - [60.0, 30.0]).T) < 10.0  # half-disc bitten out of the right edge
    F2 = F[~hole & ~bite]
    img = rasterize_descriptor(F2, P, np.zeros(len(P)), pixel_size=0.5)
    X = _pixel_centres(img)
    in_hole = np.hypot(*(X - [20.0, 30.0]).transpose(2, 0, 1)) < 5.0  # 1 px inside the rim
    in_bite = (np.hypot(*(X - [60.0, 30.0]).transpose(2, 0, 1)) < 9.0) & (X[..., 0] < 59.5)
    assert not img.covered[in_hole].any() and img.domain[in_hole].all()
    assert np.all(img.hole[in_hole] == 1.0)
    assert not img.covered[in_bite].any() and not img.domain[in_bite].any()
    assert np.all(img.hole[in_bite] == 0.0)
    # hole indicator is exactly domain & ~covered
    np.testing.assert_array_equal(img.hole == 1.0, img.domain & ~img.covered)


def test_nan_uv_faces_are_skipped():
    P, F = _sheet(30.0, 1500)
    uv = P.copy()
    left = P[:, 0] < 10.0
    uv[left] = np.nan
    img = rasterize_descriptor(F, uv, np.ones(len(P)), pixel_size=0.5)
    X = _pixel_centres(img)
    assert X[0, 0, 0] > 9.0  # the bounding box ignores the NaN vertices
    assert np.all(img.values[img.covered] == pytest.approx(1.0))


def test_pixel_size_follows_fine_pitch_perforations():
    # the example: 6.25 mm pitch over 160 mm gets 5 px per period at 128 px
    P, F = _sheet(160.0, 30000)  # h ~ 0.9 mm: the h/2 floor on the pixel allows 12 px per period
    cent = P[F].mean(axis=1)
    d, _ = cKDTree(_square_nodes(6.25, 160.0)).query(cent)
    F2 = F[d > 1.8]  # perforations of radius 1.8 mm
    c = np.zeros(len(P))
    ps = choose_pixel_size(F2, P, c)
    per_period = 6.25 / ps
    assert 10.0 <= per_period <= 14.0  # target 12, within the period estimate's accuracy
    img = rasterize_descriptor(F2, P, c)
    assert img.pixel_size == pytest.approx(ps)
    assert max(img.values.shape) > 128
    period, info = estimate_period(img)
    assert "hole" in info and period * img.pixel_size == pytest.approx(6.25, rel=0.1)


def test_coarse_pattern_keeps_128_pixels():
    P, F = _sheet(160.0, 8000)
    d, _ = cKDTree(_square_nodes(32.0, 160.0)).query(P)  # 5 periods, 25 px each at 128
    c = np.exp(-0.5 * (d / 4.0) ** 2)
    img = rasterize_descriptor(F, P, c)
    assert max(img.values.shape) == 128
    img2 = rasterize_descriptor(F, P, c, scale=2.0)
    assert img2.pixel_size == pytest.approx(img.pixel_size / 2)


def test_no_pattern_keeps_default_resolution():
    P, F = _sheet(100.0, 8000)
    c = np.random.default_rng(SEED).standard_normal(len(P))  # white noise: no dominant period
    assert choose_pixel_size(F, P, c) == pytest.approx(100.0 / 125)


def test_errors():
    P, F = _sheet(10.0, 100)
    c = np.zeros(len(P))
    with pytest.raises(InvalidParameterError, match="'pixel_size'"):
        rasterize_descriptor(F, P, c, pixel_size=-1.0)
    with pytest.raises(InvalidParameterError, match="'pixel_size'"):
        rasterize_descriptor(F, P, c, pixel_size=1e-6)
    with pytest.raises(InvalidParameterError, match="'max_size'"):
        rasterize_descriptor(F, P, c, max_size=4)
    with pytest.raises(InvalidParameterError, match="'descriptor'"):
        rasterize_descriptor(F, P, c[:-1])
    with pytest.raises(InvalidParameterError, match="'uv'"):
        rasterize_descriptor(F, np.full_like(P, np.nan), c)
    with pytest.raises(InvalidParameterError, match="'F'"):
        rasterize_descriptor(F + len(P), P, c)


@pytest.mark.parametrize("pixel", [1.0, 3.0])  # ~7 and ~60 face-averaging steps: mesh and grid prefilter
def test_prefilter_damps_a_sinusoid_as_a_gaussian_of_half_a_pixel(pixel):
    from regrid.descriptor_image import _MESH_PREFILTER_MAX_STEPS, _prefiltered, prefilter_steps

    P, F = _sheet(60.0, 40_000)  # h ~ 0.3
    edge = np.mean(np.linalg.norm(P[F[:, 0]] - P[F[:, 1]], axis=1))
    assert (prefilter_steps(pixel, edge) > _MESH_PREFILTER_MAX_STEPS) == (pixel > 2)  # both paths
    period = 4.0 * pixel
    c = np.sin(2 * np.pi * (P[:, 0] + 0.3 * P[:, 1]) / period)
    out = _prefiltered(F, P, c, pixel, edge)
    inner = np.all((P > 3 * pixel) & (P < 60 - 3 * pixel), axis=1)
    gain = float(c[inner] @ out[inner] / (c[inner] @ c[inner]))
    r = pixel / 2
    predicted = np.exp(-2 * np.pi**2 * (r / period) ** 2 * (1 + 0.3**2))  # 0.714 (|k| has the 1.09)
    # measured 0.706 (mesh) and 0.714 (grid); a radius 5 % off moves the gain by 0.024
    assert abs(gain - predicted) < 0.015, (gain, predicted)
    np.testing.assert_allclose(_prefiltered(F, P, np.full(len(P), 2.5), pixel, edge), 2.5, rtol=1e-12)
