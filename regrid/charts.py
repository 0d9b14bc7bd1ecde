"""Closed and complex surfaces: topology, local charts, and one lattice stitched from them.

A single planar flattening cannot unroll a closed surface (a tyre, a capped
cylinder) nor, without tearing, a tube. :func:`surface_topology` says what
the surface is; where one global flattening is not trustworthy (the surface
is closed, or the landmark MDS of the whole surface is distorted), the
surface is covered by *charts*, each flattened by the same landmark MDS and
searched for a lattice by the disc pipeline, and the charts' lattices are
stitched into one (:func:`detect_on_charts`):

0. **Where the relief is.** Only the structured region is charted
   (:func:`structured_region`: strong relief over the universal noise
   threshold, ridges left out, with a margin of the descriptor's radius): a
   tyre's tread band, not the plain rest of the torus; a cup's band of
   beads, not its rim, foot or handle. Each of its components is a piece.
1. **A band** (a piece that is an annulus: a tube, a tread band) is cut
   open along the shortest path between its boundaries
   (:func:`cut_annulus`) and flattened once (nearly flat intrinsically:
   0.02-0.4 % distortion on the test shapes). A band at most
   :data:`_STRIP_ASPECT` times as long as wide (a tube) is one chart, and
   its *seam shift*, the flat vector between the two copies of the cut, is
   the wrap. A longer band (a tread, ~90 elements around and 2-3 across) is
   (or a short one whose single chart finds nothing: a cone's wide band,
   its rows turning along the flattening) is
   searched in windows of that aspect along the one flattening (they share
   its uv frame); the lattice found by most of three spread windows is
   passed to the others (turned as the band turns in its flattening), and
   one window across the cut is flattened on its own (:func:`_strip_windows`).
2. **Other pieces** are covered by geodesic discs: farthest-point centres
   until every vertex lies within 0.8 R of one. R is the largest radius
   (from 0.45 sqrt(area), shrinking by quarters; median over three probes)
   whose chart is a disc flattened within :data:`MAX_CHART_DISTORTION`, and
   at most :data:`_CHART_PERIODS` lattice periods as measured on a first
   chart at the most structured centre. A chart without relief (the 98th
   percentile of its descriptor's high-pass below a sixth of the most
   structured chart's) is left out before it is flattened. Every chart is
   searched with the descriptor of the whole surface (no border effects).
   **Bounded cost** (meshes as they come): a chart under
   :data:`_MIN_CHART_VERTICES` vertices is left out (and landmark counts
   never exceed a chart's vertices); when the first chart finds no lattice,
   the :data:`_PROBE_CHARTS` next most structured are searched and, if none
   finds one either, the rest are not (a plain scan); at most
   :data:`_MAX_CHARTS` charts, the most structured; a chart that found no
   lattice keeps no stage images. The result's reason counts the charts
   left out, by cause.
3. **Stitch.** Windows of one frame relate their lattice indices by an
   integer affine map ``ij' = ij M + t`` with ``M = G G'^-1`` and ``t``
   from one window's lattice predicting the other's nodes; other charts
   relate by the nodes they validated at the same places (3D, within 0.35
   of the shortest generator): M is the unimodular matrix under which the
   two charts' generators have the closest metric and that places most of
   the matched nodes exactly (80 % agree, 3 matches at least). Two charts
   that overlap in two places around a tube agree on one shift per place;
   the shifts differ by the wrap. A spanning tree of these maps expresses
   every chart in one chart's lattice indices; a loop of maps that comes
   back shifted by a lattice vector goes around the surface: the *wrap*.
   Nodes equal modulo the wrap are one node. A chart joins the tree only
   where its metric in the root's indices is within :data:`_SAME_METRIC` of
   the root's, so a chain of close metrics that drifts off (around the tube
   of a patterned torus, not developable) starts grids of its own: regions
   of local regularity. The lattice's generators are the median metric
   (Gram matrix) over the charts; ``metric_spread`` the largest relative
   Gram difference of a chart from it (tyre windows 0.02-0.13, tubes 0, the
   largest grid on a patterned torus 0.19; tyre_family 30K seeds 0-2 and
   50K seeds 0-7, torus_family seed 0, 20K).
"""

import heapq
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from . import mesh as _mesh
from .geodesics import GeodesicSolver
from .lattice import reduce_basis, unimodular_matrices
from .lmds import flatten, flattenable_vertices, flattening_distortion

__all__ = ["Topology", "surface_topology", "split_at_creases", "structured_region", "cut_annulus", "detect_on_charts",
           "CREASE_DEGREES", "MAX_GLOBAL_DISTORTION", "MAX_CHART_DISTORTION"]

#: A global flattening is trusted up to this distortion (relative RMS error of
#: planar against geodesic landmark distances). Disc-like test shapes measure
#: 0.0000-0.0039 (square, sphere cap, 35 % missing, wall, perforated plate,
#: families; 30K vertices); an open tube flattened as a disc 0.24.
#: Calibrated on: those shapes and tube_family seeds 0-2; held out: ``benchmarks/accuracy.py --split heldout``.
MAX_GLOBAL_DISTORTION = 0.03
#: Largest distortion of one chart's flattening.
MAX_CHART_DISTORTION = 0.01
_COVER = 0.8  # every vertex within this many chart radii of a centre
_START = 0.45  # first chart radius, in sqrt(area)
_PROBES = 3  # centres the chart radius is measured at
_CHART_LANDMARKS = 150  # most landmarks of one chart
#: Fewest vertices a chart must have to be flattened (landmark MDS takes 64
#: landmarks at least, and a lattice of 6 elements, each a few vertices
#: across with gaps between, has about that many): a smaller chart (on a
#: strongly curved or coarse mesh, e.g. a 1K-vertex sphere) holds no lattice
#: and is left out, with the count in the result's reason.
_MIN_CHART_VERTICES = 64
#: Before any lattice is found, the cover stops after the first chart (the
#: most structured centre, three radii) and this many next most structured
#: charts found none: where the strongest relief repeats nowhere, the
#: plainer charts hold no lattice either, and a plain scan of 50K vertices
#: would otherwise flatten hundreds of charts (a prepared mug: 215).
_PROBE_CHARTS = 4
#: Most geodesic charts of one cover; beyond it the most structured are kept.
#: The fully patterned torus (``torus_family``, 20K) takes about 90.
_MAX_CHARTS = 128
#: Chart radius in lattice periods (when the geometry allows it): a chart ten
#: periods across fills the disc pipeline's 128-pixel image at 12.5 pixels
#: per period, the resolution ``choose_pixel_size`` asks for (12), so no
#: chart needs a larger image; and the 0.4 radii two neighbouring charts
#: share hold two periods.
_CHART_PERIODS = 5.0
_PLAIN = 1.0 / 6.0  # a chart is plain below this share of the most structured chart's relief (calibrated below)
_HIGH_PASS_STEPS = 20  # umbrella steps of the smooth part removed from the descriptor for the relief
# (tyre_family seed 0, 30K: plain charts 0.05-0.26, charts on the tread 0.64-0.92)
_MATCH = 0.35  # nodes of two charts match within this many shortest generators
_AGREE = 0.8  # share of matched nodes an integer map must place exactly
#: Two charts' lattices differing more in metric are not one lattice. Calibrated on: tube and capped families
#: seeds 0-2 (their tests); held out: the stitched grids' metric spread, ``benchmarks/accuracy.py --split heldout``.
_SAME_METRIC = 0.25


@dataclass(frozen=True)
class Topology:
    """What a surface is: ``euler = V - E + F``, boundary loops, genus (of the largest component).

    kind : "disc", "annulus", "sphere", "torus", or e.g. "genus 2 with 3 boundaries".
    """

    n_components: int
    euler: int
    n_boundaries: int
    genus: int
    closed: bool
    kind: str

    def as_dict(self):
        return {"components": self.n_components, "euler": self.euler, "boundaries": self.n_boundaries,
                "genus": self.genus, "closed": self.closed, "kind": self.kind}


