"""Regularity filters: flattening, descriptor, grid, labels, the whole pipeline, scan preparation.

Each filter is one ``@filter_def`` declaration; the body reads arrays through
:mod:`regrid.filters.meshset`, calls regrid's public functions and writes back
through :mod:`regrid.filters.meshset`. Algorithms live in ``regrid/``.
:func:`detect_arrays` and :func:`label_attributes` are the detection filter
on plain arrays, for the command line's MeshSet-free path; pymeshlab is
imported only where a MeshLab filter runs.
"""

import math

import numpy as np

import regrid
from regrid.mesh import connected_components, face_areas, mean_edge_length, vertex_adjacency, vertex_normals
from regrid.result import Flattening, summary

from . import meshlab_calls, meshset
from ._declare import Bool, Category, Enum, Float, Int, Percentage, Subset, filter_def
from .errors import FilterError, InvalidMeshError

__all__ = [
    "compute_intrinsic_flattening",
    "compute_regularity_descriptor",
    "compute_intrinsic_grid",
    "compute_structure_labels",
    "compute_regularity_labels_per_vertex",
    "meshing_prepare_scan",
    "prepare_decision",
    "reconstruct_surface",
    "point_cloud_message",
    "PymeshlabGeodesicSolver",
]

# ---------------------------------------------------------------- shared params
_N_LANDMARKS = Int("n_landmarks", 500, min=regrid.MIN_LANDMARKS, max=20000, group="flattening",
                   help="Farthest-point landmarks of the landmark-MDS flattening.")
_SEED = Int("seed", 0, min=0, group="flattening",
            help="Seed of the first landmark; results are deterministic for a seed.")
_BACKEND = Enum("geodesic_backend", "fmm", choices=("fmm", "pymeshlab"), group="flattening",
                help="Geodesic distances: regrid's fast marching, or pymeshlab's geodesic filter.")
_N_SMOOTH = Int("n_smooth", None, min=1, max=10000, group="descriptor", mlx_auto=-1,
                auto="derived from the mesh (a smoothing radius of a fixed share of the square root of its area)",
                help="Umbrella smoothing steps of the descriptor's base surface.")
_MAX_SIZE = Int("max_size", 128, min=32, max=4096, group="descriptor",
                help="Largest side of the descriptor image in pixels (doubled for refinement).")
_PATCH = Int("patch", 21, min=3, max=255, group="grid search",
             help="Side of the accumulation-image patches, in pixels.")
_SIGMA = Float("sigma", 0.075, min=1e-6, max=10.0, group="grid search", help="Width of the patch-similarity kernel.")
_MIN_ELEMENTS = Int("min_elements", regrid.MIN_ELEMENTS, min=regrid.MIN_ELEMENTS, max=100000, group="grid search",
                    help="Fewest validated elements for a grid to be reported (validation itself needs "
                         f"{regrid.MIN_ELEMENTS}, so fewer would change nothing).")
_MAX_GRIDS = Int("max_grids", None, min=1, max=regrid.MAX_GRIDS, group="grid search", mlx_auto=0,
                 auto=f"search until no further grid is found (at most {regrid.MAX_GRIDS})",
                 help="Most grids to report: after each grid its cells are taken out and the search runs "
                      "again on the rest; 1 finds a single grid.")
_KINDS = Subset("kinds", ",".join(regrid.KINDS), choices=regrid.KINDS, group="grid search",
                help="Kinds of grid to report: lattice (two generators), frieze (one row of at least "
                     f"{regrid.FRIEZE_MIN_ELEMENTS} elements, one generator), rotational (rings of at "
                     f"least {regrid.ROTATIONAL_MIN_ELEMENTS} equal elements at equal angles about a centre); "
                     "max_grids counts all kinds.")
_COLOR = Bool("color_by_label", True, group="output", help="Also write a per-label vertex colour (label 0 blue).")

DETECT_PARAMS = [_N_LANDMARKS, _SEED, _BACKEND, _N_SMOOTH, _MAX_SIZE, _PATCH, _SIGMA, _MIN_ELEMENTS, _MAX_GRIDS, _KINDS]

