"""Band windows: a piece that is an annulus (a tube, a tread) cut open, flattened once and searched along its length.

A band at most :data:`STRIP_ASPECT` times as long as wide (a tube) is one
chart (:func:`band_chart`), and its *seam shift*, the flat vector between
the two copies of the cut, is the wrap. A longer band (a tread, ~90
elements around and 2-3 across), or a short one whose single chart finds
nothing (a cone's wide band, its rows turning along the flattening), is
searched in windows of that aspect along the one flattening
(:func:`band_windows`): they share its uv frame; the middle window's
lattice, checked on two windows spread along the band (and outvoted by
their own where it is not theirs), is passed to the others (turned as the band turns
in its flattening), and one window across the cut is flattened on its own.
"""

from dataclasses import dataclass, replace

import numpy as np

from .. import mesh as _mesh
from ..lattice import basis_change_errors, reduce_basis, rotation_matrix
from ..lmds import flatten
from .chart import MAX_CHART_DISTORTION, Chart, chart_landmarks, landmarks_for_area, largest_submesh_within
from .cut import cut_annulus
from .metric import SAME_METRIC
from .topology import is_disc

#: A band (an annulus) is one chart, cut open, when it is at most this many
#: times as long as wide: a tube's image is then close to the square the
#: disc pipeline is built for. A longer band (a tyre's tread, 2-3 elements
#: wide and ~90 around) is searched in windows of this aspect along its one
#: flattening: the whole strip, ~20 times as long as wide, validates only
#: ~15 % of its nodes in one lattice (tyre_family seed 0, 30K).
STRIP_ASPECT = 3.0
#: Neighbouring windows are this many window lengths apart (so every place is
#: in two windows, and one window that finds nothing leaves no gap).
_STRIP_STEP = 0.5
#: Landmark spacings across a band's flattening, at least.
_ACROSS = 4


@dataclass(frozen=True)
class Band:
    """One flattening of an annulus cut open (:func:`flatten_band`).

    uv : (n + k, 2) of the cut mesh's vertices, rotated by `rotation` so that
    the seam shift (the flat vector from a path vertex's left copy to its
    right copy) points along +x; shift : that vector (length, 0);
    length, width : (area / length); seam_map : the rigid map ``(R, t)``
    (``x -> x R^T + t``) taking the left copies of the cut to the right ones;
    V_cut, F_cut, piece_vertices, seam : as :func:`~regrid.charts.cut.cut_annulus`
    returns them (``piece_vertices`` the piece's vertex of each cut vertex); flattening.
    """

    uv: np.ndarray
    rotation: np.ndarray
    seam_map: tuple
    shift: np.ndarray
    length: float
    width: float
    V_cut: np.ndarray
    F_cut: np.ndarray
    piece_vertices: np.ndarray
    seam: np.ndarray
    flattening: object


@dataclass(frozen=True)
class BandLattice:
    """A lattice of a band's windows: fitted generators (GridGenerators) and the band's direction where found."""

    generators: object
    direction: float


@dataclass(frozen=True)
class Window:
    """One window of a band searched: its chart and the band's direction (radians) in it."""

    chart: Chart
    direction: float


def rigid_map(A, B, *, mirror=False):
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
    err = basis_change_errors(np.asarray(result.grids[0].generators, float), np.asarray(generators.vectors, float))
    return bool(err.min() <= SAME_METRIC)


