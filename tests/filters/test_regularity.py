"""Regularity filters on a MeshSet: scan preparation, pymeshlab geodesics, write-back."""

import numpy as np
import pymeshlab
import pytest

import regrid.filters as rf
from regrid.filters import Absolute, meshset
from regrid.errors import InvalidMeshError
from regrid.mesh import vertex_normals
from regrid.filters.errors import FilterError
from regrid.filters.regularity import (COARSE_EDGE, THIN_RATIO, THIN_SHARE, PymeshlabGeodesicSolver,
                                       prepare_decision, thin_face_share)


def test_prepare_scan_cleans_and_resamples(plate):
    V, F = plate
    n = len(V)
    # duplicates of 5 vertices (unreferenced), a far stray vertex, a tiny triangle far away
    V2 = np.vstack([V, V[:5], [[100, 100, 100]], [[60, 60, 0], [60.5, 60, 0], [60, 60.5, 0]]])
    F2 = np.vstack([F, [[n + 6, n + 7, n + 8]]])
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V2, F2.astype(np.int32)))
    rep = rf.meshing_prepare_scan(ms, prepare="on", target_vertices=6000, min_component_diameter=Absolute(5.0))
    assert rep["vertices_before"] == len(V2) and rep["faces_before"] == len(F2)
    assert rep["components_removed"] == 1
    assert rep["unreferenced_removed"] + rep["duplicates_removed"] >= 6
    assert abs(rep["vertices_after"] - 6000) <= 0.15 * 6000          # the filter's own tolerance
    Vc, Fc = meshset.current_arrays(ms)
    assert len(Vc) == rep["vertices_after"] and Vc[:, 0].max() < 41
    # well-shaped: edge lengths concentrate around the target length (isotropic remeshing)
    e = np.linalg.norm(Vc[Fc[:, [1, 2, 0]]] - Vc[Fc], axis=2).ravel()
    assert np.std(e) / np.mean(e) < 0.35


def test_prepare_scan_percentage_in_bbox_units(plate_ms):
    # the plate's diameter is its bounding-box diagonal: 90 % keeps it, 100 % removes everything
    rep = rf.meshing_prepare_scan(plate_ms, prepare="on", target_vertices=None, min_component_diameter=90.0)
    assert rep["vertices_after"] == rep["vertices_before"] and rep["components_removed"] == 0
    with pytest.raises(FilterError, match="meshing_prepare_scan: no faces left after cleaning"):
        rf.meshing_prepare_scan(plate_ms, prepare="on", target_vertices=None, min_component_diameter=100.0)


def test_pymeshlab_geodesics_match_euclidean_on_a_plate():
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(20100726)
    P = np.vstack([rng.uniform(0, 20, (1500, 2)), [[0, 0], [20, 0], [0, 20], [20, 20]]])
    F = Delaunay(P).simplices
    V = np.column_stack([P, np.zeros(len(P))])
    D = PymeshlabGeodesicSolver(V, F).distances([0, 7], out_dtype=np.float64)
    E = np.linalg.norm(V[None, :, :] - V[[0, 7]][:, None, :], axis=2)
    far = E > 2.0
    rel = np.abs(D[far] - E[far]) / E[far]
    # graph-like Dijkstra on a ~0.5 mm irregular mesh: a few % of metrication error; never cut off
    assert rel.mean() < 0.06 and D.max() >= E.max() * 0.99