def surface_topology(V, F):
    """The topology of the largest connected component of ``V, F``.

    Examples
    --------
    >>> from regrid import synthetic
    >>> from regrid.charts import surface_topology
    >>> surface_topology(*(lambda s: (s.V, s.F))(synthetic.make("square", n_vertices=2000))).kind
    'disc'
    """
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    n_comp, labels = _mesh.connected_components(F, n)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    comp_sizes = np.bincount(labels[used], minlength=n_comp)
    n_components = int(np.count_nonzero(comp_sizes))
    big = int(np.argmax(comp_sizes))
    Fb = F[labels[F[:, 0]] == big]
    nv = int(np.count_nonzero(used & (labels == big)))
    ne = len(_mesh.unique_edges(Fb))
    euler = nv - ne + len(Fb)
    b = len(_mesh.boundary_loops(Fb))
    genus = max(0, (2 - euler - b) // 2)
    names = {(0, 1): "disc", (0, 2): "annulus", (0, 0): "sphere", (1, 0): "torus"}
    kind = names.get((genus, b), f"genus {genus} with {b} boundaries")
    return Topology(n_components=n_components, euler=int(euler), n_boundaries=int(b), genus=int(genus),
                    closed=b == 0, kind=kind)


#: Adjacent faces whose normals differ by more than this meet at a crease
#: (a cylinder's rim against a flat cap: 90 degrees). Smooth stamps bend
#: the normal by a few degrees per edge on the 50K-vertex test shapes.
CREASE_DEGREES = 50.0
#: Pieces between creases smaller than this share of the area are dropped.
_MIN_PIECE = 0.05


def split_at_creases(V, F, *, degrees=CREASE_DEGREES):
    """Faces grouped into the pieces that creases separate, largest first (pieces under 5 % dropped).

    Two faces sharing an edge are in one piece unless their normals differ by
    more than `degrees`. A closed part built of smooth panels (a cylinder
    with flat caps) falls apart into its panels, each then flattened or
    charted on its own, so no chart straddles the crease, whose sharp
    relief would dominate a chart's descriptor image.

    Returns
    -------
    list of (k,) int64 ndarrays of face indices.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    N = _mesh.face_normals(V, F)
    H = np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]
    face = np.tile(np.arange(m), 3)
    key = np.minimum(H[:, 0], H[:, 1]) * len(V) + np.maximum(H[:, 0], H[:, 1])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    pair = np.flatnonzero(ks[1:] == ks[:-1])
    a, b = face[order[pair]], face[order[pair + 1]]
    smooth = np.einsum("ij,ij->i", N[a], N[b]) >= np.cos(np.radians(degrees))
    adj = coo_matrix((np.ones(int(smooth.sum())), (a[smooth], b[smooth])), shape=(m, m))
    n_pieces, label = connected_components(adj, directed=False)
    area = _mesh.face_areas(V, F)
    piece_area = np.bincount(label, weights=area, minlength=n_pieces)
    keep = np.flatnonzero(piece_area >= _MIN_PIECE * area.sum())
    keep = keep[np.argsort(-piece_area[keep])]
    return [np.flatnonzero(label == k) for k in keep]


@dataclass(frozen=True)
class Chart:
    """One geodesic disc of the cover and what the disc pipeline found on it."""

    centre: int  # vertex index of the centre
    vertices: np.ndarray  # (k,) mesh indices of the chart's vertices
    distance: np.ndarray  # (k,) their geodesic distance to the centre
    result: object  # RegularityResult of the chart
    frame: object = None  # windows of one band flattening share a frame id (their uv agree)


def _chart(solver, V, F, centre, radius, front=None):
    """The largest piece of the geodesic disc of `radius` about `centre`: (vertices, distances, Vc, Fc).

    `front`: the ``(vertices, distances)`` of a bounded front from `centre`
    at least `radius` long, reused instead of marching again (a bounded
    front is the exact prefix of a longer one).
    """
    if front is None:
        _, verts, dists = solver.bounded_distances([int(centre)], float(radius))
    else:
        keep = front[1] <= radius
        verts, dists = front[0][keep], front[1][keep]
    mask = np.zeros(len(V), bool)
    mask[verts] = True
    Vc, Fc, old = _mesh.submesh(V, F, mask)
    keep = _mesh.largest_component(Fc, len(Vc))
    Vc, Fc, old2 = _mesh.submesh(Vc, Fc, keep)
    vertices = old[old2]
    dist = np.full(len(V), np.inf)
    dist[verts] = dists
    return vertices, dist[vertices], Vc, Fc


def _largest_radius(solver, V, F, centre, start, n_landmarks, seed):
    """The largest of ``start * 0.75^k`` (k < 8) whose chart about `centre` is a disc flattened within bounds."""
    R = start
    for _ in range(8):
        verts, dist, Vc, Fc = _chart(solver, V, F, centre, R)
        if len(Fc) >= 50 and _is_disc(Fc, len(Vc)):
            m = _chart_landmarks(min(64, n_landmarks), Vc, Fc)
            if m is None:
                break  # smaller charts are smaller still: none holds a lattice
            if flattening_distortion(Vc, Fc, n_landmarks=m, seed=seed) <= MAX_CHART_DISTORTION:
                return R
        R *= 0.75
    return R


def _chart_landmarks(m, Vc, Fc):
    """`m` landmarks clamped to what the chart ``Vc, Fc`` can flatten; None for a chart too small for a lattice."""
    n = flattenable_vertices(Vc, Fc)
    if n < _MIN_CHART_VERTICES:
        return None
    return int(min(m, n))


def _is_disc(Fc, n):
    return surface_topology(np.zeros((n, 3)), Fc).kind == "disc"


def _is_annulus(Fc, n):
    return surface_topology(np.zeros((n, 3)), Fc).kind == "annulus"


def _landmarks(n_landmarks, chart_area, area):
    """Landmarks of a chart: the surface's density, between 64 and :data:`_CHART_LANDMARKS`.

    A chart is a disc of small distortion; a hundred-odd landmarks flatten it
    as well as the surface's 500 do a sheet (distortion 0.04-0.1 % on the
    tube charts), and the chart's cost grows with its landmarks.
    """
    return int(np.clip(round(n_landmarks * chart_area / max(area, 1e-300)), min(64, n_landmarks),
                       min(_CHART_LANDMARKS, n_landmarks)))


#: Where the relief is concentrated (a tyre's tread band) charts cover only
#: the structured region, when it holds at most this share of the area:
#: then most of the surface is plain and charting it would cost the most.
#: A patterned surface keeps all of it (on a tube of square stamps, 30K
#: seed 7, the region misses a channel between two element columns: 73 %).
_REGION_SHARE = 0.5
#: A component of the structured region is charted when it holds at least
#: this share of the strong-relief vertices (lone noise vertices are not).
_REGION_MIN_STRONG = 0.05
#: Plain parts enclosed by the structured region are charted with it when
#: they hold less than this share of the area (the gaps between elements).
_REGION_FILL = 0.05


def _relief(F, descriptor):
    """Per-vertex relief: the descriptor's high-pass (the descriptor minus 20 umbrella steps of itself)."""
    d = np.nan_to_num(np.asarray(descriptor, float))
    return np.abs(d - _mesh.umbrella_smooth(d[:, None], F, _HIGH_PASS_STEPS)[:, 0])


def structured_region(V, F, relief):
    """The vertices near strong relief, or None where that is (almost) the whole surface.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles.
    relief : (n,) float ndarray
        Per-vertex relief, e.g. the descriptor's high-pass (``_relief``).

    Returns
    -------
    (n,) bool ndarray or None
        The region to chart; None to chart the whole surface.

    Notes
    -----
    A vertex has *strong* relief when its `relief` exceeds the universal
    threshold of the plain surface's noise, ``sigma sqrt(2 ln n)`` with
    ``sigma = median(relief) / 0.6745`` (Donoho & Johnstone: pure Gaussian
    noise on `n` vertices stays below it; the median is the plain surface's
    as long as the elements cover less than half of it). The region is every
    vertex within the descriptor's smoothing radius (4 % of sqrt(area), the
    scale the relief is measured at, so whole elements and a plain border)
    of a strong vertex, in edge rings; its components holding under
    :data:`_REGION_MIN_STRONG` of the strong vertices (noise) are dropped,
    and plain parts it encloses that hold under :data:`_REGION_FILL` of the
    area (gaps between elements) are added. None when the region holds at
    least :data:`_REGION_SHARE` of the area or there is no strong vertex.

    On the tyre-like torus (``tyre_family``) the tread band holds every
    strong vertex: plain vertices reach 0.72-1.06 of the threshold, element
    peaks 1.1-4.6 times it (30K vertices, seeds 0-5).
    """
    from scipy.sparse.csgraph import connected_components

    n = len(V)
    relief = np.asarray(relief, float)
    used = np.zeros(n, bool)
    used[np.asarray(F).ravel()] = True
    sigma = float(np.median(relief[used])) / 0.6745
    strong = used & (relief > sigma * np.sqrt(2.0 * np.log(max(int(used.sum()), 2))))
    if not strong.any():
        return None
    A = _mesh.vertex_adjacency(F, n).tocsr()
    radius = _mesh.smoothing_radius(V, F)
    strong = _without_ridges(V, A, strong, radius)
    if not strong.any():
        return None
    rings = int(np.ceil(radius / max(_mesh.mean_edge_length(V, F), 1e-300)))
    region = strong.copy()
    for _ in range(rings):
        region |= (A @ region.astype(np.float64)) > 0
    vertex_area = np.zeros(n)
    fa = _mesh.face_areas(V, F)
    for k in range(3):
        np.add.at(vertex_area, np.asarray(F)[:, k], fa / 3.0)
    total = float(vertex_area.sum())
    # noise: components of the region with few strong vertices
    idx = np.flatnonzero(region)
    n_comp, lab = connected_components(A[idx][:, idx], directed=False)
    n_strong = np.bincount(lab, weights=strong[idx], minlength=n_comp)
    region[idx[n_strong[lab] < _REGION_MIN_STRONG * strong.sum()]] = False
    # gaps: small plain parts the region encloses
    idx = np.flatnonzero(used & ~region)
    if len(idx):
        n_comp, lab = connected_components(A[idx][:, idx], directed=False)
        small = np.bincount(lab, weights=vertex_area[idx], minlength=n_comp) < _REGION_FILL * total
        region[idx[small[lab]]] = True
    if vertex_area[region].sum() >= _REGION_SHARE * total:
        return None
    return region


#: A connected set of strong-relief vertices wider than this many descriptor
#: radii (its 3D bounding box's diagonal) is a *ridge*: a rim, a fillet, a
#: crease, the relief a profile's curvature leaves along a curve, not an
#: element, which lies within one lattice cell. Measured (50K): tread
#: elements of tyre_family seed 0 up to 1.6 radii (neighbours merged); on
#: cup_family seed 0 the beads 0.1-0.2, the handle's roots 1.9-2.5, and the
#: rim and the foot 10.6-12, which hold 70 % of the strong vertices (their
#: relief 1.9-3.3 times the threshold, the beads' 1.0-1.3) and, with their
#: margin, made the region 60 % of the surface.
_RIDGE = 3.0
#: ... or wider than this many times the median extent of the strong sets:
#: a lattice's elements are many sets of one size, a ridge that the
#: threshold breaks into pieces (a rim) a few wider ones (tyre_family seed
#: 0: median 0.3 radii, widest 1.6; cup_family seeds 1-2: beads 0.1-0.2, the
#: rim's pieces 0.65-1.7).
_RIDGE_TYPICAL = 6.0


