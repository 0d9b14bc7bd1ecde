"""Result dataclasses of the pipeline stages, in pipeline order.

Each stage returns one frozen dataclass; the next stage consumes it. Arrays
use the conventions of the package: ``V`` (n, 3) float64, ``F`` (m, 3) int,
``uv`` (n, 2) float64 flattened coordinates in mesh units.

Image convention (descriptor image, accumulation image): ``image[row, col]``;
pixel ``(row, col)`` has its centre at ``uv = origin + pixel_size * (col, row)``.
"""

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "jsonable",
    "grid_uv",
    "FarthestPointSamples",
    "Flattening",
    "DescriptorImage",
    "Accumulation",
    "GridGenerators",
    "Grid",
    "ValidatedElements",
    "RegularityResult",
]


@dataclass(frozen=True)
class FarthestPointSamples:
    """Output of :func:`regrid.farthest_point_sampling`.

    indices : (k,) int64 vertex indices, in selection order.
    radius : (k,) float64; ``radius[i]`` is the geodesic distance of sample i
        to samples ``0..i-1`` when it was chosen (``radius[0] = inf``), so it is
        non-increasing; ``radius[-1]`` bounds the covering radius of all but the
        last sample.
    """

    indices: np.ndarray
    radius: np.ndarray


@dataclass(frozen=True)
class Flattening:
    """Output of :func:`regrid.flatten` (landmark MDS, paper section 3.1).

    uv : (n, 2) float64 flattened coordinates; NaN for vertices not flattened
        (components other than the largest).
    landmarks : (m,) int64 landmark vertex indices (farthest-point order).
    landmark_uv : (m, 2) float64 SMACOF positions of the landmarks.
    stress : (k,) float64 normalised stress per SMACOF iteration, entry 0 being
        the classical-scaling start; non-increasing.
    distortion : float, lower is better: relative RMS error of planar against
        geodesic distances over the landmark pairs used.
    flattened : (n,) bool, vertices that received uv.
    edge_length : float, mean edge length of the flattened component.
    info : dict, diagnostics; for a surface detected piece by piece (``method``
        ``"pieces"``: between creases, or a box's flat panels) ``piece`` (n,)
        int32, the piece of each vertex (-1 none): each piece's uv is in its
        own flattening's frame (see :func:`grid_uv`).
    """

    uv: np.ndarray
    landmarks: np.ndarray
    landmark_uv: np.ndarray
    stress: np.ndarray
    distortion: float
    flattened: np.ndarray
    edge_length: float
    timings: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class DescriptorImage:
    """The descriptor rasterised over the uv domain (paper section 3.2).

    values : (H, W) float64 descriptor, 0 where ``covered`` is False.
    covered : (H, W) bool, pixel centre lies in a flattened triangle.
    domain : (H, W) bool, pixel belongs to the region the surface spans
        (covered pixels plus interior holes); patch statistics use only it.
    hole : (H, W) float64 hole indicator, 1 on ``domain & ~covered`` else 0.
    face : (H, W) int64 index of the covering triangle, -1 if none.
    bary : (H, W, 3) float64 barycentric coordinates in ``face``.
    origin : (2,) uv of the centre of pixel (0, 0).
    pixel_size : float, uv units per pixel.
    """

    values: np.ndarray
    covered: np.ndarray
    domain: np.ndarray
    hole: np.ndarray
    face: np.ndarray
    bary: np.ndarray
    origin: np.ndarray
    pixel_size: float

    def pixel_to_uv(self, rc):
        """(k, 2) ``(row, col)`` pixel coordinates -> (k, 2) uv."""
        rc = np.asarray(rc, dtype=float)
        return self.origin + self.pixel_size * rc[..., ::-1]

    def uv_to_pixel(self, uv):
        """(k, 2) uv -> (k, 2) fractional ``(row, col)`` pixel coordinates."""
        uv = np.asarray(uv, dtype=float)
        return ((uv - self.origin) / self.pixel_size)[..., ::-1]


