"""Application filters (paper section 4): regularize, substitute, complete, super-resolve, correspond.

Each filter is one ``@filter_def`` declaration, like :mod:`.regularity`: the
body reads arrays through :mod:`.meshset`, detects the grid (reusing the
``u``, ``v`` and ``descriptor`` attributes when present) and calls
:mod:`regrid.applications`. The hole fill of scan completion is MeshLab's own
``meshing_close_holes`` (:func:`close_holes`), not a re-implementation.

An *element* parameter is one of

- a mesh file (``.ply``, ``.obj``, ``.stl``, ``.off``), labelled or plain: its
  grid is detected and its consensus element used;
- a height image: ``.npy`` (heights in mesh units) or ``.png`` / ``.tif`` /
  ``.tiff`` (grey levels scaled to ``element_height``), read with numpy or
  scikit-image, of physical width ``element_size`` mesh units (auto: one cell)
  and the height its aspect ratio gives, centred on the node, columns along
  the first generator;
- ``stamp:bump``, ``stamp:dimple``, ``stamp:cross`` or ``stamp:ring``, of peak
  height ``element_height`` (auto: the input's own element height).

Each works on one detected grid (``grid``, among the ``kinds`` asked for):
regularization, substitution, super-resolution and scan completion on every
kind, per element (a frieze's cells along its row, a rotational grid's
annular sectors); correspondence between grids of one kind only.

A filter that finds no grid raises :class:`regrid.errors.NoGridError`, an
element that is not there :class:`.errors.InputFileError`; nothing in the
MeshSet changes then.
"""

import os

import numpy as np

import regrid
from regrid import applications as apps
from regrid.applications.frames import lattice_frame
from regrid.errors import NoGridError
from regrid.mesh import boundary_loops

from . import meshlab_calls, meshset, regularity
from ._declare import Bool, Category, Float, Int, Percentage, String, filter_def
from .errors import FilterError, InputFileError

__all__ = [
    "meshing_regularize_elements",
    "meshing_substitute_elements",
    "meshing_complete_scan",
    "meshing_super_resolution",
    "compute_structural_correspondence",
    "close_holes",
    "load_element",
    "application_figure",
]

MESH_EXTENSIONS = (".ply", ".obj", ".stl", ".off")
IMAGE_EXTENSIONS = (".npy", ".png", ".tif", ".tiff")

# ---------------------------------------------------------------- shared params
# the applications work on one grid, of the kinds asked for: the grid-th (0 the strongest); the search stops
# after it (max_grids is grid + 1)
_DETECT_NAMES = tuple(p.name for p in regularity.DETECT_PARAMS if p.name != "max_grids")
_GRID = Int("grid", 0, min=0, max=regrid.MAX_GRIDS - 1, group="grid search",
            help="Which detected grid to work on, strongest first (0), among the kinds asked for; in "
                 "correspondence, the same index on the source and the target.")
_DETECT = [p for p in regularity.DETECT_PARAMS if p.name != "max_grids"] + [_GRID]
_ELEMENT = String("element", "stamp:bump", group="element",
                  help="Element: a mesh file (its consensus element), a height image (.npy, .png, .tif) "
                       "or stamp:bump|dimple|cross|ring.")
_ELEMENT_SIZE = Float("element_size", None, min=0.0, min_exclusive=True, group="element", mlx_auto=0.0,
                      auto="one lattice cell", help="Physical width of a height image in mesh units.")
_ELEMENT_HEIGHT = Float("element_height", None, min=0.0, min_exclusive=True, group="element", mlx_auto=0.0,
                        auto="the input's own element height",
                        help="Peak height of a stamp, or mesh units of a PNG/TIFF grey level 1.")
_BAND = Float("band", None, min=0.0, min_exclusive=True, group="application", mlx_auto=0.0,
              auto="one edge length", help="Half-width of the fixed strip around the grid lines, mesh units.")

def _state(name, result, before, after, element, extra=None):
    """The details an application filter returns beside its dict (for figures and the command line;
    :func:`meshset.run_filter_with_details`): ``name``, ``result`` (the detection), ``before`` and
    ``after`` (``(V, F)`` pairs), ``element`` and ``extra``."""
    return {"name": name, "result": result, "before": before, "after": after, "element": element, "extra": extra}


