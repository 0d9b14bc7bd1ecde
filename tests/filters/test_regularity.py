"""Regularity filters on a MeshSet: scan preparation, pymeshlab geodesics, write-back."""

import numpy as np
import pymeshlab
import pytest

import regrid.filters as rf
from regrid.filters import Absolute, meshset
from regrid.filters.errors import FilterError
from regrid.filters.regularity import PymeshlabGeodesicSolver


def test_prepare_scan_cleans_and_resamples(plate):
    V, F = plate
    n = len(V)
    # duplicates of 5 vertices (unreferenced), a far stray vertex, a tiny triangle far away
    V2 = np.vstack([V, V[:5], [[100, 100, 100]], [[60, 60, 0], [60.5, 60, 0], [60, 60.5, 0]]])
    F2 = np.vstack([F, [[n + 6, n + 7, n + 8]]])
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V2, F2.astype(np.int32)))
    rep = rf.meshing_prepare_scan(ms, target_vertices=6000, min_component_diameter=Absolute(5.0))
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
    rep = rf.meshing_prepare_scan(plate_ms, target_vertices=None, min_component_diameter=90.0)
    assert rep["vertices_after"] == rep["vertices_before"] and rep["components_removed"] == 0
    with pytest.raises(FilterError, match="meshing_prepare_scan: no faces left after cleaning"):
        rf.meshing_prepare_scan(plate_ms, target_vertices=None, min_component_diameter=100.0)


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