def test_pymeshlab_backend_flattens_like_fast_marching(plate_ms):
    """Both geodesic backends flatten a flat plate isometrically: uv distances
    reproduce the 3D (= geodesic) distances within the backends' accuracy."""
    V, _ = meshset.current_arrays(plate_ms)
    rng = np.random.default_rng(20100726)
    a, b = rng.integers(0, len(V), (2, 400))
    far = np.linalg.norm(V[a] - V[b], axis=1) > 5.0
    for backend in ("fmm", "pymeshlab"):
        rf.compute_intrinsic_flattening(plate_ms, geodesic_backend=backend, n_landmarks=24)
        uv = np.column_stack([meshset.get_vertex_attribute(plate_ms, "u"),
                              meshset.get_vertex_attribute(plate_ms, "v")])
        ratio = np.linalg.norm(uv[a] - uv[b], axis=1)[far] / np.linalg.norm(V[a] - V[b], axis=1)[far]
        assert abs(np.median(ratio) - 1) < 0.01 and np.percentile(abs(ratio - 1), 95) < 0.03, backend


def test_detection_returns_its_details_and_no_module_keeps_state(plate_ms):
    """What the command line needs beyond a filter's dict comes back from the call, not from a global."""
    from regrid.filters import applications, regularity
    from regrid.result import summary

    fdef = rf.get_filter("compute_regularity_labels_per_vertex")
    res, detail = meshset.run_filter_with_details(plate_ms, fdef, {"n_landmarks": 60})
    assert set(detail) == {"result", "V", "F"} and len(detail["V"]) == plate_ms.current_mesh().vertex_number()
    assert res == summary(detail["result"])
    assert meshset.run_filter_with_details(plate_ms, rf.get_filter("compute_regularity_descriptor"), {})[1] is None
    for module in (regularity, applications):
        assert not [k for k, v in vars(module).items() if k.isupper() and isinstance(v, dict) and k.startswith("_")]


# ------------------------------------------------------- prepare=auto, reconstruct
def _decimated_square(n_faces=2500):
    """The synthetic 'square' sheet (5000 vertices) decimated by MeshLab's quadric edge collapse, as a
    publisher decimates a scan: about 1300 vertices, with long thin triangles. Returns (ms, shape)."""
    from regrid import synthetic

    shape = synthetic.make("square", n_vertices=5000)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(shape.V, shape.F.astype(np.int32)), mesh_name="decimated")
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=n_faces, preservenormal=True)
    return ms, shape


def test_thin_face_share_counts_faces_by_edge_over_altitude():
    # a right isosceles triangle (longest edge / altitude 2) and one 10 long, 1 high (ratio 10)
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [10, 0, 0], [20, 0, 0], [15, 1, 0]], float)
    F = np.array([[0, 1, 2], [3, 4, 5]])
    assert THIN_RATIO > 2 and thin_face_share(V, F) == 0.5
    assert thin_face_share(V, F[:1]) == 0.0 and thin_face_share(V, F[1:]) == 1.0



@pytest.mark.parametrize("seed", (0, 1))
def test_normal_noise_is_not_long_thin_triangles_but_decimation_is(seed):
    # heavy noise along the normal (0.7 of the elevation) tilts the faces of a
    # well-sampled sheet: long and thin in 3D, not in the tangent plane, so
    # auto leaves the mesh as it is; a decimated draw's slivers stay slivers
    from regrid import synthetic

    rng = np.random.default_rng(seed)
    s = synthetic.make("square", n_vertices=20_000)
    normals = vertex_normals(s.V, s.F)
    noisy = s.V + rng.normal(0.0, 0.7 * s.elevation, (len(s.V), 1)) * normals
    d = prepare_decision(noisy, s.F, mode="auto")
    assert d["thin_face_share"] < THIN_SHARE and d["applied"] is False, d
    dec = synthetic.make_decimated("nearregular_family", seed=seed)
    assert prepare_decision(dec.V, dec.F, mode="auto")["thin_face_share"] > THIN_SHARE

