"""Tests of regrid.autocorrelation (paper section 3.2, grid generators)."""

import numpy as np
import pytest
from scipy.spatial import Delaunay, cKDTree

from regrid.accumulation import accumulation_image
from regrid.autocorrelation import find_generators, polar_resample, reduce_basis
from regrid.descriptor import compute_descriptor
from regrid.descriptor_image import rasterize_descriptor
from regrid.errors import InvalidParameterError
from regrid.result import Accumulation, DescriptorImage

SEED = 20100726


def _bump_image(shape, nodes, s=1.8):
    rr, cc = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    img = np.zeros(shape)
    for p in nodes:
        img += np.exp(-((rr - p[0]) ** 2 + (cc - p[1]) ** 2) / (2 * s * s))
    return img


def _lattice_nodes(t1, t2, shape, origin=(3.3, 4.1), margin=8.0):
    t1, t2 = np.asarray(t1, float), np.asarray(t2, float)
    k = int(3 * max(shape) / min(np.hypot(*t1), np.hypot(*t2))) + 2
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
    P = np.asarray(origin) + i.reshape(-1, 1) * t1 + j.reshape(-1, 1) * t2
    return P[np.all((P > -margin) & (P < np.asarray(shape) + margin), axis=1)]


def _image(values, pixel_size=1.0, origin=(0.0, 0.0)):
    H, W = values.shape
    cov = np.ones((H, W), bool)
    return DescriptorImage(values=values, covered=cov, domain=cov, hole=np.zeros((H, W)),
                           face=np.zeros((H, W), np.int64), bary=np.zeros((H, W, 3)),
                           origin=np.asarray(origin, float), pixel_size=pixel_size)


def _assert_same_lattice(got, true, *, len_tol=0.02, ang_tol=1.5):
    """got (2, 2) is a reduced basis of the lattice of `true`: unimodular, lengths and angle match."""
    ref = reduce_basis(true)
    M = got @ np.linalg.inv(ref)
    assert np.allclose(M, np.rint(M), atol=0.05), M
    assert abs(abs(np.linalg.det(np.rint(M))) - 1) < 1e-9
    lg, lr = np.sort(np.linalg.norm(got, axis=1)), np.sort(np.linalg.norm(ref, axis=1))
    np.testing.assert_allclose(lg, lr, rtol=len_tol)
    ag = np.degrees(np.arccos(abs(got[0] @ got[1]) / np.prod(lg)))
    ar = np.degrees(np.arccos(abs(ref[0] @ ref[1]) / np.prod(lr)))
    assert abs(ag - ar) < ang_tol
    # reduced: |t1| <= |t2| and |t1 . t2| <= |t1|^2 / 2
    assert np.linalg.norm(got[0]) <= np.linalg.norm(got[1]) + 1e-9
    assert abs(got[0] @ got[1]) <= 0.5 * got[0] @ got[0] + 1e-9


LATTICES = {
    "square": ([0.0, 13.0], [13.0, 0.0]),
    "oblique": ([0.0, 12.5], [11.0, 6.0]),
    "hexagonal": ([0.0, 14.0], [14.0 * np.sqrt(3) / 2, 7.0]),
}


