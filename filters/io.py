"""Mesh files: read PLY/OBJ/STL/OFF, write labelled PLYs, write every output atomically.

PLY files are read and written with numpy (:mod:`.ply`; plyfile reads
files with mixed polygon sizes), so regrid's own per-vertex properties
(``quality``, ``label``, ``grid``, ``u``, ``v``, ``descriptor``, colours)
survive a round trip with their types (pymeshlab drops extra vertex
properties and writes custom attributes only as doubles); the other formats
are loaded by pymeshlab. Every output goes to a temporary
file in the target directory and is then moved into place with
``os.replace``, so a failed run never leaves a partial file.
"""

import contextlib
import json
import os
import re
import tempfile
from dataclasses import dataclass, field

import numpy as np

from .errors import InputFileError
from .vertex_attributes import ATTRIBUTES, VERTEX_ATTRIBUTES

__all__ = [
    "MESH_EXTENSIONS",
    "MeshFile",
    "read_mesh",
    "load_meshset",
    "meshset_of",
    "write_ply",
    "write_json",
    "atomic_path",
    "atomic_paths",
    "remove_stale_temporaries",
    "check_output_path",
]

MESH_EXTENSIONS = (".ply", ".obj", ".stl", ".off")
_PLY_SCALARS = ("quality",) + ATTRIBUTES


@dataclass
class MeshFile:
    """A mesh read from a file: ``V`` (n,3) float64, ``F`` (m,3) int64, per-vertex extras.

    attributes : dict name -> (n,) array of the regrid properties found
        (``quality`` and those of :data:`.vertex_attributes.VERTEX_ATTRIBUTES`).
    colors : (n, 4) uint8 RGBA or None. normals : (n, 3) float64 or None.
    """

    path: str
    V: np.ndarray
    F: np.ndarray
    attributes: dict = field(default_factory=dict)
    colors: np.ndarray | None = None
    normals: np.ndarray | None = None


def _name(path):
    return os.path.basename(str(path)) or str(path)


def _check_extension(path, allowed, what):
    ext = os.path.splitext(str(path))[1].lower()
    if ext not in allowed:
        raise InputFileError(
            f"{_name(path)}: unsupported {what} extension {ext or '(none)'!r}; expected one of "
            + ", ".join(allowed) + "."
        )
    return ext


def read_mesh(path, *, allow_points=False):
    """Read a triangle mesh file; raise InputFileError naming the file and the problem.

    ``allow_points=True`` also accepts a point cloud (a file without faces: ``F`` is (0, 3)).

    Raises
    ------
    InputFileError
        Missing file, wrong extension, unreadable or truncated file, empty
        mesh, point cloud (no faces), NaN/infinite coordinates, bad indices.
    """
    path = os.fspath(path)
    ext = _check_extension(path, MESH_EXTENSIONS, "mesh file")
    if not os.path.exists(path):
        raise InputFileError(f"{_name(path)}: no such file.")
    if not os.path.isfile(path):
        raise InputFileError(f"{_name(path)}: not a regular file.")
    if os.path.getsize(path) == 0:
        raise InputFileError(f"{_name(path)}: file is empty (0 bytes).")
    if ext == ".ply":
        mesh = _read_ply(path)
    else:
        mesh = _read_pymeshlab(path)
    _check_arrays(mesh, allow_points=allow_points)
    return mesh


def _read_ply(path):
    from . import ply as plyio

    try:
        try:
            elements, _, _ = plyio.read(path)
        except plyio.VariableListLength:
            elements = _read_plyfile(path)                 # mixed polygon sizes: plyfile reads row by row
        if "vertex" not in elements:
            raise InputFileError(f"{_name(path)}: PLY file has no 'vertex' element.")
        vert = elements["vertex"]
        missing = [c for c in ("x", "y", "z") if c not in vert]
        if missing:
            raise InputFileError(f"{_name(path)}: PLY vertices have no {', '.join(missing)} property.")
        V = np.column_stack([np.asarray(vert[c], dtype=np.float64) for c in ("x", "y", "z")])
        F = np.zeros((0, 3), dtype=np.int64)
        face = elements.get("face", {})
        if face and len(next(iter(face.values()))):
            key = "vertex_indices" if "vertex_indices" in face else (
                "vertex_index" if "vertex_index" in face else None)
            if key is None:
                raise InputFileError(f"{_name(path)}: PLY faces have no 'vertex_indices' property.")
            F = _triangulate(face[key])
    except InputFileError:
        raise
    except Exception as exc:  # a malformed file raises many types (ply.PlyError, plyfile's, numpy's)
        raise InputFileError(f"{_name(path)}: unreadable or truncated PLY file ({type(exc).__name__}: "
                             f"{str(exc).strip() or 'no details'}).") from exc
    attributes = {a: np.asarray(vert[a]) for a in _PLY_SCALARS if a in vert}
    colors = None
    if all(c in vert for c in ("red", "green", "blue")):
        cols = [np.asarray(vert[c]) for c in ("red", "green", "blue")]
        cols.append(np.asarray(vert["alpha"]) if "alpha" in vert else np.full(len(V), 255))
        colors = _to_uint8(np.column_stack(cols))
    normals = None
    if all(c in vert for c in ("nx", "ny", "nz")):
        normals = np.column_stack([np.asarray(vert[c], dtype=np.float64) for c in ("nx", "ny", "nz")])
    return MeshFile(path, V, F, attributes, colors, normals)


