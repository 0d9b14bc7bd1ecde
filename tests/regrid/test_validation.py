"""Tests of regrid.validation.validate_elements (paper section 3.3, "Validation").

Images from numpy as in test_refinement: 1x (128 px, pixel 1) for the phase,
2x (256 px, pixel 0.5) over the same uv square for refinement and validation.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lattice_images import gens, lattice_nodes, make_image, perturb

from regrid.errors import InvalidParameterError
from regrid.phase import select_phase
from regrid.refinement import refine_grid
from regrid.result import DescriptorImage, Grid
from regrid.validation import validate_elements

G_HEX = np.array([[10.0, 0.0], [5.0, 8.66]])
G_SQUARE = np.array([[16.0, 0.0], [0.0, 16.0]])



def _pair(G, s, **kw):
    image, _ = make_image(G, s, **kw)
    image_2x, truth = make_image(G, s, size=(256, 256), pixel_size=0.5, **kw)
    return image, image_2x, truth


def _owner_is_label(image_2x, grid, elements):
    """Every labelled pixel's nearest node (in uv) is the node carrying that label."""
    r, c = np.nonzero(elements.label_image)
    _, nearest = cKDTree(grid.uv).query(image_2x.pixel_to_uv(np.stack([r, c], 1).astype(float)))
    return np.array_equal(elements.node_label[nearest], elements.label_image[r, c])


def test_plain_part_is_not_validated():
    # pattern on the left 55% (elements up to x = 70); the phase grid (not
    # refined) covers the whole square, so validation alone must reject the plain part
    s = np.array([33.3, 41.7])
    image, image_2x, _ = _pair(G_HEX, s, noise=0.05, pattern=lambda u: u[:, 0] < 70)
    grid = select_phase(image, gens(G_HEX))
    el = validate_elements(image_2x, grid)
    assert el.detected and el.reason == ""
    x = grid.uv[:, 0]
    assert not np.any(el.validated[x > 76])  # one spacing + element radius past the pattern
    inner = (x > 6) & (x < 64) & (grid.uv[:, 1] > 6) & (grid.uv[:, 1] < 122)
    assert np.mean(el.validated[inner]) > 0.95
    assert el.info["n_validated"] == el.validated.sum()
    # labels: 1..k in row order, regions inside the node's Voronoi cell
    assert np.array_equal(el.node_label[el.validated], np.arange(1, el.validated.sum() + 1))
    assert np.all(el.node_label[~el.validated] == 0)
    assert set(np.unique(el.label_image)) == set(range(el.validated.sum() + 1))
    assert _owner_is_label(image_2x, grid, el)
    r, c = np.nonzero(el.label_image)
    assert np.all(image_2x.pixel_to_uv(np.stack([r, c], 1).astype(float))[:, 0] < 76)


@pytest.mark.parametrize("k, l", [(6, 5), (4, 7)])
def test_k_by_l_lattice_gives_k_l_equal_elements(k, l):
    # bumps at (8 + 16 i, 8 + 16 j) on a domain of exactly k x l cells
    n_i, n_j = np.meshgrid(np.arange(k), np.arange(l), indexing="ij")
    centres = 8.0 + 16.0 * np.stack([n_i.ravel(), n_j.ravel()], 1)
    dom = lambda p: (p[:, 0] < 16 * k - 0.5) & (p[:, 1] < 16 * l - 0.5)  # noqa: E731
    kw = dict(nodes=centres, noise=0.03, domain=dom, radius=0.12)
    image, _ = make_image(G_SQUARE, np.zeros(2), **kw)
    image_2x, _ = make_image(G_SQUARE, np.zeros(2), size=(256, 256), pixel_size=0.5, **kw)
    grid = refine_grid(image_2x, select_phase(image, gens(perturb(G_SQUARE))))
    el = validate_elements(image_2x, grid)
    assert el.detected
    assert el.label_image.max() == k * l and el.validated.sum() == k * l
    areas = np.bincount(el.label_image.ravel(), minlength=k * l + 1)[1:]
    # equal elements: areas within 15% of their median (boundary pixels of a
    # ~ 8 px-radius region on 0.5 px pixels vary by a few %)
    assert np.all(np.abs(areas / np.median(areas) - 1) < 0.15)
    # each node's element contains the node and lies in its cell
    assert _owner_is_label(image_2x, grid, el)
    rc = np.rint(image_2x.uv_to_pixel(grid.uv)).astype(int)
    assert np.array_equal(el.label_image[rc[:, 0], rc[:, 1]], el.node_label)
    assert el.template.shape[0] == el.template.shape[1] and np.isnan(el.template[0, 0])


