"""Tests of regrid.phase.select_phase (paper section 3.2, "Phase selection").

Descriptor images are built directly from numpy: elements (bumps with a
negative ring, dimples, or holes with a rim) centred on a known lattice with a
known phase, pixel size 1 uv unit, so tolerances below are in pixels.
"""

import numpy as np
import pytest

from lattice_images import gens, make_image

from regrid.errors import InvalidParameterError
from regrid.grid_geometry import unit_edges
from regrid.phase import select_phase
from regrid.result import DescriptorImage, GridGenerators

# oblique lattice, spacing ~10 px (|t1| = 10.0, |t2| = 9.97), 67 degrees apart
G_OBLIQUE = np.array([[10.0, 0.5], [3.0, 9.5]])
G_HEX = np.array([[12.0, 0.0], [6.0, 10.392]])



def _phase_error(origin, s, G):
    """Distance from origin to the nearest node of the lattice s + Z^2 G."""
    c = np.linalg.solve(np.asarray(G).T, np.asarray(origin) - s)
    c = c - np.round(c)
    return float(np.linalg.norm(c @ G))


@pytest.mark.parametrize("kind", ["bump", "dimple"])
@pytest.mark.parametrize("shift", [(33.3, 41.7), (0.0, 0.0), (7.25, 118.6)])
@pytest.mark.parametrize("G", [G_OBLIQUE, G_HEX], ids=["oblique", "hex"])
def test_recovers_known_shift_modulo_lattice(kind, shift, G):
    s = np.array(shift)
    image, _ = make_image(G, s, kind=kind, noise=0.05, seed=3)
    grid = select_phase(image, gens(G))
    # elements are point-symmetric about the lattice nodes: the phase is s
    # modulo the lattice. Contract: 0.5 px; the spline-sampled fold with a 2-D
    # quadratic peak measures <= 0.04 px here (noise 5% of the relief), so 0.1 px
    assert _phase_error(grid.origin, s, G) < 0.1
    # every node is on the lattice through the origin
    assert np.allclose(grid.uv, grid.origin + grid.ij @ grid.generators)
    assert np.all(grid.ij[np.all(grid.ij == 0, axis=1)] == 0)


def test_holes_are_the_elements_not_the_web():
    # window wall: holes of radius 0.3 spacing with a strong rim feature on the web
    s = np.array([21.4, 17.9])
    image, _ = make_image(G_HEX, s, kind="hole", noise=0.05, seed=5)
    grid = select_phase(image, gens(G_HEX))
    assert _phase_error(grid.origin, s, G_HEX) < 0.5
    # every node lies in a hole (the web between holes would be covered)
    rc = np.rint(image.uv_to_pixel(grid.uv)).astype(int)
    assert np.all(image.hole[rc[:, 0], rc[:, 1]] == 1)
    assert len(grid.ij) > 80  # the nodes in holes are kept: they are in the domain


def test_nodes_are_the_lattice_points_in_the_domain_with_unit_edges():
    s = np.array([40.0, 50.0])
    disk = lambda p: np.hypot(p[:, 0] - 64, p[:, 1] - 64) < 50  # noqa: E731
    image, _ = make_image(G_OBLIQUE, s, noise=0.02, domain=disk)
    grid = select_phase(image, gens(G_OBLIQUE))
    # brute force: lattice points through the origin whose nearest pixel is in the domain
    i, j = np.meshgrid(np.arange(-30, 31), np.arange(-30, 31), indexing="ij")
    ij = np.stack([i.ravel(), j.ravel()], 1)
    uv = grid.origin + ij @ grid.generators
    rc = np.rint(image.uv_to_pixel(uv)).astype(int)
    ok = np.all((rc >= 0) & (rc < 128), axis=1)
    inside = np.zeros(len(ij), bool)
    inside[ok] = image.domain[rc[ok, 0], rc[ok, 1]]
    assert {tuple(x) for x in grid.ij} == {tuple(x) for x in ij[inside]}
    # origin is the node nearest the domain centre (64, 64): within one cell
    assert np.linalg.norm(grid.origin - 64.0) < 10.0
    # edges: exactly the pairs at unit steps
    d = grid.ij[grid.edges[:, 1]] - grid.ij[grid.edges[:, 0]]
    assert np.all(np.abs(d).sum(axis=1) == 1)
    n_pairs = sum(
        int(np.sum(np.all(grid.ij[:, None] + step == grid.ij[None], axis=2))) for step in ((1, 0), (0, 1))
    )
    assert len(grid.edges) == n_pairs
    assert grid.confidence == pytest.approx(0.9)
    assert np.all((grid.score >= 0) & (grid.score <= 1))


def test_scores_separate_patterned_from_plain_nodes():
    s = np.array([33.3, 41.7])
    image, _ = make_image(G_OBLIQUE, s, noise=0.02, pattern=lambda u: u[:, 0] < 64)
    grid = select_phase(image, gens(G_OBLIQUE))
    assert _phase_error(grid.origin, s, G_OBLIQUE) < 0.5
    on = grid.uv[:, 0] < 56
    off = grid.uv[:, 0] > 72
    assert np.min(grid.score[on]) > np.max(grid.score[off])


def test_unit_edges_helper_matches_brute_force():
    rng = np.random.default_rng(20100726)
    ij = np.unique(rng.integers(-4, 5, size=(50, 2)), axis=0)
    rng.shuffle(ij)
    E = unit_edges(ij)
    brute = {(a, b) for a in range(len(ij)) for b in range(a + 1, len(ij))
             if np.abs(ij[a] - ij[b]).sum() == 1}
    assert {tuple(e) for e in E} == brute


def test_inputs_not_modified_and_progress_reported():
    image, _ = make_image(G_HEX, np.array([5.0, 6.0]), noise=0.05)
    before = image.values.copy()
    G = G_HEX.copy()
    generators = gens(G)
    calls = []
    select_phase(image, generators, progress=lambda f, m="": calls.append(f))
    assert np.array_equal(image.values, before) and np.array_equal(generators.vectors, G_HEX)
    assert calls[0] == 0.0 and calls[-1] == 1.0 and np.all(np.diff(calls) >= 0)


def test_errors():
    image, _ = make_image(G_HEX, np.array([5.0, 6.0]))
    with pytest.raises(InvalidParameterError, match="'generators'"):
        select_phase(image, GridGenerators(vectors=np.full((2, 2), np.nan), confidence=0.0,
                                           detected=False, reason="no peaks"))
    with pytest.raises(InvalidParameterError, match="'generators'"):
        select_phase(image, gens([[1.0, 0.0], [2.0, 0.0]]))  # collinear
    with pytest.raises(InvalidParameterError, match="'generators'"):
        select_phase(image, G_HEX)
    with pytest.raises(InvalidParameterError, match="'image'"):
        select_phase(image.values, gens(G_HEX))
    empty = DescriptorImage(**{**image.__dict__, "domain": np.zeros_like(image.domain)})
    with pytest.raises(InvalidParameterError, match="'image'"):
        select_phase(empty, gens(G_HEX))
    with pytest.raises(InvalidParameterError, match="'smoothing'"):
        select_phase(image, gens(G_HEX), smoothing=0.0)
    with pytest.raises(InvalidParameterError, match="'oversampling'"):
        select_phase(image, gens(G_HEX), oversampling=2.0)