def _read_plyfile(path):
    """Elements as :func:`.ply.read` returns them, read by plyfile (any list lengths; lists stay ragged)."""
    import plyfile

    data = plyfile.PlyData.read(path)
    return {e.name: {p: e.data[p] for p in e.data.dtype.names or ()} for e in data.elements}


def _to_uint8(c):
    c = np.asarray(c)
    if np.issubdtype(c.dtype, np.floating) and c.size and c.max() <= 1.0:
        c = c * 255.0
    return np.clip(np.round(c), 0, 255).astype(np.uint8)


def _triangulate(faces):
    """Polygon index lists -> triangles (fan); vectorised per polygon size."""
    if isinstance(faces, np.ndarray) and faces.ndim == 2:     # one polygon size (numpy reader)
        faces = np.asarray(faces, dtype=np.int64)
        k = faces.shape[1]
        if k == 3:
            return faces
        if k < 3:
            return np.zeros((0, 3), dtype=np.int64)
        return np.concatenate([faces[:, [0, j, j + 1]] for j in range(1, k - 1)])
    faces = list(faces)
    sizes = np.array([len(f) for f in faces])
    if sizes.size and np.all(sizes == 3):
        return np.asarray(np.stack(faces), dtype=np.int64)
    tris = []
    for k in np.unique(sizes):
        if k < 3:
            continue
        block = np.asarray(np.stack([faces[i] for i in np.flatnonzero(sizes == k)]), dtype=np.int64)
        for j in range(1, k - 1):
            tris.append(block[:, [0, j, j + 1]])
    return np.concatenate(tris) if tris else np.zeros((0, 3), dtype=np.int64)


