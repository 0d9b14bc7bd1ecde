"""PLY/OBJ/STL/OFF reading, labelled-PLY writing, round trips with other readers, file errors."""

import os

import numpy as np
import pymeshlab
import pytest

from regrid.filters import io
from regrid.filters.errors import InputFileError


@pytest.fixture
def labelled(plate):
    V, F = plate
    rng = np.random.default_rng(20100726)
    labels = rng.integers(0, 9, len(V)).astype(np.int32)
    grid = np.where(labels > 0, 0, -1).astype(np.int32)
    uv = V[:, :2].copy()
    uv[:10] = np.nan                                     # not flattened
    desc = V[:, 2] - V[:, 2].mean()
    return V, F, labels, grid, uv, desc


@pytest.mark.parametrize("ascii", [False, True])
def test_ply_round_trip_regrid(tmp_path, labelled, ascii):
    V, F, labels, grid, uv, desc = labelled
    path = tmp_path / "out.ply"
    io.write_ply(path, V, F, labels=labels, grid=grid, uv=uv, descriptor=desc, ascii=ascii)
    m = io.read_mesh(path)
    np.testing.assert_array_equal(m.V, V)                # doubles: exact
    np.testing.assert_array_equal(m.F, F)
    np.testing.assert_array_equal(m.attributes["label"], labels)
    np.testing.assert_array_equal(m.attributes["quality"], labels.astype(np.float32))
    np.testing.assert_array_equal(m.attributes["grid"], grid)
    np.testing.assert_array_equal(m.attributes["u"], uv[:, 0].astype(np.float32))   # NaN == NaN here
    np.testing.assert_allclose(m.attributes["descriptor"], desc, rtol=1e-6, atol=1e-6)   # float32
    from regrid.filters.meshset import label_colors

    np.testing.assert_array_equal(m.colors, label_colors(labels, grid))   # one colour family per grid
    assert np.all(m.colors[labels == 0, 2] > m.colors[labels == 0, 0])     # label 0 is blue


def test_ply_properties_types(tmp_path, labelled):
    import plyfile

    V, F, labels, grid, uv, desc = labelled
    path = tmp_path / "out.ply"
    io.write_ply(path, V, F, labels=labels, grid=grid, uv=uv, descriptor=desc)
    ply = plyfile.PlyData.read(str(path))
    assert not ply.text                                  # binary by default
    dt = ply["vertex"].data.dtype
    for name, kind in [("red", "u1"), ("alpha", "u1"), ("quality", "f4"), ("label", "i4"), ("grid", "i4"),
                       ("u", "f4"), ("v", "f4"), ("descriptor", "f4"), ("nx", "f4")]:
        assert dt[name].str.endswith(kind), name
    face_prop = ply["face"].properties[0]
    assert face_prop.name == "vertex_indices" and face_prop.len_dtype.endswith("u1") \
        and face_prop.val_dtype.endswith("i4")


def test_pymeshlab_reads_quality_and_colour(tmp_path, labelled):
    V, F, labels, *_ = labelled
    path = tmp_path / "out.ply"
    io.write_ply(path, V, F, labels=labels)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    m = ms.current_mesh()
    np.testing.assert_array_equal(m.vertex_scalar_array(), labels)
    from regrid.filters.meshset import label_colors

    np.testing.assert_allclose(m.vertex_color_matrix(), label_colors(labels) / 255.0, atol=1e-6)


def test_trimesh_reads_named_properties(tmp_path, labelled):
    V, F, labels, grid, uv, desc = labelled
    path = tmp_path / "out.ply"
    io.write_ply(path, V, F, labels=labels, grid=grid, uv=uv, descriptor=desc)
    trimesh = pytest.importorskip("trimesh")
    with np.errstate(invalid="ignore"):                  # trimesh hashes the NaN u, v
        tm = trimesh.load(str(path), process=False)
    np.testing.assert_array_equal(tm.metadata["_ply_raw"]["vertex"]["data"]["label"], labels)
    np.testing.assert_array_equal(np.asarray(tm.faces), F)


def test_open3d_reads_named_properties(tmp_path, labelled):
    V, F, labels, grid, uv, desc = labelled
    path = tmp_path / "out.ply"
    io.write_ply(path, V, F, labels=labels, grid=grid, uv=uv, descriptor=desc)
    o3d = pytest.importorskip("open3d", exc_type=ImportError)
    # Open3D's tensor triangle-mesh reader keeps only positions, normals and
    # colours; its tensor point-cloud reader keeps every named vertex property.
    cloud = o3d.t.io.read_point_cloud(str(path))
    np.testing.assert_array_equal(cloud.point["label"].numpy().ravel(), labels)
    np.testing.assert_array_equal(cloud.point["grid"].numpy().ravel(), grid)
    np.testing.assert_allclose(cloud.point["descriptor"].numpy().ravel(), desc, atol=1e-5)
    np.testing.assert_allclose(cloud.point["u"].numpy().ravel(), uv[:, 0], atol=1e-5, equal_nan=True)
    mesh = o3d.t.io.read_triangle_mesh(str(path))
    np.testing.assert_array_equal(mesh.triangle.indices.numpy(), F)