def test_damaged_element_is_not_validated():
    s = np.array([33.3, 41.7])
    image, image_2x, truth = _pair(G_HEX, s, noise=0.03)
    grid = select_phase(image, gens(G_HEX))
    # erase the element of the node nearest the centre (replace by the flat web)
    target = int(np.argmin(np.linalg.norm(grid.uv - 64.0, axis=1)))
    near = np.linalg.norm(image_2x.pixel_to_uv(np.indices((256, 256)).reshape(2, -1).T.astype(float))
                          - grid.uv[target], axis=1).reshape(256, 256) < 3.0
    values = np.where(near, np.median(image_2x.values), image_2x.values)
    damaged = DescriptorImage(**{**image_2x.__dict__, "values": values})
    el = validate_elements(damaged, grid)
    assert not el.validated[target]
    assert el.validated.sum() >= 0.9 * len(grid.ij)


def test_random_bumps_with_a_forced_lattice_give_no_grid():
    # 160 bumps at random positions (seeded), one per cell on average
    rng = np.random.default_rng(20100726)
    pts = rng.uniform(0, 128, size=(160, 2))
    image, image_2x, _ = _pair(G_HEX, np.zeros(2), nodes=pts, noise=0.05)
    grid = select_phase(image, gens(G_HEX))
    el = validate_elements(image_2x, grid)
    assert not el.detected and not bool(el) and el.reason
    assert el.info["n_validated"] < 0.1 * len(grid.ij)
    assert el.label_image.max() == 0 and not el.validated.any()
    # after refinement isolated nodes snap onto random bumps; the rule still rejects
    refined = refine_grid(image_2x, grid)
    el2 = validate_elements(image_2x, refined)
    assert not el2.detected and el2.reason
    assert el2.label_image.max() == 0


def test_holes_are_validated_elements():
    s = np.array([21.4, 17.9])
    image, image_2x, _ = _pair(G_HEX, s, kind="hole", noise=0.03)
    grid = refine_grid(image_2x, select_phase(image, gens(G_HEX)))
    el = validate_elements(image_2x, grid)
    assert el.detected and el.validated.mean() > 0.9
    # the element contains its hole: labelled pixels include most hole pixels
    hole = image_2x.hole > 0.5
    assert np.mean(el.label_image[hole] > 0) > 0.8


def test_errors_and_empty_grid():
    image, image_2x, _ = _pair(G_HEX, np.array([3.0, 4.0]))
    grid = select_phase(image, gens(G_HEX))
    empty = Grid(generators=grid.generators, origin=grid.origin, ij=np.zeros((0, 2), np.int64),
                 uv=np.zeros((0, 2)), score=np.zeros(0), edges=np.zeros((0, 2), np.int64), confidence=0.1)
    el = validate_elements(image_2x, empty)
    assert not el.detected and el.label_image.shape == (256, 256)
    with pytest.raises(InvalidParameterError, match="'grid'"):
        validate_elements(image_2x, "grid")
    with pytest.raises(InvalidParameterError, match="'tolerance'"):
        validate_elements(image_2x, grid, tolerance=0.0)
    with pytest.raises(InvalidParameterError, match="'min_coverage'"):
        validate_elements(image_2x, grid, min_coverage=1.5)
    with pytest.raises(InvalidParameterError, match="'min_nodes'"):
        validate_elements(image_2x, grid, min_nodes=0)


def test_noisy_lattice_validates_and_noisy_random_does_not():
    # gaussian noise of std 0.45 per pixel on bumps of peak ~0.65: per-pixel
    # tolerances and per-node correlations (~0.3-0.5) adapt to the noise
    s = np.array([33.3, 41.7])
    image, image_2x, _ = _pair(G_HEX, s, noise=0.45, seed=5)
    grid = refine_grid(image_2x, select_phase(image, gens(G_HEX)))
    el = validate_elements(image_2x, grid)
    assert el.detected, el.reason
    inner = np.all((grid.uv > 8) & (grid.uv < 120), axis=1)
    assert np.mean(el.validated[inner]) >= 0.9
    # the score threshold lies above the off-lattice (null) correlations
    assert el.info["score_threshold"] >= np.quantile(el.info["null_score"], 0.95) - 1e-12
    # same noise on random bumps with the lattice forced: no grid
    rng = np.random.default_rng(7)
    image, image_2x, _ = _pair(G_HEX, np.zeros(2), nodes=rng.uniform(0, 128, (160, 2)), noise=0.45, seed=5)
    grid = select_phase(image, gens(G_HEX))
    assert not validate_elements(image_2x, grid).detected
    assert not validate_elements(image_2x, refine_grid(image_2x, grid)).detected