# ------------------------------------------------------------------ helpers
def _detect_current(ms, detect, caller, progress=None):
    """Detect the current mesh's grids; returns ``(result, frame, V, F)``, the frame of grid ``detect["grid"]``."""
    detect = dict(detect)
    grid = detect.pop("grid")
    result, V, F = regularity.detect_current(ms, use_stored=True, progress=progress, **detect)
    if not result.detected:
        raise NoGridError(f"{caller}: no grid found on {meshset.layer_name(ms)} ({result.reason}); "
                          "nothing to work on.")
    if grid >= len(result.grids):
        raise NoGridError(f"{caller}: grid {grid} asked for, but {meshset.layer_name(ms)} has "
                          f"{len(result.grids)} grid(s) of kinds {detect['kinds']!r}.")
    return result, lattice_frame(result, grid=grid), V, F


def _detect_values(kw):
    return {**{name: kw[name] for name in _DETECT_NAMES}, "grid": kw["grid"], "max_grids": kw["grid"] + 1}


def _replace_mesh(ms, V, F, attributes=None, labels=None):
    """Put ``V, F`` (and per-vertex attributes) in place of the current mesh, same layer position."""
    snap = {"V": np.asarray(V, dtype=np.float64), "F": np.asarray(F, dtype=np.int32).reshape(-1, 3),
            "normals": None, "color": None, "quality": None, "name": ms.current_mesh().label(),
            "attributes": {}}
    for k, v in (attributes or {}).items():
        snap["attributes"][k] = np.asarray(v, dtype=np.float64)
    if labels is not None:
        labels = np.asarray(labels)
        snap["attributes"]["label"] = labels.astype(np.float64)
        snap["quality"] = labels.astype(np.float64)
        snap["color"] = meshset.label_colors(labels) / 255.0
    meshset.replace_current_mesh(ms, snap)


def _labelled_attributes(result):
    attrs = {"grid": np.asarray(result.grid_per_vertex, dtype=np.float64)}
    if result.flattening is not None:
        uv = np.asarray(result.flattening.uv, dtype=np.float64)
        attrs.update(u=uv[:, 0], v=uv[:, 1])
    if result.descriptor is not None:
        attrs["descriptor"] = np.asarray(result.descriptor, dtype=np.float64)
    return attrs


def _grid_summary(result):
    from regrid.result import summary

    s = summary(result)
    return {"grids": s.get("grids", []), "timings": s.get("timings", {})}


# ----------------------------------------------------------------- elements
def check_element_spec(spec, caller):
    """Fail early (before any detection) on a malformed spec or a missing file."""
    spec = spec.strip()
    if spec.startswith("stamp:"):
        kind = spec[len("stamp:"):]
        if kind not in apps.ELEMENT_STAMPS:
            from ._declare import unknown_name_message

            raise InputFileError(f"{caller}: element {spec!r}: " + unknown_name_message("stamp", kind, apps.ELEMENT_STAMPS))
        return spec
    ext = os.path.splitext(spec)[1].lower()
    if ext not in MESH_EXTENSIONS + IMAGE_EXTENSIONS:
        raise InputFileError(f"{os.path.basename(spec) or spec!r}: unsupported element "
                             f"{'file extension ' + repr(ext) if ext else 'specification'}; expected a mesh "
                             f"({', '.join(MESH_EXTENSIONS)}), a height image ({', '.join(IMAGE_EXTENSIONS)}) "
                             f"or stamp:{'|'.join(apps.ELEMENT_STAMPS)}.")
    if not os.path.isfile(spec):
        raise InputFileError(f"{os.path.basename(spec)}: no such element file.")
    return spec


def _read_height_image(path, element_height, own_height):
    ext = os.path.splitext(path)[1].lower()
    name = os.path.basename(path)
    if ext == ".npy":
        try:
            img = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputFileError(f"{name}: unreadable .npy height image ({exc}).") from None
        img = np.asarray(img, dtype=np.float64)
        scale = 1.0
    else:
        from skimage import io as skio

        try:
            img = np.asarray(skio.imread(path), dtype=np.float64)
        except (OSError, ValueError) as exc:
            raise InputFileError(f"{name}: unreadable height image ({exc}).") from None
        if img.ndim == 3:
            img = img[..., :3].mean(axis=2) if img.shape[2] >= 3 else img[..., 0]
        top = img.max()
        img = img / top if top > 0 else img
        scale = own_height() if element_height is None else element_height
    if img.ndim != 2 or min(img.shape) < 2 or not np.all(np.isfinite(img)):
        raise InputFileError(f"{name}: a height image must be a finite 2-D array of at least 2 x 2 pixels; "
                             f"got shape {img.shape}.")
    return img * scale


