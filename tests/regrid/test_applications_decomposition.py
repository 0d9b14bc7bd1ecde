"""Base/detail decomposition, elements and shared helpers of regrid.applications.

Ground truth comes from ``regrid.synthetic.stamped_sheet``: the true flat
coordinates and lattice give a ``LatticeFrame`` with no detection error, so the
assertions measure the decomposition alone. Tolerances are stated in units of
the stamp elevation and the mesh edge length next to each assertion.
"""

import numpy as np
import pytest

from regrid import synthetic
from regrid.errors import InvalidElementError, NoGridError
from regrid.applications.decomposition import decompose
from regrid.applications.elements import evaluate_element, image_element, stamp_element
from regrid.applications.frames import lattice_coordinates, lattice_frame, lattice_to_uv, LatticeFrame
from regrid.applications.sampling import point_to_surface_distance
from regrid.applications.subdivision import subdivide_midpoint
from regrid.errors import InvalidParameterError
from regrid.result import RegularityResult
from tests.regrid._app_helpers import true_detail, truth_frame


# ~10 s each; .ci/run runs them with -m slow (the default suite keeps the plain-plane case)
@pytest.mark.parametrize("bend", [pytest.param("flat", marks=pytest.mark.slow), pytest.param("sine_roll", marks=pytest.mark.slow),
                                  pytest.param("cone", marks=pytest.mark.slow)])
def test_decompose_recovers_base_and_detail(bend):
    shape = synthetic.stamped_sheet(n_vertices=10_000, bend=bend, seed=11)
    V0, F0 = shape.V.copy(), shape.F.copy()
    dec = decompose(shape.V, shape.F, truth_frame(shape))
    np.testing.assert_array_equal(shape.V, V0)  # input untouched
    np.testing.assert_array_equal(shape.F, F0)
    err_base = np.einsum("ij,ij->i", dec.base - shape.base, shape.normals)
    err_detail = dec.detail - true_detail(shape)
    # The biharmonic base reproduces the bent sheet between grid lines: RMS
    # normal error below 2 % of the stamp elevation, worst vertex below 10 %.
    assert np.sqrt(np.mean(err_base**2)) < 0.02 * shape.elevation
    assert np.abs(err_base).max() < 0.10 * shape.elevation
    assert np.sqrt(np.mean(err_detail**2)) < 0.02 * shape.elevation
    # Consensus element: peak = elevation within the piecewise-linear
    # interpolation error at the cap's top, |f''| h^2 / 8 with
    # f'' = -2 (pi / (2 r))^2 elevation (cos^2 cap of radius r), plus 2 %.
    curvature = 2 * (np.pi / (2 * shape.stamp_radius)) ** 2 * shape.elevation
    tol = curvature * shape.edge_length**2 / 8 + 0.02 * shape.elevation
    assert 0 <= shape.elevation - dec.element.amplitude < tol
    assert dec.element.n_nodes == len(shape.nodes_flat)


@pytest.mark.slow
def test_laplace_sags_where_bilaplace_does_not():
    # The paper's harmonic base drops below a rolled sheet inside each cell;
    # the biharmonic one reproduces the bending (documented divergence).
    shape = synthetic.stamped_sheet(n_vertices=8_000, bend="sine_roll", seed=3)
    frame = truth_frame(shape)
    errs = {}
    for method in ("laplace", "bilaplace"):
        dec = decompose(shape.V, shape.F, frame, method=method)
        errs[method] = np.sqrt(np.mean(np.einsum("ij,ij->i", dec.base - shape.base, shape.normals) ** 2))
    assert errs["bilaplace"] < 0.3 * errs["laplace"]


def test_plain_plane_is_its_own_base():
    shape = synthetic.stamped_sheet(n_vertices=5_000, bend="flat", stamp="none", seed=2)
    frame = LatticeFrame(shape.flat, np.array([[10.0, 0], [0, 10.0]]), np.array([5.0, 5.0]),
                         np.array([[i, j] for i in range(10) for j in range(8)]),
                         np.array([[5.0 + 10 * i, 5.0 + 10 * j] for i in range(10) for j in range(8)]),
                         np.ones(80, bool))
    dec = decompose(shape.V, shape.F, frame, n_smooth=0)
    # Cotangent weights of the flat uv reproduce linear functions exactly.
    assert np.abs(dec.base - shape.V).max() < 1e-8 * shape.edge_length * 100
    assert np.abs(dec.detail).max() < 1e-8


def test_lattice_coordinates_round_trip_through_warp():
    rng = np.random.default_rng(20100726)
    G = np.array([[10.0, 1.0], [-2.0, 9.0]])
    ij = np.array([[i, j] for i in range(-3, 4) for j in range(-3, 4)])
    node_uv = ij @ G + rng.normal(0, 0.3, ij.shape)  # refined nodes off the ideal lattice
    uv = rng.uniform(-25, 25, (500, 2))
    frame = LatticeFrame(uv, G, np.zeros(2), ij, node_uv, np.ones(len(ij), bool))
    alpha = lattice_coordinates(frame)
    np.testing.assert_allclose(lattice_to_uv(frame, alpha), uv, atol=1e-6)
    # nodes map to their integer indices
    np.testing.assert_allclose(lattice_coordinates(frame, node_uv), ij, atol=1e-6)