def _without_ridges(V, A, strong, radius):
    """`strong` without its ridges (:data:`_RIDGE`); unchanged when every strong vertex is on one."""
    from scipy.sparse.csgraph import connected_components

    idx = np.flatnonzero(strong)
    n_comp, lab = connected_components(A[idx][:, idx], directed=False)
    lo = np.full((n_comp, 3), np.inf)
    hi = np.full((n_comp, 3), -np.inf)
    np.minimum.at(lo, lab, V[idx])
    np.maximum.at(hi, lab, V[idx])
    extent = np.linalg.norm(hi - lo, axis=1)
    ridge = extent > min(_RIDGE * radius, _RIDGE_TYPICAL * float(np.median(extent)))
    if ridge.all():
        return strong
    out = strong.copy()
    out[idx[ridge[lab]]] = False
    return out


def detect_on_charts(V, F, *, detect, descriptor, topology, why, n_landmarks=500, seed=0, min_nodes=8,
                     progress=None):
    """Detect one lattice over a surface no single flattening unrolls.

    Parameters
    ----------
    V, F : the mesh.
    detect : callable ``detect(Vc, Fc, flattening=..., descriptor=..., generators=None)`` -> RegularityResult
        The disc pipeline, run on each chart; `generators` (GridGenerators),
        when given, is a lattice already found in the chart's uv frame (a
        window of a band), searched without a generator search of its own.
    descriptor : (n,) float ndarray, the descriptor of the whole surface.
    topology : Topology of the surface; why : str, why charts are used.
    n_landmarks, seed : as for :func:`regrid.detect_regularity` (landmarks of
        a chart in proportion to its area, 100 at least).
    min_nodes : int, fewest nodes of a stitched grid.
    progress : callable ``progress(fraction, message)`` or None.

    Returns
    -------
    dict
        ``charts`` (list of :class:`Chart`), ``radius`` (of the geodesic
        charts; NaN when only bands were charted), ``period`` (the lattice
        period that set it, or None), ``region_share`` (of the vertices
        charted), ``grids``: one dict per
        stitched lattice with ``generators`` (2, 2), ``ij`` (k, 2) node
        indices (one per node, canonical modulo the wrap), ``xyz`` (k, 3),
        ``vertex`` (k,), ``score`` (k,), ``wrap`` ((2,) int or None),
        ``metric_spread`` (see the module notes),
        ``items`` [(chart, grid)], ``maps`` {(chart, grid): (M, t)};
        ``labels`` (n,) int32 and ``grid_per_vertex`` (n,) int32 and ``uv``
        (n, 2) lattice-frame coordinates (NaN where no chart found the lattice).
    """
    progress = progress or (lambda f, m: None)
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    descriptor = np.asarray(descriptor, float)
    area = float(_mesh.face_areas(V, F).sum())
    high = _relief(F, descriptor)
    region = structured_region(V, F, high)
    # a plain chart holds no element: its relief (98th percentile of the
    # descriptor's high-pass, so the smooth baseline that curvature leaves in
    # the descriptor does not count) is below a sixth of the most structured
    # chart's
    # a band (an annulus: a tube, a tread) is flattened once, cut open, and
    # charted along its length; other parts are covered by geodesic discs
    charts, seam_shifts, seams, parts = [], {}, {}, []
    windows_unsearched = 0
    for Vp, Fp, old in _parts(V, F, region):
        strip = _strip(Vp, Fp, area, n_landmarks, seed) if _is_annulus(Fp, len(Vp)) else None
        if strip is None:
            parts.append((Vp, Fp, old))
            continue
        if strip["length"] <= _STRIP_ASPECT * strip["width"]:
            chart = _strip_chart(strip, old, detect, descriptor)
            if chart.result.detected:
                seam_shifts[len(charts)] = strip["shift"]
                charts.append(chart)
                continue
            # no lattice over the whole band (a wide band of small elements on
            # a cone, whose rows turn by ~15 degrees along its flattening: a
            # tapered cup's wall): searched in windows, as a long band is
        frame = len(seams)
        seams[frame] = strip["seam_map"]
        band_charts, unsearched = _strip_windows(strip, Vp, Fp, old, detect, descriptor, frame, area, n_landmarks,
                                                 seed)
        charts.extend(band_charts)
        windows_unsearched += unsearched
    covers = [_cover(Vp, Fp, old, high, n_landmarks=n_landmarks, seed=seed) for Vp, Fp, old in parts]
    # the radius from the measured period: a first chart, at the most
    # structured centre, gives the lattice; charts of _CHART_PERIODS periods
    # (if the geometry allows that much) then cover the surface
    first, period = _first_chart(covers, detect, descriptor, area, n_landmarks, seed) if covers else (None, None)
    if period is not None and _CHART_PERIODS * period < covers[0]["radius"]:
        covers = [_cover(Vp, Fp, old, high, n_landmarks=n_landmarks, seed=seed, radius=_CHART_PERIODS * period)
                  for Vp, Fp, old in parts]
        first = None
    R = covers[0]["radius"] if covers else float("nan")  # NaN: bands only, no geodesic charts
    progress(0.1, f"{len(charts)} band charts" + (f", charts of radius {R:.3g}" if covers else ""))
    # a plain chart holds no element: its relief (98th percentile of the
    # descriptor's high-pass, so the smooth baseline that curvature leaves in
    # the descriptor does not count) is below a sixth of the most structured
    # chart's
    floor = _PLAIN * max((x for c in covers for x in c["relief"]), default=0.0)
    skipped = {"plain": 0, "small": 0, "distorted": 0, "budget": 0, "probed": 0, "windows": windows_unsearched}
    # the centres charted: not plain, and at most _MAX_CHARTS, the most structured
    todo = [(k, c) for k, cover in enumerate(covers) for c in range(len(cover["centres"]))]
    rank = {kc: r for r, kc in enumerate(sorted(todo, key=lambda kc: -covers[kc[0]]["relief"][kc[1]]))}
    plain = {kc for kc in todo if covers[kc[0]]["relief"][kc[1]] < floor}
    over = set(sorted((kc for kc in todo if kc not in plain), key=rank.get)[_MAX_CHARTS:])
    skipped["plain"], skipped["budget"] = len(plain), len(over)
    todo = [kc for kc in todo if kc not in plain and kc not in over]
    done_charts = {}  # (part, centre) -> Chart or None, flattened and searched

    def chart_at(k, c):
        if (k, c) not in done_charts:
            if first is not None and first[0] == (k, c):
                done_charts[(k, c)] = first[1]
            else:
                flat = _flatten_chart(covers[k], c, area, n_landmarks, seed)
                if isinstance(flat, str):
                    skipped[flat] += 1
                    done_charts[(k, c)] = None
                else:
                    done_charts[(k, c)] = _light(_detect_chart(flat, detect, descriptor), keep=not done_charts)
        return done_charts[(k, c)]

    # no lattice at the most structured centre: the next most structured
    # charts decide whether any chart is worth flattening (_PROBE_CHARTS)
    if covers and period is None and not any(ch.result.detected for ch in charts):
        probe = [kc for kc in sorted(todo, key=rank.get) if first is None or kc != first[0]][:_PROBE_CHARTS]
        if not any(ch is not None and ch.result.detected for ch in (chart_at(k, c) for k, c in probe)):
            skipped["probed"] = len(todo) - len(probe) - (first is not None)
            todo = [kc for kc in todo if kc in done_charts or (first is not None and kc == first[0])]
    n_centres = max(len(todo), 1)
    for done, (k, c) in enumerate(todo, 1):
        chart = chart_at(k, c)
        if chart is not None:
            charts.append(chart)
        progress(0.1 + 0.8 * done / n_centres, f"chart {done}/{n_centres}")
    grids = [_without_plain_nodes(g, V, high) for g in _stitch(charts, min_nodes, seam_shifts, seams)]
    labels, grid_of_vertex, uv = _per_vertex(len(V), charts, grids)
    return {"charts": charts, "radius": R, "grids": grids, "labels": labels, "grid_per_vertex": grid_of_vertex,
            "uv": uv, "topology": topology, "why": why, "period": period, "skipped": skipped,
            "skipped_reason": _skipped_reason(skipped),
            "region_share": 1.0 if region is None else float(np.mean(region))}


def _skipped_reason(skipped):
    """The charts a cover left out, in words ("" when none)."""
    words = {"small": f"too small for a lattice (under {_MIN_CHART_VERTICES} vertices)",
             "distorted": f"not flattened within {MAX_CHART_DISTORTION:.0%}",
             "plain": f"plain (relief under {_PLAIN:.2g} of the most structured chart's)",
             "budget": f"beyond the {_MAX_CHARTS} most structured",
             "probed": f"not searched, as the {_PROBE_CHARTS + 1} most structured found no lattice",
             "windows": "band windows not searched, as three spread along the band found no lattice"}
    parts = [f"{n} {words[k]}" for k, n in skipped.items() if n]
    return "charts left out: " + ", ".join(parts) if parts else ""


def _light(chart, *, keep=False):
    """`chart` without the stage images of a chart that found no lattice (unless `keep`).

    A chart's descriptor image, accumulation (with every reference's
    similarity map) and generator search are what a figure of it shows; a
    cover of a few hundred charts that kept them all held 5 GB (a prepared
    50K toy scan). The first chart keeps them for the result's figures.
    """
    if keep or chart.result.detected:
        return chart
    return replace(chart, result=replace(chart.result, image=None, accumulation=None, generators=None,
                                         descriptor=None))