def load_element(spec, generators, *, element_size=None, element_height=None, own_height=None, detect=None,
                 caller="load_element"):
    """The :class:`regrid.applications.Element` an *element* parameter names (see the module doc).

    Parameters
    ----------
    spec : str
        Mesh file, height image or ``stamp:<kind>``.
    generators : (2, 2) float array
        Lattice of the mesh the element is for.
    element_size : float, default=None
        Physical width of a height image (mesh units); None is one cell (the
        longest generator).
    element_height : float, default=None
        Stamp height, or PNG/TIFF scale; None asks ``own_height()``.
    own_height : callable, default=None
        ``own_height() -> float``, the input's element height (only called
        when needed).
    detect : dict, default=None
        Detection parameters for a mesh-file element (its first grid of those kinds is used).
    """
    spec = check_element_spec(spec, caller)
    G = np.asarray(generators, dtype=np.float64)
    if spec.startswith("stamp:"):
        height = own_height() if element_height is None else element_height
        return apps.stamp_element(spec[len("stamp:"):], G, height=height)
    ext = os.path.splitext(spec)[1].lower()
    if ext in IMAGE_EXTENSIONS:
        img = _read_height_image(spec, element_height, own_height)
        width = float(np.linalg.norm(G, axis=1).max()) if element_size is None else element_size
        return apps.image_element(img, (width, width * img.shape[0] / img.shape[1]), G)
    from . import io

    ms2, _ = io.load_meshset(spec)
    detect = {k: v for k, v in (detect or {}).items() if k != "grid"}
    if "max_grids" in detect:
        detect["max_grids"] = 1
    result, V, F = regularity.detect_current(ms2, use_stored=True, progress=None, **detect)
    if not result.detected:
        raise NoGridError(f"{os.path.basename(spec)}: no grid found on the element mesh ({result.reason}).")
    return apps.decompose(V, F, result).element


def _own_height(V, F, frame):
    return lambda: abs(apps.decompose(V, F, frame).element.amplitude)


# ---------------------------------------------------------------- hole fill
def close_holes(V, F, *, max_hole_edges=None, edge_length=None):
    """Close the holes of ``V, F`` with MeshLab's ``meshing_close_holes`` (all but the outer border).

    Parameters
    ----------
    V : (n, 3) float array
    F : (m, 3) int array
    max_hole_edges : int, default=None
        Largest hole (boundary edges) to close; None closes every boundary
        loop but the longest (the outer border).
    edge_length : float, default=None
        Refine the fill to this edge length (MeshLab's ``refinehole``); None
        keeps MeshLab's coarse fill.

    Returns
    -------
    V2 : (n', 3) float64 ndarray
        The input vertices first, then those the refined fill added.
    F2 : (m', 3) int64 ndarray
    filled_per_vertex : (n',) bool ndarray
        Vertices of the new faces.
    new_faces : (m',) bool ndarray
        The faces the fill created.
    """
    import pymeshlab

    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    loops = boundary_loops(F)
    if max_hole_edges is None:
        max_hole_edges = max((len(lp) for lp in loops), default=1) - 1
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F.astype(np.int32)))
    extra = {}
    if edge_length is not None:
        extra = {"refinehole": True, "refineholeedgelen": pymeshlab.PureValue(float(edge_length))}
    try:
        meshlab_calls.apply(ms, "meshing_close_holes", maxholesize=int(max(max_hole_edges, 3)), selfintersection=False,
                            **extra)
    except pymeshlab.PyMeshLabException as exc:
        raise FilterError(f"close_holes: pymeshlab meshing_close_holes failed: {str(exc).strip().splitlines()[0]}") \
            from None
    m = ms.current_mesh()
    V2 = np.array(m.vertex_matrix(), dtype=np.float64)
    F2 = np.array(m.face_matrix(), dtype=np.int64).reshape(-1, 3)
    new_faces = np.array(m.face_selection_array(), dtype=bool)
    filled = np.zeros(len(V2), dtype=bool)
    filled[F2[new_faces].ravel()] = True
    filled[len(V):] = True
    return V2, F2, filled, new_faces


