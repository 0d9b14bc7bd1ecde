"""One chart: the record of a flattened piece of surface searched by the disc pipeline, and its sizing rules."""

from dataclasses import dataclass, replace

import numpy as np

from .. import mesh as _mesh
from ..lmds import flattenable_vertices

#: Largest distortion of one chart's flattening.
MAX_CHART_DISTORTION = 0.01
#: Fewest vertices a chart must have to be flattened (landmark MDS takes 64
#: landmarks at least, and a lattice of 6 elements, each a few vertices
#: across with gaps between, has about that many): a smaller chart (on a
#: strongly curved or coarse mesh, e.g. a 1K-vertex sphere) holds no lattice
#: and is left out, with the count in the result's reason.
MIN_CHART_VERTICES = 64
_CHART_LANDMARKS = 150  # most landmarks of one chart


@dataclass(frozen=True)
class Chart:
    """One chart (a geodesic disc of the cover, a band or a window of one) and what the disc pipeline found on it."""

    centre: int  # vertex index of the centre
    vertices: np.ndarray  # (k,) mesh indices of the chart's vertices
    distance: np.ndarray  # (k,) their distance to the centre (geodesic; along a band, from its middle)
    result: object  # RegularityResult of the chart
    frame: object = None  # windows of one band flattening share a frame id (their uv agree)


@dataclass(frozen=True)
class FlatChart:
    """A chart flattened but not yet searched: its centre, surface vertices and distances, mesh and flattening."""

    centre: int
    vertices: np.ndarray
    distance: np.ndarray
    V: np.ndarray
    F: np.ndarray
    flattening: object


def detect_chart(flat_chart, detect, descriptor):
    """The :class:`Chart` of `flat_chart` searched by `detect` with the surface's `descriptor`."""
    res = detect(flat_chart.V, flat_chart.F, flattening=flat_chart.flattening,
                 descriptor=descriptor[flat_chart.vertices])
    return Chart(centre=flat_chart.centre, vertices=flat_chart.vertices, distance=flat_chart.distance, result=res)


def largest_submesh_within(V, F, mask):
    """The largest connected piece of the submesh of ``V, F`` on the vertices in `mask`.

    Returns
    -------
    (Vc, Fc, vertices)
        Its vertices and triangles, and ``vertices`` (k,) the index in `V` of each of its vertices.
    """
    Vc, Fc, sub = _mesh.submesh(V, F, mask)
    Vc, Fc, sub_of_largest = _mesh.largest_submesh(Vc, Fc)
    return Vc, Fc, sub[sub_of_largest]


def chart_landmarks(m, Vc, Fc):
    """`m` landmarks clamped to what the chart ``Vc, Fc`` can flatten; None for a chart too small for a lattice."""
    n = flattenable_vertices(Vc, Fc)
    if n < MIN_CHART_VERTICES:
        return None
    return int(min(m, n))


def landmarks_for_area(n_landmarks, chart_area, area):
    """Landmarks of a chart: the surface's density, between 64 and :data:`_CHART_LANDMARKS`.

    A chart is a disc of small distortion; a hundred-odd landmarks flatten it
    as well as the surface's 500 do a sheet (distortion 0.04-0.1 % on the
    tube charts), and the chart's cost grows with its landmarks.
    """
    return int(np.clip(round(n_landmarks * chart_area / max(area, 1e-300)), min(64, n_landmarks),
                       min(_CHART_LANDMARKS, n_landmarks)))


def without_stage_images(chart, *, keep=False):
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
