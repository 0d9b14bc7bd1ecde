"""Closed and complex surfaces: topology, local charts, and one lattice stitched from them.

A single planar flattening cannot unroll a closed surface (a tyre, a capped
cylinder) nor, without tearing, a tube. :func:`surface_topology` says what
the surface is; where one global flattening is not trustworthy, the surface
is covered by *charts*, each flattened by the same landmark MDS and searched
for a lattice by the disc pipeline, and the charts' lattices are stitched
into one (:func:`detect_on_charts`). One module per job:

- :mod:`~regrid.charts.topology`: what a surface is (components, genus, boundaries);
- :mod:`~regrid.charts.creases`: the smooth pieces that creases separate, and a box's flat panels;
- :mod:`~regrid.charts.relief`: where the relief is, and its pieces;
- :mod:`~regrid.charts.chart`: the chart record and its sizing rules;
- :mod:`~regrid.charts.cover`: the geodesic-disc cover and the chart radius search;
- :mod:`~regrid.charts.cut`, :mod:`~regrid.charts.bands`: a band cut open, and its windows;
- :mod:`~regrid.charts.metric`, :mod:`~regrid.charts.maps`: when two charts' lattices are one, integer maps between chart grids;
- :mod:`~regrid.charts.stitch`, :mod:`~regrid.charts.per_vertex`: one lattice from the chart grids, per vertex;
- :mod:`~regrid.charts.detect`: the steps in order (:func:`detect_on_charts`).

docs/algorithm.md section 12 explains the method and its measurements.
"""

from .chart import MAX_CHART_DISTORTION, Chart
from .creases import CREASE_DEGREES, PANEL_DEGREES, split_at_creases, split_into_panels
from .cut import cut_annulus
from .detect import MAX_GLOBAL_DISTORTION, ChartsResult, detect_on_charts
from .maps import integer_map
from .metric import SAME_METRIC
from .relief import Piece, descriptor_relief, region_pieces, structured_region
from .stitch import StitchedGrid, canonical_indices, primitive_wrap
from .topology import Topology, surface_topology

__all__ = ["Topology", "surface_topology", "split_at_creases", "split_into_panels", "PANEL_DEGREES", "structured_region", "cut_annulus", "detect_on_charts",
           "CREASE_DEGREES", "MAX_GLOBAL_DISTORTION", "MAX_CHART_DISTORTION", "SAME_METRIC", "ChartsResult",
           "Chart", "StitchedGrid", "Piece", "descriptor_relief", "region_pieces", "canonical_indices",
           "integer_map", "primitive_wrap"]