def test_prepare_decision_auto_resamples_coarse_or_thin_meshes_only():
    from regrid import synthetic

    fine = synthetic.make("square", n_vertices=10_000)
    d = prepare_decision(fine.V, fine.F, mode="auto")
    assert d["applied"] is False and d["why"].startswith("well sampled")
    assert d["edge_over_sqrt_area"] < COARSE_EDGE and d["thin_face_share"] < THIN_SHARE
    ms, _ = _decimated_square()
    V, F = meshset.current_arrays(ms)
    d = prepare_decision(V, F, mode="auto")
    assert d["applied"] is True and d["thin_face_share"] > THIN_SHARE and "long thin triangles" in d["why"]
    # on and off decide alone, and still say what they measured
    assert prepare_decision(fine.V, fine.F, mode="on")["applied"] is True
    off = prepare_decision(V, F, mode="off")
    assert off["applied"] is False and off["why"].startswith("prepare=off: mean edge")


def test_auto_prepare_resamples_a_decimated_sheet_and_keeps_its_relief():
    """The decimated sheet is resampled (auto), and the descriptor still shows the bumps: at the
    bump tops it is at least half the bump height and a larger multiple of its median magnitude than
    on the decimated input (resampling places vertices on the surface and adds none of its own relief)."""
    from scipy.spatial import cKDTree

    from regrid import compute_descriptor

    ms, shape = _decimated_square()
    V0, F0 = meshset.current_arrays(ms)

    def relief(V, F):
        d = compute_descriptor(V, F)
        tops = d[cKDTree(V).query(shape.nodes_xyz)[1]]
        return tops.mean() / shape.elevation, tops.mean() / np.median(np.abs(d))

    rep = rf.meshing_prepare_scan(ms, target_vertices=10_000)
    assert rep["prepare"]["mode"] == "auto" and rep["prepare"]["applied"] is True
    assert rep["vertices_before"] == len(V0) and abs(rep["vertices_after"] - 10_000) <= 0.15 * 10_000
    V, F = meshset.current_arrays(ms)
    assert thin_face_share(V, F) < THIN_SHARE / 5
    height, contrast = relief(V, F)
    assert height > 0.5 and contrast > max(2.5, relief(V0, F0)[1])


def test_auto_prepare_leaves_a_well_sampled_mesh_alone(plate):
    from regrid import synthetic

    shape = synthetic.make("square", n_vertices=10_000)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(shape.V, shape.F.astype(np.int32)), mesh_name="fine")
    rep = rf.meshing_prepare_scan(ms)
    assert rep["prepare"]["applied"] is False and rep["vertices_after"] == len(shape.V)
    np.testing.assert_array_equal(meshset.current_arrays(ms)[1], shape.F)


def _cloud_ms(n_vertices):
    from regrid import synthetic

    shape = synthetic.make("square", n_vertices=n_vertices)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=shape.V), mesh_name="cloud")
    return ms, shape


def test_prepare_scan_refuses_a_point_cloud_without_reconstruct():
    ms, _ = _cloud_ms(3000)
    with pytest.raises(InvalidMeshError, match=r"cloud: mesh has 0 faces \(a point cloud\); pass "
                                                  r"reconstruct=True \(--reconstruct\)"):
        rf.meshing_prepare_scan(ms)
    assert ms.current_mesh().face_number() == 0                   # left as it was


def test_prepare_scan_reconstructs_a_point_cloud_by_ball_pivoting():
    from regrid.mesh import boundary_edges, connected_components

    ms, shape = _cloud_ms(3000)
    rep = rf.meshing_prepare_scan(ms, reconstruct=True, prepare="off")
    rec = rep["reconstruction"]
    assert rec["method"] == "ball pivoting" and rec["normals_computed"] and rec["points"] == len(shape.V)
    V, F = meshset.current_arrays(ms)
    # one sheet: one component, an open boundary, and about 2 triangles per point as on any triangulated disc
    assert len(np.unique(connected_components(F, len(V))[1][np.unique(F)])) == 1
    assert len(boundary_edges(F)) > 0 and abs(len(F) - 2 * len(V)) < 0.05 * 2 * len(V)
    assert np.isclose(rec["ball_radius"], 2.0 * rec["point_spacing"]) and rep["vertices_after"] == len(V)