def flatten_band(piece, area, n_landmarks, seed):
    """The :class:`Band` of a piece that is an annulus, or None.

    None when it cannot be cut open or its flattening distorts by more than
    :data:`MAX_CHART_DISTORTION`.
    """
    Vp, Fp = piece.V, piece.F
    part_area = float(_mesh.face_areas(Vp, Fp).sum())
    cut = cut_annulus(Vp, Fp)
    if cut is None:
        return None
    V_cut, F_cut, piece_vertices, seam = cut
    # the surface's landmark density, and at least 4 landmark spacings across
    # the band (a tread two or three elements wide: with fewer, the
    # interpolation stretches it across by a few percent), at most n_landmarks
    around = float(np.mean([np.linalg.norm(Vp[lp] - Vp[np.roll(lp, -1)], axis=1).sum()
                            for lp in _mesh.boundary_loops(Fp)]))
    across = part_area / max(around, 1e-300)
    m = chart_landmarks(int(np.clip(round(max(n_landmarks * part_area / max(area, 1e-300),
                                              _ACROSS ** 2 * around / across)), min(64, n_landmarks), n_landmarks)),
                        V_cut, F_cut)
    if m is None:
        return None
    flattening = flatten(V_cut, F_cut, n_landmarks=m, seed=seed)
    if flattening.distortion > MAX_CHART_DISTORTION or not np.all(flattening.flattened):
        return None
    t = np.median(flattening.uv[seam[:, 1]] - flattening.uv[seam[:, 0]], axis=0)
    length = float(np.hypot(*t))
    if length <= 0:
        return None
    c, s = t / length
    rotation = np.array([[c, s], [-s, c]])  # t -> (length, 0)
    uv = flattening.uv @ rotation.T
    return Band(uv=uv, rotation=rotation, seam_map=rigid_map(uv[seam[:, 0]], uv[seam[:, 1]]),
                shift=np.array([length, 0.0]), length=length, width=part_area / length, V_cut=V_cut, F_cut=F_cut,
                piece_vertices=piece_vertices, seam=seam, flattening=flattening)


def band_chart(band, surface_vertices, detect, descriptor):
    """The chart of a band cut open and flattened once; `surface_vertices` maps the piece's vertices to the surface's.

    Its *seam shift* (the flat vector between the two copies of the cut) is
    the wrap, in the chart's lattice (see :func:`regrid.charts.stitch.stitch`). A node's
    centrality is its distance from the strip's middle across the cut, so a
    node seen at both ends is taken from the end where more of it lies inside.
    """
    uv, flattening = band.uv, band.flattening
    d = np.abs(uv[:, 0] - 0.5 * (uv[:, 0].min() + uv[:, 0].max()))
    verts = surface_vertices[band.piece_vertices]
    flat = replace(flattening, uv=uv, landmark_uv=flattening.landmark_uv @ band.rotation.T)
    res = detect(band.V_cut, band.F_cut, flattening=flat, descriptor=descriptor[verts])
    return Chart(centre=int(verts[np.argmin(d)]), vertices=verts, distance=d, result=res)


def band_windows(band, piece, detect, descriptor, frame, area, n_landmarks, seed):
    """Charts of a long band: windows along its one flattening (cut open), sharing its uv frame.

    Windows are :data:`STRIP_ASPECT` times as long as the band is wide (at
    most a third of the band: a short band whose one chart found nothing),
    every :data:`_STRIP_STEP` window lengths, none across the cut. The disc
    pipeline on the middle window gives the generators, checked on two
    windows a third of the band to either side (their own search where
    they do not find it: the lattice most of the three find); every other window is searched with
    the lattice of the nearest window that found it (same frame, so no
    accumulation image or generator search of its own; its own search where
    that finds nothing), and a window whose grid is not that lattice counts
    as failed. They are stitched in the common frame and across the cut by
    the seam map (see :func:`regrid.charts.stitch.stitch`). Returns
    ``(charts, windows not searched)``: none of the others is searched when
    none of the three finds a lattice.
    """
    windows = _BandWindows(band, piece.surface_vertices, detect, descriptor, frame)
    spread = windows.search_spread()
    lattice = _band_lattice(spread)
    if lattice is None:
        # no lattice in the windows spread along the band: the others, each a
        # full search of its own, are not searched
        return [w.chart for w in filter(None, spread.values())], windows.n_windows - len(spread)
    out, failed = windows.search_all(spread, lattice)
    out += windows.search_beside(failed)
    across = _window_across_cut(band, piece, windows, detect, descriptor, area, n_landmarks, seed)
    if across is not None:
        out.append(across)
    return out, 0