def _flatten_chart(cover, c, area, n_landmarks, seed, radius=None):
    """Chart `c` of `cover` flattened: ``(centre, vertices, distance, Vc, Fc, flattening)``, or None.

    A chart across a crease or a strongly curved part shrinks (twice at most)
    until it is a disc flattened within :data:`MAX_CHART_DISTORTION`, or is
    left out ("small" or "distorted"). `vertices` are the surface's indices.
    Each radius of a centre is tried once per cover (``cover["tried"]``):
    the first chart's retries at 0.75 and 0.5625 of the radius shrink from
    there and met the same radii again (a prepared 50K scan: 9 flattenings
    of that centre, 5 of them repeats).
    """
    r0 = cover["radius"] if radius is None else radius
    for r in (r0, 0.75 * r0, 0.5625 * r0):
        key = (int(c), round(r / cover["radius"], 9))
        if key not in cover["tried"]:
            cover["tried"][key] = _flatten_at(cover, c, r, area, n_landmarks, seed)
        got = cover["tried"][key]
        if got is None:
            continue
        return got
    return "distorted"


def _flatten_at(cover, c, r, area, n_landmarks, seed):
    """One radius of :func:`_flatten_chart`: the flattened chart, "small", "distorted", or None (not a disc)."""
    verts, dist, Vc, Fc = _chart(cover["solver"], cover["V"], cover["F"], cover["centres"][c], r,
                                 front=cover["fronts"][c] if r <= cover["radius"] else None)
    if len(Fc) < 50 or not _is_disc(Fc, len(Vc)):
        return None
    ca = float(_mesh.face_areas(Vc, Fc).sum())
    m = _chart_landmarks(_landmarks(n_landmarks, ca, area), Vc, Fc)
    if m is None:
        return "small"  # smaller radii give smaller charts
    fl = flatten(Vc, Fc, n_landmarks=m, seed=seed)
    if fl.distortion <= MAX_CHART_DISTORTION:
        return int(cover["old"][cover["centres"][c]]), cover["old"][verts], dist, Vc, Fc, fl
    return None


def _detect_chart(flat_chart, detect, descriptor):
    centre, verts, dist, Vc, Fc, fl = flat_chart
    res = detect(Vc, Fc, flattening=fl, descriptor=descriptor[verts])
    return Chart(centre=centre, vertices=verts, distance=dist, result=res)


def _first_chart(covers, detect, descriptor, area, n_landmarks, seed):
    """``(((part, centre index), Chart) or None, period or None)``: the chart at the most structured centre.

    The chart returned is the one at the cover's radius (None when that one
    could not be flattened), whether or not it found the lattice.

    The chart is searched at the cover's radius and, if no lattice is found,
    at 0.75 and 0.5625 of it (a chart much longer than wide, on a narrow
    band, resolves the period by too few pixels); the period is the
    shortest generator of the first lattice found.
    """
    k, c = max(((k, c) for k, cov in enumerate(covers) for c in range(len(cov["centres"]))),
               key=lambda kc: covers[kc[0]]["relief"][kc[1]])
    R = covers[k]["radius"]
    at_R = None  # the chart at the cover's radius, searched: the cover reuses it
    searched = {}  # id of a flattening -> its chart (two radii can shrink to one flattening)
    for r in (R, 0.75 * R, 0.5625 * R):
        flat = _flatten_chart(covers[k], c, area, n_landmarks, seed, radius=r)
        if isinstance(flat, str):
            continue
        if id(flat[5]) not in searched:
            searched[id(flat[5])] = _detect_chart(flat, detect, descriptor)
        chart = searched[id(flat[5])]
        if r == R:
            at_R = ((k, c), chart)
        if chart.result.detected:
            period = float(np.linalg.norm(chart.result.grids[0].generators, axis=1).min())
            return at_R, period
    return at_R, None


def _parts(V, F, region):
    """``(V, F, old)`` of each piece charted: the whole surface, or each component of `region` (largest first)."""
    if region is None:
        return [(V, F, np.arange(len(V)))]
    Vr, Fr, old = _mesh.submesh(V, F, region)
    n_comp, lab = _mesh.connected_components(Fr, len(Vr))
    sizes = np.bincount(lab[Fr[:, 0]], minlength=n_comp)
    out = []
    for k in np.argsort(-sizes, kind="stable"):
        if sizes[k] < 50:
            break
        Vp, Fp, sub = _mesh.submesh(Vr, Fr, lab == k)
        out.append((Vp, Fp, old[sub]))
    return out


def _cover(V, F, old, high, *, n_landmarks, seed, radius=None):
    """Chart radius, centres and their bounded fronts (with relief) on one piece ``V, F``.

    The radius is the median, over a few well-spread centres, of the largest
    radius whose chart is a disc flattened within MAX_CHART_DISTORTION; the
    centres are farthest-point samples until every vertex is within
    :data:`_COVER` radii of one. `old` maps the piece's vertices to the
    surface's (whose relief `high` is). `radius`: the chart radius, if already known.
    """
    solver = GeodesicSolver(V, F)
    area = float(_mesh.face_areas(V, F).sum())
    if radius is None:
        probes = solver.farthest_point_sampling(min(_PROBES, len(solver.largest_component)), seed=seed).indices
        R = float(np.median([_largest_radius(solver, V, F, c, _START * np.sqrt(area), n_landmarks, seed)
                             for c in probes]))
    else:
        R = float(radius)
    n_est = int(np.ceil(area / (np.pi * (_COVER * R) ** 2) * 2.5)) + 4
    n_est = min(n_est, len(solver.largest_component))
    fps = solver.farthest_point_sampling(n_est, seed=seed)
    rad = np.asarray(fps.radius)
    k = int(np.argmax(rad <= _COVER * R)) if np.any(rad <= _COVER * R) else len(rad)
    centres = np.asarray(fps.indices[:max(k, 1)], dtype=np.int64)
    relief, fronts = [], []
    # every centre's front in one parallel call (each is exactly the front
    # marched alone; one call per centre cost a prepared 50K scan 9 s for
    # its ~500 centres, mostly the kernel launch)
    indptr, verts, dists = solver.bounded_distances(centres, float(R))
    for i in range(len(centres)):
        verts0, dists0 = verts[indptr[i]:indptr[i + 1]], dists[indptr[i]:indptr[i + 1]]
        fronts.append((verts0, dists0))
        relief.append(float(np.percentile(high[old[verts0]], 98.0)) if len(verts0) else 0.0)
    return {"V": V, "F": F, "old": old, "solver": solver, "radius": R, "centres": centres, "fronts": fronts,
            "relief": relief, "tried": {}}


# ---------------------------------------------------------------------------
# stitching


def _items(charts):
    """Every (chart, grid) with validated nodes: their ij, xyz, vertex, score, centre distance."""
    out = []
    for c, ch in enumerate(charts):
        r = ch.result
        if not r.detected:
            continue
        for g, (grid, el) in enumerate(zip(r.grids, r.elements)):
            ok = np.asarray(el.validated, bool)
            if not ok.any():
                continue
            vert_local = np.asarray(r.node_vertex[g])[ok]
            out.append({"chart": c, "grid": g, "ij": np.asarray(grid.ij, np.int64)[ok],
                        "xyz": np.asarray(r.node_xyz[g], float)[ok], "vertex": ch.vertices[vert_local],
                        "score": np.asarray(el.score, float)[ok], "central": ch.distance[vert_local],
                        "label": np.asarray(el.node_label)[ok], "G": np.asarray(grid.generators, float),
                        "origin": np.asarray(grid.origin, float), "uv": np.asarray(grid.uv, float)[ok],
                        "frame": ch.frame})
    return out


_CANDIDATES = unimodular_matrices()


def _integer_map(a, b, Ga=None, Gb=None, *, metric_tol=0.05):
    """Integer affine map ``b = a M + t`` between matched lattice indices; (M, t, agreement, others) or None.

    ``others``: further shifts that at least 2 (and a fifth of the) matches
    agree on, where two charts overlap in two places around a periodic
    surface; each differs from ``t`` by a wrap (in ``b``'s indices).

    With both charts' generators, the candidates are the unimodular M (entries
    within +-2) under which the two lattices have the closest metric
    (``Ga Ga^T`` against ``(M Gb)(M Gb)^T``, relative to the largest entry:
    within `metric_tol` of the closest, which must itself be within
    :data:`_SAME_METRIC`), so a map is found even when the shared nodes lie
    on one line (a thin overlap), and between charts of a band two or three
    rows wide, whose generator across the band each chart measures to a few
    percent only; M is the candidate that places most matches exactly.
    Without generators, M is the rounded least-squares fit.
    """
    n = len(a)
    if n < (3 if Ga is not None else 4):
        return None
    if Ga is None:
        X = np.c_[a, np.ones(n)].astype(float)
        if np.linalg.matrix_rank(X) < 3:
            return None
        sol, *_ = np.linalg.lstsq(X, b.astype(float), rcond=None)
        cands = [np.rint(sol[:2]).astype(np.int64)]
    else:
        gram_a = Ga @ Ga.T
        MG = _CANDIDATES @ Gb  # (k, 2, 2)
        gram_b = MG @ np.transpose(MG, (0, 2, 1))
        err = np.abs(gram_b - gram_a).max(axis=(1, 2)) / np.abs(gram_a).max()
        if err.min() > _SAME_METRIC:
            return None
        cands = _CANDIDATES[err <= err.min() + metric_tol]
    best = None
    for M in cands:
        if abs(round(np.linalg.det(M))) != 1:
            continue
        d = b - a @ M
        vals, counts = np.unique(d, axis=0, return_counts=True)
        order = np.argsort(-counts, kind="stable")
        # two charts larger than half a tube's girth overlap on both sides:
        # each side agrees on its own shift, and the shifts differ by the wrap
        shifts = [vals[k] for k in order if counts[k] >= max(2, 0.2 * n)] or [vals[order[0]]]
        agree = float(sum(counts[k] for k in order if counts[k] >= max(2, 0.2 * n)) / n)
        key = (int(counts[order[0]]), agree)
        if best is None or key > best[0]:
            best = (key, np.asarray(M, np.int64), shifts[0], agree, shifts[1:])
    if best is None or best[3] < _AGREE:
        return None
    return best[1], best[2], best[3], best[4]