# ------------------------------------------------------- pymeshlab geodesics
class PymeshlabGeodesicSolver:
    """Geodesic distances by pymeshlab's "Colorize by geodesic distance from a given point".

    Same ``distances(sources)`` interface as :class:`regrid.GeodesicSolver`.
    Guards against the filter's two traps: its default ``maxdistance`` (tied
    to the bounding-box diagonal) silently cuts long distances, so an
    effectively infinite cut-off is passed; and it returns zeros without
    failing when it finds no source, so a result that is zero away from the
    source raises. Vertices in other components get ``inf``.
    """

    def __init__(self, V, F):
        import pymeshlab

        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        self.n_vertices = len(self.V)
        self._ms = pymeshlab.MeshSet()
        self._ms.add_mesh(pymeshlab.Mesh(self.V, self.F.astype(np.int32)))
        _, self._component = connected_components(self.F, self.n_vertices)
        diag = float(np.linalg.norm(self.V.max(0) - self.V.min(0)))
        self._cutoff = pymeshlab.PureValue(max(diag, 1.0) * 1e6)

    def distances(self, sources, *, out_dtype=np.float32, progress=None):
        sources = np.atleast_1d(np.asarray(sources, dtype=np.int64))
        if sources.size and (sources.min() < 0 or sources.max() >= self.n_vertices):
            raise FilterError(f"pymeshlab geodesics: source indices must lie in [0, {self.n_vertices - 1}].")
        out = np.empty((len(sources), self.n_vertices), dtype=out_dtype)
        for i, s in enumerate(sources):
            self._ms.compute_scalar_by_geodesic_distance_from_given_point_per_vertex(
                startpoint=self.V[s], maxdistance=self._cutoff)
            d = np.array(self._ms.current_mesh().vertex_scalar_array(), dtype=np.float64)
            same = self._component == self._component[s]
            if np.count_nonzero(same) > 1 and not np.any(d[same] > 0):
                raise FilterError(f"pymeshlab geodesics: the filter returned all zeros for source vertex {s} "
                                  "(no seed found); refusing a silent failure.")
            d[~same] = np.inf
            out[i] = d
            if progress is not None:
                progress((i + 1) / len(sources), "pymeshlab geodesics")
        return out


def _flatten_options(backend):
    """Extra options of ``regrid.flatten`` for the chosen geodesic backend."""
    return {} if backend == "fmm" else {"geodesic_solver": PymeshlabGeodesicSolver}


# ------------------------------------------------------------------ helpers
def _stored_flattening(ms, V, F):
    u = meshset.get_vertex_attribute(ms, "u")
    v = meshset.get_vertex_attribute(ms, "v")
    if u is None or v is None:
        return None
    uv = np.column_stack([u, v])
    flattened = np.all(np.isfinite(uv), axis=1)
    if not flattened.any():
        return None
    keep = flattened[F].all(axis=1)
    h = mean_edge_length(V, F[keep]) if keep.any() else mean_edge_length(V, F)
    return Flattening(uv=uv, landmarks=np.zeros(0, np.int64), landmark_uv=np.zeros((0, 2)),
                      stress=np.zeros(0), distortion=float("nan"), flattened=flattened, edge_length=float(h),
                      info={"source": "u, v vertex attributes"})


def detect_current(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch, sigma, min_elements,
                   max_grids, kinds, use_stored, progress):
    """Run (or reuse) the pipeline on the current mesh; returns (result, V, F)."""
    V, F = meshset.current_arrays(ms, caller="regrid")
    flattening = _stored_flattening(ms, V, F) if use_stored else None
    descriptor = meshset.get_vertex_attribute(ms, "descriptor") if use_stored else None
    if descriptor is not None and not np.all(np.isfinite(descriptor)):
        descriptor = None
    result = detect_arrays(V, F, n_landmarks=n_landmarks, seed=seed, geodesic_backend=geodesic_backend,
                           n_smooth=n_smooth, max_size=max_size, patch=patch, sigma=sigma,
                           min_elements=min_elements, max_grids=max_grids, kinds=kinds, flattening=flattening,
                           descriptor=descriptor, progress=progress)
    return result, V, F


def detect_arrays(V, F, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch, sigma, min_elements,
                  max_grids, kinds, flattening=None, descriptor=None, progress=None):
    """The detection of the filters on arrays (the filters' parameter values)."""
    options = dict(n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth, max_size=max_size, patch=patch,
                   sigma=sigma, min_elements=min_elements, max_grids=max_grids, kinds=kinds,
                   flattening=flattening, descriptor=descriptor, progress=progress)
    fopts = _flatten_options(geodesic_backend) if flattening is None else {}
    if fopts:
        options["flatten_options"] = fopts
    return regrid.detect_regularity(V, F, **options)