@dataclass(frozen=True)
class Accumulation:
    """Accumulation image A(w) over displacements w (paper eq. 5).

    image : (S, S) float64, S odd (257 by default); the centre pixel is w = 0.
    pixel_size : float, uv units per pixel of displacement (that of the
        descriptor image it came from).
    pairs : (S, S) float64 number of (reference, target) pairs summed at each
        w; None when unknown (then every positive pixel counts).
    info : dict, diagnostics (``channels``, ...), not read by later stages.
    references : (K, 2) int64 (row, col) centres of the reference patches.
    similarity : (K, S, S) float32 NCC of each reference with the patch at
        each displacement, NaN where none; the image is
        ``sum_k exp(-(1 - similarity[k]) / (2 sigma^2))``.
    kernel : (K, S, S) float32 the terms of that sum per reference (0 where
        no target patch), so any subset of references sums without recomputing.
    sigma : float, the kernel width of that sum.
    """

    image: np.ndarray
    pixel_size: float
    info: dict = field(default_factory=dict)
    pairs: np.ndarray | None = None
    references: np.ndarray | None = None
    similarity: np.ndarray | None = None
    kernel: np.ndarray | None = None
    sigma: float = 0.075


@dataclass(frozen=True)
class GridGenerators:
    """Two grid generators from the autocorrelation of the accumulation image.

    vectors : (2, 2) float64, rows t1, t2 in uv units, a reduced basis
        (``|t1| <= |t2|``, ``|t1 . t2| <= |t1|^2 / 2``); NaN when not detected.
    confidence : float in [0, 1], higher is better.
    detected : bool; ``reason`` says why not when False.
    autocorrelation : the (polar) autocorrelation image kept for figures.
    info : dict, diagnostics of the search (``n_peaks``, ``hit_fraction``,
        ...), not read by later stages.

    What the later steps read (set by :func:`regrid.find_generators`):

    vectors_px : (2, 2) float64 the fitted basis in (row, col) pixels of
        the accumulation image; None when no basis was fitted.
    bases : tuple of (2, 2) candidate bases in pixels, best first (the
        hypotheses of the regional search).
    support : (k,) float64 per reference patch, its support of the lattice
        (hit fraction on - off the lattice, NaN undecided); None without a
        regional search.
    supporters : (k,) bool, the references that support it; None without
        a regional search.
    region : (H, W) bool pixel mask of the descriptor image where the
        regional search found the lattice; None for the whole surface.
    full_support : bool, the lattice covers the surface (no further grid
        is searched).
    split : bool, the supporters were one group of a hypothesis that
        stood for two neighbouring lattices.
    local : bool, the lattice holds only within one tile of the image.
    near_regular : bool, the lattice holds only within the accumulation's
        first rings (its spacing and angle drift): it ranks below every
        lattice coherent over the whole accumulation.
    crowded : bool, another pattern stands beside this one (the lattice
        holds only locally, or a different lattice, not a sub- or
        superlattice of this one, was detected in the same search): its
        grid is looked for within its region first.
    """

    vectors: np.ndarray
    confidence: float
    detected: bool
    reason: str = ""
    autocorrelation: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    vectors_px: np.ndarray | None = None
    bases: tuple = ()
    support: np.ndarray | None = None
    supporters: np.ndarray | None = None
    region: np.ndarray | None = None
    full_support: bool = False
    split: bool = False
    local: bool = False
    near_regular: bool = False
    crowded: bool = False

    def __bool__(self):
        return bool(self.detected)


