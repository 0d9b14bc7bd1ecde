"""Detail substitution and regularisation, shown on detected grids (paper fig. 7).

Bars (issue): substituting bumps by dimples and running detection again gives
the same lattice (generators within 1 %) and the new element (detail sign
flipped at the nodes); regularising a sheet whose stamps vary by +-30 % in
height brings the variation below +-5 % while the base moves by < 2 % of the
stamp elevation.
"""

import numpy as np
import pytest

from regrid import detect_regularity, synthetic
from regrid.errors import InvalidElementError, NoGridError
from regrid.applications.decomposition import decompose
from regrid.applications.elements import stamp_element
from regrid.applications.detail_substitution import regularize_detail, substitute_detail
from regrid.errors import InvalidParameterError
from tests.regrid._app_helpers import gram, true_heights, truth_frame

N_VERTICES = 8_000
N_LANDMARKS = 150


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bumps_to_dimples_keeps_the_lattice(seed):
    shape = synthetic.stamped_sheet(n_vertices=N_VERTICES, seed=seed, stamp="bump")
    before = detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=seed)
    assert before.detected
    G = before.grids[0].generators
    dimple = stamp_element("dimple", G, height=shape.elevation, radius=0.3)
    out = substitute_detail(shape.V, shape.F, before, dimple)
    assert out.changed_per_vertex.mean() > 0.8  # nearly every vertex lies in a validated cell
    after = detect_regularity(out.V, shape.F, n_landmarks=N_LANDMARKS, seed=seed)
    assert after.detected
    g0, g1 = gram(G), gram(after.grids[0].generators)
    # generators within 1 %: squared lengths within 2 %, and the cross term
    assert np.all(np.abs(g1[:2] - g0[:2]) <= 0.02 * g0[:2])
    assert abs(g1[2] - g0[2]) <= 0.02 * g0[0]
    # The new element: detail at the re-detected nodes is negative, about -elevation
    dec = decompose(out.V, shape.F, after)
    amp = dec.element.amplitude
    # |amp| = elevation within the piecewise-linear sampling error at the cap's
    # bottom, |f''| h^2 / 8 with f'' = 2 (pi / (2 r))^2 elevation, plus 2 %
    # (0.127 at 8K; the true dimpled sheet measures -0.893 on seed 1 with the
    # same lattice, the substituted one -0.896)
    curvature = 2 * (np.pi / (2 * shape.stamp_radius)) ** 2 * shape.elevation
    tol = curvature * shape.edge_length**2 / 8 + 0.02 * shape.elevation
    assert amp < 0 and abs(amp + shape.elevation) < tol
    at_nodes = dec.detail[after.node_vertex[0][after.elements[0].validated]]
    assert np.mean(at_nodes < -0.5 * shape.elevation) >= 0.95
    # against the truth: the result is the dimpled sheet to within 10 % of the elevation (RMS)
    truth = synthetic.stamped_sheet(n_vertices=N_VERTICES, seed=seed, stamp="dimple")
    assert np.allclose(truth.flat, shape.flat)  # same triangulation
    rms = np.sqrt(np.mean(np.sum((out.V - truth.V) ** 2, axis=1)))
    assert rms < 0.1 * shape.elevation


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 4])
def test_regularize_removes_height_variation(seed):
    # 15K vertices (edge ~0.9, stamp radius ~3.3 edges): at 8K the height
    # measurement itself (least squares against the exact profile at the
    # vertices) scatters by ~4.5 % even with the true lattice.
    shape = synthetic.stamped_sheet(n_vertices=15_000, seed=seed, element_heights=(0.7, 1.3))
    h0 = true_heights(shape, shape.V)
    assert np.abs(h0 / np.median(h0) - 1).max() > 0.2  # the input does vary by ~ +-30 %
    result = detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=seed)
    assert result.detected
    out = regularize_detail(shape.V, shape.F, result)
    h1 = true_heights(shape, out.V)
    # elements of the true nodes whose cell was validated (the others are kept as they were)
    validated_xyz = result.node_xyz[0][result.elements[0].validated]
    near = np.min(np.linalg.norm(shape.nodes_xyz[:, None] - validated_xyz[None], axis=2), axis=1)
    kept = near < 0.35 * np.linalg.norm(shape.generators, axis=1).min()
    assert kept.mean() > 0.9
    dev = np.abs(h1[kept] / np.median(h1[kept]) - 1)
    # from +-30 % to the bar: every element within +-5 % (worst measured
    # 3.1-3.8 % on seeds 3-5, RMS 1.2-1.3 %: the base is fixed off the element's
    # support, so it is interpolated only across the footprints and the
    # remaining deviation is that interpolation error), RMS below 3 %
    assert np.sqrt(np.mean(dev**2)) < 0.03
    assert dev.max() < 0.05
    # the base does not move: same lattice, base re-computed on the output
    dec0 = out.decomposition
    dec1 = decompose(out.V, shape.F, result)
    assert np.abs(np.einsum("ij,ij->i", dec1.base - dec0.base, dec0.normals)).max() < 0.02 * shape.elevation
    # and away from the stamps the surface is where it was
    outside = np.min(np.linalg.norm(shape.flat[:, None] - shape.nodes_flat[None], axis=2), axis=1) > 1.3 * shape.stamp_radius
    assert np.abs(np.linalg.norm(out.V - shape.V, axis=1)[outside]).max() < 0.05 * shape.elevation


def test_substitution_errors():
    shape = synthetic.stamped_sheet(n_vertices=3_000, seed=1)
    frame = truth_frame(shape)
    with pytest.raises(InvalidParameterError, match="'element'"):
        substitute_detail(shape.V, shape.F, frame, "dimple")
    bad = stamp_element("bump", frame.generators, height=1.0)
    bad = type(bad)(np.full((4, 4), np.nan), bad.generators)
    with pytest.raises(InvalidElementError, match="NaN"):
        substitute_detail(shape.V, shape.F, frame, bad)
    with pytest.raises(InvalidParameterError, match="'band'"):
        regularize_detail(shape.V, shape.F, frame, band=-1.0)
    empty = type(frame)(frame.uv, frame.generators, frame.origin, frame.node_ij, frame.node_uv,
                        np.zeros(len(frame.node_ij), bool))
    with pytest.raises(NoGridError, match="no validated node"):
        regularize_detail(shape.V, shape.F, empty)


def test_substitution_keeps_input_and_unvalidated_cells():
    shape = synthetic.stamped_sheet(n_vertices=4_000, seed=5)
    frame = truth_frame(shape)
    validated = np.arange(len(frame.node_ij)) % 2 == 0  # every other element only
    frame = type(frame)(frame.uv, frame.generators, frame.origin, frame.node_ij, frame.node_uv, validated)
    V0 = shape.V.copy()
    out = substitute_detail(shape.V, shape.F, frame, stamp_element("ring", frame.generators, height=0.5))
    np.testing.assert_array_equal(shape.V, V0)
    np.testing.assert_array_equal(out.V[~out.changed_per_vertex], shape.V[~out.changed_per_vertex])
    assert np.abs(out.V[out.changed_per_vertex] - shape.V[out.changed_per_vertex]).max() > 0.3