def test_stamp_elements():
    G = np.array([[10.0, 0.0], [0.0, 10.0]])
    at = {k: stamp_element(k, G, height=2.0, radius=0.3) for k in ("bump", "dimple", "cross", "ring")}
    centre = np.zeros((1, 2))
    corner = np.full((1, 2), 0.5)
    assert evaluate_element(at["bump"], centre)[0] == pytest.approx(2.0, rel=0.02)
    assert evaluate_element(at["dimple"], centre)[0] == pytest.approx(-2.0, rel=0.02)
    assert evaluate_element(at["cross"], centre)[0] == pytest.approx(2.0, rel=0.02)
    assert abs(evaluate_element(at["ring"], centre)[0]) < 1e-9  # ring: zero at its centre
    assert at["ring"].heights.max() == pytest.approx(2.0, rel=0.05)
    for e in at.values():
        assert abs(evaluate_element(e, corner)[0]) < 1e-9  # compact support inside the cell
    # cross ridges run along the generators: along t1 high, along the diagonal low
    along = evaluate_element(at["cross"], np.array([[0.15, 0.0]]))[0]
    diag = evaluate_element(at["cross"], np.array([[0.15, 0.15]]))[0]
    assert along > 0.9 * 2.0 and diag < 0.1 * 2.0


def test_image_element_matches_physical_size():
    G = np.array([[10.0, 0.0], [0.0, 10.0]])
    x = np.linspace(-3, 3, 61)
    X, Y = np.meshgrid(x, x)
    img = np.exp(-(X**2 + Y**2) / 2.0) - np.exp(-9 / 2.0)
    e = image_element(img, (6.0, 6.0), G, resolution=100)
    # at physical offset (2, 0) = cell coordinates (0.2, 0): exp(-2) - exp(-4.5)
    assert evaluate_element(e, np.array([[0.2, 0.0]]))[0] == pytest.approx(np.exp(-2) - np.exp(-4.5), abs=0.01)
    assert evaluate_element(e, np.array([[0.45, 0.0]]))[0] == 0.0  # outside the 6 x 6 image


def test_element_errors():
    G = np.eye(2) * 10
    with pytest.raises(InvalidParameterError, match="'kind'"):
        stamp_element("star", G, height=1.0)
    with pytest.raises(InvalidParameterError, match="'height'"):
        stamp_element("bump", G, height=0.0)
    with pytest.raises(InvalidParameterError, match="'generators'"):
        stamp_element("bump", [[1, 0], [2, 0]], height=1.0)
    with pytest.raises(InvalidParameterError, match="'size'"):
        image_element(np.zeros((4, 4)), (0.0, 1.0), G)
    with pytest.raises(InvalidElementError, match="NaN"):
        image_element(np.full((4, 4), np.nan), (1.0, 1.0), G)


def test_decompose_errors():
    shape = synthetic.stamped_sheet(n_vertices=3_000, seed=1)
    frame = truth_frame(shape)
    with pytest.raises(InvalidParameterError, match="'method'"):
        decompose(shape.V, shape.F, frame, method="poisson")
    with pytest.raises(InvalidParameterError, match="'exclude_per_vertex'"):
        decompose(shape.V, shape.F, frame, exclude_per_vertex=np.zeros(3, bool))
    with pytest.raises(InvalidParameterError, match="'structure'"):
        decompose(shape.V[:-1], shape.F[shape.F.max(axis=1) < len(shape.V) - 1], frame)
    with pytest.raises(InvalidParameterError, match="'structure'"):
        decompose(shape.V, shape.F, "grid")
    none = RegularityResult(False, "no repeating structure", None, None, None, None, None, (),
                            np.zeros(len(shape.V), np.int32), np.full(len(shape.V), -1, np.int32))
    with pytest.raises(NoGridError, match="no repeating structure"):
        decompose(shape.V, shape.F, none)
    with pytest.raises(NoGridError, match="no validated node"):
        decompose(shape.V, shape.F, LatticeFrame(frame.uv, frame.generators, frame.origin, frame.node_ij,
                                                 frame.node_uv, np.zeros(len(frame.node_ij), bool)))
    with pytest.raises(InvalidParameterError, match="'grid'"):
        lattice_frame(RegularityResult(True, "", None, None, None, None, None, (object(),),
                                       np.zeros(1, np.int32), np.zeros(1, np.int32)), grid=3)


def test_point_to_surface_distance_exact_on_a_plane():
    rng = np.random.default_rng(20100726)
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    P = np.c_[rng.uniform(0, 1, (200, 2)), rng.normal(0, 1, 200)]
    np.testing.assert_allclose(point_to_surface_distance(P, V, F), np.abs(P[:, 2]), atol=1e-12)
    # outside the square: distance to the nearest edge / corner
    d = point_to_surface_distance(np.array([[2.0, 0.5, 0.0], [2.0, 2.0, 1.0]]), V, F)
    np.testing.assert_allclose(d, [1.0, np.sqrt(3.0)], atol=1e-12)


def test_subdivide_midpoint_preserves_surface():
    shape = synthetic.stamped_sheet(n_vertices=2_000, bend="flat", stamp="none", seed=4)
    V1, F1, (uv1,), parent = subdivide_midpoint(shape.V, shape.F, (shape.flat,))
    assert len(F1) == 4 * len(shape.F)
    area = lambda V, F: 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    assert area(V1, F1).sum() == pytest.approx(area(shape.V, shape.F).sum(), rel=1e-12)
    shift = uv1 - V1[:, :2]  # flat sheet: uv and xy differ by a translation
    np.testing.assert_allclose(shift, shift[:1].repeat(len(shift), 0), atol=1e-9)
    assert np.all(area(np.c_[uv1, np.zeros(len(uv1))], F1) > 0)
