"""Scan completion on a detected grid (paper fig. 8).

Bar (issue): cut holes totalling ~20 % of the area (some covering whole
elements) from a synthetic sheet with a known intact version, fill them with
pymeshlab's ``meshing_close_holes`` (tests may use pymeshlab; regrid/ does
not), detect, complete: RMS distance of the filled regions to the intact
surface <= 20 % of the stamp elevation and >= 3x lower than the fill alone.
"""

import numpy as np
import pytest

from regrid import detect_regularity, synthetic
from regrid.applications.scan_completion import complete_scan, refine_filled
from regrid.errors import InvalidParameterError
from regrid.mesh import boundary_loops
from tests.regrid._app_helpers import cut_holes, rms_to, truth_frame

pytest.importorskip("pymeshlab")
from regrid.filters.applications import close_holes  # noqa: E402  (the filter layer's MeshLab fill)


@pytest.mark.parametrize(
    "seed, refine_in_pymeshlab",
    # ~15 s each (MeshLab hole filling and refinement); .ci/run runs them with -m slow
    [pytest.param(0, True, marks=pytest.mark.slow), pytest.param(1, True, marks=pytest.mark.slow), pytest.param(2, True, marks=pytest.mark.slow), pytest.param(0, False, marks=pytest.mark.slow)],
)
def test_completion_beats_smooth_fill(seed, refine_in_pymeshlab):
    intact = synthetic.stamped_sheet(n_vertices=12_000, seed=seed)
    V, F, r = cut_holes(intact, seed=seed)
    assert r > 2 * intact.stamp_radius  # each hole swallows at least one whole element
    V2, F2, filled, new_faces = close_holes(V, F, edge_length=intact.edge_length if refine_in_pymeshlab else None)
    assert len(boundary_loops(F2)) == 1  # only the outer border is left
    if refine_in_pymeshlab:
        result = detect_regularity(V2, F2, n_landmarks=150, seed=seed)
    else:
        # The coarse fill adds no vertex (checked), so the detection of the
        # holey scan is also one of the filled mesh; detection on the coarse
        # fill's long slivers is slow (reported to the lead).
        assert len(V2) == len(V) and np.array_equal(V2, V)
        result = detect_regularity(V, F, n_landmarks=150, seed=seed)
    assert result.detected
    healed = complete_scan(V2, F2, filled, result)
    filled_faces = healed.filled_per_vertex[healed.F].all(axis=1)
    rms_fill = rms_to(intact, V2, F2, new_faces)
    rms_healed = rms_to(intact, healed.V, healed.F, filled_faces)
    assert rms_healed <= 0.2 * intact.elevation
    assert rms_healed * 3 <= rms_fill
    # the healthy scan away from the seams is untouched
    far = healed.weight_per_vertex == 0
    n_old = len(V2)
    np.testing.assert_array_equal(healed.V[:n_old][far[:n_old]], V2[far[:n_old]])
    assert len(boundary_loops(healed.F)) == 1  # refinement kept the mesh closed over the holes


def test_refine_filled_reaches_edge_length_with_good_triangles():
    intact = synthetic.stamped_sheet(n_vertices=5_000, seed=4, bend="flat")
    V, F, _ = cut_holes(intact, fraction=0.1, n_holes=2, seed=4)
    V2, F2, filled, _ = close_holes(V, F)
    uv = V2[:, :2]  # flat sheet: xy is a valid flattening
    V3, F3, filled3, uv3 = refine_filled(V2, F2, filled, uv, edge_length=intact.edge_length)
    fm = filled3[F3].all(axis=1)
    E = np.concatenate([F3[fm][:, [0, 1]], F3[fm][:, [1, 2]], F3[fm][:, [2, 0]]])
    lengths = np.linalg.norm(uv3[E[:, 0]] - uv3[E[:, 1]], axis=1)
    assert lengths.max() <= 1.5 * intact.edge_length * 1.0001  # split until <= 1.5 h
    P = uv3[F3]
    a, b, c = P[:, 1] - P[:, 0], P[:, 2] - P[:, 1], P[:, 0] - P[:, 2]
    cross = a[:, 0] * (-c[:, 1]) - a[:, 1] * (-c[:, 0])
    assert np.all(cross > 0)  # no triangle flipped in the plane
    cosines = []
    for x, y in ((a, -c), (b, -a), (c, -b)):
        cosines.append(np.einsum("ij,ij->i", x, y) / np.linalg.norm(x, axis=1) / np.linalg.norm(y, axis=1))
    min_angle = np.degrees(np.arccos(np.clip(np.max(cosines, axis=0), -1, 1)))
    assert np.median(min_angle[fm]) > 35  # Delaunay flips + relaxation: well-shaped fill


def test_completion_errors():
    intact = synthetic.stamped_sheet(n_vertices=3_000, seed=1)
    frame = truth_frame(intact)
    with pytest.raises(InvalidParameterError, match="'filled_per_vertex'"):
        complete_scan(intact.V, intact.F, np.zeros(5, bool), frame)
    with pytest.raises(InvalidParameterError, match="'feather'"):
        complete_scan(intact.V, intact.F, np.zeros(len(intact.V), bool), frame, feather=-1.0)
    with pytest.raises(InvalidParameterError, match="'refine'"):
        complete_scan(intact.V, intact.F, np.zeros(len(intact.V), bool), frame, refine=1)
    with pytest.raises(InvalidParameterError, match="'fill_method'"):
        complete_scan(intact.V, intact.F, np.zeros(len(intact.V), bool), frame, fill_method="cubic")