def label_attributes(result, n_vertices, *, color_by_label):
    """What "Detect and Label" writes per vertex: ``(attributes, quality, colors or None)``."""
    attrs = {"label": result.labels, "grid": result.grid_per_vertex, **_uv_attributes(result, n_vertices)}
    if result.descriptor is not None:
        attrs["descriptor"] = result.descriptor
    labels = np.asarray(result.labels)
    colors = meshset.label_colors(labels, result.grid_per_vertex) if color_by_label else None
    return attrs, labels.astype(np.float64), colors


def _uv_attributes(result, n):
    uv = np.full((n, 2), np.nan)
    if result.flattening is not None:
        uv = np.asarray(result.flattening.uv, dtype=np.float64)
    return {"u": uv[:, 0], "v": uv[:, 1]}


# ------------------------------------------------------------------ filters
@filter_def(
    name="compute_intrinsic_flattening",
    label="Regularity: Intrinsic Flattening",
    category=Category.TEXTURE | Category.MEASURE,
    description=(
        "Flattens the current mesh isometrically by landmark MDS on geodesic distances (classical "
        "scaling, SMACOF, interpolation; Mitra, Bronstein & Bronstein 2010, section 3.1) and writes "
        "the planar coordinates to the custom per-vertex attributes 'u' and 'v' (mesh units; NaN for "
        "vertices outside the largest component). Geodesics come from regrid's fast marching or from "
        "pymeshlab's geodesic filter."
    ),
    params=[_N_LANDMARKS, _SEED, _BACKEND],
    returns="``distortion`` (lower is better), ``n_landmarks``, ``n_flattened``, ``final_stress``.",
)
def compute_intrinsic_flattening(ms, *, n_landmarks, seed, geodesic_backend, progress=None):
    V, F = meshset.current_arrays(ms, caller="compute_intrinsic_flattening")
    fl = regrid.flatten(V, F, n_landmarks=n_landmarks, seed=seed, progress=progress,
                        **_flatten_options(geodesic_backend))
    uv = np.asarray(fl.uv, dtype=np.float64)
    meshset.set_vertex_attributes(ms, {"u": uv[:, 0], "v": uv[:, 1]})
    return {
        "distortion": float(fl.distortion),
        "n_landmarks": int(len(fl.landmarks)),
        "n_flattened": int(np.count_nonzero(fl.flattened)),
        "final_stress": float(fl.stress[-1]) if len(fl.stress) else None,
    }


@filter_def(
    name="compute_regularity_descriptor",
    label="Regularity: Detail Descriptor",
    category=Category.QUALITY,
    description=(
        "Computes the per-vertex detail descriptor (signed height of the surface over a smoothed base "
        "surface, paper section 3.2) and writes it to the custom per-vertex attribute 'descriptor'."
    ),
    params=[_N_SMOOTH],
    returns="``min``, ``max``, ``std`` of the descriptor.",
)
def compute_regularity_descriptor(ms, *, n_smooth, progress=None):
    V, F = meshset.current_arrays(ms, caller="compute_regularity_descriptor")
    d = np.asarray(regrid.compute_descriptor(V, F, n_smooth=n_smooth), dtype=np.float64)
    meshset.set_vertex_attributes(ms, {"descriptor": d})
    return {"min": float(d.min()), "max": float(d.max()), "std": float(d.std())}


@filter_def(
    name="compute_intrinsic_grid",
    label="Regularity: Intrinsic Grid",
    category=Category.MEASURE,
    description=(
        "Finds the intrinsic grid of repeated elements (generators, nodes, validated elements; paper "
        "sections 3.2-3.3) and returns it as a dict without changing the mesh. Uses the 'u', 'v' and "
        "'descriptor' vertex attributes when present (from the flattening and descriptor filters), "
        "otherwise computes them."
    ),
    params=list(DETECT_PARAMS),
    returns="The grid summary: ``detected``, ``reason``, ``grids`` (generators, nodes, ...), ``timings``.",
    details=True,
)
def compute_intrinsic_grid(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch, sigma,
                           min_elements, max_grids, kinds, progress=None):
    result, V, F = detect_current(ms, n_landmarks=n_landmarks, seed=seed, geodesic_backend=geodesic_backend,
                                  n_smooth=n_smooth, max_size=max_size, patch=patch, sigma=sigma,
                                  min_elements=min_elements, max_grids=max_grids, kinds=kinds, use_stored=True, progress=progress)
    return summary(result), {"result": result, "V": V, "F": F}


