"""Near-regular lattices: tracked node by node into one grid, with their drift (issue 19).

Unit cases build descriptor images from numpy (as test_refinement.py); the
family cases run the whole detection on draws of
:data:`regrid.synthetic.NEARREGULAR_FAMILIES` that nothing was tuned on
(development used seeds 0-3; these are 10-14).
"""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from lattice_images import gens, make_image

from regrid import detect_regularity, synthetic
from regrid.evaluation import score_detection
from regrid.accumulation import accumulation_image
from regrid.autocorrelation import find_generators
from regrid.grid_geometry import lattice_drift, local_lattice, node_generators
from regrid.phase import select_phase
from regrid.refinement import refine_grid
from regrid.validation import validate_elements

G_HEX = np.array([[10.0, 0.0], [5.0, 8.66]])


def _drifting_nodes(G, strain, turn_deg, extent):
    """Nodes of `G` whose spacing grows linearly along u by +-`strain`, turned by +-`turn_deg` along v."""
    W, H = extent
    ij = np.array([(i, j) for i in range(-30, 31) for j in range(-30, 31)])
    q = ij @ G
    p = q * (1.0 + strain * q[:, 0] / (W / 2))[:, None]
    a = np.radians(turn_deg) * q[:, 1] / (H / 2)
    uv = np.array([W / 2, H / 2]) + np.stack(
        [np.cos(a) * p[:, 0] - np.sin(a) * p[:, 1], np.sin(a) * p[:, 0] + np.cos(a) * p[:, 1]], 1)
    return uv[np.all((uv > 4) & (uv < np.array(extent) - 4), axis=1)]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tracking_follows_a_drifting_lattice(seed):
    # +-12 % spacing and +-6 degrees across a 128 x 128 image: the affine
    # refinement keeps only the middle, tracking from its validated nodes
    # reaches the rest (measured recall 0.89, 1.00, 0.99; precision 1.00)
    nodes = _drifting_nodes(G_HEX, 0.12, 6.0, (128, 128))
    image, _ = make_image(G_HEX, np.zeros(2), nodes=nodes, noise=0.05, seed=seed)
    image_2x, truth = make_image(G_HEX, np.zeros(2), size=(256, 256), pixel_size=0.5, nodes=nodes, noise=0.05,
                                 seed=seed)
    rigid = refine_grid(image_2x, select_phase(image, gens(G_HEX)), track=False)
    elements = validate_elements(image_2x, rigid)
    ok = elements.validated
    start = replace(rigid, ij=rigid.ij[ok], uv=rigid.uv[ok], score=elements.score[ok],
                    edges=np.zeros((0, 2), np.int64))
    tracked = refine_grid(image_2x, start)
    recall = np.mean(cKDTree(tracked.uv).query(truth)[0] < 1.0)
    precision = np.mean(cKDTree(truth).query(tracked.uv)[0] < 1.0)
    assert np.mean(cKDTree(rigid.uv[ok]).query(truth)[0] < 1.0) < 0.7  # the drift mattered
    assert recall >= 0.85 and precision >= 0.95
    assert tracked.info["tracked"].sum() >= 0.3 * len(truth)
    # without tracking the same start keeps its own nodes only
    assert len(refine_grid(image_2x, start, track=False).ij) <= ok.sum()


def test_local_lattice_and_drift_of_an_exact_lattice():
    G = np.array([[3.0, 1.0], [-1.0, 2.5]])
    ij = np.array([(i, j) for i in range(-3, 4) for j in range(-2, 5)])
    uv = np.array([5.0, -2.0]) + ij @ G
    at, B = local_lattice([[4, 0], [0, 0]], ij, uv)
    assert np.allclose(at, np.array([5.0, -2.0]) + np.array([[4, 0], [0, 0]]) @ G, atol=1e-4)
    assert np.allclose(B, G, atol=1e-4)
    local, median, drift = lattice_drift(ij, uv)
    assert np.allclose(median, G, atol=1e-4) and np.allclose(local, G, atol=1e-4)
    assert max(drift["length"]) < 1e-5 and drift["angle_deg"] < 1e-3 and drift["nodes"] == len(ij)
    # node_generators keeps the lattice's own cell where a node has no neighbours
    lonely = np.r_[ij, [[40, 40]]]
    B = node_generators(lonely, np.r_[uv, [[500.0, 500.0]]], G)
    assert np.allclose(B[-1], G)