def test_elements_cut_by_missing_data_validate_on_what_remains():
    # a missing interior disc (radius 18 uv, ~10 cells: missing data, not an
    # element hole): a node whose element is at least half outside it still
    # validates, nodes in it do not, and labels never enter it
    s = np.array([33.3, 41.7])
    c = np.array([64.0, 64.0])
    image, image_2x, truth = _pair(G_HEX, s, noise=0.03)
    def punch(im):
        puv = im.pixel_to_uv(np.indices(im.values.shape).reshape(2, -1).T.astype(float))
        gone = (np.linalg.norm(puv - c, axis=1) < 18.0).reshape(im.values.shape)
        cov = im.covered & ~gone
        return DescriptorImage(**{**im.__dict__, "covered": cov, "values": np.where(cov, im.values, 0.0),
                                  "hole": (im.domain & ~cov).astype(float)}), gone
    (image, _), (image_2x, gone) = punch(image), punch(image_2x)
    grid = refine_grid(image_2x, select_phase(image, gens(G_HEX)))
    el = validate_elements(image_2x, grid)
    assert el.detected
    r = np.linalg.norm(grid.uv - c, axis=1)
    # bump radius (support) ~ 0.3 spacing = 3 uv: centres beyond 18 + 0.5 keep most of it
    rim = (r > 18.5) & (r < 26.0)
    assert np.count_nonzero(rim) >= 6 and np.mean(el.validated[rim]) >= 0.9
    assert not np.any(el.validated[r < 15.0])
    assert not np.any(el.label_image[gone] > 0)