@dataclass(frozen=True)
class Grid:
    """A lattice of nodes in the flattened domain (after phase and refinement).

    generators : (2, 2) float64 rows t1, t2 (uv units); for a frieze (1, 2),
        the one generator ``t`` of its row.
    origin : (2,) uv of the lattice node ij = (0, 0) after phase selection.
    ij : (k, 2) int64 lattice indices of the kept nodes.
    uv : (k, 2) float64 refined node positions.
    score : (k,) float64 per-node match score in [0, 1], higher is better.
    edges : (e, 2) int64 pairs of node rows joined by a kept connection.
    confidence : float in [0, 1], higher is better.
    lattice_residual : float, lower is better: RMS distance of the refined
        nodes to the affine lattice, in units of the shortest generator (NaN
        before refinement, or without nodes).
    info : dict, diagnostics of the stage that made the grid (not read by
        later stages).
    kind : str, ``"lattice"`` (two generators), ``"frieze"`` (one row:
        ``ij`` is ``[i, 0]``, see :mod:`regrid.frieze`) or ``"rotational"``
        (rings of ``order`` elements about ``centre``: ``ij`` is ``[k,
        ring]``, ``generators`` (1, 2) the chord from node ``[0, 0]`` to
        ``[1, 0]``, see :mod:`regrid.rotational`).

    Rotational grids only (defaults elsewhere):

    centre : (2,) float64 uv of the centre; None for other kinds.
    order : int, elements per ring (0 for other kinds).
    radii : (rings,) float64 radius of each ring (uv units), inner first.
    centre_vertex : int, the vertex nearest the centre on the surface (-1
        until the result is assembled, and for other kinds).
    centre_xyz : (3,) float64 the centre on the surface (None likewise).
    """

    generators: np.ndarray
    origin: np.ndarray
    ij: np.ndarray
    uv: np.ndarray
    score: np.ndarray
    edges: np.ndarray
    confidence: float
    info: dict = field(default_factory=dict)
    lattice_residual: float = float("nan")
    kind: str = "lattice"
    centre: np.ndarray | None = None
    order: int = 0
    radii: np.ndarray | None = None
    centre_vertex: int = -1
    centre_xyz: np.ndarray | None = None


@dataclass(frozen=True)
class ValidatedElements:
    """Structural elements validated by greedy growth (paper section 3.3): the label image and
    per-node verdicts of one grid (one element as a height field over a lattice cell, for the
    applications, is :class:`regrid.applications.Element`).

    label_image : (H, W) int32 over the image the elements were grown on:
        0 no element, k >= 1 the element of grid node ``node_label == k``.
    validated : (k,) bool per grid node (row of ``Grid.ij``).
    node_label : (k,) int32 label of each node's element, 0 if not validated;
        validated nodes are numbered 1, 2, ... in row order.
    score : (k,) float64 similarity of each node's element to the consensus,
        higher is better.
    template : (h, w) float64 consensus element (robust mean over validated
        nodes) sampled on the image grid, centred on the node; NaN outside.
    detected : bool, False when the grid is rejected ("no grid is an
        answer": too few nodes validate, or the nodes share no element); then
        no node is validated and ``label_image`` is all 0.
    reason : str, why ``detected`` is False ("" otherwise).
    score_threshold : float, the least score of a validated element (what
        :func:`regrid.validation.element_matches` counts as a match starts
        from it); 0.0 when the validation stopped before scoring.
    info : dict, diagnostics of the validation, not read by later stages.
    """

    label_image: np.ndarray
    validated: np.ndarray
    node_label: np.ndarray
    score: np.ndarray
    template: np.ndarray
    info: dict = field(default_factory=dict)
    detected: bool = True
    reason: str = ""
    score_threshold: float = 0.0

    def __bool__(self):
        return bool(self.detected)