def _band_lattice(spread):
    """The band's lattice: the one most of the spread windows find (the most confident of those), or None.

    A window may find a wrong second generator across a band two or three rows wide.
    """
    found = [w for w in filter(None, spread.values()) if _lattice_of(w.chart.result) is not None]
    if not found:
        return None
    best = max(found, key=lambda w: (sum(_same_lattice_as(o.chart.result, _lattice_of(w.chart.result)) for o in found),
                                     w.chart.result.generators.confidence))
    return BandLattice(_lattice_of(best.chart.result), best.direction)


class _BandWindows:
    """The windows along one band's flattening, searched with or without a lattice carried to them."""

    def __init__(self, band, surface_vertices, detect, descriptor, frame):
        self.band, self.surface_vertices, self.detect, self.descriptor, self.frame = (
            band, surface_vertices, detect, descriptor, frame)
        self.window = min(STRIP_ASPECT * band.width, band.length / STRIP_ASPECT)
        self.x = band.uv[:, 0]
        self.lo, self.hi = float(self.x.min()), float(self.x.max())
        self.n_windows = max(2, int(np.ceil((self.hi - self.lo - self.window) / (_STRIP_STEP * self.window))) + 1)
        self.centres = np.linspace(self.lo + 0.5 * self.window, self.hi - 0.5 * self.window, self.n_windows)
        self.step = float(self.centres[1] - self.centres[0])
        self.lattices = []  # (window centre, BandLattice) of each window that found the band's lattice
        self.lattice = None  # the band's lattice, once known

    def search(self, c, lattice):
        """The :class:`Window` centred at `c`, searched with `lattice` (a BandLattice, or None: its own search)."""
        band, uv = self.band, self.band.uv
        gap = np.abs(self.x - c)
        Vc, Fc, sub = largest_submesh_within(band.V_cut, band.F_cut, gap <= 0.5 * self.window)
        if len(Fc) < 50:
            return None
        flat = replace(band.flattening, uv=uv[sub], flattened=np.ones(len(sub), bool),
                       landmarks=np.zeros(0, np.int64), landmark_uv=np.zeros((0, 2)), stress=np.zeros(0))
        verts = self.surface_vertices[band.piece_vertices[sub]]
        a = _direction(uv[sub])
        known = None
        if lattice is not None:  # the band's lattice, turned as the band turns here
            g, a0 = lattice.generators, lattice.direction
            known = replace(g, vectors=np.asarray(g.vectors, float) @ rotation_matrix(a - a0).T)
        res = self.detect(Vc, Fc, flattening=flat, descriptor=self.descriptor[verts], generators=known)
        chart = Chart(centre=int(verts[np.argmin(gap[sub])]), vertices=verts, distance=gap[sub], result=res,
                      frame=self.frame)
        return Window(chart, a)

    def search_spread(self):
        """{window: Window or None} of the middle window and those a third of the band to either side, searched.

        The middle window is searched on its own; the two others with its
        lattice (turned as the band turns), and on their own where that
        lattice is not theirs (not found there, or refined to another
        metric), so that they outvote a wrong middle lattice. Their own
        searches cost the most (tyre_family seed 0, 50K, load 1.5: the
        window a third before the middle took 1.16 s on its own, five
        generator searches for two grids, merged, and three that failed;
        0.1 s with the middle's lattice, as every other window).
        """
        mid = 0.5 * (self.lo + self.hi)
        third = self.band.length / 3
        probes = list(dict.fromkeys(int(np.argmin(np.abs(self.centres - c))) for c in (mid, mid - third, mid + third)))
        spread = {probes[0]: self.search(self.centres[probes[0]], None)}
        lattice = _band_lattice(spread)  # the middle window's, or None
        for k in probes[1:]:
            got = self.search(self.centres[k], lattice)
            if lattice is not None and got is not None and not _same_lattice_as(got.chart.result, lattice.generators):
                got = self.search(self.centres[k], None)
            spread[k] = got
        return spread

    def nearest(self, c):
        """The lattice of the found window nearest `c` (the band's, before any)."""
        return min(self.lattices, key=lambda cl: abs(cl[0] - c))[1] if self.lattices else self.lattice

    def search_all(self, spread, lattice):
        """``(charts, centres of the windows that failed)``: every window, from the middle out.

        Each window is searched with the lattice of the nearest window that
        found the band's: on a cone the lattice turns and its pitch drifts
        along the band, by more than a metric tolerance end to end.
        """
        self.lattice = lattice
        order = np.argsort(np.abs(self.centres - 0.5 * (self.lo + self.hi)), kind="stable")
        out, failed = [], []
        for k in order:
            known = self.nearest(self.centres[k])
            got = spread[k] if k in spread else self.search(self.centres[k], known)
            if got is not None and not got.chart.result.detected and k not in spread:
                got = self.search(self.centres[k], None)  # the lattice carried over misses here: its own search
            if got is None:
                continue
            chart, res = got.chart, got.chart.result
            if res.detected and not _same_lattice_as(res, known.generators):
                chart = replace(chart, result=replace(res, detected=False, reason="not the band's lattice"))
            if chart.result.detected:
                self.lattices.append((self.centres[k], BandLattice(_lattice_of(chart.result), got.direction)))
            else:
                failed.append(self.centres[k])
            out.append(chart)
        return out, failed

    def search_beside(self, failed):
        """Charts of windows half a step to either side of each failed one, searched with the lattice.

        A window that found nothing leaves its neighbours a cell or two
        apart, too far to relate (the band bends a little in its flattening).
        """
        out = []
        for c in failed:
            for shifted in (c - 0.5 * self.step, c + 0.5 * self.step):
                if self.lo + 0.5 * self.window <= shifted <= self.hi - 0.5 * self.window:
                    known = self.nearest(shifted)
                    got = self.search(shifted, known)
                    if got is not None and _same_lattice_as(got.chart.result, known.generators):
                        out.append(got.chart)
        return out


