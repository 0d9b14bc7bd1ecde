"""The numpy PLY reader/writer against plyfile (bytes and values) and pymeshlab (what it reads)."""

import numpy as np
import plyfile
import pymeshlab
import pytest

from regrid.filters import io, ply
from regrid.filters.errors import InputFileError


def _vertex_rows(n, rng):
    dt = [("x", "f8"), ("y", "f8"), ("z", "f8"), ("nx", "f4"), ("ny", "f4"), ("nz", "f4"), ("red", "u1"),
          ("green", "u1"), ("blue", "u1"), ("alpha", "u1"), ("quality", "f4"), ("label", "i4"), ("grid", "i4"),
          ("u", "f4"), ("v", "f4"), ("descriptor", "f4"), ("s16", "i2"), ("u16", "u2"), ("u32", "u4"), ("i8", "i1")]
    rows = np.empty(n, dtype=dt)
    for name, kind in dt:
        if kind.startswith("f"):
            rows[name] = rng.normal(0, 1e3, n) * rng.random(n) ** 3       # many magnitudes
        else:
            info = np.iinfo(kind)
            rows[name] = rng.integers(info.min, info.max, n, endpoint=True)
    rows["u"][:7] = np.nan
    return rows


def _faces(n_faces, n_vertices, rng, k=3):
    face = np.empty(n_faces, dtype=[("vertex_indices", "i4", (k,))])
    face["vertex_indices"] = rng.integers(0, n_vertices, (n_faces, k))
    return face


def _plyfile_write(path, elements, *, text, byte_order="=", comments=("written by regrid",)):
    """How regrid wrote PLYs before (plyfile, uchar list counts)."""
    described = []
    for name, rows in elements:
        lists = [f for f in rows.dtype.names if rows.dtype[f].shape]
        described.append(plyfile.PlyElement.describe(rows, name, len_types={f: "u1" for f in lists},
                                                      val_types={f: rows.dtype[f].base.str[1:] for f in lists}))
    plyfile.PlyData(described, text=text, byte_order=byte_order, comments=list(comments)).write(str(path))


@pytest.mark.parametrize("text", [False, True])
def test_writer_bytes_are_plyfiles(tmp_path, text):
    rng = np.random.default_rng(1)
    elements = [("vertex", _vertex_rows(300, rng)), ("face", _faces(500, 300, rng))]
    ply.write(tmp_path / "numpy.ply", elements, text=text, comments=["written by regrid"])
    _plyfile_write(tmp_path / "plyfile.ply", elements, text=text)
    assert (tmp_path / "numpy.ply").read_bytes() == (tmp_path / "plyfile.ply").read_bytes()


@pytest.mark.parametrize("text, byte_order", [(False, "<"), (False, ">"), (True, "=")])
def test_reader_values_are_plyfiles(tmp_path, text, byte_order):
    rng = np.random.default_rng(2)
    edge = np.empty(40, dtype=[("vertex1", "i4"), ("vertex2", "i4"), ("weight", "f8")])
    edge["vertex1"], edge["vertex2"], edge["weight"] = rng.integers(0, 300, (3, 40))
    elements = [("vertex", _vertex_rows(300, rng)), ("face", _faces(500, 300, rng, k=4)), ("edge", edge)]
    path = tmp_path / "in.ply"
    _plyfile_write(path, elements, text=text, byte_order=byte_order, comments=("one", "two words"))
    got, comments, is_text = ply.read(path)
    want = plyfile.PlyData.read(str(path))
    assert is_text == text and comments == ["one", "two words"]
    assert list(got) == [e.name for e in want.elements]
    for e in want.elements:
        assert list(got[e.name]) == list(e.data.dtype.names)
        for prop in e.data.dtype.names:
            a = got[e.name][prop]
            b = np.stack(e.data[prop]) if e.data.dtype[prop] == object else e.data[prop]
            assert a.dtype == b.dtype.newbyteorder("=") and a.dtype.isnative, (e.name, prop)
            np.testing.assert_array_equal(a, b, err_msg=f"{e.name}.{prop}")      # NaN == NaN here


@pytest.mark.parametrize("text", [False, True])
def test_mixed_polygons_fall_back_to_plyfile(tmp_path, text):
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], float)
    vert = np.empty(5, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    vert["x"], vert["y"], vert["z"] = V.T
    face = np.empty(2, dtype=[("vertex_indices", object)])
    face["vertex_indices"] = [np.array([0, 1, 2, 3], "i4"), np.array([1, 4, 2], "i4")]
    path = tmp_path / "mixed.ply"
    plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex"), plyfile.PlyElement.describe(face, "face")],
                    text=text).write(str(path))
    with pytest.raises(ply.VariableListLength):
        ply.read(path)
    m = io.read_mesh(path)
    np.testing.assert_array_equal(m.V, V)
    np.testing.assert_array_equal(m.F, [[1, 4, 2], [0, 1, 2], [0, 2, 3]])   # grouped by polygon size
    quads = tmp_path / "quads.ply"
    face = np.empty(1, dtype=[("vertex_indices", "i4", (4,))])
    face["vertex_indices"] = [0, 1, 2, 3]
    ply.write(quads, [("vertex", vert), ("face", face)], text=text)
    np.testing.assert_array_equal(io.read_mesh(quads).F, [[0, 1, 2], [0, 2, 3]])   # one size: no fallback