def _detect_with_element(ms, kw, caller, progress):
    """Check the element spec, detect the current mesh's grid, load the element for it.

    ``kw`` holds the filter's keyword values (detection params, ``element``,
    ``element_size``, ``element_height``). Returns ``(result, frame, V, F, element)``.
    """
    check_element_spec(kw["element"], caller)
    detect = _detect_values(kw)
    result, frame, V, F = _detect_current(ms, detect, caller, progress)
    el = load_element(kw["element"], frame.generators, element_size=kw["element_size"],
                      element_height=kw["element_height"], own_height=_own_height(V, F, frame),
                      detect=detect, caller=caller)
    return result, frame, V, F, el


# ------------------------------------------------------------------ filters
@filter_def(
    name="meshing_regularize_elements",
    label="Regularity: Regularize Elements",
    category=Category.SMOOTHING | Category.REMESHING,
    description=(
        "Detects the grid (of any kind: see kinds and grid), splits the surface into a smooth base and normal detail (paper section 4, "
        "geometry substitution) and replaces the detail of every validated cell by the consensus element "
        "(the median of all elements), which conceals manufacturing or acquisition irregularities. The base "
        "is fixed on the grid lines and off the elements' support. Same connectivity; writes the labels."
    ),
    params=_DETECT + [_BAND],
    returns="``changed_vertices``, ``element_height``, ``n_elements`` and the grid summary.",
    details=True,
)
def meshing_regularize_elements(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch, sigma,
                                min_elements, kinds, grid, band, progress=None):
    caller = "meshing_regularize_elements"
    kw = dict(locals())
    result, frame, V, F = _detect_current(ms, _detect_values(kw), caller, progress)
    out = apps.regularize_detail(V, F, frame, band=band)
    _replace_mesh(ms, out.V, F, _labelled_attributes(result), labels=result.labels)
    state = _state(caller, result, (V, F), (out.V, F), out.element)
    return {"changed_vertices": int(out.changed_per_vertex.sum()), "element_height": out.element.amplitude,
            "n_elements": int(out.decomposition.element.n_nodes), **_grid_summary(result)}, state


@filter_def(
    name="meshing_substitute_elements",
    label="Regularity: Substitute Elements",
    category=Category.REMESHING,
    description=(
        "Detects the grid (any kind) and replaces the detail of every validated cell by another element, mapped onto "
        "the smooth base by normal displacement (paper section 4, fig. 7): the consensus element of another "
        "mesh file, a height image (.npy in mesh units, PNG/TIFF grey levels) of a given physical size, or "
        "a built-in stamp (stamp:bump, stamp:dimple, stamp:cross, stamp:ring). Same connectivity."
    ),
    params=_DETECT + [_ELEMENT, _ELEMENT_SIZE, _ELEMENT_HEIGHT, _BAND],
    returns="``changed_vertices``, ``element_height`` (the new element's) and the grid summary.",
    details=True,
)
def meshing_substitute_elements(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch, sigma,
                                min_elements, kinds, grid, element, element_size, element_height, band,
                                progress=None):
    caller = "meshing_substitute_elements"
    result, frame, V, F, el = _detect_with_element(ms, dict(locals()), caller, progress)
    out = apps.substitute_detail(V, F, frame, el, band=band)
    _replace_mesh(ms, out.V, F, _labelled_attributes(result), labels=result.labels)
    state = _state(caller, result, (V, F), (out.V, F), el)
    return {"changed_vertices": int(out.changed_per_vertex.sum()), "element_height": el.amplitude,
            **_grid_summary(result)}, state


