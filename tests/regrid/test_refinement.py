"""Tests of regrid.refinement.refine_grid (paper section 3.3, "Refinement").

Images are built from numpy: bumps on a known lattice, the 1x image (128 px,
pixel 1) for phase selection and the 2x image (256 px, pixel 0.5) over the same
uv square for refinement, as in the pipeline. Generators are perturbed by 2%
in length and 1.5 degrees, the error the autocorrelation stage may leave.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lattice_images import gens, lattice_nodes, make_image, perturb

from regrid.errors import InvalidParameterError
from regrid.phase import select_phase
from regrid.refinement import refine_grid
from regrid.result import DescriptorImage, Grid

G_OBLIQUE = np.array([[10.0, 0.5], [3.0, 9.5]])
G_HEX = np.array([[10.0, 0.0], [5.0, 8.66]])



def _basis_error(H, G):
    """Largest distance of a true generator to the nearest short vector of lattice H."""
    h1, h2 = H
    cand = np.array([h1, h2, h1 + h2, h1 - h2])
    cand = np.concatenate([cand, -cand])
    return max(np.linalg.norm(cand - g, axis=1).min() for g in G)


def _pair(G, s, **kw):
    image, _ = make_image(G, s, **kw)
    image_2x, truth = make_image(G, s, size=(256, 256), pixel_size=0.5, **kw)
    return image, image_2x, truth


@pytest.mark.parametrize("G", [G_OBLIQUE, G_HEX], ids=["oblique", "hex"])
def test_refined_nodes_follow_a_deformed_lattice(G):
    # sinusoidal warp of amplitude 0.6 uv (6% of the spacing), period 90 uv
    s = np.array([33.3, 41.7])
    image, image_2x, truth = _pair(G, s, noise=0.05, warp=0.6, warp_period=90.0, seed=7)
    G_bad = perturb(G)
    grid = select_phase(image, gens(G_bad))
    spacing = np.linalg.norm(G, axis=1).min()
    before, _ = cKDTree(truth).query(grid.uv)
    refined = refine_grid(image_2x, grid)
    after, _ = cKDTree(truth).query(refined.uv)
    # contract: >= 95% of the nodes within 0.1 spacing of the true node
    assert np.mean(after < 0.1 * spacing) >= 0.95
    # measured: 95% within 0.01 spacing (median 0.004); margin x3
    assert np.quantile(after, 0.95) < 0.03 * spacing
    assert np.mean(before < 0.1 * spacing) < 0.5  # the perturbation mattered
    # fully patterned: (almost) every node is kept, with a high score
    assert len(refined.ij) >= 0.95 * len(grid.ij)
    assert np.median(refined.score) > 0.8
    # the fitted generators are closer to the truth than the perturbed ones
    assert _basis_error(refined.generators, G) < 0.5 * _basis_error(G_bad, G)
    assert refined.lattice_residual < 0.1


def _bumps(nodes, size, pixel_size, sigma, seed):
    """DescriptorImage of Gaussian bumps (no ring: a positive element, as the descriptor of a stamp) at `nodes`."""
    H, W = size
    rr, cc = np.mgrid[0:H, 0:W] * pixel_size
    values = sum(np.exp(-((cc - x) ** 2 + (rr - y) ** 2) / (2 * sigma**2)) for x, y in nodes)
    values = values + 0.05 * np.random.default_rng(seed).standard_normal((H, W))
    every = np.ones((H, W), bool)
    return DescriptorImage(values=values, covered=every, domain=every, hole=np.zeros((H, W)),
                           face=np.full((H, W), -1, np.int64), bary=np.zeros((H, W, 3)), origin=np.zeros(2),
                           pixel_size=float(pixel_size))


def test_the_two_rows_of_a_band_are_not_pushed_apart():
    # a band two rows wide: each row has its neighbour on one side only; a
    # Gaussian local mean of the element signal rises towards it and pushed
    # both rows outwards (measured: rows 0.11-0.12 uv too far apart, 1.2 % of
    # the row spacing); the last search, on the signal less its cell mean, 0.008-0.01
    G = G_OBLIQUE
    _, uv = lattice_nodes(G, np.array([3.3, 61.7]), (128, 128))
    truth = uv[(uv[:, 1] > 55) & (uv[:, 1] < 75)]
    for seed in (0, 1):
        image, image_2x = (_bumps(truth, (n, n), px, 1.5, seed) for n, px in ((128, 1.0), (256, 0.5)))
        refined = refine_grid(image_2x, select_phase(image, gens(G)))
        d, j = cKDTree(truth).query(refined.uv)
        assert np.all(d < 0.1 * 10.0) and len(np.unique(j)) == len(j) == 28  # every element in the image once
        dy = refined.uv[:, 1] - truth[j, 1]
        upper = truth[j, 1] > 65
        assert abs(dy[upper].mean() - dy[~upper].mean()) < 0.03


def test_unpatterned_and_masked_nodes_are_dropped():
    # pattern on the left 55% of the square; a masked (out-of-domain) block
    s = np.array([33.3, 41.7])
    block = lambda p: (p[:, 0] > 20) & (p[:, 0] < 50) & (p[:, 1] > 80) & (p[:, 1] < 110)  # noqa: E731
    image, image_2x, truth = _pair(G_HEX, s, noise=0.05, pattern=lambda u: u[:, 0] < 70,
                                   domain=lambda p: ~block(p))
    grid0 = select_phase(image, gens(perturb(G_HEX)))
    # feed every lattice node of the square, including those in the masked block
    i, j = np.meshgrid(np.arange(-20, 21), np.arange(-20, 21), indexing="ij")
    ij = np.stack([i.ravel(), j.ravel()], 1)
    uv = grid0.origin + ij @ grid0.generators
    inside = np.all((uv > 0) & (uv < 127.5), axis=1)
    ij, uv = ij[inside], uv[inside]
    grid = Grid(generators=grid0.generators, origin=grid0.origin, ij=ij, uv=uv,
                score=np.ones(len(ij)), edges=np.zeros((0, 2), np.int64), confidence=0.5)
    refined = refine_grid(image_2x, grid)
    kept = refined.info["kept"]
    # no kept node on the plain part (elements end at x = 70, one spacing margin)
    assert not np.any(refined.uv[:, 0] > 75)
    # nodes whose patch is mostly in the masked block are dropped
    in_block = block(uv) & ~block(uv + 6) | block(uv) & block(uv - 6)
    assert np.all(refined.info["domain_fraction"][kept] >= 0.5)
    assert not np.any(kept[block(uv) & (refined.info["domain_fraction"] < 0.5)])
    assert np.any(in_block)
    # the patterned nodes away from the block and border are kept, on the elements
    patterned = (uv[:, 0] > 8) & (uv[:, 0] < 62) & (uv[:, 1] > 8) & (uv[:, 1] < 120) & ~block(uv - 8) \
        & ~block(uv + 8) & ~block(uv)
    assert np.mean(kept[patterned]) > 0.95
    d, _ = cKDTree(truth).query(refined.uv)
    assert np.mean(d < 0.1 * 10.0) >= 0.95
    # edges join kept nodes at unit steps only
    step = refined.ij[refined.edges[:, 1]] - refined.ij[refined.edges[:, 0]]
    assert np.all(np.abs(step).sum(axis=1) == 1)
    assert len(refined.edges) > len(refined.ij)  # a connected patch has ~2 edges per node


def test_exact_generators_keep_nodes_in_place_and_input_unchanged():
    s = np.array([12.5, 70.2])
    image, image_2x, truth = _pair(G_OBLIQUE, s, noise=0.02)
    grid = select_phase(image, gens(G_OBLIQUE))
    uv_before = grid.uv.copy()
    refined = refine_grid(image_2x, grid)
    assert np.array_equal(grid.uv, uv_before)
    d, _ = cKDTree(truth).query(refined.uv)
    # exact lattice, sub-pixel search on 0.5 px pixels: within 0.05 spacing
    assert np.quantile(d, 0.95) < 0.05 * 10.0


def test_empty_grid_and_errors():
    image, image_2x, _ = _pair(G_HEX, np.array([3.0, 4.0]))
    grid = select_phase(image, gens(G_HEX))
    empty = Grid(generators=grid.generators, origin=grid.origin, ij=np.zeros((0, 2), np.int64),
                 uv=np.zeros((0, 2)), score=np.zeros(0), edges=np.zeros((0, 2), np.int64), confidence=0.1)
    assert len(refine_grid(image_2x, empty).ij) == 0
    with pytest.raises(InvalidParameterError, match="'grid'"):
        refine_grid(image_2x, grid.uv)
    with pytest.raises(InvalidParameterError, match="'image_2x'"):
        refine_grid(None, grid)
    with pytest.raises(InvalidParameterError, match="'search_radius'"):
        refine_grid(image_2x, grid, search_radius=0.8)
    with pytest.raises(InvalidParameterError, match="'n_iterations'"):
        refine_grid(image_2x, grid, n_iterations=0)
    with pytest.raises(InvalidParameterError, match="'min_correlation'"):
        refine_grid(image_2x, grid, min_correlation=2.0)


def _spiked(image, fraction, seed):
    """Copy of `image` with `fraction` of its pixels spiked by 3-6 x the element peak, random sign."""
    rng = np.random.default_rng(seed)
    values = image.values.copy()
    k = int(round(fraction * values.size))
    idx = rng.choice(values.size, size=k, replace=False)
    peak = np.abs(image.values).max()
    values.flat[idx] += rng.uniform(3, 6, k) * rng.choice([-1.0, 1.0], k) * peak
    return DescriptorImage(**{**image.__dict__, "values": np.where(image.covered, values, 0.0)})


@pytest.mark.parametrize("noise", ["gaussian", "shot"])
def test_noisy_lattice_keeps_its_nodes(noise):
    # bump peak ~0.65: gaussian noise of std 0.45 per pixel (SNR ~1.4 at the
    # peak, per-node NCC with the consensus ~0.3-0.5: far below the 0.5 of a
    # fixed threshold) or 1% of the pixels spiked by 3-6 x the peak
    s = np.array([33.3, 41.7])
    if noise == "gaussian":
        image, image_2x, truth = _pair(G_HEX, s, noise=0.45, seed=3)
    else:
        image, image_2x, truth = _pair(G_HEX, s, noise=0.02, seed=3)
        image, image_2x = _spiked(image, 0.01, 4), _spiked(image_2x, 0.01, 5)
    grid = select_phase(image, gens(perturb(G_HEX)))
    refined = refine_grid(image_2x, grid)
    # the threshold adapts: it lies above the off-lattice (null) correlations
    assert refined.info["threshold"] >= np.quantile(refined.info["null_correlation"], 0.9) - 1e-12
    inner = np.all((grid.uv > 8) & (grid.uv < 120), axis=1)
    assert np.mean(refined.info["kept"][inner]) >= 0.9
    d, _ = cKDTree(truth).query(refined.uv)
    # noise moves the correlation peak by a fraction of the bump width; 0.1 spacing is the contract
    assert np.mean(d < 0.1 * 10.0) >= 0.9


def test_noise_without_lattice_keeps_few_nodes():
    # pure noise: correlations on the lattice are like those off it, so at
    # most ~ (1 - null_quantile) of the nodes pass, far from a patterned grid
    image, image_2x, _ = _pair(G_HEX, np.zeros(2), nodes=np.zeros((0, 2)), noise=0.3, seed=11)
    grid = select_phase(image, gens(G_HEX))
    refined = refine_grid(image_2x, grid)
    assert len(refined.ij) <= 0.3 * len(grid.ij)


def test_missing_data_hole_nodes_on_its_rim_are_kept():
    # an interior hole of radius 18 (area ~10 cells) is missing data, not an
    # element: nodes whose patch is mostly outside it are kept and stay on the
    # elements, nodes in it are dropped
    s = np.array([33.3, 41.7])
    c = np.array([64.0, 64.0])
    image, image_2x, truth = _pair(G_HEX, s, noise=0.05)
    def punch(im):
        puv = im.pixel_to_uv(np.indices(im.values.shape).reshape(2, -1).T.astype(float))
        gone = (np.linalg.norm(puv - c, axis=1) < 18.0).reshape(im.values.shape)
        cov = im.covered & ~gone
        return DescriptorImage(**{**im.__dict__, "covered": cov, "values": np.where(cov, im.values, 0.0),
                                  "hole": (im.domain & ~cov).astype(float)})
    image, image_2x = punch(image), punch(image_2x)
    refined = refine_grid(image_2x, select_phase(image, gens(perturb(G_HEX))))
    r = np.linalg.norm(refined.uv - c, axis=1)
    assert not np.any(r < 18.0 - 5.0)  # patch radius is 5: inside minus a patch radius is dropped
    ring = (r > 18.0 + 1.0) & (r < 18.0 + 10.0)
    assert np.count_nonzero(ring) >= 8
    d, _ = cKDTree(truth).query(refined.uv)
    assert np.mean(d[ring] < 0.1 * 10.0) >= 0.9


def test_cell_mean_is_flat_on_a_periodic_signal_and_convolves_as_scipy_signal():
    from scipy.signal import fftconvolve

    from regrid.element_signal import _convolve_same, cell_mean

    rng = np.random.default_rng(3)
    G = np.array([[9.0, 1.5], [2.0, 8.0]])  # uv generators (mm), pixel 0.5 mm
    x, y = np.meshgrid(np.arange(160) * 0.5, np.arange(140) * 0.5)
    k = np.linalg.solve(G.T, np.stack([x.ravel(), y.ravel()]))  # lattice coordinates of each pixel
    periodic = (np.cos(2 * np.pi * k[0]) + 0.5 * np.sin(2 * np.pi * k[1])).reshape(x.shape)
    m = cell_mean(periodic, np.ones(x.shape), G, 0.5)
    inner = (slice(20, -20), slice(20, -20))
    assert np.abs(m[inner]).max() < 0.02  # a periodic signal of zero mean: every cell mean ~0
    # the convolution under it: scipy.signal's 'same' mode, to rounding, on odd kernels of either shape
    for shape, ks in (((50, 70), (9, 9)), ((33, 41), (15, 7))):
        a, K = rng.random(shape), rng.random(ks)
        np.testing.assert_allclose(_convolve_same(np.stack([a, 2 * a]), K),
                                   [fftconvolve(a, K, mode="same"), fftconvolve(2 * a, K, mode="same")],
                                   rtol=0, atol=1e-12)


def test_reference_nodes_fall_back_below_three():
    from regrid.refinement import _at_least_three

    few, all_ = np.array([True, True, False, False]), np.ones(4, bool)
    assert _at_least_three(few, all_) is all_
    enough = np.array([True, True, True, False])
    assert _at_least_three(enough, all_) is enough


def test_keep_threshold_needs_eight_null_samples():
    from regrid.refinement import _KeepThreshold

    class Nulls:
        def __init__(self, values):
            self.values = np.asarray(values, float)

        def null(self, at, C, cells):
            return self.values

    G = np.eye(2)
    assert _KeepThreshold(Nulls([0.9] * 7), G, 0.2, 0.9)(None, None)[0] == 0.5  # too few: a fixed 0.5
    assert _KeepThreshold(Nulls([0.1] * 20), G, 0.2, 0.9)(None, None)[0] == 0.2  # the floor
    assert _KeepThreshold(Nulls(np.linspace(0, 1, 11)), G, 0.2, 0.9)(None, None)[0] == pytest.approx(0.9)


def test_masked_ncc_map_is_the_formula_in_double_precision():
    from scipy import fft

    from regrid.node_matching import NodeMatcher

    rng = np.random.default_rng(5)
    z = rng.standard_normal((40, 50))
    observed = rng.random(z.shape) < 0.8
    observed[:, :12] = False  # a part unobserved: some patches under the least observed fraction
    matcher = NodeMatcher(None, z, observed, 4, 2)
    T = rng.standard_normal((9, 9))
    C = matcher.ncc_map(T)
    # the same terms, array by array
    K = np.zeros(matcher.N, np.float32)
    idx = np.ix_(np.arange(-4, 5) % matcher.N[0], np.arange(-4, 5) % matcher.N[1])
    K[idx] = T
    FK = np.conj(fft.rfft2(K))
    K[idx] = T * T
    FK2 = np.conj(fft.rfft2(K))
    back = lambda X: fft.irfft2(X, s=matcher.N)[:40, :50].astype(float)  # noqa: E731
    c_ft, c_mt, c_mt2 = back(matcher.Ff * FK), back(matcher.Fm * FK), back(matcher.Fm * FK2)
    bm = np.maximum(matcher.box_m, 1e-9)
    num = c_ft - matcher.box_f * c_mt / bm
    vf = np.maximum(matcher.box_f2 - matcher.box_f**2 / bm, 0.0)
    den = np.sqrt(vf * np.maximum(c_mt2 - c_mt**2 / bm, 0.0))
    ok = (matcher.box_m >= 0.25 * 81) & (den > 1e-9 * float(np.sum(T * T)))
    want = np.where(ok, np.clip(num / np.where(ok, den, 1.0), -1.0, 1.0), 0.0)
    assert np.any(ok) and not np.all(ok)
    assert C.tobytes() == want.tobytes()