@filter_def(
    name="compute_structure_labels",
    label="Regularity: Structure Labels",
    category=Category.QUALITY | Category.VERTEX_COLORING,
    description=(
        "Labels every vertex with the structural element it belongs to: vertex quality and the custom "
        "attribute 'label' hold the label (0 unstructured, k >= 1 the k-th element), 'grid' the grid "
        "index (-1 none), and vertex colours show the labels (0 blue). Uses the 'u', 'v' and "
        "'descriptor' attributes when present, otherwise computes them."
    ),
    params=list(DETECT_PARAMS) + [_COLOR],
    returns="The grid summary (as compute_intrinsic_grid); all labels 0 when no grid is found.",
    details=True,
)
def compute_structure_labels(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch, sigma,
                             min_elements, max_grids, kinds, color_by_label, progress=None):
    result, V, F = detect_current(ms, n_landmarks=n_landmarks, seed=seed, geodesic_backend=geodesic_backend,
                                  n_smooth=n_smooth, max_size=max_size, patch=patch, sigma=sigma,
                                  min_elements=min_elements, max_grids=max_grids, kinds=kinds, use_stored=True, progress=progress)
    meshset.set_vertex_labels(ms, result.labels, grid=result.grid_per_vertex, color=color_by_label)
    return summary(result), {"result": result, "V": V, "F": F}


@filter_def(
    name="compute_regularity_labels_per_vertex",
    label="Regularity: Detect and Label",
    category=Category.QUALITY | Category.VERTEX_COLORING,
    description=(
        "Detects an intrinsic grid of repeated elements (Mitra, Bronstein & Bronstein 2010: geodesic "
        "flattening, descriptor image, accumulation and autocorrelation, phase, refinement, greedy "
        "validation) and stores each vertex's element label in vertex quality and the custom attribute "
        "'label'; 0 marks unstructured vertices, coloured blue, k >= 1 the k-th element. Also writes "
        "the attributes 'grid', 'u', 'v' and 'descriptor'. Always recomputes from the geometry."
    ),
    params=list(DETECT_PARAMS) + [_COLOR],
    returns="The grid summary: ``detected``, ``reason``, ``grids``, ``timings``, ``parameters``.",
    details=True,
)
def compute_regularity_labels_per_vertex(ms, *, n_landmarks, seed, geodesic_backend, n_smooth, max_size, patch,
                                         sigma, min_elements, max_grids, kinds, color_by_label, progress=None):
    result, V, F = detect_current(ms, n_landmarks=n_landmarks, seed=seed, geodesic_backend=geodesic_backend,
                                  n_smooth=n_smooth, max_size=max_size, patch=patch, sigma=sigma,
                                  min_elements=min_elements, max_grids=max_grids, kinds=kinds, use_stored=False, progress=progress)
    attrs, quality, colors = label_attributes(result, len(V), color_by_label=color_by_label)
    meshset.set_vertex_attributes(ms, attrs, quality=quality, colors=colors)
    return summary(result), {"result": result, "V": V, "F": F}


# ------------------------------------------------------------ scan preparation
#: ``prepare="auto"`` resamples a mesh whose mean edge exceeds this share of the square root of its area:
#: two pixels of the descriptor image of a square chart of that area at the default ``max_size`` (128 px),
#: about 4,700 vertices on a well-shaped mesh (``2 / sqrt(3) * (128 / 2) ** 2``).
COARSE_EDGE = 2.0 / _MAX_SIZE.default
#: A face is long and thin when its longest edge exceeds this multiple of its shortest altitude
#: (``max_edge ** 2 / (2 area)``): 1.15 for an equilateral triangle, 2 for a right isosceles one.
THIN_RATIO = 3.0
#: ``prepare="auto"`` resamples a mesh with more than this share of long thin faces (regrid's synthetic
#: meshes have at most 0.5 %, the decimated scans of ``shared/scans`` 15 % to 76 %).
THIN_SHARE = 0.10
#: Ball-pivoting radius of ``reconstruct``, in median nearest-neighbour distances of the points.
BALL_RADIUS = 2.0