def test_truncated_and_malformed_files_name_the_file(tmp_path):
    rng = np.random.default_rng(3)
    good = tmp_path / "good.ply"
    ply.write(good, [("vertex", _vertex_rows(50, rng)), ("face", _faces(60, 50, rng))])
    data = good.read_bytes()
    (tmp_path / "cut.ply").write_bytes(data[:-5])
    with pytest.raises(InputFileError, match=r"cut\.ply: unreadable or truncated PLY file .*row 59: .*end-of-file"):
        io.read_mesh(tmp_path / "cut.ply")                  # in the faces: plyfile says where
    (tmp_path / "short.ply").write_bytes(data[:data.index(b"end_header\n") + 200])
    with pytest.raises(InputFileError, match=r"short\.ply: unreadable .*'vertex': 50 rows of .* \(truncated\)"):
        io.read_mesh(tmp_path / "short.ply")
    lengths = bytearray(data)
    lengths[data.index(b"end_header\n") + 11 + 50 * _vertex_rows(1, rng).itemsize] = 4   # first face: 4 entries
    (tmp_path / "lengths.ply").write_bytes(bytes(lengths))
    with pytest.raises(InputFileError, match=r"lengths\.ply: face indices must lie in \[0, 49\]"):   # misaligned
        io.read_mesh(tmp_path / "lengths.ply")
    text = tmp_path / "text.ply"
    ply.write(text, [("vertex", _vertex_rows(5, rng)), ("face", _faces(2, 5, rng))], text=True)
    header, body = text.read_bytes().split(b"end_header\n")
    (tmp_path / "bad.ply").write_bytes(header + b"end_header\n" + body.replace(b" ", b" x ", 1))
    with pytest.raises(InputFileError, match=r"bad\.ply: .*malformed value"):
        io.read_mesh(tmp_path / "bad.ply")
    (tmp_path / "type.ply").write_bytes(data.replace(b"property double x", b"property quad x"))
    with pytest.raises(InputFileError, match=r"type\.ply: .*header line 4: cannot parse 'property quad x'"):
        io.read_mesh(tmp_path / "type.ply")


@pytest.mark.parametrize("binary", [True, False])
def test_reads_what_pymeshlab_reads(tmp_path, plate, binary):
    """A PLY MeshLab wrote (quality, colours, normals): the numpy reader gives what pymeshlab loads."""
    V, F = plate
    rng = np.random.default_rng(4)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F.astype(np.int32), v_scalar_array=rng.integers(0, 9, len(V)).astype(float),
                               v_color_matrix=rng.integers(0, 256, (len(V), 4)) / 255.0))
    path = str(tmp_path / "meshlab.ply")
    ms.save_current_mesh(path, binary=binary, save_vertex_quality=True, save_vertex_color=True,
                         save_vertex_normal=True)
    ms2 = pymeshlab.MeshSet()
    ms2.load_new_mesh(path)
    m = ms2.current_mesh()
    got = io.read_mesh(path)
    np.testing.assert_array_equal(got.V, m.vertex_matrix())
    np.testing.assert_array_equal(got.F, m.face_matrix())
    np.testing.assert_array_equal(got.attributes["quality"], m.vertex_scalar_array())
    np.testing.assert_array_equal(got.colors, np.round(np.asarray(m.vertex_color_matrix()) * 255))
    normals = got.normals / np.linalg.norm(got.normals, axis=1, keepdims=True)
    np.testing.assert_allclose(normals, m.vertex_normal_matrix() / np.linalg.norm(m.vertex_normal_matrix(), axis=1,
                                                                                   keepdims=True), atol=1e-5)


@pytest.mark.parametrize("ascii", [False, True])
def test_labelled_ply_round_trips_through_pymeshlab(tmp_path, plate, ascii):
    """What regrid writes, pymeshlab reads as before: vertices, faces, quality = label, colours."""
    V, F = plate
    labels = np.random.default_rng(5).integers(0, 12, len(V))
    grid = np.where(labels > 0, labels % 2, -1)
    path = tmp_path / "l.ply"
    io.write_ply(path, V, F, labels=labels, grid=grid, uv=V[:, :2], descriptor=V[:, 2], ascii=ascii)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    m = ms.current_mesh()
    np.testing.assert_array_equal(m.vertex_matrix(), V)
    np.testing.assert_array_equal(m.face_matrix(), F)
    np.testing.assert_array_equal(m.vertex_scalar_array(), labels)
    from regrid.filters.meshset import label_colors

    np.testing.assert_allclose(m.vertex_color_matrix(), label_colors(labels, grid) / 255.0, atol=1e-6)
    back = io.read_mesh(path)
    for name, want in (("label", labels), ("grid", grid), ("u", V[:, 0]), ("v", V[:, 1]), ("descriptor", V[:, 2])):
        np.testing.assert_array_equal(back.attributes[name], np.asarray(want, dtype=back.attributes[name].dtype))
