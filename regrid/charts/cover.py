"""The geodesic-disc cover of a piece: the chart radius search, the centres, and the charts searched.

A piece that is not a band is covered by geodesic discs: farthest-point
centres until every vertex lies within :data:`_COVER` R of one. R is the
largest radius (from :data:`_START` sqrt(area), shrinking by quarters;
median over :data:`_PROBES` probes) whose chart is a disc flattened within
:data:`~regrid.charts.chart.MAX_CHART_DISTORTION`, and at most
:data:`_CHART_PERIODS` lattice periods as measured on a first chart at the
most structured centre. A plain chart is left out before it is flattened,
and the cost is bounded (:data:`_PROBE_CHARTS`, :data:`_MAX_CHARTS`); the
result's reason counts the charts left out, by cause (:func:`skipped_reason`).
"""

from dataclasses import dataclass, field

import numpy as np

from .. import mesh as _mesh
from .._parallel import map_in_threads
from ..geodesics import GeodesicSolver
from ..lmds import flatten, flattening_distortion
from .chart import (MAX_CHART_DISTORTION, MIN_CHART_VERTICES, FlatChart, chart_landmarks, detect_chart,
                    landmarks_for_area, largest_submesh_within, without_stage_images)
from .topology import is_disc

_COVER = 0.8  # every vertex within this many chart radii of a centre
_START = 0.45  # first chart radius, in sqrt(area)
_PROBES = 3  # centres the chart radius is measured at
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
#: A plain chart holds no element: its relief (98th percentile of the
#: descriptor's high-pass, so the smooth baseline that curvature leaves in
#: the descriptor does not count) is below this share of the most structured
#: chart's (tyre_family seed 0, 30K: plain charts 0.05-0.26, charts on the tread 0.64-0.92).
_PLAIN = 1.0 / 6.0


@dataclass(frozen=True)
class Cover:
    """The geodesic cover of one piece ``V, F``: chart radius, centres and their bounded fronts.

    surface_vertices : (n,) int, the surface's vertex of each of the piece's;
    fronts : ``(vertices, distances)`` from each centre up to `radius`;
    relief : the 98th percentile of the surface's relief in each front;
    tried : {(centre index, radius / `radius`): flattened chart or why not}, filled as charts are flattened.
    """

    V: np.ndarray
    F: np.ndarray
    surface_vertices: np.ndarray
    solver: GeodesicSolver
    radius: float
    centres: np.ndarray
    fronts: list
    relief: list
    tried: dict = field(default_factory=dict)


def geodesic_disc(solver, V, F, centre, radius, front=None):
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
    Vc, Fc, vertices = largest_submesh_within(V, F, mask)
    dist = np.full(len(V), np.inf)
    dist[verts] = dists
    return vertices, dist[vertices], Vc, Fc


def _largest_radius(solver, V, F, centre, start, n_landmarks, seed):
    """The largest of ``start * 0.75^k`` (k < 8) whose chart about `centre` is a disc flattened within bounds."""
    R = start
    for _ in range(8):
        verts, dist, Vc, Fc = geodesic_disc(solver, V, F, centre, R)
        if len(Fc) >= 50 and is_disc(Fc, len(Vc)):
            m = chart_landmarks(min(64, n_landmarks), Vc, Fc)
            if m is None:
                break  # smaller charts are smaller still: none holds a lattice
            if flattening_distortion(Vc, Fc, n_landmarks=m, seed=seed) <= MAX_CHART_DISTORTION:
                return R
        R *= 0.75
    return R


def geodesic_cover(piece, high, *, n_landmarks, seed, radius=None):
    """The :class:`Cover` of one :class:`~regrid.charts.relief.Piece`.

    The radius is the median, over a few well-spread centres, of the largest
    radius whose chart is a disc flattened within MAX_CHART_DISTORTION; the
    centres are farthest-point samples until every vertex is within
    :data:`_COVER` radii of one. `high` is the surface's relief. `radius`:
    the chart radius, if already known.
    """
    V, F = piece.V, piece.F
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
        relief.append(float(np.percentile(high[piece.surface_vertices[verts0]], 98.0)) if len(verts0) else 0.0)
    return Cover(V=V, F=F, surface_vertices=piece.surface_vertices, solver=solver, radius=R, centres=centres,
                 fronts=fronts, relief=relief)