@filter_def(
    name="meshing_complete_scan",
    label="Regularity: Complete Scan",
    category=Category.REMESHING | Category.CLEANING,
    description=(
        "Completes a scan with holes (paper section 4, fig. 8): closes every hole but the outer border with "
        "MeshLab's Close Holes (refined to the mesh's edge length), detects the grid on the filled mesh, "
        "replaces the filled geometry by the smooth base plus the consensus element along the grid and "
        "blends the seams. Replaces the current mesh (more vertices); 'filled' holds 1 on filled vertices."
    ),
    params=_DETECT + [
        Int("max_hole_size", None, min=1, max=10_000_000, group="application", mlx_auto=0,
            auto="every hole but the outer border", help="Largest hole to close, in boundary edges."),
        Bool("refine_fill", True, group="application",
             help="Refine MeshLab's fill to the mesh's edge length before detection."),
        Percentage("feather", None, min=0.0, max=100.0, min_exclusive=True, group="application", mlx_auto=0.0,
                   auto="two edge lengths", help="Width of the seam blend, % of the bounding-box diagonal."),
    ],
    returns="``filled_vertices``, ``added_vertices``, ``holes_closed`` and the grid summary.",
    details=True,
)
def meshing_complete_scan(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch, sigma,
                          min_elements, kinds, grid, max_hole_size, refine_fill, feather, progress=None):
    caller = "meshing_complete_scan"
    kw = dict(locals())
    V, F = meshset.current_arrays(ms, caller=caller)
    n_holes = max(len(boundary_loops(F)) - 1, 0)
    from regrid.mesh import mean_edge_length

    h = mean_edge_length(V, F)
    V2, F2, filled, _ = close_holes(V, F, max_hole_edges=max_hole_size,
                                    edge_length=h if refine_fill else None)
    import pymeshlab

    work = pymeshlab.MeshSet()
    meshset.add_mesh(work, V2, F2, name=ms.current_mesh().label())
    result, frame, _, _ = _detect_current(work, _detect_values(kw), caller, progress)
    healed = apps.complete_scan(V2, F2, filled, frame, feather=feather)
    _replace_mesh(ms, healed.V, healed.F, {"filled": healed.filled_per_vertex.astype(np.float64),
                                           "u": healed.uv[:, 0], "v": healed.uv[:, 1]})
    state = _state(caller, result, (V, F), (healed.V, healed.F), healed.decomposition.element,
              {"filled_per_vertex": healed.filled_per_vertex})
    return {"filled_vertices": int(healed.filled_per_vertex.sum()), "added_vertices": int(len(healed.V) - len(V)),
            "holes_closed": int(n_holes - max(len(boundary_loops(healed.F)) - 1, 0)),
            **_grid_summary(result)}, state


@filter_def(
    name="meshing_super_resolution",
    label="Regularity: Super-Resolution",
    category=Category.REMESHING,
    description=(
        "Super-resolves a coarse scan with a high-resolution element (paper section 4: a close-up scan, a "
        "CAD height image or the consensus of a fine scan): detects the grid, subdivides the mesh, computes "
        "its smooth base and maps the element onto it in every validated cell, each cell's element aligned "
        "to the coarse detail by local registration. Replaces the current mesh (4^k times the faces)."
    ),
    params=_DETECT + [_ELEMENT, _ELEMENT_SIZE, _ELEMENT_HEIGHT,
                      Int("n_subdivisions", None, min=0, max=4, group="application", mlx_auto=-1,
                          auto="follows the element's sample spacing (at most 3)", help="1-to-4 subdivisions.")],
    returns="``vertices``, ``n_subdivisions``, ``element_height`` and the grid summary.",
    details=True,
)
def meshing_super_resolution(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch, sigma,
                             min_elements, kinds, grid, element, element_size, element_height, n_subdivisions,
                             progress=None):
    caller = "meshing_super_resolution"
    result, frame, V, F, el = _detect_with_element(ms, dict(locals()), caller, progress)
    out = apps.super_resolve(V, F, frame, el, n_subdivisions=n_subdivisions)
    _replace_mesh(ms, out.V, out.F, {"u": out.uv[:, 0], "v": out.uv[:, 1]})
    state = _state(caller, result, (V, F), (out.V, out.F), el)
    return {"vertices": int(len(out.V)), "n_subdivisions": int(out.n_subdivisions),
            "element_height": el.amplitude, **_grid_summary(result)}, state


