"""Rotational grids (issue 23): rings of equal elements at equal angles about a centre.

Families with exact truth (regrid.synthetic.ROTATIONAL_FAMILIES), five seeds each (slow): the grid
matched is rotational, its order exact, its angle step within 2 %, node recall >= 0.85 and
precision >= 0.9, and no other grid. Negatives (random bumps in an annulus, a single element) give
no grid with a reason; a hexagonal lattice stays one lattice. The default suite runs the search on
descriptor images built from numpy, one seed of a family, and the scorer against wrong answers.
"""

import functools
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from regrid import InvalidParameterError, detect_regularity, synthetic
from regrid.evaluation import score_rotational
from regrid.frieze import check_kinds
from regrid.result import summary
from regrid.rotational import ROTATIONAL_MIN_ELEMENTS, find_rotational
from regrid.rotational_centre import N_ANGLES, order_scores

from lattice_images import make_image

N_VERTICES = 20_000
N_FAST = 10_000  # the default suite's one draw
N_LANDMARKS = 300
KINDS = "lattice,rotational"
#: Test seeds; the thresholds of regrid/rotational.py were set on seeds 0-5 of each family
#: (benchmarks/rotational.py --seeds 0-5).
SEEDS = (10, 11, 12, 13, 14)


def _detect(shape, seed=0, **options):
    return detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=seed, **{"kinds": KINDS, **options})


@functools.lru_cache(maxsize=None)
def _family(name, seed, n_vertices=N_VERTICES):
    shape = synthetic.make_rotational(name, seed=seed, n_vertices=n_vertices)
    return shape, _detect(shape, seed)


def _rosette_image(order, radii, *, size=(160, 160), phase=0.3, radius=0.12, noise=0.0, seed=0):
    """A descriptor image of blobs on rings of `order` about the image's centre (uv = pixels)."""
    c = np.array([size[1] / 2.0 + 3.3, size[0] / 2.0 - 2.1])
    nodes = np.concatenate([c + R * np.c_[np.cos(phase + 2 * np.pi * np.arange(order) / order),
                                          np.sin(phase + 2 * np.pi * np.arange(order) / order)] for R in radii])
    arc = 2 * np.pi * radii[0] / order
    G = np.array([[arc, 0.0], [0.0, arc]])
    image, _ = make_image(G, (0, 0), size=size, nodes=nodes, radius=radius, noise=noise, seed=seed)
    return image, c, nodes


# -------------------------------------------------------------------------- the search on images


@pytest.mark.parametrize("order, radii", [(7, (30.0,)), (12, (28.0, 45.0)), (24, (50.0,))])
def test_rosette_image_gives_its_order_centre_and_every_element(order, radii):
    image, c, nodes = _rosette_image(order, radii)
    search = find_rotational(image)
    assert len(search.grids) == 1, search.reason
    grid, elements = search.grids[0]
    assert grid.kind == "rotational" and grid.order == order
    assert np.linalg.norm(grid.centre - c) < 0.05 * 2 * np.pi * radii[0] / order
    np.testing.assert_allclose(grid.radii, radii, rtol=0.02)
    assert int(elements.validated.sum()) == len(nodes)
    assert set(map(tuple, grid.ij[:, ::-1].tolist())) == {(j, k) for j in range(len(radii)) for k in range(order)}
    d = np.min(np.linalg.norm(grid.uv[elements.validated][:, None] - nodes[None], axis=2), axis=1)
    assert d.max() < 0.1 * 2 * np.pi * radii[0] / order
    # labels: one sector per element, on the rings only
    labels = elements.label_image
    assert set(np.unique(labels[labels > 0])) == set(range(1, len(nodes) + 1))


def test_rosette_image_with_noise_and_a_second_search_beside_it():
    image, _, _ = _rosette_image(9, (30.0,), noise=0.05)
    search = find_rotational(image, max_grids=2)
    assert [g.order for g, _ in search.grids] == [9]


