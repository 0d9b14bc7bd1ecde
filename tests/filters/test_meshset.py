"""MeshSet <-> arrays: reading, writing attributes, labels and colours, layers kept."""

import numpy as np
import pymeshlab
import pytest

from regrid.errors import InvalidMeshError
from regrid.filters import meshset
from regrid.filters.errors import FilterError


def test_current_arrays_round_trip(plate_ms, plate):
    V, F = plate
    V2, F2 = meshset.current_arrays(plate_ms)
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, F)
    assert meshset.mesh_diagonal(plate_ms) == pytest.approx(np.linalg.norm(V.max(0) - V.min(0)))


def test_current_arrays_errors():
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.random.default_rng(0).random((5, 3))), mesh_name="cloud")
    with pytest.raises(InvalidMeshError, match=r"cloud: mesh has 0 faces \(a point cloud\); xyz needs"):
        meshset.current_arrays(ms, caller="xyz")


def test_attributes_overwrite_and_survive_rebuilds(plate_ms):
    n = plate_ms.current_mesh().vertex_number()
    meshset.set_vertex_attribute(plate_ms, "u", np.arange(n))
    meshset.set_vertex_attribute(plate_ms, "u", np.arange(n) * 2.0)          # replace, not fail
    meshset.set_vertex_labels(plate_ms, np.arange(n) % 4, grid=np.zeros(n))
    np.testing.assert_array_equal(meshset.get_vertex_attribute(plate_ms, "u"), np.arange(n) * 2.0)
    np.testing.assert_array_equal(meshset.get_vertex_attribute(plate_ms, "label"), np.arange(n) % 4)
    np.testing.assert_array_equal(plate_ms.current_mesh().vertex_scalar_array(), np.arange(n) % 4)
    col = plate_ms.current_mesh().vertex_color_matrix()
    np.testing.assert_allclose(col, meshset.label_colors(np.arange(n) % 4, np.zeros(n, int)) / 255.0, atol=1e-6)
    assert meshset.get_vertex_attribute(plate_ms, "nonexistent") is None
    with pytest.raises(Exception, match="attribute 'v' has 3 values"):
        meshset.set_vertex_attribute(plate_ms, "v", np.zeros(3))


def test_rebuild_keeps_layer_order(plate_ms):
    plate_ms.create_sphere(subdiv=1)
    plate_ms.set_current_mesh(0)
    n = plate_ms.current_mesh().vertex_number()
    meshset.set_vertex_labels(plate_ms, np.ones(n, int))
    assert plate_ms.mesh_number() == 2 and plate_ms.current_mesh().vertex_number() == n
    plate_ms.set_current_mesh(1)
    assert plate_ms.current_mesh().vertex_number() == 42          # icosphere, subdiv 1


def test_label_colors_distinct_and_blue_for_zero():
    c = meshset.label_colors(np.arange(0, 8))
    assert c.dtype == np.uint8 and c.shape == (8, 4)
    assert c[0, 2] > c[0, 0] and c[0, 2] > c[0, 1]                   # 0: blue
    assert len({tuple(x) for x in c}) == 8


def _layer_state(m):
    """Everything a layer holds that a rebuild could lose."""
    state = {"V": m.vertex_matrix(), "F": m.face_matrix(), "normals": m.vertex_normal_matrix(),
             "label": m.label()}
    if m.has_face_color():
        state["face_color"] = m.face_color_matrix()
    if m.has_wedge_tex_coord():
        state["wedge_uv"] = m.wedge_tex_coord_matrix()
    state["attr"] = m.vertex_custom_scalar_attribute_array("label")
    return {k: np.array(v) if not isinstance(v, str) else v for k, v in state.items()}


def test_writing_the_current_layer_keeps_the_other_layers_whole(plate):
    """Wedge texture coordinates, face colours and custom attributes of the other layers survive; their
    normals are recomputed by pymeshlab's add_mesh (no call keeps them) and keep their direction."""
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.create_sphere(subdiv=2)
    ms.compute_color_random_per_face()
    ms.compute_texcoord_parametrization_flat_plane_per_wedge()
    other = ms.current_mesh()
    other.add_vertex_custom_scalar_attribute(np.arange(other.vertex_number(), dtype=float), "label")
    before = _layer_state(ms.current_mesh())
    other_id = ms.current_mesh_id()
    V, F = plate
    ms.add_mesh(pymeshlab.Mesh(V, F.astype(np.int32)), mesh_name="plate")
    plate_id = ms.current_mesh_id()
    meshset.set_vertex_attributes(ms, {"label": np.ones(len(V))}, quality=np.ones(len(V)))
    assert meshset.mesh_ids(ms) == [other_id, plate_id] and ms.current_mesh_id() == plate_id
    assert np.all(meshset.get_vertex_attribute(ms, "label") == 1.0)
    after = _layer_state(ms.mesh(other_id))
    assert set(after) == set(before) >= {"face_color", "wedge_uv", "attr", "normals"}
    for key in set(before) - {"normals"}:
        np.testing.assert_array_equal(after[key], before[key], err_msg=key)
    unit = [N / np.linalg.norm(N, axis=1, keepdims=True) for N in (before["normals"], after["normals"])]
    assert np.min(np.sum(unit[0] * unit[1], axis=1)) > 0.99


def test_a_failing_prepare_scan_leaves_the_meshset_as_it_was(plate):
    """The cleaning steps change the mesh (duplicates removed) before the check that fails."""
    import pymeshlab

    import regrid.filters as rf

    V, F = plate
    V2 = np.vstack([V, V[:5]])  # five unreferenced duplicates: cleaning removes them
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V2, F.astype(np.int32)), mesh_name="plate")
    before = (np.array(ms.current_mesh().vertex_matrix()), np.array(ms.current_mesh().face_matrix()))
    with pytest.raises(FilterError, match="no faces left after cleaning"):
        rf.meshing_prepare_scan(ms, target_vertices=None, min_component_diameter=100.0)
    assert ms.mesh_number() == 1 and ms.current_mesh().label() == "plate"
    np.testing.assert_array_equal(ms.current_mesh().vertex_matrix(), before[0])
    np.testing.assert_array_equal(ms.current_mesh().face_matrix(), before[1])