def _matches(p, q):
    """Indices of the nodes of items p and q at the same place (mutual nearest, within tolerance)."""
    short = min(np.linalg.norm(p["G"], axis=1).min(), np.linalg.norm(q["G"], axis=1).min())
    tol = _MATCH * short
    d, j = cKDTree(q["xyz"]).query(p["xyz"])
    back = cKDTree(p["xyz"]).query(q["xyz"])[1]
    i = np.flatnonzero((d <= tol) & (back[j] == np.arange(len(p["xyz"]))))
    return i, j[i]


def _stitch(charts, min_nodes, seam_shifts=None, seams=None):
    """One global lattice per connected set of chart grids (see the module notes).

    `seam_shifts`: {chart: flat vector} for charts that are a band cut open
    (:func:`_strip_charts`): the lattice vector nearest that vector (within
    :data:`_MATCH` shortest generators) is a wrap. `seams`: {frame: seam
    map} of bands searched in windows (:func:`_strip_windows`): windows of
    one frame relate by their uv, and the first and last across the cut.
    """
    seam_shifts = seam_shifts or {}
    items = _items(charts)
    edges, extra_shifts = {}, {}
    for a in range(len(items)):
        for b in range(a + 1, len(items)):
            if items[a]["chart"] == items[b]["chart"]:
                continue
            if items[a]["frame"] is not None and items[a]["frame"] == items[b]["frame"]:
                m = _frame_map(items[a], items[b])
                if m is not None:
                    edges[(a, b)] = m
                    continue
                # the frame's lattice does not predict the other window's
                # nodes (a cone's band, its rows turning and its pitch
                # drifting along the band): related by their shared nodes
            i, j = _matches(items[a], items[b])
            m = _integer_map(items[a]["ij"][i], items[b]["ij"][j], items[a]["G"], items[b]["G"])
            if m is not None:
                edges[(a, b)] = (m[0], m[1], m[2] * len(i))
                extra_shifts[(a, b)] = [m[1] - t2 for t2 in m[3]]
    edges.update(_seam_edges(items, seams or {}))
    incident = {}
    for key in edges:
        for k in key:
            incident.setdefault(k, []).append(key)
    # components, largest item first as the root of each; within one, the maps
    # agreed on by most node pairs first (a maximum spanning tree), so a map
    # a cell off closes a loop (and is no wrap, see _same_places) rather than
    # carrying its error into the tree
    order = sorted(range(len(items)), key=lambda k: -len(items[k]["ij"]))
    maps, comp = {}, {}
    grids = []
    for root in order:
        if root in maps:
            continue
        maps[root] = (np.eye(2, dtype=np.int64), np.zeros(2, np.int64))
        comp[root] = len(grids)
        members, loops = [root], []
        heap = [(-edges[key][2], n, root, key) for n, key in enumerate(incident.get(root, []))]
        heapq.heapify(heap)
        count = len(heap)
        while heap:
            _, _, p, (a, b) = heapq.heappop(heap)
            M, t, _ = edges[(a, b)]
            q = b if p == a else a
            # the map from p's indices to q's
            Mpq, tpq = (M, t) if p == a else _inverse(M, t)
            Mp, tp = maps[p]
            Mi, ti = _inverse(Mpq, tpq)  # q -> p
            Mq, tq = Mi @ Mp, ti @ Mp + tp
            if q not in maps:
                Bq = np.linalg.inv(Mq) @ items[q]["G"]  # the root's index basis in q's uv
                if _gram_gap(items[root]["G"] @ items[root]["G"].T, Bq @ Bq.T) > _SAME_METRIC:
                    continue  # a chain of close metrics drifting off (a torus): not the root's lattice
                maps[q] = (Mq, tq)
                comp[q] = comp[root]
                members.append(q)
                for key in incident.get(q, []):
                    if key != (a, b):
                        heapq.heappush(heap, (-edges[key][2], count, q, key))
                        count += 1
            else:
                loops.append((q, Mq, tq))
        wraps = []
        for m in members:  # a band cut open: its seam shift in lattice indices
            it = items[m]
            if it["chart"] in seam_shifts:
                w = np.linalg.solve(it["G"].T, np.asarray(seam_shifts[it["chart"]], float))
                wi = np.rint(w).astype(np.int64)
                short = float(np.linalg.norm(it["G"], axis=1).min())
                if np.any(wi != 0) and np.linalg.norm((w - wi) @ it["G"]) <= _MATCH * short:
                    wraps.append(wi @ maps[m][0])
        for (a, b), shifts in extra_shifts.items():  # one pair overlapping twice: its shifts differ by a wrap
            if a in maps and b in maps and comp.get(a) == comp[root]:
                wraps.extend(np.asarray(w) @ maps[b][0] for w in shifts)
        for q, Mq, tq in loops:
            Mo, to = maps[q]
            if not np.array_equal(Mo, Mq):
                continue
            d = tq - to  # one node's global indices via the two paths differ by this
            if np.any(d != 0):
                wraps.append(d)
        wrap = _primitive_wrap(_same_places(wraps, items, members, maps))
        grids.append(_global_grid(items, members, maps, wrap))
    return _distinct(grids, min_nodes)


def _same_places(wraps, items, members, maps):
    """The candidate wraps under which the stitched nodes are one place in 3D.

    A wrap maps every node onto itself: where the stitched lattice holds
    nodes ``ij`` and ``ij + w`` (one node reached by two paths), they lie
    within :data:`_MATCH` of the shortest generator of each other (median
    over such pairs). A loop of maps that disagree by a cell (a wrong shift
    between two charts) gives a short shift whose pairs are neighbouring
    nodes, a cell apart: it is no wrap. A candidate without such pairs stays.
    """
    if not wraps:
        return wraps
    xyz, keys = {}, []
    for m in members:
        it = items[m]
        M, t = maps[m]
        for key, x in zip(map(tuple, (it["ij"] @ M + t).tolist()), it["xyz"]):
            xyz.setdefault(key, x)
    short = min(float(np.linalg.norm(items[m]["G"], axis=1).min()) for m in members)
    kept = []
    for w in wraps:
        w = [int(v) for v in w]
        d = [np.linalg.norm(xyz[k] - xyz[(k[0] + w[0], k[1] + w[1])]) for k in xyz
             if (k[0] + w[0], k[1] + w[1]) in xyz]
        if not d or float(np.median(d)) <= _MATCH * short:
            kept.append(np.asarray(w, np.int64))
    return kept


def _gram_gap(A, B):
    """Largest entry of the difference of two metrics (Gram matrices), relative to A's largest."""
    return float(np.abs(B - A).max() / np.abs(A).max())


def _distinct(grids, min_nodes):
    """The stitched grids, largest first, each without the nodes an earlier one has; small ones dropped.

    Charts whose lattice did not stitch to the others (too few shared nodes)
    repeat nodes of a larger grid: those nodes stay with the larger grid.
    """
    kept, taken = [], []
    for g in sorted(grids, key=lambda g: -len(g["ij"])):
        keep = np.ones(len(g["ij"]), bool)
        short = float(np.linalg.norm(g["generators"], axis=1).min())
        if taken:
            d, _ = cKDTree(np.concatenate(taken)).query(g["xyz"])
            keep = d > 0.5 * short
        if keep.sum() < min_nodes:
            continue
        if not keep.all():
            drop = {k for k, n in g["node_of"].items() if not keep[n]}
            new_index = np.cumsum(keep) - 1
            g = {**g, "ij": g["ij"][keep], "xyz": g["xyz"][keep], "vertex": g["vertex"][keep],
                 "score": g["score"][keep],
                 "node_of": {k: int(new_index[n]) for k, n in g["node_of"].items() if k not in drop}}
        kept.append(g)
        taken.append(g["xyz"])
    return kept


#: A stitched node whose relief (the most within a quarter of the shortest
#: generator) is under this share of its grid's median is on plain surface
#: and dropped: tracking carries a lattice a row beyond the elements, onto a
#: plain band (cup_family 50K seed 16: 19 such nodes at 0.01-0.22, the 328
#: on beads 0.06-1.9, 1 % of them under 0.12).
_PLAIN_NODE = 0.25


def _without_plain_nodes(g, V, high):
    """Grid `g` without its nodes on plain surface (:data:`_PLAIN_NODE`)."""
    short = float(np.linalg.norm(g["generators"], axis=1).min())
    near = cKDTree(V).query_ball_point(g["xyz"], 0.25 * short)
    relief = np.array([high[k].max() if len(k) else 0.0 for k in near])
    keep = relief >= _PLAIN_NODE * float(np.median(relief))
    if keep.all():
        return g
    drop = {k for k, n in g["node_of"].items() if not keep[n]}
    new_index = np.cumsum(keep) - 1
    return {**g, "ij": g["ij"][keep], "xyz": g["xyz"][keep], "vertex": g["vertex"][keep], "score": g["score"][keep],
            "node_of": {k: int(new_index[n]) for k, n in g["node_of"].items() if k not in drop}}