@pytest.mark.parametrize("name", sorted(LATTICES))
def test_known_lattices_in_uv_units(name):
    t1, t2 = (np.array(v) for v in LATTICES[name])
    ps, origin = 0.37, (5.0, -3.0)
    img = _image(_bump_image((180, 180), _lattice_nodes(t1, t2, (180, 180))), ps, origin)
    g = find_generators(accumulation_image(img))
    assert g.detected and bool(g) and g.reason == ""
    assert 0.5 < g.confidence <= 1.0
    true_uv = ps * np.array([t1, t2])[:, ::-1]  # (row, col) px -> (u, v) = ps * (col, row)
    _assert_same_lattice(g.vectors, true_uv)
    # least squares over many peaks: length errors far below a pixel
    err_px = np.abs(np.sort(np.linalg.norm(g.vectors, axis=1)) - np.sort(np.linalg.norm(reduce_basis(true_uv), axis=1))) / ps
    assert err_px.max() < 0.05 and g.info["n_peaks"] >= 50
    np.testing.assert_allclose(g.vectors_px, g.vectors[:, ::-1] / ps)
    assert g.autocorrelation.shape == (257 // 2 + 1, 180)


def test_non_reduced_construction_returns_reduced_shorter_basis():
    # built from t1 and t1 + 2 t2' (a long basis that generates the same lattice)
    a, b = np.array([0.0, 11.0]), np.array([12.0, 3.0])
    long_basis = np.array([a, 2 * a + b])
    img = _image(_bump_image((180, 180), _lattice_nodes(*long_basis, (180, 180))))
    g = find_generators(accumulation_image(img))
    assert g.detected
    _assert_same_lattice(g.vectors, np.array([a, b])[:, ::-1])
    assert np.linalg.norm(g.vectors, axis=1).max() < np.linalg.norm(2 * a + b) * 0.8


def test_denser_grid_is_preferred_over_its_sublattices():
    # every lattice point is a peak, so 2 t1, t2 or t1 + t2, t1 - t2 also "fit"; the
    # shortest generators (densest grid) must be returned
    t1, t2 = np.array([0.0, 10.0]), np.array([10.0, 0.0])
    img = _image(_bump_image((160, 160), _lattice_nodes(t1, t2, (160, 160))))
    g = find_generators(accumulation_image(img))
    np.testing.assert_allclose(np.sort(np.linalg.norm(g.vectors, axis=1)), [10.0, 10.0], rtol=0.01)


def test_reduce_basis():
    B = reduce_basis([[1.0, 0.0], [7.3, 1.0]])
    np.testing.assert_allclose(B, [[1.0, 0.0], [0.3, 1.0]])
    B = reduce_basis([[0.0, -2.0], [-5.0, 1.0]])
    assert B[0, 0] >= 0 and B[0, 0] * B[1, 1] - B[0, 1] * B[1, 0] > 0
    assert abs(B[0] @ B[1]) <= 0.5 * B[0] @ B[0]


def test_polar_resample_of_a_ring():
    S = 65
    rr, cc = np.mgrid[0:S, 0:S] - S // 2
    R = np.exp(-0.5 * (np.hypot(rr, cc) - 20.0) ** 2)
    P = polar_resample(R)
    assert P.shape == (33, 180)
    assert np.all(np.argmax(P, axis=0) == 20)  # every angle peaks at radius 20


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_bumps_are_not_a_lattice(seed):
    rng = np.random.default_rng(SEED + seed)
    nodes = rng.uniform(-5, 165, (220, 2))  # ~same density as a 11 px lattice, no order
    g = find_generators(accumulation_image(_image(_bump_image((160, 160), nodes))))
    assert not g.detected and not g and g.reason
    assert np.all(np.isnan(g.vectors)) and g.confidence < 0.4


@pytest.mark.parametrize("seed", [0, 1])
def test_pure_noise_is_not_a_lattice(seed):
    noise = np.random.default_rng(SEED + seed).standard_normal((160, 160))
    g = find_generators(accumulation_image(_image(noise)))
    assert not g.detected and g.reason


def test_empty_accumulation_is_not_a_lattice():
    g = find_generators(Accumulation(image=np.zeros((33, 33)), pixel_size=1.0))
    assert not g.detected and "empty" in g.reason


def _sheet(size, n, seed=SEED):
    rng = np.random.default_rng(seed)
    h = size / np.sqrt(n)
    k = int(round(size / h)) + 1
    x, y = np.meshgrid(np.linspace(0, size, k), np.linspace(0, size, k))
    P = np.c_[x.ravel(), y.ravel()]
    inner = np.all((P > 0) & (P < size), axis=1)
    P[inner] += rng.uniform(-0.35, 0.35, (inner.sum(), 2)) * h
    return P, Delaunay(P).simplices


def _chain(V, F, uv):
    img = rasterize_descriptor(F, uv, compute_descriptor(V, F))
    return find_generators(accumulation_image(img)), img


def test_plain_bent_sheet_is_not_a_lattice():
    P, F = _sheet(200.0, 12000)
    th = P[:, 0] / 60.0
    V = np.c_[60 * np.sin(th), P[:, 1], 60 * np.cos(th)]
    g, _ = _chain(V, F, P)
    assert not g.detected and g.reason


def test_noisy_bent_hexagonal_bump_sheet():
    # 10 mm hexagonal lattice of 1 mm bumps, rolled on a cylinder, vertex noise 0.7 x height
    P, F = _sheet(200.0, 20000)
    t1, t2 = np.array([10.0, 0.0]), np.array([5.0, 5.0 * np.sqrt(3)])
    nodes = _lattice_nodes(t1, t2, (200.0, 200.0), origin=(5.0, 5.0))
    d, _ = cKDTree(nodes).query(P)
    z = np.exp(-0.5 * (d / 1.5) ** 2) * (d < 6.0)
    z = z + 0.7 * np.random.default_rng(SEED).standard_normal(len(z))
    th = P[:, 0] / 80.0
    V = np.c_[(80 + z) * np.sin(th), P[:, 1], (80 + z) * np.cos(th)]
    g, img = _chain(V, F, P)  # uv = the exact unrolled coordinates
    assert g.detected, g.reason
    _assert_same_lattice(g.vectors, np.array([t1, t2]))


def test_errors():
    acc = Accumulation(image=np.zeros((33, 33)), pixel_size=1.0)
    with pytest.raises(InvalidParameterError, match="'accumulation'"):
        find_generators(np.zeros((33, 33)))
    with pytest.raises(InvalidParameterError, match="'min_confidence'"):
        find_generators(acc, min_confidence=1.5)
    with pytest.raises(InvalidParameterError, match="'min_peaks'"):
        find_generators(acc, min_peaks=1)


def _partial_sheet(noise=0.0, shot=0.0, seed=SEED, n=16000):
    """200 x 160 mm sheet, 10 mm square lattice of 1 mm bumps on the left 55 % only, the
    whole sheet sine-rolled (the plain part's descriptor then varies smoothly across the roll)."""
    P, F = _sheet(200.0, n, seed=seed)
    P = P * [1.0, 0.8]
    t1, t2 = np.array([10.0, 0.0]), np.array([0.0, 10.0])
    nodes = _lattice_nodes(t1, t2, (200.0, 160.0), origin=(5.0, 5.0))
    nodes = nodes[nodes[:, 0] < 0.55 * 200.0 - 5.0]
    d, _ = cKDTree(nodes).query(P)
    z = np.exp(-0.5 * (d / 1.5) ** 2) * (d < 6.0)
    rng = np.random.default_rng(seed)
    z = z + noise * rng.standard_normal(len(z))
    spikes = rng.random(len(z)) < shot
    z[spikes] += rng.uniform(3.0, 6.0, spikes.sum())
    # sine roll: height 4 sin(2 pi x / 100) (radius of curvature >= 63 mm), stamps along the normal
    x = P[:, 0]
    h = 4.0 * np.sin(2 * np.pi * x / 100.0)
    slope = 4.0 * 2 * np.pi / 100.0 * np.cos(2 * np.pi * x / 100.0)
    nrm = np.c_[-slope, np.zeros_like(x), np.ones_like(x)] / np.sqrt(1 + slope ** 2)[:, None]
    V = np.c_[x, P[:, 1], h] + z[:, None] * nrm
    # uv: arc length along the roll (isometric unrolling), rotated by 20 degrees
    xs = np.linspace(0, 200, 4001)
    arc = np.r_[0, np.cumsum(np.hypot(np.diff(xs), np.diff(4.0 * np.sin(2 * np.pi * xs / 100.0))))]
    uv = np.c_[np.interp(x, xs, arc), P[:, 1]]
    a = np.radians(20.0)
    uv = uv @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
    return V, F, uv, np.array([t1, t2]) @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])