def test_elements_at_uneven_angles_are_no_ring_and_the_reason_says_so():
    order, R, size = 10, 35.0, (160, 160)
    c = np.array([size[1] / 2.0 + 3.3, size[0] / 2.0 - 2.1])
    jitter = np.random.default_rng(1).uniform(-0.2, 0.2, order)  # of a step: RMS 0.12 steps, 0.12 arc spacings
    theta = 0.3 + 2 * np.pi * (np.arange(order) + jitter) / order
    arc = 2 * np.pi * R / order
    image, _ = make_image(np.eye(2) * arc, (0, 0), size=size, nodes=c + R * np.c_[np.cos(theta), np.sin(theta)],
                          radius=0.12)
    search = find_rotational(image)
    assert search.grids == ()
    assert search.reason == "the best ring about a centre holds 10 alike elements, but they lie at uneven angles"


def test_four_elements_are_no_rotational_grid_with_a_reason():
    image, _, _ = _rosette_image(4, (30.0,))
    search = find_rotational(image)
    assert search.grids == ()
    assert search.reason


def _segment_ring(order, R, alpha_deg, mirrored, size=170):
    """A descriptor image of `order` short grooves at equal angles on a circle, each turned `alpha_deg` from
    its radius; `mirrored`: every other one turned the other way (the mirror image of its neighbours)."""
    image, _ = make_image(np.eye(2) * 12.0, (0, 0), size=(size, size), nodes=np.zeros((0, 2)))
    rr, cc = np.mgrid[0:size, 0:size].astype(float)
    c = np.array([size / 2 + 2.3, size / 2 - 1.7])
    arc = 2 * np.pi * R / order
    values = 0.01 * np.random.default_rng(1).standard_normal((size, size))
    for k in range(order):
        theta = 0.2 + 2 * np.pi * k / order
        turn = theta + np.radians(alpha_deg) * (-1 if mirrored and k % 2 else 1)
        du, dv = cc - c[0] - R * np.cos(theta), rr - c[1] - R * np.sin(theta)
        along, across = du * np.cos(turn) + dv * np.sin(turn), dv * np.cos(turn) - du * np.sin(turn)
        values += np.exp(-along ** 2 / (2 * (0.3 * arc) ** 2) - across ** 2 / (2 * (0.07 * arc) ** 2))
    return replace(image, values=values)


@pytest.mark.parametrize("order, R", [(6, 35.0), (8, 40.0)])
@pytest.mark.parametrize("alpha", [30.0, 45.0])
def test_alternate_mirror_images_are_no_ring_of_the_full_order(order, R, alpha):
    """Equal grooves turned alike from their radii are a ring of `order`; turned alternately left and right
    (a circle about a square tile's middle crossing its edges: the chance ring of 7 on the tile-set scan)
    they are two interleaved rings of half the order, and no rotational grid, with the reason."""
    ring = find_rotational(_segment_ring(order, R, alpha, mirrored=False))
    assert [(g.order, int(e.validated.sum())) for g, e in ring.grids] == [(order, order)]
    mirrored = find_rotational(_segment_ring(order, R, alpha, mirrored=True))
    assert mirrored.grids == () and "mirror images" in mirrored.reason


def test_hexagonal_lattice_image_is_not_a_rosette():
    G = np.array([[12.0, 0.0], [6.0, 12.0 * np.sqrt(3) / 2]])
    image, _ = make_image(G, (3.0, 4.0), size=(140, 140), radius=0.15)
    search = find_rotational(image)
    assert search.grids == (), [(g.order, g.radii) for g, _ in search.grids]


def test_random_bumps_image_is_no_rotational_grid():
    rng = np.random.default_rng(3)
    nodes = rng.uniform(10, 150, size=(40, 2))
    image, _ = make_image(np.eye(2) * 12.0, (0, 0), size=(160, 160), nodes=nodes, radius=0.15)
    assert find_rotational(image).grids == ()