def _inverse(M, t):
    Mi = np.rint(np.linalg.inv(M)).astype(np.int64)
    return Mi, -t @ Mi


def _primitive_wrap(wraps):
    """The shortest lattice vector that all loop shifts are multiples of (None without a loop shift)."""
    if not wraps:
        return None
    W = np.array(wraps, dtype=np.int64)
    w0 = W[int(np.argmin(np.abs(W).sum(axis=1)))]
    g = np.gcd.reduce(np.abs(w0))
    u = w0 // max(g, 1)
    cross = W[:, 0] * u[1] - W[:, 1] * u[0]
    W = W[cross == 0]  # shifts along one direction (a tube's circumference)
    n = (W @ u) // int(u @ u)
    k = int(np.gcd.reduce(np.abs(n))) if len(n) else 1
    w = k * u
    if w[0] < 0 or (w[0] == 0 and w[1] < 0):
        w = -w
    return w


def _canonical(ij, wrap):
    """Representatives modulo `wrap`: each index shifted by whole wraps into one period."""
    if wrap is None:
        return ij
    w = np.asarray(wrap, dtype=np.int64)
    k = np.floor((ij @ w) / float(w @ w) + 1e-9).astype(np.int64)
    return ij - k[:, None] * w[None]


def _global_grid(items, members, maps, wrap):
    """Nodes of the stitched lattice (every node once) and its consensus generators."""
    rows = []
    grams, weights = [], []
    for m in members:
        it = items[m]
        M, t = maps[m]
        gij = _canonical(it["ij"] @ M + t, wrap)
        rows.append((m, gij))
        # the global basis in this chart's uv: rows of M^-1 G
        B = np.linalg.inv(M) @ it["G"]
        grams.append(B @ B.T)
        weights.append(len(it["ij"]))
    gram = np.median(np.array(grams), axis=0)
    # how far the charts' metrics lie from the consensus (relative Gram
    # difference): a few hundredths on a developable part, more where the
    # surface bends its lattice (a torus)
    spread = max(_gram_gap(gram, g) for g in grams)
    g1 = np.sqrt(gram[0, 0])
    c = gram[0, 1] / g1
    G = np.array([[g1, 0.0], [c, np.sqrt(max(gram[1, 1] - c * c, 1e-300))]])
    # nodes: one per class, taken from the chart where it is most central
    best = {}
    for m, gij in rows:
        it = items[m]
        for r, key in enumerate(map(tuple, gij.tolist())):
            cand = (it["central"][r], m, r)
            if key not in best or cand < best[key]:
                best[key] = cand
    # one node at one place: where two charts' maps disagree by a cell (a
    # band two rows wide leaves that open at times) the same element gets two
    # indices; the one seen most centrally stays
    keys = sorted(best, key=lambda k: best[k])
    X = np.array([items[best[k][1]]["xyz"][best[k][2]] for k in keys]).reshape(-1, 3)
    short = float(np.sqrt(min(np.linalg.eigvalsh(gram).min(), gram[0, 0], gram[1, 1])))
    taken = np.zeros(len(keys), bool)
    tree = cKDTree(X) if len(X) else None
    for n in range(len(keys)):
        if not taken[n]:
            near = tree.query_ball_point(X[n], 0.5 * short)
            taken[[k for k in near if k > n]] = True
    keys = sorted(k for n, k in enumerate(keys) if not taken[n])
    ij = np.array(keys, dtype=np.int64).reshape(-1, 2)
    xyz = np.array([items[best[k][1]]["xyz"][best[k][2]] for k in keys]).reshape(-1, 3)
    vertex = np.array([items[best[k][1]]["vertex"][best[k][2]] for k in keys], dtype=np.int64)
    score = np.array([items[best[k][1]]["score"][best[k][2]] for k in keys])
    # reduced generators, indices and wrap in the reduced basis
    Gr = reduce_basis(G)
    U = np.rint(Gr @ np.linalg.inv(G)).astype(np.int64)  # Gr = U G
    Ui = np.rint(np.linalg.inv(U)).astype(np.int64)
    ij = ij @ Ui
    wrap_r = None if wrap is None else np.asarray(wrap) @ Ui
    node_of = {k: n for n, k in enumerate(keys)}
    return {"generators": Gr, "ij": ij, "xyz": xyz, "vertex": vertex, "score": score, "metric_spread": spread,
            "wrap": None if wrap_r is None else [int(x) for x in wrap_r], "wrap_original": wrap,
            "items": [(items[m]["chart"], items[m]["grid"]) for m in members],
            "maps": {(items[m]["chart"], items[m]["grid"]): maps[m] for m in members},
            "node_of": node_of, "basis_change": Ui, "G_unreduced": G,
            "item_data": {(items[m]["chart"], items[m]["grid"]): items[m] for m in members}}


# ---------------------------------------------------------------------------
# per-vertex outputs


def _per_vertex(n, charts, grids):
    """Labels (global node numbers), grid index and lattice-frame uv per vertex.

    Each vertex takes its value from the chart nearest (geodesically, to the
    centre) among those that label it; uv from the nearest chart that found
    the lattice, as ``real lattice indices @ generators`` in the global
    frame (the lattice coordinates: on a periodic surface they jump by the
    wrap at one seam).
    """
    labels = np.zeros(n, np.int32)
    grid_of = np.full(n, -1, np.int32)
    uv = np.full((n, 2), np.nan)
    best_label = np.full(n, np.inf)
    best_uv = np.full(n, np.inf)
    best_cell = np.full(n, np.inf)
    offset = 0
    owner = {}
    for gi, g in enumerate(grids):
        for key in g["items"]:
            owner[key] = (gi, offset)
        offset += len(g["ij"])
    for c, ch in enumerate(charts):
        r = ch.result
        if not r.detected:
            continue
        for gk in range(len(r.grids)):
            key = (c, gk)
            if key not in owner:
                continue
            gi, off = owner[key]
            g = grids[gi]
            it = g["item_data"][key]
            M, t = g["maps"][key]
            # chart element label -> global node number (1-based, unique over grids)
            lut = np.zeros(int(max(np.max(r.labels), it["label"].max())) + 1, np.int32)
            gij = _canonical(it["ij"] @ M + t, g["wrap_original"])
            for lab, key_ij in zip(it["label"], map(tuple, gij.tolist())):
                node = g["node_of"].get(key_ij)
                if node is not None:
                    lut[lab] = off + node + 1
            mine = np.asarray(r.grid_per_vertex) == gk
            lab_local = np.where(mine, np.asarray(r.labels), 0)
            glabel = lut[np.clip(lab_local, 0, len(lut) - 1)]
            d = ch.distance
            take = (glabel > 0) & (d < best_label[ch.vertices])
            labels[ch.vertices[take]] = glabel[take]
            best_label[ch.vertices[take]] = d[take]
            # uv: lattice coordinates through this chart's map
            cuv = np.asarray(r.flattening.uv, float)
            real = np.linalg.solve(it["G"].T, (cuv - it["origin"]).T).T @ M + t
            if g["wrap_original"] is not None:
                w = np.asarray(g["wrap_original"], float)
                real = real - np.floor(real @ w / (w @ w) + 1e-9)[:, None] * w[None]
            xy = real @ g["G_unreduced"]
            take = np.isfinite(xy).all(axis=1) & (d < best_uv[ch.vertices])
            uv[ch.vertices[take]] = xy[take]
            best_uv[ch.vertices[take]] = d[take]
            # the grid's cells: as the chart's own disc pipeline marks them
            take = mine & (d < best_cell[ch.vertices])
            grid_of[ch.vertices[take]] = gi
            best_cell[ch.vertices[take]] = d[take]
    return labels, grid_of, uv


# ---------------------------------------------------------------------------
# an annulus cut open


def cut_annulus(V, F):
    """Cut an annulus open along the shortest edge path between its two boundary loops.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles of an annulus (two boundary loops).

    Returns
    -------
    (Vd, Fd, old, seam) or None
        ``Vd`` (n + k, 3): the vertices, then a copy of each of the k path
        vertices, moved by 1e-4 of the mean edge towards the faces it takes
        (so a duplicate merge does not join the cut again); ``Fd`` the faces,
        those on the right of the path (walked from the first loop to the
        second) using the copies; ``old`` (n + k,) the vertex of ``V, F``;
        ``seam`` (k, 2) the two vertices of ``Vd`` of each path vertex (left,
        right). None unless ``V, F`` has exactly two boundary loops and the
        path splits each vertex's fan in two.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    loops = _mesh.boundary_loops(F)
    if len(loops) != 2:
        return None
    E = _mesh.unique_edges(F)
    w = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    G = csr_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n))
    dist, pred, _ = dijkstra(G, indices=loops[0], min_only=True, return_predecessors=True)
    end = int(loops[1][np.argmin(dist[loops[1]])])
    if not np.isfinite(dist[end]):
        return None
    path = [end]
    while pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    path = np.array(path[::-1], dtype=np.int64)  # first loop -> second loop
    if len(path) < 2:
        return None
    cut = {(int(a), int(b)) for a, b in zip(path[:-1], path[1:])}
    cut |= {(b, a) for a, b in cut}
    # faces around each path vertex: a Python loop over the path only (tens of vertices)
    order = np.argsort(F.ravel(), kind="stable")
    starts = np.searchsorted(F.ravel()[order], np.arange(n + 1))
    Fd = F.copy()
    h = float(w.mean())
    Vd, old, seam = [np.asarray(V, float)], [np.arange(n)], []
    for i, v in enumerate(path):
        faces = order[starts[v]:starts[v + 1]] // 3
        # left face: the one where the path's edge at v runs in the face's order
        a, b = (v, path[i + 1]) if i + 1 < len(path) else (path[i - 1], v)
        group = _fan_groups(F, faces, int(v), cut)
        if len(set(group.values())) != 2:
            return None
        left = next(f for f in faces if _runs(F[f], a, b))
        right = [f for f in faces if group[f] != group[left]]
        copy = n + i
        for f in right:
            Fd[f][Fd[f] == v] = copy
        c = np.asarray(V)[F[right]].mean(axis=(0, 1))
        Vd.append(np.asarray(V)[v] + 1e-4 * h * (c - V[v]) / max(np.linalg.norm(c - V[v]), 1e-300))
        old.append([v])
        seam.append((int(v), copy))
    return np.vstack(Vd), Fd, np.concatenate(old), np.array(seam, dtype=np.int64)


def _runs(face, a, b):
    """Whether the directed edge a -> b is one of the face's edges in its orientation."""
    k = int(np.flatnonzero(face == a)[0]) if a in face else -1
    return k >= 0 and int(face[(k + 1) % 3]) == b


