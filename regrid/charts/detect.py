"""Detection on charts: the relief region's pieces charted (bands or geodesic covers) and their lattices stitched.

Where one global flattening is not trustworthy (the surface is closed, or
the landmark MDS of the whole surface is distorted), only the structured
region is charted (:mod:`regrid.charts.relief`); each band is cut open and
searched whole or in windows (:mod:`regrid.charts.bands`), every other piece
is covered by geodesic discs (:mod:`regrid.charts.cover`); each chart is
searched for a lattice by the disc pipeline, and the charts' lattices are
stitched into one per region of regularity (:mod:`regrid.charts.stitch`).
"""

from dataclasses import dataclass

import numpy as np

from .. import mesh as _mesh
from .bands import STRIP_ASPECT, band_chart, band_windows, flatten_band
from .cover import covers_at_period, search_covers, skipped_reason
from .per_vertex import per_vertex
from .relief import descriptor_relief, region_pieces, structured_region
from .stitch import stitch, without_plain_nodes
from .topology import is_annulus

#: A global flattening is trusted up to this distortion (relative RMS error of
#: planar against geodesic landmark distances). Disc-like test shapes measure
#: 0.0000-0.0039 (square, sphere cap, 35 % missing, wall, perforated plate,
#: families; 30K vertices); an open tube flattened as a disc 0.24.
#: Calibrated on: those shapes and tube_family seeds 0-2; held out: ``benchmarks/accuracy.py --split heldout``.
MAX_GLOBAL_DISTORTION = 0.03

@dataclass(frozen=True)
class ChartsResult:
    """What :func:`detect_on_charts` found.

    charts : list of :class:`~regrid.charts.chart.Chart`; radius : of the
    geodesic charts (NaN when only bands were charted); period : the lattice
    period that set it, or None; grids : list of
    :class:`~regrid.charts.stitch.StitchedGrid`; labels (n,) int32,
    grid_per_vertex (n,) int32 and uv (n, 2) lattice-frame coordinates (NaN
    where no chart found the lattice); topology, why : as given; skipped :
    {cause: charts left out}, skipped_reason : the same in words;
    region_share : the share of the vertices charted.
    """

    charts: list
    radius: float
    grids: list
    labels: np.ndarray
    grid_per_vertex: np.ndarray
    uv: np.ndarray
    topology: object
    why: str
    period: object
    skipped: dict
    skipped_reason: str
    region_share: float


def _chart_bands(pieces, detect, descriptor, area, n_landmarks, seed):
    """``(charts, seam_shifts, seams, other pieces, windows not searched)`` of the pieces that are bands.

    A band (an annulus: a tube, a tread) is flattened once, cut open, and
    charted whole when short, else (or when that chart finds nothing) along
    its length in windows; `seam_shifts` {chart: flat vector} and `seams`
    {frame: seam map} tell the stitching where each band closes.
    """
    charts, seam_shifts, seams, others = [], {}, {}, []
    windows_unsearched = 0
    for piece in pieces:
        band = flatten_band(piece, area, n_landmarks, seed) if is_annulus(piece.F, len(piece.V)) else None
        if band is None:
            others.append(piece)
            continue
        if band.length <= STRIP_ASPECT * band.width:
            chart = band_chart(band, piece.surface_vertices, detect, descriptor)
            if chart.result.detected:
                seam_shifts[len(charts)] = band.shift
                charts.append(chart)
                continue
            # no lattice over the whole band (a wide band of small elements on
            # a cone, whose rows turn by ~15 degrees along its flattening: a
            # tapered cup's wall): searched in windows, as a long band is
        frame = len(seams)
        seams[frame] = band.seam_map
        window_charts, unsearched = band_windows(band, piece, detect, descriptor, frame, area, n_landmarks, seed)
        charts.extend(window_charts)
        windows_unsearched += unsearched
    return charts, seam_shifts, seams, others, windows_unsearched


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
    ChartsResult
    """
    progress = progress or (lambda f, m: None)
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    descriptor = np.asarray(descriptor, float)
    area = float(_mesh.face_areas(V, F).sum())
    high = descriptor_relief(F, descriptor)
    region = structured_region(V, F, high)
    charts, seam_shifts, seams, others, windows_unsearched = _chart_bands(
        region_pieces(V, F, region), detect, descriptor, area, n_landmarks, seed)
    covers, first, period = covers_at_period(others, high, detect, descriptor, area, n_landmarks=n_landmarks,
                                             seed=seed)
    R = covers[0].radius if covers else float("nan")  # NaN: bands only, no geodesic charts
    progress(0.1, f"{len(charts)} band charts" + (f", charts of radius {R:.3g}" if covers else ""))
    skipped = {"plain": 0, "small": 0, "distorted": 0, "budget": 0, "probed": 0, "windows": windows_unsearched}
    probe = period is None and not any(ch.result.detected for ch in charts)
    charts += search_covers(covers, first, probe=probe, detect=detect, descriptor=descriptor, area=area,
                            n_landmarks=n_landmarks, seed=seed, skipped=skipped, progress=progress)
    grids = [without_plain_nodes(g, V, high) for g in stitch(charts, min_nodes, seam_shifts, seams)]
    labels, grid_of_vertex, uv = per_vertex(len(V), charts, grids)
    return ChartsResult(charts=charts, radius=R, grids=grids, labels=labels, grid_per_vertex=grid_of_vertex, uv=uv,
                        topology=topology, why=why, period=period, skipped=skipped,
                        skipped_reason=skipped_reason(skipped), region_share=1.0 if region is None
                        else float(np.mean(region)))