@pytest.mark.parametrize("ext", [".obj", ".stl", ".off"])
def test_other_formats_via_pymeshlab(tmp_path, plate, ext):
    V, F = plate
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F.astype(np.int32)))
    path = tmp_path / f"m{ext}"
    ms.save_current_mesh(str(path))
    m = io.read_mesh(path)
    assert len(m.F) == len(F)
    # STL stores triangle soup; pymeshlab merges it back, positions kept in float32.
    assert np.allclose(np.sort(m.V, axis=0), np.sort(V, axis=0), atol=1e-4) or ext == ".stl"


def _write(path, text, mode="w"):
    with open(path, mode) as fh:
        fh.write(text)
    return path


def test_read_errors_name_file_and_problem(tmp_path, plate):
    V, F = plate
    with pytest.raises(InputFileError, match=r"^nope\.ply: no such file\.$"):
        io.read_mesh(tmp_path / "nope.ply")
    with pytest.raises(InputFileError, match=r"mesh\.xyz: unsupported mesh file extension '\.xyz'"):
        io.read_mesh(_write(tmp_path / "mesh.xyz", "1 2 3\n"))
    good = tmp_path / "good.ply"
    io.write_ply(good, V, F)
    data = good.read_bytes()
    with pytest.raises(InputFileError, match=r"cut\.ply: unreadable or truncated PLY file"):
        io.read_mesh(_write(tmp_path / "cut.ply", data[: len(data) // 2], "wb"))
    with pytest.raises(InputFileError, match=r"empty\.ply: file is empty"):
        io.read_mesh(_write(tmp_path / "empty.ply", ""))
    with pytest.raises(InputFileError, match=r"junk\.obj: "):
        io.read_mesh(_write(tmp_path / "junk.obj", "\x00\x01garbage"))
    io.write_ply(tmp_path / "cloud.ply", V, np.zeros((0, 3), int))
    with pytest.raises(InputFileError, match=r"cloud\.ply: mesh has 0 faces \(a point cloud\)"):
        io.read_mesh(tmp_path / "cloud.ply")
    Vn = V.copy()
    Vn[3] = np.nan
    io.write_ply(tmp_path / "nan.ply", Vn, F, normals=np.zeros_like(V))
    with pytest.raises(InputFileError, match=r"nan\.ply: 1 of \d+ vertices have NaN"):
        io.read_mesh(tmp_path / "nan.ply")
    hdr = "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n" \
          "element face 0\nproperty list uchar int vertex_indices\nend_header\n"
    with pytest.raises(InputFileError, match=r"nov\.ply: mesh has 0 vertices; regrid needs a triangle mesh"):
        io.read_mesh(_write(tmp_path / "nov.ply", hdr))


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError, match="boom"):
        with io.atomic_path(target) as tmp:
            _write(tmp, "partial")
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []
    io.write_json(target, {"a": np.float64(1.5), "b": np.array([1, 2]), "c": float("nan")})
    assert target.read_text().replace(" ", "").replace("\n", "") == '{"a":1.5,"b":[1,2],"c":null}'
    assert os.listdir(tmp_path) == ["out.json"]
    assert (os.stat(target).st_mode & 0o644) == 0o644


def test_stale_temporaries_of_a_killed_write_are_removed(tmp_path):
    target = tmp_path / "a.ply"
    with io.atomic_path(target) as tmp:                       # as a killed process leaves it
        _write(tmp, "partial")
        leftover = os.path.basename(tmp)
        os.link(tmp, tmp_path / "keep")                       # survive the context's own clean-up
    os.replace(tmp_path / "keep", tmp_path / leftover)
    os.remove(target)
    for other in (".a.b.12345678.tmp.ply", ".a.1234567.tmp.ply", "a.ply.bak", ".a.12345678.tmp.json"):
        _write(tmp_path / other, "not ours")                  # another file's temporary, or not atomic_path's
    assert io.remove_stale_temporaries(target) == [leftover]
    assert sorted(os.listdir(tmp_path)) == sorted([".a.b.12345678.tmp.ply", ".a.1234567.tmp.ply", "a.ply.bak",
                                                   ".a.12345678.tmp.json"])


def test_load_meshset_keeps_regrid_attributes(tmp_path, labelled):
    from regrid.filters import meshset

    V, F, labels, grid, uv, desc = labelled
    path = tmp_path / "l.ply"
    io.write_ply(path, V, F, labels=labels, grid=grid, uv=uv, descriptor=desc)
    ms, _ = io.load_meshset(path)
    np.testing.assert_array_equal(meshset.get_vertex_attribute(ms, "label"), labels)
    np.testing.assert_array_equal(ms.current_mesh().vertex_scalar_array(), labels)
    np.testing.assert_allclose(meshset.get_vertex_attribute(ms, "v")[10:], uv[10:, 1], atol=1e-4)