def flatten_chart(cover, c, area, n_landmarks, seed, radius=None):
    """Chart `c` of `cover` flattened: a :class:`~regrid.charts.chart.FlatChart`, or why not ("distorted").

    A chart across a crease or a strongly curved part shrinks (twice at most)
    until it is a disc flattened within :data:`MAX_CHART_DISTORTION`, or is
    left out ("small" or "distorted"). `vertices` are the surface's indices.
    Each radius of a centre is tried once per cover (``cover.tried``):
    the first chart's retries at 0.75 and 0.5625 of the radius shrink from
    there and met the same radii again (a prepared 50K scan: 9 flattenings
    of that centre, 5 of them repeats).
    """
    r0 = cover.radius if radius is None else radius
    for r in (r0, 0.75 * r0, 0.5625 * r0):
        key = (int(c), round(r / cover.radius, 9))
        if key not in cover.tried:
            cover.tried[key] = _flatten_at(cover, c, r, area, n_landmarks, seed)
        got = cover.tried[key]
        if got is None:
            continue
        return got
    return "distorted"


def _flatten_at(cover, c, r, area, n_landmarks, seed):
    """One radius of :func:`flatten_chart`: the flattened chart, "small", "distorted", or None (not a disc)."""
    verts, dist, Vc, Fc = geodesic_disc(cover.solver, cover.V, cover.F, cover.centres[c], r,
                                        front=cover.fronts[c] if r <= cover.radius else None)
    if len(Fc) < 50 or not is_disc(Fc, len(Vc)):
        return None
    ca = float(_mesh.face_areas(Vc, Fc).sum())
    m = chart_landmarks(landmarks_for_area(n_landmarks, ca, area), Vc, Fc)
    if m is None:
        return "small"  # smaller radii give smaller charts
    flattening = flatten(Vc, Fc, n_landmarks=m, seed=seed)
    if flattening.distortion <= MAX_CHART_DISTORTION:
        return FlatChart(centre=int(cover.surface_vertices[cover.centres[c]]),
                         vertices=cover.surface_vertices[verts], distance=dist, V=Vc, F=Fc, flattening=flattening)
    return None


@dataclass(frozen=True)
class FirstChart:
    """The chart at the most structured centre: ``(cover index, centre index)`` and the chart searched."""

    key: tuple
    chart: object


def first_chart(covers, detect, descriptor, area, n_landmarks, seed):
    """``(FirstChart or None, period or None)``: the chart at the most structured centre.

    The chart returned is the one at the cover's radius (None when that one
    could not be flattened), whether or not it found the lattice.

    The chart is searched at the cover's radius and, if no lattice is found,
    at 0.75 and 0.5625 of it (a chart much longer than wide, on a narrow
    band, resolves the period by too few pixels); the period is the
    shortest generator of the first lattice found.
    """
    k, c = max(((k, c) for k, cov in enumerate(covers) for c in range(len(cov.centres))),
               key=lambda kc: covers[kc[0]].relief[kc[1]])
    R = covers[k].radius
    at_R = None  # the chart at the cover's radius, searched: the cover reuses it
    searched = {}  # id of a flattening -> its chart (two radii can shrink to one flattening)
    for r in (R, 0.75 * R, 0.5625 * R):
        flat = flatten_chart(covers[k], c, area, n_landmarks, seed, radius=r)
        if isinstance(flat, str):
            continue
        if id(flat.flattening) not in searched:
            searched[id(flat.flattening)] = detect_chart(flat, detect, descriptor)
        chart = searched[id(flat.flattening)]
        if r == R:
            at_R = FirstChart((k, c), chart)
        if chart.result.detected:
            period = float(np.linalg.norm(chart.result.grids[0].generators, axis=1).min())
            return at_R, period
    return at_R, None


def covers_at_period(pieces, high, detect, descriptor, area, *, n_landmarks, seed):
    """``(covers, first, period)``: the pieces' covers, at :data:`_CHART_PERIODS` periods where that is smaller.

    The radius from the measured period: a first chart, at the most
    structured centre, gives the lattice (:func:`first_chart`); charts of
    :data:`_CHART_PERIODS` periods (if the geometry allows that much) then
    cover the surface, and the first chart is searched again among them.
    """
    covers = map_in_threads(lambda p: geodesic_cover(p, high, n_landmarks=n_landmarks, seed=seed), pieces)
    first, period = first_chart(covers, detect, descriptor, area, n_landmarks, seed) if covers else (None, None)
    if period is not None and _CHART_PERIODS * period < covers[0].radius:
        covers = map_in_threads(lambda p: geodesic_cover(p, high, n_landmarks=n_landmarks, seed=seed,
                                                         radius=_CHART_PERIODS * period), pieces)
        first = None
    return covers, first, period