@dataclass(frozen=True)
class RegularityResult:
    """Everything :func:`regrid.detect_regularity` found; ``bool(result) is result.detected``.

    image : the descriptor image at twice the resolution of the one the
        accumulation was computed on (``image.pixel_size`` is half of
        ``accumulation.pixel_size``): the image refinement, validation and
        the labels use, and on which ``ValidatedElements.label_image`` lies.
    labels : (n,) int32, 0 unstructured, k >= 1 the k-th structural element.
    grid_per_vertex : (n,) int32, -1 none, else index into ``grids``.
    elements : per grid, the :class:`ValidatedElements` it validated.
    node_xyz, node_vertex : per grid, (k, 3) float64 node positions mapped
        back to the surface and (k,) int64 nearest vertex.
    rejected : the :class:`ValidatedElements` of grids that validated but whose
        lattice does not explain the elements around them (chance
        alignments in an irregular pattern), with their ``reason`` and
        ``info["lattice_share"]``; kept for diagnostics.
    topology : :class:`regrid.charts.Topology` of the surface.
    wraps : per grid, the wrap (lattice indices of the vector that goes once
        around a periodic surface) or None.
    charts : one dict per chart (``centre``, ``n_vertices``, ``detected``,
        ``distortion``) when the surface was covered by local charts, else
        empty; ``charts_why`` says why charts were used. With charts,
        ``flattening.uv`` holds lattice-frame coordinates (real lattice
        indices times the generators, from the nearest chart that found
        the lattice; on a periodic surface they jump by the wrap at one
        seam), and ``image``/``accumulation``/``generators`` are those of
        the chart that holds the first grid's root.
    timings : wall seconds per stage and ``total`` (the whole call). The
        descriptor runs on a second thread beside the flattening:
        ``descriptor`` is its own wall time, ``descriptor.wait`` what the
        caller still waited for it after the flattening, so the stages sum
        to more than ``total``.
    """

    detected: bool
    reason: str
    flattening: Flattening | None
    descriptor: np.ndarray | None
    image: DescriptorImage | None
    accumulation: Accumulation | None
    generators: GridGenerators | None
    grids: tuple
    labels: np.ndarray
    grid_per_vertex: np.ndarray
    elements: tuple = ()
    node_xyz: tuple = ()
    node_vertex: tuple = ()
    rejected: tuple = ()
    topology: object = None
    wraps: tuple = ()
    charts: tuple = ()
    charts_why: str = ""
    timings: dict = field(default_factory=dict)
    parameters: dict = field(default_factory=dict)

    def __bool__(self):
        return bool(self.detected)


def _grid_summary(grid, elements, node_xyz, node_vertex, wrap=None):
    G = np.asarray(grid.generators, dtype=float)
    lengths = np.linalg.norm(G, axis=1)
    angle = None
    if len(G) == 2:
        cos = float(np.dot(G[0], G[1]) / max(lengths[0] * lengths[1], 1e-300))
        angle = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    local = grid.info.get("local_generators")
    median = grid.info.get("median_generators")
    nodes = []
    for r in range(len(grid.ij)):
        if elements is not None and not elements.validated[r]:
            continue
        nodes.append(
            {
                "ij": [int(grid.ij[r, 0]), int(grid.ij[r, 1])],
                "uv": [float(grid.uv[r, 0]), float(grid.uv[r, 1])],
                "xyz": [float(x) for x in node_xyz[r]],
                "vertex": int(node_vertex[r]),
                "score": float(grid.score[r] if elements is None else elements.score[r]),
                "label": int(elements.node_label[r]) if elements is not None else 0,
            }
        )
        if local is not None and np.all(np.isfinite(local[r])):
            nodes[-1]["local_generators"] = np.asarray(local[r], float).tolist()
    out = {
        "kind": grid.kind,
        "generators": G.tolist(),
        "generator_lengths": lengths.tolist(),
        "angle_deg": angle,
        "confidence": float(grid.confidence),
        "origin": [float(x) for x in grid.origin],
        "nodes": nodes,
        "elements": len(nodes),
        "lattice_share": float(elements.info.get("lattice_share", float("nan"))) if elements is not None else None,
        "wrap": None if wrap is None else [int(x) for x in wrap],
        "median_generators": None if median is None else jsonable(np.asarray(median, float), finite=True),
        "drift": None if "drift" not in grid.info else jsonable(grid.info["drift"], finite=True),
        "source": "parts" if grid.info.get("parts") else "relief",
    }
    if grid.info.get("parts"):
        out.update(gaps=[float(x) for x in grid.info["gaps"]],
                   part_vertices=[int(x) for x in grid.info["part_vertices"]])
    if grid.kind == "rotational":
        out.update(centre={"vertex": int(grid.centre_vertex),
                           "xyz": None if grid.centre_xyz is None else [float(x) for x in grid.centre_xyz],
                           "uv": [float(x) for x in grid.centre]},
                   order=int(grid.order), radius=[float(r) for r in grid.radii],
                   angle_step_deg=360.0 / int(grid.order))
    return out