def test_partially_patterned_sheet():
    # the plain 45 % is smooth but not constant (roll leakage, 1D along the roll axis): its
    # patches match their translates along a line; only 2D-textured patches may be references
    V, F, uv, G = _partial_sheet()
    g, img = _chain(V, F, uv)
    assert g.detected, g.reason
    assert g.confidence > 0.5
    # generators within the bars (5 %, 3 degrees); the grid is the one of the left part
    _assert_same_lattice(g.vectors, G, len_tol=0.05, ang_tol=3.0)
    # without the 2D-texture rule on reference patches the plain part's 1D patches dominate the
    # whole-image accumulation; the regional search (references that support the lattice) still
    # finds the left part's lattice
    acc = accumulation_image(img, min_texture=0.0)
    g0 = find_generators(acc)
    assert g0.detected, g0.reason
    _assert_same_lattice(g0.vectors, G, len_tol=0.05, ang_tol=3.0)
    support = g0.supporters
    refs_col = acc.references[:, 1] * acc.pixel_size  # supporters lie on the patterned side
    assert np.mean(refs_col[support]) < np.mean(refs_col[~support])


@pytest.mark.parametrize("noise,shot,n", [(0.7, 0.0, 45000), (0.0, 0.01, 16000)])
def test_partial_sheet_under_noise(noise, shot, n):
    # normal noise 0.7 x bump height, or 1 % of the vertices spiked by 3-6 heights; the
    # normal noise needs enough vertices per bump (45K here: 0.7 mm^2 per vertex, 3.5x
    # coarser than the 50K-vertex 110 x 90 mm sheets) to be averaged out
    V, F, uv, G = _partial_sheet(noise=noise, shot=shot, n=n)
    g, _ = _chain(V, F, uv)
    assert g.detected, g.reason
    assert g.confidence > 0.5  # threshold 0.3; negatives score 0 (tests above)
    _assert_same_lattice(g.vectors, G, len_tol=0.05, ang_tol=3.0)


