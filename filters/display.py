"""The viewer's display mesh: a decimated copy of a labelled mesh, every label boundary kept.

A viewer page carries the mesh as base64 typed arrays, so its size grows with
the mesh (about 70 MB at 1M vertices). Past a byte budget the page shows a
display mesh instead, made by MeshLab's quadric edge collapse restricted to
the *inside* of the label regions:

- a face whose three vertices share one key (label and grid) is selected,
  the others (the one-triangle strip along every label boundary) are not;
- the collapse runs on the selected faces only: MeshLab keeps every vertex
  with an unselected face fixed (not moved, not removed), so the strip and
  the label boundary in it stay as they are, at full resolution, and every
  collapse joins two vertices of one label;
- the mesh border (holes, the sheet's rim) is preserved as well.

Each display vertex is one vertex of the full mesh (moved by the collapse
inside its own region), so it carries that vertex's label, grid, descriptor
and colour; the full-resolution mesh and its PLY are untouched.
"""

from dataclasses import dataclass

import numpy as np

from . import meshlab_calls
from .errors import FilterError

__all__ = ["DisplayMesh", "page_bytes", "face_budget", "display_mesh", "region_keys"]

#: Raw bytes per vertex besides colourings (float32 position, int8 normal), per colouring (uint8 RGB),
#: per face (uint32 triangle); base64 sends 4 characters per 3 bytes.
_VERTEX_BYTES, _COLORING_BYTES, _FACE_BYTES, _BASE64 = 12 + 3, 3, 12, 4 / 3


@dataclass(frozen=True)
class DisplayMesh:
    """What the viewer draws.

    Attributes
    ----------
    source : (k,) int64 ndarray
        The full-mesh vertex each display vertex is (its label, colours, ...).
    V : (k, 3) float64 ndarray
        Display positions (a collapse moves a vertex within its region).
    F : (l, 3) int64 ndarray
        Display triangles, indices into `V`.
    decimated : bool
        False when the mesh fits the budget and is shown as it is.
    """

    source: np.ndarray
    V: np.ndarray
    F: np.ndarray
    decimated: bool


def page_bytes(n_vertices, n_faces, n_colorings):
    """Bytes the mesh arrays of a viewer page take (base64), for ``n_colorings`` colourings."""
    raw = n_vertices * (_VERTEX_BYTES + n_colorings * _COLORING_BYTES) + n_faces * _FACE_BYTES
    return int(np.ceil(raw * _BASE64))


def face_budget(max_bytes, n_colorings, n_border=0):
    """The most faces whose display mesh fits ``max_bytes``.

    A surface with ``B`` border vertices has about ``(F + B) / 2`` vertices for
    ``F`` faces (Euler's formula, its genus small), and a decimation keeps
    every border vertex, so they are paid for first.
    """
    per_vertex = page_bytes(1, 0, n_colorings)
    per_face = page_bytes(0, 1, n_colorings) + per_vertex / 2
    return max(int((max_bytes - per_vertex * n_border / 2) // per_face), 1)


def display_mesh(V, F, keys, *, max_bytes, n_colorings):
    """The mesh to draw: ``V, F`` itself when it fits ``max_bytes``, else a decimated copy.

    Parameters
    ----------
    V : (n, 3) float ndarray
    F : (m, 3) int ndarray
    keys : (n,) int ndarray or None
        Per-vertex region key (label and grid combined); a collapse never
        joins vertices of two keys, and the faces across keys are kept.
        None: one region.
    max_bytes : int
        Byte budget of the page's mesh arrays (:func:`page_bytes`).
    n_colorings : int
        Colourings the page carries per vertex.

    Returns
    -------
    DisplayMesh
        With at most :func:`face_budget` faces (border vertices paid for)
        unless the label-boundary strip alone holds more (it is never decimated).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    identity = DisplayMesh(np.arange(len(V)), V, F, False)
    if page_bytes(len(V), len(F), n_colorings) <= max_bytes:
        return identity
    if keys is None:
        inside = np.ones(len(F), bool)
    else:
        k = np.asarray(keys)[F]
        inside = (k[:, 0] == k[:, 1]) & (k[:, 1] == k[:, 2])
    if not inside.any():
        return identity
    import pymeshlab

    from regrid.mesh import boundary_edges

    target = face_budget(max_bytes, n_colorings, len(np.unique(boundary_edges(F)))) - int((~inside).sum())

    # vertex quality carries each vertex's index through the collapse (integers are exact in it up to 2^53)
    mesh = pymeshlab.Mesh(vertex_matrix=V, face_matrix=F.astype(np.int32),
                          v_scalar_array=np.arange(len(V), dtype=np.float64),
                          f_scalar_array=inside.astype(np.float64))
    ms = pymeshlab.MeshSet()
    ms.add_mesh(mesh)
    try:
        meshlab_calls.apply(ms, "compute_selection_by_condition_per_face", condselect="fq > 0.5")
        meshlab_calls.apply(
            ms, "meshing_decimation_quadric_edge_collapse",
            targetfacenum=max(target, 1),                 # with selected=True it counts the selected faces
            selected=True, preserveboundary=True,
            boundaryweight=1.0, preservenormal=True, planarquadric=True, qualitythr=0.3, autoclean=True)
    except pymeshlab.PyMeshLabException as exc:
        raise FilterError(f"viewer display mesh: the quadric edge collapse failed ({exc}).") from None
    out = ms.current_mesh()
    out.compact()
    source = np.round(out.vertex_scalar_array()).astype(np.int64)
    if len(np.unique(source)) != len(source) or source.min(initial=0) < 0 or source.max(initial=0) >= len(V):
        raise FilterError("viewer display mesh: the collapse lost track of the vertices it kept.")
    return DisplayMesh(source, np.array(out.vertex_matrix(), dtype=np.float64),
                       np.array(out.face_matrix(), dtype=np.int64).reshape(-1, 3), True)


def region_keys(labels, grid):
    """One int per vertex from its label and grid (either may be None); None when both are."""
    if labels is None and grid is None:
        return None
    cols = [np.round(np.nan_to_num(np.asarray(a, dtype=np.float64))).astype(np.int64).reshape(-1)
            for a in (labels, grid) if a is not None]
    if len(cols) == 1:
        return cols[0]
    label, g = cols
    return label * (int(g.max()) - int(g.min()) + 1) + (g - g.min())       # one key per (label, grid) pair