_PREPARE = Enum("prepare", "auto", choices=("auto", "on", "off"), group="scan preparation",
                help="Clean and resample the scan first: on; off; or auto, only when the mesh is coarse (mean "
                     f"edge above 1/{1 / COARSE_EDGE:g} of the square root of its area) or has long thin triangles "
                     f"(over {THIN_SHARE:.0%} of faces with longest edge above {THIN_RATIO:g}x their shortest "
                     "altitude).")
_RECONSTRUCT = Bool("reconstruct", False, group="scan preparation",
                    help="Build a triangle mesh from a point cloud (a mesh without faces) by ball pivoting, "
                         f"radius {BALL_RADIUS:g}x the median nearest-neighbour distance, normals computed if "
                         "missing; without it a point cloud is refused.")


def point_cloud_message(name, *, flag="--reconstruct"):
    """The refusal of a point cloud, naming the option that reconstructs it."""
    return (f"{name}: mesh has 0 faces (a point cloud); pass {flag} to build a triangle mesh from its points "
            "(ball pivoting).")


def thin_face_share(V, F, *, normal_steps=10):
    """Share of the faces of ``V, F`` whose longest edge exceeds :data:`THIN_RATIO` times their shortest altitude.

    Measured in the surface's tangent plane: each face's edges are projected
    on the plane normal to its vertices' normals averaged over
    `normal_steps` rings, so noise along the normal (which tilts the faces of
    a well-sampled scan) does not count as long thin triangles while a
    decimated scan's slivers do. On the 50K ``gaussian_noise`` sheet (noise
    0.7 of the elevation) the 3D share is 45 %, the tangent-plane share 4 %;
    decimated scans and families keep theirs (``benchmarks/scans.py``
    prints each scan's share in its reason).
    """
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    if len(F) == 0:
        return 0.0
    A = vertex_adjacency(F, len(V))
    N = vertex_normals(V, F)
    for _ in range(normal_steps):
        N = A @ N + N
        N /= np.maximum(np.linalg.norm(N, axis=1), np.finfo(float).tiny)[:, None]
    n = N[F].sum(axis=1)
    n /= np.maximum(np.linalg.norm(n, axis=1), np.finfo(float).tiny)[:, None]
    E = V[F[:, [1, 2, 0]]] - V[F]
    E -= np.einsum("ijk,ik->ij", E, n)[..., None] * n[:, None, :]
    longest = np.max(np.einsum("ijk,ijk->ij", E, E), axis=1)
    twice_area = np.linalg.norm(np.cross(E[:, 0], E[:, 1]), axis=1)
    return float(np.mean(longest > THIN_RATIO * np.maximum(twice_area, np.finfo(float).tiny)))


def prepare_decision(V, F, *, mode):
    """Whether ``prepare=mode`` cleans and resamples ``V, F``, with the measured reason.

    Returns a dict: ``mode``, ``applied`` (bool), ``why`` (one line), ``edge_over_sqrt_area`` (the mean edge
    over the square root of the area; coarse above :data:`COARSE_EDGE`) and ``thin_face_share`` (long thin
    faces; too many above :data:`THIN_SHARE`).
    """
    edge = mean_edge_length(V, F) / math.sqrt(max(float(face_areas(V, F).sum()), np.finfo(float).tiny))
    thin = thin_face_share(V, F)
    coarse, needles = edge > COARSE_EDGE, thin > THIN_SHARE
    measured = (f"mean edge {edge:.4g} of sqrt(area) ({'above' if coarse else 'within'} 1/{1 / COARSE_EDGE:g}), "
                f"{thin:.1%} long thin faces ({'above' if needles else 'within'} {THIN_SHARE:.0%})")
    if mode == "auto":
        applied = bool(coarse or needles)
        why = (" and ".join(w for w, on in (("coarse", coarse), ("long thin triangles", needles)) if on)
               if applied else "well sampled") + ": " + measured
    else:
        applied = mode == "on"
        why = f"prepare={mode}: " + measured
    return {"mode": mode, "applied": applied, "why": why, "edge_over_sqrt_area": float(edge),
            "thin_face_share": thin}