def _two_lattice_image(rng, size=(150, 240)):
    """Bumps on lattice A (left 45 %) and on A scaled by 1 + d and turned (right 45 %), a plain gap between."""
    t = rng.uniform(0, np.pi)
    spacing = rng.uniform(11.0, 13.0)
    angle = np.radians(rng.uniform(65, 90))
    A = spacing * np.array([[np.cos(t), np.sin(t)], [1.1 * np.cos(t + angle), 1.1 * np.sin(t + angle)]])
    d = rng.uniform(0.06, 0.12)
    turn = np.radians(rng.uniform(-4, 4))
    R = np.array([[np.cos(turn), np.sin(turn)], [-np.sin(turn), np.cos(turn)]])
    B = (1 + d) * A @ R
    H, W = size
    left = _lattice_nodes(A[0], A[1], size, origin=rng.uniform(0, 5, 2))
    right = _lattice_nodes(B[0], B[1], size, origin=rng.uniform(0, 5, 2))
    left = left[left[:, 1] < 0.45 * W]
    right = right[right[:, 1] > 0.55 * W]
    return _image(_bump_image(size, np.r_[left, right], s=2.0)), A, B


def test_reference_cells_give_each_set_of_references_the_pixels_nearest_to_it():
    # the pixels are looked up once; each set of references gets the pixels whose nearest
    # reference it holds, within 1.5 reference spacings
    from regrid.repeats import ReferenceCells, supported_region

    rng = np.random.default_rng(SEED)
    img, _, _ = _two_lattice_image(rng)
    acc = accumulation_image(img)
    shape = img.values.shape
    refs = acc.references.astype(float)
    spacing = np.median(cKDTree(refs).query(refs, k=2)[0][:, 1])
    rc = np.argwhere(np.ones(shape, bool)).astype(float)
    d = np.linalg.norm(rc[:, None] - refs[None], axis=2)
    nearest, near = np.argmin(d, axis=1), d.min(axis=1) <= 1.5 * spacing
    two = np.sort(d, axis=1)[:, :2]
    clear = (two[:, 1] - two[:, 0] > 1e-9).reshape(shape)  # pixels as near to two references hold either's
    cells = ReferenceCells(acc, shape)
    cols = acc.references[:, 1]
    for keep in (cols < 0.5 * shape[1], rng.random(len(cols)) < 0.3, np.ones(len(cols), bool)):
        want = (keep[nearest] & near).reshape(shape)
        assert np.array_equal(cells.region(keep)[clear], want[clear])
        assert np.array_equal(supported_region(acc, keep, shape), cells.region(keep))