def test_a_blob_ring_keeps_its_nodes_on_the_elements_and_drops_those_on_their_flanks():
    from regrid import ring_checks
    from regrid import rotational as rot

    order, R = 10, 35.0
    image, c, nodes = _rosette_image(order, (R,))
    s = 2 * np.pi * R / order
    w = np.asarray(image.covered, float)
    free = np.asarray(image.domain, bool)
    v = ring_checks.relief_map(np.where(w > 0, image.values, 0.0), w, s, float(image.pixel_size))
    theta = 0.3 + 2 * np.pi * np.arange(order) / order

    def ring(radius):
        return rot._Ring(R=R, extent=0.1 * s, theta0=0.3, radius=np.asarray(radius, float), theta=theta,
                         validated=np.ones(order, bool))

    on = ring(np.full(order, R))
    assert ring_checks.centred_on_peaks(image, v, free, c, on) and on.validated.all()
    # every node half an arc spacing outwards, on the elements' outer flanks: no element pattern
    flanks = ring(np.full(order, R + 0.5 * s))
    assert not ring_checks.centred_on_peaks(image, v, free, c, flanks)
    assert not flanks.validated.any()
    # one node of ten on a flank: that node alone is dropped
    one = ring(np.where(np.arange(order) == 4, R + 0.5 * s, R))
    assert ring_checks.centred_on_peaks(image, v, free, c, one)
    assert np.flatnonzero(~one.validated).tolist() == [4]


