"""MeshSet <-> arrays: reading, writing attributes, labels and colours, layers kept."""

import numpy as np
import pymeshlab
import pytest

from regrid.errors import InvalidMeshError
from regrid.filters import meshset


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