class _CoverSearch:
    """The charts of the covers, each flattened and searched once, when first asked for."""

    def __init__(self, covers, first, detect, descriptor, area, n_landmarks, seed, skipped):
        self.covers, self.first, self.skipped = covers, first, skipped
        self.detect, self.descriptor = detect, descriptor
        self.area, self.n_landmarks, self.seed = area, n_landmarks, seed
        self.done = {}  # (cover, centre) -> Chart or None, flattened and searched

    def is_first(self, kc):
        return self.first is not None and self.first.key == kc

    def charts_at(self, keys, on_done=None):
        """The charts of the (cover, centre) pairs `keys` (None where left out, counted in ``skipped``).

        Those not yet done are flattened and searched at once on the cores;
        only the first chart done keeps its stage images, as when they are
        searched one by one in the order of `keys`. ``on_done(k, n)`` as
        the k-th of the n new charts is done.
        """
        new = [kc for kc in dict.fromkeys(keys) if kc not in self.done and not self.is_first(kc)]
        keep_first = not self.done and not (keys and self.is_first(keys[0]))
        flats = map_in_threads(self._flat_searched, new, on_done=on_done)
        for i, (kc, got) in enumerate(zip(new, flats)):
            if isinstance(got, str):
                self.skipped[got] += 1
                got = None
            elif got is not None:
                got = without_stage_images(got, keep=keep_first and i == 0)
            self.done[kc] = got
        for kc in keys:
            if self.is_first(kc) and kc not in self.done:
                self.done[kc] = self.first.chart
        return [self.done[kc] for kc in keys]

    def _flat_searched(self, kc):
        """The chart of `kc` flattened and searched, or why it was left out (a key of ``skipped``)."""
        flat = flatten_chart(self.covers[kc[0]], kc[1], self.area, self.n_landmarks, self.seed)
        return flat if isinstance(flat, str) else detect_chart(flat, self.detect, self.descriptor)


def _centres_to_chart(covers, skipped):
    """``(todo, rank)``: the (cover, centre) pairs charted (not plain, at most :data:`_MAX_CHARTS`) and their rank.

    ``rank`` orders every centre by relief, most structured first; the plain
    and the over-budget ones are counted in `skipped`.
    """
    floor = _PLAIN * max((x for c in covers for x in c.relief), default=0.0)
    todo = [(k, c) for k, cover in enumerate(covers) for c in range(len(cover.centres))]
    rank = {kc: r for r, kc in enumerate(sorted(todo, key=lambda kc: -covers[kc[0]].relief[kc[1]]))}
    plain = {kc for kc in todo if covers[kc[0]].relief[kc[1]] < floor}
    over = set(sorted((kc for kc in todo if kc not in plain), key=rank.get)[_MAX_CHARTS:])
    skipped["plain"], skipped["budget"] = len(plain), len(over)
    return [kc for kc in todo if kc not in plain and kc not in over], rank


def search_covers(covers, first, *, probe, detect, descriptor, area, n_landmarks, seed, skipped, progress):
    """The charts of the covers that were flattened and searched (the surface's indices), in cover order.

    `first` (:class:`FirstChart` or None) is reused. With `probe` (no lattice
    found yet), the :data:`_PROBE_CHARTS` most structured charts after the
    first decide whether any chart is worth flattening: if none finds a
    lattice, the rest are not searched. `skipped` counts the charts left out.
    """
    todo, rank = _centres_to_chart(covers, skipped)
    search = _CoverSearch(covers, first, detect, descriptor, area, n_landmarks, seed, skipped)
    if covers and probe:
        probes = [kc for kc in sorted(todo, key=rank.get) if not search.is_first(kc)][:_PROBE_CHARTS]
        if not any(ch is not None and ch.result.detected for ch in search.charts_at(probes)):
            skipped["probed"] = len(todo) - len(probes) - (first is not None)
            todo = [kc for kc in todo if kc in search.done or search.is_first(kc)]
    charts = search.charts_at(todo, on_done=lambda k, n: progress(0.1 + 0.8 * k / n, f"chart {k}/{n}"))
    return [chart for chart in charts if chart is not None]


def skipped_reason(skipped):
    """The charts a cover left out, in words ("" when none)."""
    words = {"small": f"too small for a lattice (under {MIN_CHART_VERTICES} vertices)",
             "distorted": f"not flattened within {MAX_CHART_DISTORTION:.0%}",
             "plain": f"plain (relief under {_PLAIN:.2g} of the most structured chart's)",
             "budget": f"beyond the {_MAX_CHARTS} most structured",
             "probed": f"not searched, as the {_PROBE_CHARTS + 1} most structured found no lattice",
             "windows": "band windows not searched, as three spread along the band found no lattice"}
    parts = [f"{n} {words[k]}" for k, n in skipped.items() if n]
    return "charts left out: " + ", ".join(parts) if parts else ""