def test_excluded_pixels_hold_no_element():
    image, c, _ = _rosette_image(10, (35.0,))
    H, W = image.values.shape
    exclude = np.zeros((H, W), bool)
    exclude[:, : W // 2] = True  # half the ring is owned by another grid
    search = find_rotational(image, exclude=exclude)
    assert search.grids == ()


def test_order_scores_pick_the_order_not_a_divisor_or_multiple():
    theta = 2 * np.pi * np.arange(N_ANGLES) / N_ANGLES
    for n in (5, 9, 20):
        ring = np.exp(-((np.angle(np.exp(1j * n * theta)) / 0.6) ** 2))  # narrow blobs: harmonics n, 2n, ...
        F = np.fft.rfft(ring - ring.mean())
        P = (np.abs(F) ** 2)[None, None, :]
        H = order_scores(P)
        assert 5 + int(np.argmax(H[0])) == n


# -------------------------------------------------------------------------- kinds, schema, scorer


def test_kinds_accept_rotational():
    assert check_kinds("rotational,lattice", "t") == ("lattice", "rotational")
    with pytest.raises(InvalidParameterError):
        check_kinds("lattice,spiral", "t")


def test_summary_carries_centre_order_and_radii():
    shape, result = _family("rosette_family", 0, N_FAST)
    assert result.detected, result.reason
    g = summary(result)["grids"][0]
    assert g["kind"] == "rotational" and g["order"] == shape.params["rotational"]["order"]
    assert set(g["centre"]) == {"vertex", "xyz", "uv"} and g["centre"]["vertex"] >= 0
    assert len(g["radius"]) == shape.params["rotational"]["rings"]
    assert all(n["ij"][1] < len(g["radius"]) for n in g["nodes"])
    assert np.linalg.norm(np.asarray(g["centre"]["xyz"]) - shape.params["rotational"]["centre_xyz"]) \
        < 0.2 * np.linalg.norm(shape.lattices[0].generators[0])


def test_scorer_against_wrong_answers():
    shape, result = _family("rosette_family", 0, N_FAST)
    right = score_rotational(shape, result)
    assert right["kind_ok"] and right["order_ok"] and right["recall"] == 1.0 and right["precision"] == 1.0
    assert right["step_error"] < 0.02
    grid, elements = result.grids[0], result.elements[0]
    n = grid.order
    # the same nodes read with one more element per ring: a wrong order
    assert not score_rotational(shape, replace(result, grids=(replace(grid, order=n + 1),)))["order_ok"]
    # nodes turned by 3 % more per step about the centre: a wrong step
    d = grid.uv - grid.centre
    turn = 0.03 * 2 * np.pi / n * grid.ij[:, 0]
    c, s_ = np.cos(turn), np.sin(turn)
    uv = grid.centre + np.c_[c * d[:, 0] - s_ * d[:, 1], s_ * d[:, 0] + c * d[:, 1]]
    assert score_rotational(shape, replace(result, grids=(replace(grid, uv=uv),)))["step_error"] > 0.02
    # nodes half a step off: no match
    xyz = result.node_xyz[0]
    shifted = SimpleNamespace(detected=True, grids=result.grids, elements=result.elements,
                              node_xyz=(xyz + 0.5 * np.linalg.norm(shape.lattices[0].generators[0]),))
    assert score_rotational(shape, shifted)["recall"] < 0.5
    # half the nodes: recall 0.5, precision still 1
    ok = elements.validated.copy()
    ok[np.flatnonzero(ok)[::2]] = False
    half = replace(result, elements=(replace(elements, validated=ok),))
    m = score_rotational(shape, half)
    assert m["recall"] == pytest.approx(ok.sum() / len(shape.lattices[0].nodes_xyz)) and m["precision"] == 1.0
    # a lattice grid on the same nodes: the kind is wrong
    assert not score_rotational(shape, replace(result, grids=(replace(grid, kind="lattice"),)))["kind_ok"]
    # no grid
    assert score_rotational(shape, replace(result, detected=False))["recall"] == 0.0


def test_family_truth_is_exact():
    for name in synthetic.ROTATIONAL_FAMILIES:
        s = synthetic.make_rotational(name, seed=3, n_vertices=3000)
        info, truth = s.params["rotational"], s.lattices[0]
        assert truth.kind == "rotational" and 5 <= info["order"] <= 64
        assert len(truth.nodes_flat) == info["order"] * info["rings"]
        d = truth.nodes_flat - np.asarray(info["centre"])
        for j, R in enumerate(info["radius"]):
            ring = truth.ij[:, 1] == j
            np.testing.assert_allclose(np.hypot(d[ring, 0], d[ring, 1]), R)
            t = np.unwrap(np.arctan2(d[ring, 1], d[ring, 0]))
            np.testing.assert_allclose(np.diff(t) % (2 * np.pi), 2 * np.pi / info["order"])
        assert truth.structured.any()
    assert synthetic.make_rotational("rosette_family", seed=3, n_vertices=3000).params == \
        synthetic.make_rotational("rosette_family", seed=3, n_vertices=3000).params
    with pytest.raises(InvalidParameterError):
        synthetic.make_rotational("spiral_family", seed=0)


def test_default_kinds_search_every_kind_and_lattice_only_skips_the_ring_search():
    shape, found = _family("rosette_family", 0, N_FAST)
    default = detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=0)
    assert [g.kind for g in default.grids] == [g.kind for g in found.grids] == ["rotational"]
    assert np.array_equal(default.labels, found.labels)
    lattice = detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, kinds="lattice")
    assert all(g.kind == "lattice" for g in lattice.grids)
    assert "rotational" not in lattice.timings


# -------------------------------------------------------------------------- families (slow)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", synthetic.ROTATIONAL_FAMILIES)
def test_rotational_family(name, seed):
    shape, result = _family(name, seed)
    m = score_rotational(shape, result)
    assert m["kind_ok"], (m, result.reason)
    assert m["order_ok"], m
    assert m["step_error"] <= 0.02, m
    assert m["recall"] >= 0.85 and m["precision"] >= 0.9, m
    assert len(result.grids) == 1, [g.kind for g in result.grids]


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", synthetic.ROTATIONAL_NEGATIVE_FAMILIES)
def test_rotational_negative(name, seed):
    shape, result = _family(name, seed)
    assert not result.detected, [(g.kind, g.order) for g in result.grids]
    assert result.reason