def _read_pymeshlab(path):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(path)
    except pymeshlab.PyMeshLabException as exc:
        raise InputFileError(f"{_name(path)}: unreadable or truncated mesh file "
                             f"({str(exc).strip().splitlines()[0] if str(exc).strip() else 'no details'}).") from exc
    m = ms.current_mesh()
    V = np.array(m.vertex_matrix(), dtype=np.float64)
    F = np.array(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
    colors = _to_uint8(np.array(m.vertex_color_matrix())) if m.has_vertex_color() and len(V) else None
    attributes = {}
    if m.has_vertex_scalar():
        attributes["quality"] = np.array(m.vertex_scalar_array())
    return MeshFile(path, V, F, attributes, colors, None)


def _check_arrays(mesh, *, allow_points=False):
    from regrid.mesh import mesh_problem  # numba and scipy load only once a mesh is read

    F = mesh.F
    if allow_points and np.asarray(F).size == 0:
        F = np.zeros((1, 3), dtype=np.int64)        # a point cloud: check the vertices only
    problem = mesh_problem(mesh.V, F)
    if problem is not None:
        raise InputFileError(f"{_name(mesh.path)}: {problem}.")


def load_meshset(path, *, allow_points=False):
    """A ``pymeshlab.MeshSet`` holding the file's mesh (regrid attributes kept), and the MeshFile."""
    mesh = read_mesh(path, allow_points=allow_points)
    return meshset_of(mesh), mesh


def meshset_of(mesh):
    """A ``pymeshlab.MeshSet`` holding a :class:`MeshFile` (regrid attributes kept), named after its file."""
    import pymeshlab

    from . import meshset

    path = mesh.path
    ms = pymeshlab.MeshSet()
    extras = {k: v for k, v in mesh.attributes.items() if k in meshset.ATTRIBUTES}
    meshset.add_mesh(ms, mesh.V, mesh.F, name=os.path.splitext(_name(path))[0], attributes=extras,
                     quality=mesh.attributes.get("quality"), colors=mesh.colors, normals=mesh.normals)
    return ms


def check_output_path(path, allowed, what="output file"):
    """Check an output path before any work: extension and an existing, writable directory."""
    path = os.fspath(path)
    _check_extension(path, allowed, what)
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise InputFileError(f"{_name(path)}: output directory {d!r} does not exist.")
    if not os.access(d, os.W_OK):
        raise InputFileError(f"{_name(path)}: output directory {d!r} is not writable.")
    if os.path.isdir(path):
        raise InputFileError(f"{_name(path)}: output path is a directory.")
    return path


def _temporary_affixes(path):
    """The directory, prefix and suffix of :func:`atomic_path`'s temporary names for ``path``."""
    path = os.fspath(path)
    base, ext = os.path.splitext(os.path.basename(path))
    return os.path.dirname(os.path.abspath(path)), f".{base}.", f".tmp{ext}"


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; move it to ``path`` only if the block succeeds."""
    with atomic_paths([path]) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_paths(paths):
    """Yield one temporary path next to each of ``paths`` (None stays None); move them all into place
    only if the block succeeds, so a failure in any output leaves every path as it was."""
    made = []
    try:
        umask = os.umask(0)
        os.umask(umask)
        for path in paths:
            if not path:                            # None (or "") is an output not asked for
                made.append(None)
                continue
            d, prefix, suffix = _temporary_affixes(path)
            fd, tmp = tempfile.mkstemp(dir=d, prefix=prefix, suffix=suffix)
            os.close(fd)
            made.append(tmp)
            os.chmod(tmp, 0o666 & ~umask)          # mkstemp creates 0600; outputs get normal modes
        yield list(made)
        for path, tmp in zip(paths, made):
            if tmp:
                os.replace(tmp, os.fspath(path))
    finally:
        for tmp in made:
            if tmp is not None and os.path.exists(tmp):
                os.remove(tmp)


def remove_stale_temporaries(path):
    """Remove the temporary files :func:`atomic_path` left for ``path`` in a killed process; returns their names.

    Only names of the exact form ``atomic_path`` makes (``.BASE.XXXXXXXX.tmpEXT``) are removed.
    """
    d, prefix, suffix = _temporary_affixes(path)
    pattern = re.compile(re.escape(prefix) + r"[a-z0-9_]{8}" + re.escape(suffix))
    removed = []
    with contextlib.suppress(FileNotFoundError):
        for name in os.listdir(d):
            if pattern.fullmatch(name):
                with contextlib.suppress(FileNotFoundError):
                    os.remove(os.path.join(d, name))
                removed.append(name)
    return removed


def write_json(path, obj):
    """Write JSON atomically (indent 1, NaN written as null)."""
    from regrid.result import jsonable

    text = json.dumps(jsonable(obj, finite=True), indent=1)
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            fh.write(text + "\n")


def write_ply(path, V, F, *, labels=None, grid=None, uv=None, descriptor=None, normals=None,
              colors=None, attributes=None, ascii=False):
    """Write a labelled PLY (the bytes plyfile would write), atomically.

    Vertex properties: ``x, y, z`` double (round trips exact), ``nx, ny, nz`` float32, ``red, green, blue,
    alpha`` uchar, ``quality`` float32 (= label), ``label`` int32, ``grid``
    int32, ``u, v`` float32 (NaN where not flattened), ``descriptor``
    float32, then ``attributes`` (the other regrid attributes by name, such as
    ``corr`` and ``filled``, typed as :data:`.vertex_attributes.VERTEX_ATTRIBUTES`
    says). Faces: ``vertex_indices`` list (uchar count, int32 index).
    Properties whose array is None are left out (``labels=None`` writes no
    quality/label/colour unless ``colors`` is given).
    """
    from regrid.mesh import vertex_normals

    from . import meshset
    from . import ply as plyio

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    if normals is None:
        normals = vertex_normals(V, F)
    cols = [("x", "f8"), ("y", "f8"), ("z", "f8"), ("nx", "f4"), ("ny", "f4"), ("nz", "f4")]
    data = {"x": V[:, 0], "y": V[:, 1], "z": V[:, 2],
            "nx": normals[:, 0], "ny": normals[:, 1], "nz": normals[:, 2]}
    if colors is None and labels is not None:
        colors = meshset.label_colors(labels, grid)
    if colors is not None:
        colors = _to_uint8(colors)
        for k, c in enumerate(("red", "green", "blue", "alpha")):
            cols.append((c, "u1"))
            data[c] = colors[:, k] if colors.shape[1] > k else np.full(n, 255, np.uint8)
    if labels is not None:
        cols += [("quality", "f4"), ("label", "i4")]
        data["quality"] = np.asarray(labels, dtype=np.float32)
        data["label"] = np.asarray(labels, dtype=np.int32)
    if grid is not None:
        cols.append(("grid", "i4"))
        data["grid"] = np.asarray(grid, dtype=np.int32)
    if uv is not None:
        uv = np.asarray(uv, dtype=np.float32)
        cols += [("u", "f4"), ("v", "f4")]
        data["u"], data["v"] = uv[:, 0], uv[:, 1]
    if descriptor is not None:
        cols.append(("descriptor", "f4"))
        data["descriptor"] = np.asarray(descriptor, dtype=np.float32)
    attributes = attributes or {}
    unknown = set(attributes) - set(VERTEX_ATTRIBUTES)
    if unknown:
        raise ValueError(f"write_ply: unknown vertex attributes {sorted(unknown)}; known: {', '.join(ATTRIBUTES)}")
    for name in ATTRIBUTES:  # the other regrid attributes, in table order
        if name in attributes:
            kind = VERTEX_ATTRIBUTES[name]
            cols.append((name, kind))
            value = np.asarray(attributes[name])
            data[name] = (np.round(value) if kind.startswith("i") else value).astype(kind)
    vert = np.empty(n, dtype=cols)
    for name, _ in cols:
        vert[name] = data[name]
    face = np.empty(len(F), dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = F
    with atomic_path(path) as tmp:
        plyio.write(tmp, [("vertex", vert), ("face", face)], text=bool(ascii), comments=["written by regrid"])
