"""MeshSet <-> arrays: the only way filter bodies read and write pymeshlab meshes.

pymeshlab's ``Mesh`` has no setters for vertex colour or quality and refuses to
add a custom attribute that already exists, so writing per-vertex data
rebuilds the current mesh (same vertices, faces, normals, colours, quality and
regrid's custom attributes) and puts it back in the same layer position.

pymeshlab is imported by the functions that call it, so importing this module
(as every filter declaration does) does not load MeshLab.
"""

import numpy as np

from regrid.errors import InvalidMeshError
from regrid.mesh import mesh_problem

from .errors import FilterError
from .vertex_attributes import ATTRIBUTES as _VERTEX_ATTRIBUTE_NAMES

__all__ = [
    "ATTRIBUTES",
    "current_arrays",
    "mesh_diagonal",
    "get_vertex_attribute",
    "set_vertex_attribute",
    "set_vertex_attributes",
    "set_vertex_labels",
    "label_colors",
    "add_mesh",
    "run_filter",
    "run_filter_with_details",
    "put_current_mesh",
]

#: Custom per-vertex scalar attributes regrid writes (kept across rebuilds); see :mod:`.vertex_attributes`.
ATTRIBUTES = _VERTEX_ATTRIBUTE_NAMES


def layer_name(ms):
    import pymeshlab

    try:
        m = ms.current_mesh()
    except pymeshlab.PyMeshLabException as exc:
        raise FilterError(f"the MeshSet has no current mesh ({exc}).") from None
    return m.label() or f"layer {ms.current_mesh_id()}"