@pytest.mark.slow
@pytest.mark.parametrize("seed", (7, 18))
def test_an_irregular_brick_bond_holds_no_ring(seed):
    """A staggered bond seats six bricks about a gap at roughly equal angles: ``bond_family`` seed 18 gave
    a chance ring of 6 on the flanks of its bricks, seed 7 (with the detection's seed 0) another."""
    shape = synthetic.make_family("bond_family", seed=seed, n_vertices=N_VERTICES)
    result = detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, kinds="lattice,frieze,rotational")
    assert not result.detected, [(g.kind, len(g.ij)) for g in result.grids]


@pytest.mark.slow
def test_a_ring_about_a_lattice_node_gives_way_to_the_lattice_of_the_detail_band():
    """A tapered wall's staggered beads (``tapered_wall_family`` seed 10, 20K): on the descriptor no
    lattice passes, but six beads ring a bead (a ring of order 6 about a lattice node, the centre
    test missed it); the detail band holds the whole lattice, which outranks the ring (measured:
    222 nodes; before, with rotational grids asked for, the ring alone)."""
    shape = synthetic.make_family("tapered_wall_family", seed=10, n_vertices=N_VERTICES)
    result = _detect(shape, kinds="lattice,frieze,rotational")
    assert [g.kind for g in result.grids] == ["lattice"] and result.parameters["descriptor_band"] == "detail"
    assert len(result.grids[0].ij) >= 150


@pytest.mark.slow
def test_hexagonal_lattice_stays_one_lattice():
    shape = synthetic.stamped_sheet(generators=((10.0, 0.0), (5.0, 5.0 * np.sqrt(3))), n_vertices=N_VERTICES, seed=1)
    result = _detect(shape)
    assert [g.kind for g in result.grids] == ["lattice"]


def test_min_elements_constant():
    assert ROTATIONAL_MIN_ELEMENTS == 5


def test_filters_kinds_parameter_accepts_rotational():
    from regrid.filters import regularity

    (kinds,) = [p for p in regularity.DETECT_PARAMS if p.name == "kinds"]
    assert kinds.check("rotational,lattice", "t") == "lattice,rotational"
    assert kinds.parse_text("rotational", "t") == "rotational"
    assert kinds.default == "lattice,frieze,rotational"


def test_applications_take_a_rotational_grid_as_a_polar_frame():
    from regrid.applications.frames import lattice_coordinates, lattice_frame

    _, result = _family("rosette_family", 0, N_FAST)
    g = result.grids[0]
    frame = lattice_frame(result)
    assert frame.kind == "rotational" and frame.order == g.order and np.allclose(frame.radii, g.radii)
    alpha = lattice_coordinates(frame, g.uv)  # the refined nodes sit at their own indices
    assert np.allclose(alpha, frame.node_ij, atol=1e-6)


@pytest.mark.parametrize("fractional", [False, True])
def test_polar_sampler_rings_are_bilinear_samples_of_values_and_weight(fractional):
    """The ring samples about whole-pixel and fractional centres are the bilinear samples of the values,
    and the ring's cover the mean bilinear sample of the weight (float32 sums: within 1e-5 here)."""
    from regrid.image_sampling import bilinear
    from regrid.rotational_centre import PolarSampler

    rng = np.random.default_rng(4)
    f = rng.standard_normal((60, 70))
    w = (rng.uniform(size=(60, 70)) > 0.2).astype(float)
    sampler = PolarSampler(f, w, 20.0)
    centres = rng.integers(15, 45, size=(5, 2)).astype(float)
    if fractional:
        centres += rng.uniform(-0.5, 0.5, size=centres.shape)
    radii = np.arange(2.0, 14.0)
    vals, cover = sampler.rings(centres, radii, 64)
    theta = 2 * np.pi * np.arange(64) / 64
    rc = centres[:, None, None, :] + radii[None, :, None, None] * np.stack([np.sin(theta), np.cos(theta)], -1)
    want_f, want_w = bilinear([f, w], rc)
    assert vals.shape == (5, len(radii), 64) and cover.shape == (5, len(radii))
    assert np.allclose(vals, want_f, atol=1e-5) and np.allclose(cover, want_w.mean(axis=-1), atol=1e-5)