def _fan_groups(F, faces, v, cut):
    """Faces around vertex v grouped by the edges (v, u) they share that are not cut: {face: group}."""
    parent = {int(f): int(f) for f in faces}

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    by_edge = {}
    for f in faces:
        for u in F[f]:
            if u != v and (v, int(u)) not in cut:
                by_edge.setdefault(int(u), []).append(int(f))
    for fs in by_edge.values():
        for g in fs[1:]:
            parent[find(g)] = find(fs[0])
    return {int(f): find(int(f)) for f in faces}


#: A band (an annulus) is one chart, cut open, when it is at most this many
#: times as long as wide: a tube's image is then close to the square the
#: disc pipeline is built for. A longer band (a tyre's tread, 2-3 elements
#: wide and ~90 around) is searched in windows of this aspect along its one
#: flattening: the whole strip, ~20 times as long as wide, validates only
#: ~15 % of its nodes in one lattice (tyre_family seed 0, 30K).
_STRIP_ASPECT = 3.0
#: Neighbouring windows are this many window lengths apart (so every place is
#: in two windows, and one window that finds nothing leaves no gap).
_STRIP_STEP = 0.5
#: Landmark spacings across a band's flattening, at least.
_ACROSS = 4


def _rigid(A, B, *, mirror=False):
    """Least-squares rotation (a reflection too, with `mirror`) and translation ``(R, t)``, ``B ~ A R^T + t``."""
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    U, _, Wt = np.linalg.svd((A - ca).T @ (B - cb))
    D = np.diag([1.0, 1.0 if mirror else np.sign(np.linalg.det(U @ Wt))])
    R = (U @ D @ Wt).T
    return R, cb - ca @ R.T


def _lattice_of(result):
    """The lattice `result` found, as GridGenerators with its first grid's fitted (reduced) generators, or None.

    The fitted generators, not the autocorrelation's: those can be several
    percent off on a window two or three rows wide.
    """
    if not result.detected or result.generators is None or not result.generators.detected:
        return None
    return replace(result.generators, vectors=reduce_basis(np.asarray(result.grids[0].generators, float)))


def _same_lattice_as(result, generators):
    """Whether `result`'s first grid has `generators`' metric under some small unimodular basis change.

    The metric, not the vectors: the band bends by a few degrees along its
    flattening, so a window's lattice is the band's turned a little.
    """
    if not result.detected:
        return False
    Gw = np.asarray(result.grids[0].generators, float)
    MG = _CANDIDATES @ np.asarray(generators.vectors, float)
    gram = Gw @ Gw.T
    err = np.abs(MG @ np.transpose(MG, (0, 2, 1)) - gram).max(axis=(1, 2)) / np.abs(gram).max()
    return bool(err.min() <= _SAME_METRIC)


def _strip(Vp, Fp, area, n_landmarks, seed):
    """One flattening of an annulus cut open, or None (see :func:`_strip_chart`).

    None when its flattening distorts by more than :data:`MAX_CHART_DISTORTION`.
    ``seam_map`` is the rigid map ``(R, t)`` (``x -> x R^T + t``) taking the
    left copies of the cut to the right ones.

    Returns a dict: ``uv`` (n + k, 2) of the cut mesh's vertices, rotated so
    that the seam shift (the flat vector from a path vertex's left copy to
    its right copy) points along +x; ``shift`` that vector (length, 0);
    ``length``, ``width`` (area / length); ``Vd, Fd, old, seam`` as
    :func:`cut_annulus` returns them; ``flattening``.
    """
    part_area = float(_mesh.face_areas(Vp, Fp).sum())
    cut = cut_annulus(Vp, Fp)
    if cut is None:
        return None
    Vd, Fd, old, seam = cut
    # the surface's landmark density, and at least 4 landmark spacings across
    # the band (a tread two or three elements wide: with fewer, the
    # interpolation stretches it across by a few percent), at most n_landmarks
    around = float(np.mean([np.linalg.norm(Vp[lp] - Vp[np.roll(lp, -1)], axis=1).sum()
                            for lp in _mesh.boundary_loops(Fp)]))
    across = part_area / max(around, 1e-300)
    m = _chart_landmarks(int(np.clip(round(max(n_landmarks * part_area / max(area, 1e-300),
                                               _ACROSS ** 2 * around / across)), min(64, n_landmarks), n_landmarks)),
                         Vd, Fd)
    if m is None:
        return None
    fl = flatten(Vd, Fd, n_landmarks=m, seed=seed)
    if fl.distortion > MAX_CHART_DISTORTION or not np.all(fl.flattened):
        return None
    t = np.median(fl.uv[seam[:, 1]] - fl.uv[seam[:, 0]], axis=0)
    length = float(np.hypot(*t))
    if length <= 0:
        return None
    c, s = t / length
    Rot = np.array([[c, s], [-s, c]])  # t -> (length, 0)
    uv = fl.uv @ Rot.T
    return {"uv": uv, "rotation": Rot, "seam_map": _rigid(uv[seam[:, 0]], uv[seam[:, 1]]), "shift": np.array([length, 0.0]), "length": length, "width": part_area / length,
            "Vd": Vd, "Fd": Fd, "old": old, "seam": seam, "flattening": fl}


def _strip_chart(strip, old, detect, descriptor):
    """The chart of a band cut open and flattened once (:func:`_strip`); `old` maps its vertices to the surface's.

    Its *seam shift* (the flat vector between the two copies of the cut) is
    the wrap, in the chart's lattice (see :func:`_stitch`). A node's
    centrality is its distance from the strip's middle across the cut, so a
    node seen at both ends is taken from the end where more of it lies inside.
    """
    uv, fl = strip["uv"], strip["flattening"]
    d = np.abs(uv[:, 0] - 0.5 * (uv[:, 0].min() + uv[:, 0].max()))
    verts = old[strip["old"]]
    flat = replace(fl, uv=uv, landmark_uv=fl.landmark_uv @ strip["rotation"].T)
    res = detect(strip["Vd"], strip["Fd"], flattening=flat, descriptor=descriptor[verts])
    return Chart(centre=int(verts[np.argmin(d)]), vertices=verts, distance=d, result=res)