def test_shot_noise_spikes_do_not_break_elements():
    # 1% of the pixels spiked by 3-6 x the element peak (single-pixel outliers):
    # the median consensus ignores them and a spike costs one pixel of coverage
    s = np.array([33.3, 41.7])
    image, image_2x, _ = _pair(G_HEX, s, noise=0.02, seed=2)
    rng = np.random.default_rng(9)
    spiked = []
    for im in (image, image_2x):
        v = im.values.copy()
        idx = rng.choice(v.size, size=v.size // 100, replace=False)
        v.flat[idx] += rng.uniform(3, 6, len(idx)) * rng.choice([-1.0, 1.0], len(idx)) * np.abs(im.values).max()
        spiked.append(DescriptorImage(**{**im.__dict__, "values": v}))
    image, image_2x = spiked
    grid = refine_grid(image_2x, select_phase(image, gens(G_HEX)))
    el = validate_elements(image_2x, grid)
    assert el.detected, el.reason
    inner = np.all((grid.uv > 8) & (grid.uv < 120), axis=1)
    assert np.mean(el.validated[inner]) >= 0.9


def test_element_matches_lie_on_the_lattice_unless_elements_stand_between():
    # the lattice on the left half; then the same element at off-lattice
    # places next to it (half a cell from the nearest node), as around a
    # cluster that lines up by chance within an irregular pattern
    from regrid.validation import MIN_LATTICE_SHARE, element_matches

    s = np.array([3.3, 4.7])
    left = lambda u: u[:, 0] < 60  # noqa: E731
    image, image_2x, _ = _pair(G_HEX, s, noise=0.03, pattern=left)
    grid = refine_grid(image_2x, select_phase(image, gens(G_HEX)))
    el = validate_elements(image_2x, grid)
    assert el.detected
    uv, on = element_matches(image_2x, grid, el)
    assert len(uv) >= 0.9 * el.validated.sum() and np.mean(on) >= 0.97

    ij, nodes = lattice_nodes(G_HEX, s, (128, 128))
    rng = np.random.default_rng(7)
    deep = nodes[(nodes[:, 0] > 50) & (nodes[:, 0] < 64) & (nodes[:, 1] > 10) & (nodes[:, 1] < 118)]
    extra = deep + 0.5 * G_HEX[0] + rng.uniform(-0.5, 0.5, deep.shape)
    both = np.r_[nodes[left(nodes)], extra]
    cluttered, _ = make_image(G_HEX, s, size=(256, 256), pixel_size=0.5, noise=0.03, nodes=both)
    uv2, on2 = element_matches(cluttered, grid, el)
    assert np.mean(on2) < MIN_LATTICE_SHARE
    # the off-lattice matches are the added elements
    assert np.all(cKDTree(extra).query(uv2[~on2])[0] < 1.5)
    reach = cKDTree(grid.uv[el.validated]).query(extra)[0] <= 0.8 * np.linalg.norm(G_HEX, axis=1).max()
    assert (~on2).sum() >= 0.8 * reach.sum() >= 8


def test_cell_offsets_cover_the_voronoi_cell_with_a_margin():
    from regrid.validation import _cell_offsets

    off, cell = _cell_offsets(np.array([[10.0, 0.0], [0.0, 10.0]]), 1.0)
    assert off.shape[:2] == cell.shape and off.shape[2] == 2
    assert cell[off.shape[0] // 2, off.shape[1] // 2]  # the node's own pixel
    assert not cell[0].any() and not cell[-1].any()  # the one-pixel margin
    assert cell.sum() == 11 * 11  # |offset| <= 5 along both axes (ties on the cell's edges kept)


def test_patch_pixels_clamp_and_mask_outside_the_image():
    from regrid.image_sampling import patch_pixels

    off = np.array([[-1, 0], [0, 0], [0, 1]])
    at = patch_pixels(np.array([[0.2, 3.6]]), off, (5, 5))
    assert at.pix.tolist() == [[[-1, 4], [0, 4], [0, 5]]]
    assert at.inside.tolist() == [[False, True, False]]
    assert at.rows.tolist() == [[0, 0, 0]] and at.cols.tolist() == [[4, 4, 4]]


def test_local_maxima_keep_every_plateau_pixel_and_the_border():
    from regrid.image_sampling import local_maxima

    a = np.array([[0.0, 1.0, 1.0, 0.0, 3.0],
                  [0.0, 0.0, 0.0, 0.0, 0.0]])
    assert local_maxima(a, size=3).tolist() == [[False, True, True, False, True],
                                                [False, False, False, False, False]]
    assert local_maxima(np.full((2, 2), -np.inf), size=3).all()  # thresholds come after


def test_local_maxima_at_the_candidates_are_the_local_maxima_there():
    from regrid.image_sampling import local_maxima, local_maxima_at

    rng = np.random.default_rng(3)
    a = np.round(rng.random((40, 50)) * 8) / 8  # plateaus
    o = np.arange(-3, 4)
    disc = np.hypot(*np.meshgrid(o, o, indexing="ij")) <= 3
    where = rng.random(a.shape) < 0.3
    assert np.array_equal(local_maxima_at(a, where, disc), where & local_maxima(a, footprint=disc))


def test_bilinear_adds_the_four_corners_in_order():
    from regrid.image_sampling import bilinear

    rng = np.random.default_rng(4)
    img = rng.standard_normal((7, 9))
    rc = np.concatenate([rng.random((200, 2)) * [10.0, 12.0] - 1.5, [[np.nan, 2.0], [1e300, 3.0]]])
    # the per-corner sum, in the order of the corners, an outside corner adding 0 * img[0, 0]
    r0, c0 = np.floor(rc[:, 0]), np.floor(rc[:, 1])
    fr, fc = rc[:, 0] - r0, rc[:, 1] - c0
    want = np.zeros(len(rc))
    for dr, dc, w in ((0, 0, (1 - fr) * (1 - fc)), (0, 1, (1 - fr) * fc), (1, 0, fr * (1 - fc)), (1, 1, fr * fc)):
        r, c = r0 + dr, c0 + dc
        ok = (r >= 0) & (r < 7) & (c >= 0) & (c < 9)
        flat = np.where(ok, np.nan_to_num(r, nan=0.0) * 9 + np.nan_to_num(c, nan=0.0), 0).astype(np.int64)
        want += np.where(ok, w, 0.0) * img.ravel()[flat]
    (got,) = bilinear([img], rc)
    assert got.tobytes() == want.tobytes()

@pytest.mark.parametrize("cval", [-np.inf, 0.0, 0.3])
def test_local_maxima_under_a_disc_are_the_maximum_filters(cval):
    # a footprint of centred row runs (a disc, or rows of any widths) is taken row by row: the
    # same pixels as scipy's filter, ties and the border included; a map with NaN takes the filter
    from scipy import ndimage

    from regrid.image_sampling import local_maxima

    rng = np.random.default_rng(7)
    for trial in range(40):
        H, W = rng.integers(1, 40, 2)
        a = np.round(rng.normal(size=(H, W)), 1 if trial % 2 else 6)
        r = int(rng.integers(0, 12))
        o = np.arange(-r, r + 1)
        disc = np.hypot(*np.meshgrid(o, o, indexing="ij")) <= r
        if trial % 3 == 0:
            disc = np.abs(o)[None, :] <= rng.integers(-1, r + 1, 2 * r + 1)[:, None]
        if not disc.any():
            continue
        if trial % 5 == 0:
            a[rng.integers(H), rng.integers(W)] = np.nan
        want = a >= ndimage.maximum_filter(a, footprint=disc, mode="constant", cval=cval)
        assert np.array_equal(local_maxima(a, footprint=disc, cval=cval), want), trial