def _window_across_cut(band, piece, windows, detect, descriptor, area, n_landmarks, seed):
    """The chart of a window of the uncut band across the cut, flattened on its own, or None.

    The two ends of one long flattening agree to a few tenths of a cell
    only; this window is stitched to the end windows by their shared nodes
    and closes the loop. It reaches a window to either side, at most a third
    of the band in all (a short band's lattice turns too much over more, on
    a cone), and is searched with the band's lattice aligned on its left part.
    """
    Vp, Fp, surface_vertices = piece.V, piece.F, piece.surface_vertices
    lo, hi = windows.lo, windows.hi
    n = len(Vp)
    xp = windows.x[:n]  # the band's own vertices (a path vertex: its left copy, at the start)
    ends = np.zeros(n, bool)
    ends[band.seam[:, 0]] = True
    reach = min(windows.window, band.length / 6.0)
    mask = (xp <= lo + reach) | (xp >= hi - reach) | ends
    Vc, Fc, sub = largest_submesh_within(Vp, Fp, mask)
    ca = float(_mesh.face_areas(Vc, Fc).sum())
    m = chart_landmarks(landmarks_for_area(n_landmarks, ca, area), Vc, Fc) if len(Fc) >= 50 else None
    if m is None or not is_disc(Fc, len(Vc)):
        return None
    flat = flatten(Vc, Fc, n_landmarks=m, seed=seed)
    if not flat.distortion <= MAX_CHART_DISTORTION:
        return None
    verts = surface_vertices[sub]
    dist = np.minimum(xp[sub] - lo, hi - xp[sub])
    # the band's lattice in this window's frame: aligned on its left part
    lattice = windows.nearest(lo)
    g, a0 = lattice.generators, lattice.direction
    left = (xp[sub] <= lo + reach) & ~ends[sub]
    a = _direction(band.uv[sub[left]])
    R, _ = rigid_map(band.uv[sub[left]], flat.uv[left], mirror=_mirrored(band.uv[sub[left]], flat.uv[left]))
    known = replace(g, vectors=np.asarray(g.vectors, float) @ rotation_matrix(a - a0).T @ R.T)
    res = detect(Vc, Fc, flattening=flat, descriptor=descriptor[verts], generators=known)
    if not res.detected:  # the lattice carried over misses here: its own search
        res = detect(Vc, Fc, flattening=flat, descriptor=descriptor[verts])
    return Chart(centre=int(verts[np.argmin(dist)]), vertices=verts, distance=dist, result=res)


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