def summary(result):
    """JSON-serialisable summary of a :class:`RegularityResult` (the report's core).

    Keys: ``detected``, ``reason``, ``grids`` (kind: ``"lattice"``,
    ``"frieze"`` or ``"rotational"``; generators: two rows for a lattice, one
    for a frieze, whose nodes have ``ij = [i, 0]``, and for a rotational grid
    the chord from node ``[0, 0]`` to ``[1, 0]``; a rotational grid also has
    ``centre`` {vertex, xyz, uv}, ``order``, ``radius`` (per ring, uv units,
    inner first) and ``angle_step_deg``, its nodes ``ij = [k, ring]``;
    generator_lengths; angle_deg between the two generators, None for a
    frieze or rotational grid; confidence, origin, nodes [ij, uv, xyz, vertex, score, label,
    local_generators: the node's own generators, see
    :func:`regrid.grid_geometry.lattice_drift`], elements, lattice_share:
    the share of the element's matches around the grid that lie on its
    lattice, median_generators: the median of the nodes' local generators,
    drift: how far they spread — ``length`` per generator and ``angle_deg``
    as half their range, ``turn_deg``, ``max_length_dev``,
    ``max_angle_dev_deg``, ``nodes``, and ``space``, ``"uv"`` or ``"xyz"``
    for a grid stitched over charts), source: ``"relief"`` (found in the
    descriptor image) or ``"parts"`` (a row, ring or lattice of alike thin parts standing on
    the body, :func:`regrid.parts.find_part_rows`, which adds ``gaps``:
    the geodesic distances between consecutive feet, a lattice's along its ``edges``, and
    ``part_vertices``), ``timings`` (seconds per stage and ``total``), ``parameters``.
    Only validated nodes are listed; an empty ``grids`` list means no
    regular structure was found.
    """
    grids = []
    if result.detected:
        for g, grid in enumerate(result.grids):
            elements = result.elements[g] if g < len(result.elements) else None
            wrap = result.wraps[g] if g < len(result.wraps) else None
            grids.append(
                _grid_summary(grid, elements, result.node_xyz[g], result.node_vertex[g], wrap)
            )
    return {
        "detected": bool(result.detected),
        "reason": result.reason,
        "grids": grids,
        "timings": {k: float(v) for k, v in result.timings.items()},
        "parameters": dict(result.parameters),
        "topology": _topology_summary(result),
    }


def grid_uv(result, grid):
    """(n, 2) float64: the flattened coordinates in the frame of grid `grid`, NaN off the piece holding it.

    A surface detected piece by piece keeps each piece's uv in its own
    flattening's frame, so the uv of two pieces overlap; a grid's cells are
    meaningful only on its own piece (the one holding most of its nodes'
    vertices). Other results: ``result.flattening.uv`` as it is.
    """
    uv = result.flattening.uv
    piece = (result.flattening.info or {}).get("piece")
    if piece is None or grid >= len(result.node_vertex) or len(result.node_vertex[grid]) == 0:
        return uv
    own = np.asarray(piece)[np.asarray(result.node_vertex[grid], np.int64)]
    own = own[own >= 0]
    if len(own) == 0:
        return uv
    keep = np.asarray(piece) == int(np.bincount(own).argmax())
    return np.where(keep[:, None], uv, np.nan)


def _topology_summary(result):
    if result.topology is None:
        return None
    out = dict(result.topology.as_dict())
    method = (result.flattening.info or {}).get("method") if result.flattening is not None else None
    out["flattening"] = "pieces" if method == "pieces" else "charts" if result.charts else "global"
    out["why"] = result.charts_why or "one global flattening (a disc-like surface, low distortion)"
    if result.charts:
        out["charts"] = [dict(c) for c in result.charts]
    return out


def jsonable(obj, *, finite=False):
    """`obj` with numpy arrays and scalars as Python lists and numbers, for ``json.dumps``.

    The one JSON cleaning of reports, script results and synthetic truths:
    dicts (keys as ``str``), lists and tuples recursively, arrays as nested
    lists, numpy scalars as ``int``, ``float`` or ``bool``; other objects as
    their ``repr``. With ``finite=True`` NaN and infinities become None
    (JSON has no NaN).

    Examples
    --------
    >>> jsonable({"a": np.arange(2), "b": (np.float32(0.5), np.nan)}, finite=True)
    {'a': [0, 1], 'b': [0.5, None]}
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v, finite=finite) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, finite=finite) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist(), finite=finite)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return None if finite and not np.isfinite(x) else x
    if obj is None or isinstance(obj, str):
        return obj
    return repr(obj)