@filter_def(
    name="compute_structural_correspondence",
    label="Regularity: Structural Correspondence",
    category=Category.MEASURE | Category.QUALITY,
    description=(
        "Structural correspondence between the current mesh (source) and another layer (target) with an "
        "equivalent grid of the same kind (paper section 4, fig. 9): detects both grids, matches them up to a "
        "change of basis, phase and symmetry (lattices: GL(2, Z) and the point group; friezes: a shift, the "
        "row reversed or mirrored; rotational grids of one order: the dihedral group), and maps every source "
        "vertex through its lattice coordinates; grids of different kinds are refused. "
        "Writes the custom attribute 'corr' (target vertex index, -1 where invalid) to the source."
    ),
    params=_DETECT + [Int("target_layer", None, min=0, group="application", mlx_auto=-1,
                          auto="the other layer of a two-layer MeshSet", help="Mesh id of the target layer.")],
    returns="``valid_vertices``, ``match`` (matrix, offset, scale, ambiguity), ``nodes`` (matched pairs).",
    details=True,
)
def compute_structural_correspondence(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch,
                                      sigma, min_elements, kinds, grid, target_layer, progress=None):
    caller = "compute_structural_correspondence"
    kw = dict(locals())
    detect = _detect_values(kw)
    source_id = ms.current_mesh_id()
    ids = meshset.mesh_ids(ms)
    if target_layer is None:
        others = [i for i in ids if i != source_id]
        if len(others) != 1:
            raise FilterError(f"{caller}: target_layer auto (the other layer) needs exactly two layers; "
                              f"the MeshSet has {len(ids)}.")
        target_layer = others[0]
    if target_layer not in ids or target_layer == source_id:
        raise FilterError(f"{caller}: target layer {target_layer} is not another layer of the MeshSet "
                          f"(layers {ids}, source {source_id}).")
    ms.set_current_mesh(target_layer)
    try:
        rb, fb, Vb, Fb = _detect_current(ms, detect, caller)
    finally:
        ms.set_current_mesh(source_id)
    ra, fa, Va, Fa = _detect_current(ms, detect, caller, progress)
    c = apps.structural_correspondence(Va, Fa, fa, Vb, Fb, fb)
    meshset.set_vertex_attributes(ms, {"corr": c.corr.astype(np.float64)})
    state = _state(caller, ra, (Va, Fa), (Vb, Fb), None, {"correspondence": c, "target_result": rb})
    out = {"valid_vertices": int(c.valid.sum()), "match": _match_dict(c.match),
           "nodes": _node_pairs(ra, rb, c, grid)}
    return out, state


def _match_dict(m):
    return {"kind": m.kind, "matrix": np.asarray(m.matrix).tolist(), "offset": np.asarray(m.offset).tolist(), "scale": m.scale,
            "residual": m.residual, "overlap": int(m.overlap), "phase_ambiguous": bool(m.phase_ambiguous),
            "alternatives": [[np.asarray(a).tolist(), np.asarray(b).tolist()] for a, b in m.alternatives]}


def _node_pairs(ra, rb, c, grid):
    ga, gb = ra.grids[grid], rb.grids[grid]
    out = []
    for i, j in enumerate(np.asarray(c.node_map)):
        if j < 0:
            continue
        out.append({"source_ij": np.asarray(ga.ij[i]).tolist(), "target_ij": np.asarray(gb.ij[j]).tolist(),
                    "source_vertex": int(ra.node_vertex[grid][i]), "target_vertex": int(rb.node_vertex[grid][j]),
                    "source_xyz": np.asarray(ra.node_xyz[grid][i]).tolist(),
                    "target_xyz": np.asarray(rb.node_xyz[grid][j]).tolist()})
    return out


# ------------------------------------------------------------------ figure
def application_figure(state, *, title=None):
    """Before / after figure of an application filter's run from its details (the ``state`` that
    :func:`meshset.run_filter_with_details` returns); matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    name = state["name"]
    if name == "compute_structural_correspondence":
        (Va, Fa), (Vb, Fb) = state["before"], state["after"]
        return apps.correspondence_figure(Va, Fa, Vb, Fb, state["extra"]["correspondence"], title=title)
    (V0, F0), (V1, F1) = state["before"], state["after"]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    lo = min(V0[:, 2].min(), V1[:, 2].min())
    hi = max(V0[:, 2].max(), V1[:, 2].max())
    for ax, (V, F), t in ((axes[0], (V0, F0), "input"), (axes[1], (V1, F1), "output")):
        ax.tripcolor(V[:, 0], V[:, 1], F, V[:, 2], shading="gouraud", cmap="viridis", vmin=lo, vmax=hi)
        ax.set_aspect("equal")
        ax.set_title(f"{t} ({len(V)} vertices), height z")
        ax.set_xticks([])
        ax.set_yticks([])
    el = state["element"]
    if el is not None:
        im = axes[2].imshow(el.heights, origin="lower", cmap="coolwarm", extent=(-0.5, 0.5, -0.5, 0.5))
        fig.colorbar(im, ax=axes[2], shrink=0.8)
        axes[2].set_title(f"element applied (peak {el.amplitude:+.3g})")
        axes[2].set_xlabel("cell coordinate s1")
        axes[2].set_ylabel("s2")
    else:
        axes[2].axis("off")
    fig.suptitle(title or state["name"])
    fig.tight_layout()
    return fig