def reconstruct_surface(ms):
    """Replace the current point cloud of ``ms`` by a ball-pivoting triangle mesh; returns a report dict."""
    import pymeshlab
    from scipy.spatial import cKDTree

    m = ms.current_mesh()
    P = np.array(m.vertex_matrix(), dtype=np.float64)
    if len(P) < 3:
        raise FilterError(f"reconstruct: {len(P)} points; a surface needs at least 3.")
    spacing = float(np.median(cKDTree(P).query(P, k=2)[0][:, 1]))
    if not spacing > 0:
        raise FilterError("reconstruct: the median nearest-neighbour distance is 0 (duplicate points); "
                          "remove duplicates first.")
    normals = np.array(m.vertex_normal_matrix(), dtype=np.float64)
    computed = not (normals.shape == P.shape and np.all(np.isfinite(normals))
                    and np.all(np.linalg.norm(normals, axis=1) > 0.5))
    try:
        if computed:
            meshlab_calls.apply(ms, "compute_normal_for_point_clouds", k=10)
        meshlab_calls.apply(ms, "generate_surface_reconstruction_ball_pivoting",
                            ballradius=pymeshlab.PureValue(BALL_RADIUS * spacing))
        meshlab_calls.apply(ms, "meshing_remove_unreferenced_vertices")
    except pymeshlab.PyMeshLabException as exc:
        raise FilterError(f"reconstruct: pymeshlab ball pivoting failed: {str(exc).strip().splitlines()[0]}") from exc
    if ms.current_mesh().face_number() == 0:
        raise FilterError(f"reconstruct: ball pivoting (radius {BALL_RADIUS * spacing:.4g}) built no faces.")
    return {"method": "ball pivoting", "points": len(P), "point_spacing": spacing,
            "ball_radius": BALL_RADIUS * spacing, "normals_computed": bool(computed),
            "vertices": ms.current_mesh().vertex_number(), "faces": ms.current_mesh().face_number()}


@filter_def(
    name="meshing_prepare_scan",
    label="Regularity: Prepare Scan",
    category=Category.CLEANING | Category.REMESHING,
    description=(
        "Prepares a raw scan for detection with MeshLab's own filters. A point cloud is first turned into "
        "a triangle mesh by ball pivoting ('reconstruct'; refused without it). Then, when 'prepare' is on "
        "(or auto and the mesh is coarse or has long thin triangles): removes duplicate and "
        "unreferenced vertices, repairs non-manifold edges and vertices, removes small connected "
        "components (diameter below a % of the bounding-box diagonal), then resamples to about "
        "'target_vertices' vertices with isotropic explicit remeshing (target edge length from the "
        "surface area; adjusted once if the count is off by more than 15 %; new vertices lie on the "
        "surface, so the relief is kept). Replaces the current mesh."
    ),
    params=[
        _PREPARE,
        _RECONSTRUCT,
        Int("target_vertices", 50_000, min=1, max=5_000_000, group="scan preparation", mlx_auto=0,
            auto="the mesh's own sampling (cleaning only, no resampling)",
            help="Vertex count to resample to."),
        Percentage("min_component_diameter", 10.0, min=0.0, max=100.0, group="scan preparation",
                   help="Remove components whose diameter is below this, % of bounding-box diagonal."),
        Int("iterations", 6, min=1, max=100, group="scan preparation",
            help="Iterations of each isotropic remeshing pass."),
    ],
    returns=("``prepare`` (``mode``, ``applied``, ``why``, the measures), ``reconstruction`` (or None), "
             "``vertices_before/after``, ``faces_before/after``, ``duplicates_removed``, "
             "``unreferenced_removed``, ``non_manifold_fixed``, ``components_removed``, ``target_edge_length``."),
)
def meshing_prepare_scan(ms, *, prepare, reconstruct, target_vertices, min_component_diameter, iterations,
                         progress=None):
    import pymeshlab

    name = meshset.layer_name(ms)
    m0 = ms.current_mesh()
    report = {"vertices_before": m0.vertex_number(), "faces_before": m0.face_number(), "reconstruction": None}
    if m0.vertex_number() > 0 and m0.face_number() == 0 and not reconstruct:
        raise InvalidMeshError(point_cloud_message(name, flag="reconstruct=True (--reconstruct)"))
    # every step runs on a copy, which replaces the current layer only once all succeeded: a failing
    # step leaves the MeshSet as it was
    label = m0.label()
    work = pymeshlab.MeshSet()
    work.add_mesh(m0, mesh_name=label)
    m = work.current_mesh
    if m().face_number() == 0 and m().vertex_number() > 0:
        report["reconstruction"] = reconstruct_surface(work)
    V, F = meshset.current_arrays(work, caller="meshing_prepare_scan")
    report["prepare"] = prepare_decision(V, F, mode=prepare)
    if report["prepare"]["applied"]:
        report.update(_clean_and_resample(work, target_vertices=target_vertices,
                                          min_component_diameter=min_component_diameter, iterations=iterations,
                                          progress=progress))
    report["vertices_after"] = m().vertex_number()
    report["faces_after"] = m().face_number()
    meshset.current_arrays(work, caller="meshing_prepare_scan")
    if report["prepare"]["applied"] or report["reconstruction"] is not None:
        meshset.put_current_mesh(ms, work.current_mesh(), label)
    return {k: (int(v) if isinstance(v, (int, np.integer)) else v) for k, v in report.items()}