def current_arrays(ms, *, caller="regrid"):
    """``(V (n,3) float64, F (m,3) int64)`` of the current mesh, checked.

    Raises
    ------
    InvalidMeshError
        Empty mesh, point cloud (no faces) or non-finite coordinates; the
        message names the layer and ``caller``.
    """
    name = layer_name(ms)
    m = ms.current_mesh()
    if not m.is_compact():
        m.compact()
    V = np.array(m.vertex_matrix(), dtype=np.float64)
    F = np.array(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
    problem = mesh_problem(V, F, needs=caller)
    if problem is not None:
        raise InvalidMeshError(f"{name}: {problem}.")
    return V, F


def mesh_diagonal(ms):
    """Bounding-box diagonal of the current mesh (what Percentage params refer to)."""
    layer_name(ms)
    return float(ms.current_mesh().bounding_box().diagonal())


def get_vertex_attribute(ms, name, default=None):
    """Custom per-vertex scalar attribute ``name`` as (n,) float64, or ``default`` if absent."""
    import pymeshlab

    try:
        return np.array(ms.current_mesh().vertex_custom_scalar_attribute_array(name), dtype=np.float64)
    except pymeshlab.PyMeshLabException:
        return default


def label_colors(labels, grid=None):
    """(n, 4) uint8 RGBA per label (blue for 0, one colour family per grid): :func:`regrid.labels.label_colors`."""
    from regrid.labels import label_colors as _colors

    grid = None if grid is None else np.asarray(grid).astype(np.int64)
    return np.asarray(_colors(np.asarray(labels).astype(np.int64), grid), dtype=np.uint8)


def _snapshot(ms):
    """Everything of the current mesh a rebuild keeps."""
    m = ms.current_mesh()
    if not m.is_compact():
        m.compact()
    snap = {
        "V": np.array(m.vertex_matrix(), dtype=np.float64),
        "F": np.array(m.face_matrix(), dtype=np.int32).reshape(-1, 3),
        "normals": np.array(m.vertex_normal_matrix(), dtype=np.float64),
        "color": np.array(m.vertex_color_matrix(), dtype=np.float64) if m.has_vertex_color() else None,
        "quality": np.array(m.vertex_scalar_array(), dtype=np.float64) if m.has_vertex_scalar() else None,
        "name": m.label(),
        "attributes": {},
    }
    for a in ATTRIBUTES:
        value = get_vertex_attribute(ms, a)
        if value is not None:
            snap["attributes"][a] = value
    return snap


def replace_current_mesh(ms, snap):
    """Rebuild the current mesh of ``ms`` from a snapshot dict (V, F, normals,
    color, quality, name, attributes), keeping the layer order and every other
    layer whole (:func:`put_current_mesh`). pymeshlab has no setters for colour,
    quality or an existing custom attribute, so every write-back goes through this."""
    import pymeshlab

    n = len(snap["V"])
    kwargs = {"vertex_matrix": snap["V"], "face_matrix": snap["F"]}
    if snap["normals"] is not None and snap["normals"].shape == (n, 3):
        kwargs["v_normals_matrix"] = snap["normals"]
    if snap["color"] is not None:
        kwargs["v_color_matrix"] = snap["color"]
    if snap["quality"] is not None:
        kwargs["v_scalar_array"] = snap["quality"]
    mesh = pymeshlab.Mesh(**kwargs)
    for a, values in snap["attributes"].items():
        mesh.add_vertex_custom_scalar_attribute(np.asarray(values, dtype=np.float64), a)
    put_current_mesh(ms, mesh, snap["name"])


def put_current_mesh(ms, mesh, name):
    """Put ``mesh`` (a ``pymeshlab.Mesh``) in place of the current layer of ``ms``, named ``name``.

    The layer order and ids (0, 1, ... as after loading) are kept, and the
    other layers whole: ``MeshSet.add_mesh`` copies a mesh with everything it
    holds (vertex and face colours and quality, texture coordinates, custom
    attributes), so they are copied aside, the MeshSet cleared and every
    layer added back in order. The one thing no pymeshlab call keeps is the
    vertex normals: ``add_mesh`` recomputes them (area-weighted, not unit
    length), on every layer, as it does for any mesh it is given.
    """
    import pymeshlab

    ids = mesh_ids(ms)
    cur = ms.current_mesh_id()
    aside = pymeshlab.MeshSet()
    for i in ids:
        aside.add_mesh(mesh if i == cur else ms.mesh(i), mesh_name=name if i == cur else ms.mesh(i).label())
    ms.clear()
    for k, j in enumerate(mesh_ids(aside)):
        layer = aside.mesh(j)
        ms.add_mesh(layer, mesh_name=layer.label(), set_as_current=(ids[k] == cur))


def mesh_ids(ms):
    """Ids of the layers of ``ms``, in order."""
    ids, i = [], 0
    while len(ids) < ms.mesh_number():
        if ms.mesh_id_exists(i):
            ids.append(i)
        i += 1
    return ids


def set_vertex_attributes(ms, attributes, *, quality=None, colors=None):
    """Write several per-vertex arrays to the current mesh in one rebuild.

    Parameters
    ----------
    attributes : dict of str -> (n,) array
        Custom scalar attributes (stored as doubles by pymeshlab), replacing
        attributes of the same name.
    quality : (n,) array, default=None
        New vertex quality.
    colors : (n, 4) uint8 or float in [0, 1], default=None
        New vertex colours (RGBA).
    """
    snap = _snapshot(ms)
    n = len(snap["V"])
    for a, values in attributes.items():
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        if values.shape != (n,):
            raise FilterError(f"{snap['name'] or 'current mesh'}: attribute {a!r} has {values.size} values "
                              f"for {n} vertices.")
        snap["attributes"][a] = values
    if quality is not None:
        snap["quality"] = np.asarray(quality, dtype=np.float64).reshape(n)
    if colors is not None:
        colors = np.asarray(colors)
        snap["color"] = colors / 255.0 if colors.dtype == np.uint8 else colors.astype(np.float64)
    replace_current_mesh(ms, snap)


def clear_vertex_attributes(ms):
    """Drop regrid's custom attributes from the current mesh (after resampling made them stale)."""
    snap = _snapshot(ms)
    snap["attributes"] = {}
    replace_current_mesh(ms, snap)


def current_vertex_data(ms):
    """Per-vertex data of the current mesh: normals, colours (uint8 or None), quality, attributes."""
    snap = _snapshot(ms)
    colors = None if snap["color"] is None else np.clip(np.round(snap["color"] * 255), 0, 255).astype(np.uint8)
    return {"normals": snap["normals"], "colors": colors, "quality": snap["quality"],
            "attributes": snap["attributes"]}


def set_vertex_attribute(ms, name, values):
    """Write one custom per-vertex scalar attribute ``name`` (replacing an existing one)."""
    set_vertex_attributes(ms, {name: values})


def set_vertex_labels(ms, labels, *, grid=None, color=True):
    """Store labels: vertex quality = label, ``label`` (and ``grid``) attributes, colours.

    Label 0 (unstructured) is coloured blue; ``color=False`` keeps existing colours.
    """
    labels = np.asarray(labels)
    attrs = {"label": labels}
    if grid is not None:
        attrs["grid"] = grid
    set_vertex_attributes(ms, attrs, quality=labels.astype(np.float64),
                          colors=label_colors(labels, grid) if color else None)


def add_mesh(ms, V, F, *, name="", attributes=None, quality=None, colors=None, normals=None):
    """Add ``V, F`` (and per-vertex data) as a new current layer."""
    import pymeshlab

    kw = {"vertex_matrix": np.asarray(V, dtype=np.float64),
          "face_matrix": np.asarray(F, dtype=np.int32).reshape(-1, 3)}
    if normals is not None:
        kw["v_normals_matrix"] = np.asarray(normals, dtype=np.float64)
    if quality is not None:
        kw["v_scalar_array"] = np.asarray(quality, dtype=np.float64)
    if colors is not None:
        colors = np.asarray(colors)
        kw["v_color_matrix"] = colors / 255.0 if colors.dtype == np.uint8 else np.asarray(colors, dtype=np.float64)
    mesh = pymeshlab.Mesh(**kw)
    for a, values in (attributes or {}).items():
        mesh.add_vertex_custom_scalar_attribute(np.asarray(values, dtype=np.float64), a)
    ms.add_mesh(mesh, mesh_name=name)


def run_filter(ms, fdef, kwargs, *, progress=None):
    """Check ``kwargs`` against ``fdef``, resolve Percentages, run the implementation; its dict."""
    return run_filter_with_details(ms, fdef, kwargs, progress=progress)[0]


def run_filter_with_details(ms, fdef, kwargs, *, progress=None):
    """:func:`run_filter`, returning ``(dict, details)``: ``details`` is what a filter declared with
    ``details=True`` returns beyond its dict (a dict with at least ``result``, the detection), else None."""
    import pymeshlab

    values = fdef.check_params(kwargs)
    if not isinstance(ms, pymeshlab.MeshSet):
        raise FilterError(f"{fdef.name}: the first argument must be a pymeshlab.MeshSet; "
                          f"got {type(ms).__name__}.")
    layer_name(ms)
    if any(type(p).__name__ == "Percentage" for p in fdef.params):
        values = fdef.resolve(values, mesh_diagonal(ms))
    out = fdef.func(ms, progress=progress, **values)
    return out if fdef.details else (out, None)