def test_lattice_drift_measures_a_linear_stretch():
    # spacing along i grows as 10 (1 + 2 a i), a = 0.01, i in [-4, 4]: the
    # local generator's length ranges over 10 (1 +- 0.08) (+-8 %), exactly
    # for the interior nodes' symmetric stencil, one-sided at the border
    ij = np.array([(i, j) for i in range(-4, 5) for j in range(-4, 5)])
    a = 0.01
    uv = np.stack([10.0 * ij[:, 0] * (1 + a * ij[:, 0]), 10.0 * ij[:, 1]], 1)
    _, _, drift = lattice_drift(ij, uv)
    assert drift["length"][0] == pytest.approx(0.08, rel=0.15)
    assert drift["length"][1] < 1e-4


@pytest.mark.slow
@pytest.mark.parametrize("family", synthetic.NEARREGULAR_FAMILIES)
@pytest.mark.parametrize("seed", [10, 11, 12, 13, 14])
def test_near_regular_family_is_one_grid(family, seed):
    # issue 19's bars, at the defaults on 50K vertices: one grid, recall and
    # precision >= 0.9, the median lattice within 2 %, the drift within a
    # quarter of the true one (or 0.5 % / 0.5 degree where it is smaller)
    shape = synthetic.make_family(family, seed=seed, n_vertices=50_000)
    result = detect_regularity(shape.V, shape.F)
    m = score_detection(shape, result)
    lat = m["lattices"][0]
    assert m["n_grids"] == 1
    assert lat["recall"] >= 0.9 and lat["precision"] >= 0.9
    assert lat["length_error"] <= 0.02
    # the drift in the truth's basis (a hexagonal lattice has three reduced bases)
    truth, error = shape.lattices[0].drift, lat["drift_error"]
    assert error["length"] <= max(0.25 * max(truth["length"]), 0.005)
    assert error["angle_deg"] <= max(0.25 * truth["angle_deg"], 0.5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_lattice_coherent_only_near_the_centre_is_near_regular(seed):
    # +-25 % spacing and +-12 degrees across the image: the accumulation's
    # far lattice points smear (found 0.08-0.23 of them), its first rings
    # hold (0.64-0.94 within three periods): a near-regular lattice, found,
    # marked as such, with generators of the local lattice somewhere in the
    # image (7.5-12.5 long; the nodes are the later stages' to track)
    nodes = _drifting_nodes(G_HEX, 0.25, 12.0, (192, 192))
    image, _ = make_image(G_HEX, np.zeros(2), size=(192, 192), nodes=nodes, noise=0.05, seed=seed)
    g = find_generators(accumulation_image(image))
    assert g.detected and g.near_regular
    assert g.info["found_fraction"] < 0.3 <= g.info["found_near_fraction"]
    lengths = np.sort(np.linalg.norm(g.vectors, axis=1))
    assert np.all((lengths >= 0.9 * 7.5) & (lengths <= 1.1 * 12.5))
    assert abs(np.degrees(np.arccos(abs(g.vectors[0] @ g.vectors[1]) / lengths.prod())) - 60.0) <= 15.0


def test_an_exact_lattice_is_not_near_regular_and_noise_is_no_lattice():
    image, _ = make_image(G_HEX, np.zeros(2), size=(192, 192), noise=0.05)
    g = find_generators(accumulation_image(image))
    assert g.detected and not g.near_regular
    rng = np.random.default_rng(3)
    scattered = rng.uniform(4, 188, size=(300, 2))
    image, _ = make_image(G_HEX, np.zeros(2), size=(192, 192), nodes=scattered, noise=0.05)
    assert not find_generators(accumulation_image(image)).detected


@pytest.mark.slow
def test_flared_wall_family_faint_beads():
    # a bowl's flared wall (pitch drift 20-30 %) with faint beads (0.03-0.05
    # row spacings high): the near-regular accumulation test and the
    # descriptor's detail band (second try) find 6 of these 8 draws, each as
    # one grid with recall and precision 1.00 (the main of 2026-12-24 found 2);
    # the constants were set on a real scan (the bead bowl), not on these draws
    found = 0
    for seed in range(8):
        shape = synthetic.make_family("flared_wall_family", seed=seed, n_vertices=30_000)
        result = detect_regularity(shape.V, shape.F)
        if not result.detected:
            continue
        m = score_detection(shape, result)
        lat = m["lattices"][0]
        assert m["n_grids"] == 1
        assert lat["recall"] >= 0.9 and lat["precision"] >= 0.9
        found += 1
    assert found >= 6