@pytest.mark.parametrize("seed", range(4))
def test_neighbouring_lattices_of_similar_spacing_are_told_apart(seed):
    # two lattices 6-12 % apart in spacing (and up to 4 degrees in orientation) side by side:
    # the generators are one of them, not a blend, and its supporters lie on its side
    from regrid.repeats import split_supporters

    rng = np.random.default_rng(SEED + seed)
    img, A, B = _two_lattice_image(rng)
    acc = accumulation_image(img)
    g = find_generators(acc, image_shape=img.values.shape)
    assert g.detected, g.reason
    # vectors are (u, v) = (col, row): compare in pixel (row, col) units
    got = g.vectors[:, ::-1]
    errors = []
    for truth in (A, B):
        M = got @ np.linalg.inv(reduce_basis(truth))
        errors.append(np.abs(M - np.rint(M)).max())
    which = int(np.argmin(errors))
    _assert_same_lattice(got, (A, B)[which], len_tol=0.02, ang_tol=1.5)
    cols = acc.references[:, 1]
    side = cols < 0.5 * img.values.shape[1] if which == 0 else cols > 0.5 * img.values.shape[1]
    keep = g.supporters
    assert np.mean(side[keep]) >= 0.9
    # a blended hypothesis (the mean of both, in the accumulation's pixels) is split into the
    # two sides' supporters
    Ar, Br = reduce_basis(A), reduce_basis(B)
    blend = 0.5 * (Ar + np.rint(Ar @ np.linalg.inv(Br)) @ Br) / acc.pixel_size
    groups = split_supporters(acc.similarity, blend, np.ones(len(acc.references), bool))
    assert len(groups) >= 2
    left = cols < 0.5 * img.values.shape[1]
    purity = [max(np.mean(left[m]), np.mean(~left[m])) for m in groups[:2]]
    assert min(purity) >= 0.9, purity
    assert {bool(np.mean(left[m]) > 0.5) for m in groups[:2]} == {True, False}


def test_a_narrow_strip_is_scored_on_the_displacements_it_shows():
    # a band three cells wide (a chart of a tyre's tread): lattice points more
    # than its width across it cannot show in the accumulation image; counted
    # as misses they lower the found fraction, with clip_to_overlap they do not
    t1, t2 = np.array([0.0, 13.0]), np.array([12.0, 5.0])
    shape = (40, 200)
    img = _image(_bump_image(shape, _lattice_nodes(t1, t2, shape)))
    acc = accumulation_image(img)
    plain = find_generators(acc, image_shape=shape)
    clipped = find_generators(acc, image_shape=shape, clip_to_overlap=True)
    assert clipped.detected, clipped.reason
    _assert_same_lattice(clipped.vectors, np.array([t1, t2])[:, ::-1])
    assert clipped.info["found_fraction"] > plain.info.get("found_fraction", 0.0)
    with pytest.raises(InvalidParameterError, match="'clip_to_overlap'"):
        find_generators(acc, clip_to_overlap=1)


def _strips(seed, size=160):
    """Straight ridges (a band's rounded edges, grooves) at a drawn angle and offsets; their direction in uv."""
    rng = np.random.default_rng(SEED + 100 + seed)
    rr, cc = np.mgrid[0:size, 0:size].astype(float)
    angle = rng.uniform(0.0, np.pi)
    across = (rr - size / 2) * np.cos(angle) - (cc - size / 2) * np.sin(angle)
    img = 0.03 * rng.standard_normal((size, size))
    for offset in rng.uniform(-0.4 * size, 0.4 * size, rng.integers(2, 5)):
        width = rng.uniform(2.0, 5.0)
        img += np.exp(-(across - offset) ** 2 / (2 * width * width))
    along_rc = np.array([np.sin(angle), np.cos(angle)])  # across is constant along it
    return img, along_rc[::-1]  # (row, col) -> (u, v)


def _strip_seed(seed):
    if seed == 12:  # the regional accumulation is undefined all along its second generator: no ridge is seen
        return pytest.param(seed, marks=pytest.mark.xfail(strict=True,
                                                          reason="regional accumulation undefined along t2"))
    return seed if seed < 8 or seed in (26, 31) else pytest.param(seed, marks=pytest.mark.slow)


@pytest.mark.parametrize("seed", [_strip_seed(s) for s in range(40)])
def test_a_generator_along_straight_ridges_is_no_period(seed):
    # a descriptor constant along a direction makes a ridge in the accumulation image, on which noise puts
    # peaks anywhere: no generator may run along it (the side band of a rounded slab gave such a lattice)
    img, along = _strips(seed)
    g = find_generators(accumulation_image(_image(img)))
    if g.detected:
        cos = np.abs(g.vectors @ along) / np.linalg.norm(g.vectors, axis=1)
        assert cos.max() < np.cos(np.radians(10.0)), (g.vectors, along)
    else:
        assert g.reason