def _clean_and_resample(work, *, target_vertices, min_component_diameter, iterations, progress):
    """MeshLab's cleaning, then isotropic remeshing to about ``target_vertices`` (None: cleaning only)."""
    import pymeshlab

    m = work.current_mesh
    report = {}

    def step(name, **kw):
        before = (m().vertex_number(), m().face_number())
        try:
            meshlab_calls.apply(work, name, **kw)
        except pymeshlab.PyMeshLabException as exc:
            raise FilterError(f"meshing_prepare_scan: pymeshlab filter {name} failed: "
                              f"{str(exc).strip().splitlines()[0]}") from exc
        return before[0] - m().vertex_number(), before[1] - m().face_number()

    report["duplicates_removed"] = step("meshing_remove_duplicate_vertices")[0]
    report["duplicate_faces_removed"] = step("meshing_remove_duplicate_faces")[1]
    report["unreferenced_removed"] = step("meshing_remove_unreferenced_vertices")[0]
    nm_edges = step("meshing_repair_non_manifold_edges", method="Remove Faces")
    nm_verts = step("meshing_repair_non_manifold_vertices")
    report["non_manifold_fixed"] = {"edge_faces_removed": int(nm_edges[1]),
                                    "vertices_split": int(-nm_verts[0])}
    n_comp_before = _n_components(work)
    step("meshing_remove_connected_component_by_diameter",
         mincomponentdiag=pymeshlab.PureValue(min_component_diameter))
    report["components_removed"] = n_comp_before - _n_components(work)
    if m().vertex_number() == 0 or m().face_number() == 0:
        raise FilterError("meshing_prepare_scan: no faces left after cleaning "
                          f"(min_component_diameter {min_component_diameter:g} mesh units too large?).")
    if progress is not None:
        progress(0.3, "cleaned")
    report["target_edge_length"] = None
    if target_vertices is not None:
        Vc, Fc = meshset.current_arrays(work, caller="meshing_prepare_scan")
        area = float(face_areas(Vc, Fc).sum())
        # An equilateral triangulation with edge h has about 2 area / (sqrt(3) h^2) vertices.
        h = math.sqrt(2.0 * area / (math.sqrt(3.0) * target_vertices))
        for attempt in range(2):
            step("meshing_isotropic_explicit_remeshing", iterations=iterations, targetlen=pymeshlab.PureValue(h),
                 maxsurfdist=pymeshlab.PureValue(h), checksurfdist=False)
            count = m().vertex_number()
            report["target_edge_length"] = h
            if abs(count - target_vertices) <= 0.15 * target_vertices or attempt == 1:
                break
            h *= math.sqrt(count / target_vertices)        # vertex count ~ 1 / h^2; remesh again
        if progress is not None:
            progress(1.0, "resampled")
        meshset.clear_vertex_attributes(work)           # regrid attributes are stale after resampling
    return {k: (int(v) if isinstance(v, (int, np.integer)) else v) for k, v in report.items()}


def _n_components(ms):
    F = np.array(ms.current_mesh().face_matrix(), dtype=np.int64).reshape(-1, 3)
    n = ms.current_mesh().vertex_number()
    if len(F) == 0:
        return 0
    _, comp = connected_components(F, n)
    return int(len(np.unique(comp[np.unique(F)])))