def _strip_windows(strip, Vp, Fp, old, detect, descriptor, frame, area, n_landmarks, seed):
    """Charts of a long band: windows along its one flattening (cut open), sharing its uv frame.

    Windows are :data:`_STRIP_ASPECT` times as long as the band is wide (at
    most a third of the band: a short band whose one chart found nothing),
    every :data:`_STRIP_STEP` window lengths, none across the cut. The disc
    pipeline on three windows spread along the band gives the generators
    (the lattice most of them find); every other window is searched with
    the lattice of the nearest window that found it (same frame, so no
    accumulation image or generator search of its own; its own search where
    that finds nothing), and a window whose grid is not that lattice counts
    as failed. They are
    stitched in the common frame and across the cut by the seam map (see
    :func:`_stitch`). Returns ``(charts, windows not searched)``: none of
    the others is searched when none of the three finds a lattice.
    """
    uv, length, width = strip["uv"], strip["length"], strip["width"]
    Vd, Fd, oldd = strip["Vd"], strip["Fd"], strip["old"]
    fl = strip["flattening"]
    window = min(_STRIP_ASPECT * width, length / _STRIP_ASPECT)
    x = uv[:, 0]
    lo, hi = float(x.min()), float(x.max())
    n_windows = max(2, int(np.ceil((hi - lo - window) / (_STRIP_STEP * window))) + 1)
    centres = np.linspace(lo + 0.5 * window, hi - 0.5 * window, n_windows)
    step = float(centres[1] - centres[0])
    order = np.argsort(np.abs(centres - 0.5 * (lo + hi)), kind="stable")
    def search(c, generators):
        gap = np.abs(x - c)
        Vc, Fc, sub = _mesh.submesh(Vd, Fd, gap <= 0.5 * window)
        keep = _mesh.largest_component(Fc, len(Vc))
        Vc, Fc, sub2 = _mesh.submesh(Vc, Fc, keep)
        sub = sub[sub2]
        if len(Fc) < 50:
            return None
        flat = replace(fl, uv=uv[sub], flattened=np.ones(len(sub), bool), landmarks=np.zeros(0, np.int64),
                       landmark_uv=np.zeros((0, 2)), stress=np.zeros(0))
        verts = old[oldd[sub]]
        a = _direction(uv[sub])
        known = None
        if generators is not None:  # the band's lattice, turned as the band turns here
            g, a0 = generators
            R = np.array([[np.cos(a - a0), -np.sin(a - a0)], [np.sin(a - a0), np.cos(a - a0)]])
            known = replace(g, vectors=np.asarray(g.vectors, float) @ R.T)
        res = detect(Vc, Fc, flattening=flat, descriptor=descriptor[verts], generators=known)
        chart = Chart(centre=int(verts[np.argmin(gap[sub])]), vertices=verts, distance=gap[sub], result=res,
                      frame=frame)
        return chart, a

    # the band's lattice: the disc pipeline on three windows spread along it
    # (the middle one and a third of the band to either side), and the
    # lattice most of them find (the most confident of those); a window may
    # find a wrong second generator across a band two or three rows wide
    mid = 0.5 * (lo + hi)
    probes = list(dict.fromkeys(int(np.argmin(np.abs(centres - c))) for c in (mid, mid - length / 3, mid + length / 3)))
    full = {k: search(centres[k], None) for k in probes}
    found = [(ch.result, a) for ch, a in filter(None, full.values()) if _lattice_of(ch.result) is not None]
    best = max(found, key=lambda ra: (sum(_same_lattice_as(o, _lattice_of(ra[0])) for o, _ in found),
                                      ra[0].generators.confidence)) if found else None
    generators = None if best is None else (_lattice_of(best[0]), best[1])
    if generators is None:
        # no lattice in the windows spread along the band: the others, each a
        # full search of its own, are not searched
        return [ch for ch, _ in filter(None, full.values())], n_windows - len(full)
    # each window is searched with the lattice of the nearest window that
    # found the band's (from the middle out): on a cone the lattice turns and
    # its pitch drifts along the band, by more than a metric tolerance end to end
    lattices = []  # (window centre, (lattice, direction))

    def nearest(c):
        return min(lattices, key=lambda cl: abs(cl[0] - c))[1] if lattices else generators

    out, failed = [], []
    for k in order:
        known = nearest(centres[k])
        got = full[k] if k in full else search(centres[k], known)
        if got is not None and not got[0].result.detected and known is not None and k not in full:
            got = search(centres[k], None)  # the lattice carried over misses here: its own search
        if got is None:
            continue
        chart, a = got
        res = chart.result
        if generators is None and _lattice_of(res) is not None:
            generators = known = (_lattice_of(res), a)
        if known is not None and res.detected and not _same_lattice_as(res, known[0]):
            chart = replace(chart, result=replace(res, detected=False, reason="not the band's lattice"))
        if chart.result.detected:
            lattices.append((centres[k], (_lattice_of(chart.result), a)))
        else:
            failed.append(centres[k])
        out.append(chart)
    # a window that found nothing leaves its neighbours a cell or two apart, too
    # far to relate (the band bends a little in its flattening): windows half a
    # step to either side are searched with the lattice instead
    if generators is not None:
        for c in failed:
            for shifted in (c - 0.5 * step, c + 0.5 * step):
                if lo + 0.5 * window <= shifted <= hi - 0.5 * window:
                    known = nearest(shifted)
                    got = search(shifted, known)
                    if got is not None and _same_lattice_as(got[0].result, known[0]):
                        out.append(got[0])
    # across the cut: a window of the uncut band, flattened on its own (the two
    # ends of one long flattening agree to a few tenths of a cell only),
    # stitched to the end windows by their shared nodes; it closes the loop
    n = len(Vp)
    xp = x[:n]  # the band's own vertices (a path vertex: its left copy, at the start)
    ends = np.zeros(n, bool)
    ends[strip["seam"][:, 0]] = True
    # (a window to either side, at most a third of the band in all: a short
    # band's lattice turns too much over more, on a cone)
    reach = min(window, length / 6.0)
    mask = (xp <= lo + reach) | (xp >= hi - reach) | ends
    Vc, Fc, sub = _mesh.submesh(Vp, Fp, mask)
    keep = _mesh.largest_component(Fc, len(Vc))
    Vc, Fc, sub2 = _mesh.submesh(Vc, Fc, keep)
    sub = sub[sub2]
    ca = float(_mesh.face_areas(Vc, Fc).sum())
    m = _chart_landmarks(_landmarks(n_landmarks, ca, area), Vc, Fc) if len(Fc) >= 50 else None
    if m is not None and _is_disc(Fc, len(Vc)):
        flat = flatten(Vc, Fc, n_landmarks=m, seed=seed)
        if flat.distortion <= MAX_CHART_DISTORTION:
            verts = old[sub]
            dist = np.minimum(xp[sub] - lo, hi - xp[sub])
            known = None
            if generators is not None:  # the band's lattice in this window's frame: aligned on its left part
                g, a0 = nearest(lo)
                left = (xp[sub] <= lo + reach) & ~ends[sub]
                a = _direction(uv[sub[left]])
                turn = np.array([[np.cos(a - a0), -np.sin(a - a0)], [np.sin(a - a0), np.cos(a - a0)]])
                R, _ = _rigid(uv[sub[left]], flat.uv[left], mirror=_mirrored(uv[sub[left]], flat.uv[left]))
                known = replace(g, vectors=np.asarray(g.vectors, float) @ turn.T @ R.T)
            res = detect(Vc, Fc, flattening=flat, descriptor=descriptor[verts], generators=known)
            if not res.detected and known is not None:  # the lattice carried over misses here: its own search
                res = detect(Vc, Fc, flattening=flat, descriptor=descriptor[verts])
            out.append(Chart(centre=int(verts[np.argmin(dist)]), vertices=verts, distance=dist, result=res))
    return out, 0


def _direction(P):
    """Angle (radians, within 90 degrees of +x) of a band's piece P (k, 2) along +x: its halves' centroids' chord.

    The chord from the centroid of the points left of their median x to that
    of the others: along the band for a window as long as wide too (a wide
    band's), where the long axis of the points is either way.
    """
    x = P[:, 0]
    right = x > np.median(x)
    if right.all() or not right.any():
        return 0.0
    d = P[right].mean(axis=0) - P[~right].mean(axis=0)
    return float(np.arctan2(d[1], d[0]))


def _mirrored(A, B):
    """Whether the point sets A and B (k, 2) correspond by a reflection rather than a rotation."""
    A, B = A - A.mean(axis=0), B - B.mean(axis=0)
    return bool(np.linalg.det(A.T @ B) < 0)


def _frame_matches(p, q, reach=6.0):
    """Node pairs of items p, q of one frame: q's nodes near p's, given p's lattice indices by rounding.

    Returns ``(a, b)``: (k, 2) indices in p's and q's lattices of the same
    nodes. In a common uv frame p's lattice predicts q's nodes (within
    :data:`_MATCH` of its shortest generator) up to `reach` cells (longest
    generators) beyond its own, so two windows relate even where few nodes
    were validated by both, or a window between them found none.
    """
    Gp = p["G"]
    short = float(np.linalg.norm(Gp, axis=1).min())
    d, _ = cKDTree(p["uv"]).query(q["uv"])
    near = d <= reach * float(np.linalg.norm(Gp, axis=1).max()) * 1.01
    real = np.linalg.solve(Gp.T, (q["uv"][near] - p["origin"]).T).T
    a = np.rint(real).astype(np.int64)
    ok = np.linalg.norm((real - a) @ Gp, axis=1) <= _MATCH * short
    return a[ok], q["ij"][near][ok]


def _frame_map(p, q):
    """Integer map ``ij_q = ij_p M + t`` between two items of one frame, and its support; or None.

    In a common uv frame ``M = G_p G_q^-1`` (rounded; within 0.2 of an
    integer matrix, unimodular), so a band two rows wide, whose matches
    alone leave a shear along its rows open, still gets the right one; ``t``
    is the shift most of the predicted pairs (:func:`_frame_matches`, 3 at
    least) agree on, :data:`_AGREE` of them; the support is their number.
    """
    X = p["G"] @ np.linalg.inv(q["G"])
    M = np.rint(X).astype(np.int64)
    if np.abs(X - M).max() > 0.2 or abs(round(np.linalg.det(M))) != 1:
        return None
    for reach in (6.0, 2.0):  # nearer nodes only where the far ones disagree (a lattice drifting along a cone)
        a, b = _frame_matches(p, q, reach)
        if len(a) < 3:
            return None
        vals, counts = np.unique(b - a @ M, axis=0, return_counts=True)
        k = int(np.argmax(counts))
        if counts[k] >= _AGREE * len(a):
            return M, vals[k], int(counts[k])
    return None


def _seam_edges(items, seams):
    """Integer maps across the cut of each band: {(a, b): (M, t, support)} from the seam map.

    An item near the cut's left side (of the two with the smallest x of their
    nodes) has its nodes mapped by the seam map beyond the right end, where an
    item near the right side (of the two with the largest) predicts their
    indices; the nearest pair that agrees on an integer map gives the edge.
    """
    edges = {}
    for frame, (R, t) in seams.items():
        mine = [k for k, it in enumerate(items) if it["frame"] == frame]
        lefts = sorted(mine, key=lambda k: items[k]["uv"][:, 0].min())[:2]
        rights = sorted(mine, key=lambda k: -items[k]["uv"][:, 0].max())[:2]
        for a, b in ((a, b) for a in lefts for b in rights if a != b):
            # a's lattice and nodes carried across the cut, into b's part of the frame
            moved = dict(items[a], uv=items[a]["uv"] @ R.T + t, G=items[a]["G"] @ R.T,
                         origin=items[a]["origin"] @ R.T + t)
            m = _frame_map(moved, items[b])
            if m is not None:  # keyed (b, a), never a key of the frame's own edges (a < b there)
                edges[(b, a) if a < b else (a, b)] = (*(_inverse(m[0], m[1]) if a < b else (m[0], m[1])), m[2])
                break
    return edges
