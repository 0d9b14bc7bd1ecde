"""Generated stamped and embossed surfaces with exact ground truth.

Every shape is built in a flat rectangle ``[0, W] x [0, H]`` (millimetres):
jittered hexagonal samples plus straight boundary samples are triangulated
with :class:`scipy.spatial.Delaunay` (an irregular triangulation, never grid
connectivity), elements ("stamps") are placed on a lattice of nodes, the sheet
is bent by an exact isometry (or, for ``"sphere_cap"``, the exponential map)
and the stamps displace the vertices along the normal of the bent base surface.
Holes (windows, perforations, missing parts) are cut out of the triangulation
with sampled outlines, so their rims are clean.

The ground truth (lattice generators, node positions in the flat domain and on
the surface, the structured-vertex mask, elevation, mean edge length) is exact
by construction; see :class:`SyntheticShape`.

Randomness comes from ``seed`` only. Independent random streams are used for
the triangulation, the missing parts, random element positions, element
heights and the two noises, so e.g. ``noise=0.7`` and ``noise=0`` with the
same seed give the same triangulation and differ only by the noise.

Parameterised *families* (:data:`FAMILIES`, :func:`make_family`) draw every
parameter from the seed: a lattice on a wavy-bordered region with
off-lattice distractors, a lattice on a sheet with random star-shaped holes,
and two or three lattices on separate regions of one sheet; and, as
negatives (:data:`NEGATIVE_FAMILIES`), an irregular bond: elements in
courses at random positions along them, periodic in one direction only;
and near-regular lattices (:data:`NEARREGULAR_FAMILIES`): nodes moved by a
smooth warp so that the local spacing and angle drift across the pattern,
with the median and per-node generators and their drift
(:func:`lattice_drift`) as truth; friezes (:data:`FRIEZE_FAMILIES`: one
or more rows of elements with one generator each, truth ``kind="frieze"``)
and their negatives (:data:`FRIEZE_NEGATIVE_FAMILIES`), and a keyboard's
rows of keys packed edge to edge (:data:`DENSE_FRIEZE_FAMILIES`); rotational patterns
(:data:`ROTATIONAL_FAMILIES`, :func:`make_rotational`: rosettes, ribs and teeth
about a centre, truth ``kind="rotational"``) and their negatives.

The package is split by job: ``truth`` (:class:`SyntheticShape`,
:class:`LatticeTruth`), ``basis`` (lattice bases), ``cuts`` (hole outlines
and signed distances), ``triangulate``, ``bends``, ``stamps``, ``sheet``
(:func:`stamped_sheet` and the element layers), ``shapes`` (named shapes and
plates), ``families``, ``nearregular`` (warped lattices), ``wall`` (a
tapered mug wall), ``cup`` (a closed cup with a handle), ``slab`` (a closed
slab with rounded edges, its lattice on the top face), ``parts`` (a row of
alike posts or arches standing on a closed slab, :func:`make_parts`), ``decimation``
(:func:`decimate`, :func:`make_decimated`: publishers' coarse meshes) and ``points``
(:func:`scan_points`: a scanner's point cloud of a surface).
"""

from .basis import lattice_error, reduce_generators
from .bends import BENDS, bend_sheet
from .closed import CLOSED_FAMILIES, make_closed
from .decimation import decimate, make_decimated
from .families import (DENSE_FRIEZE_FAMILIES, FAMILIES, FLARED_FAMILIES, FRIEZE_FAMILIES, FRIEZE_NEGATIVE_FAMILIES,
                       NEARREGULAR_FAMILIES, NEGATIVE_FAMILIES, make_family)
from .frieze import frieze_row
from .nearregular import lattice_drift
from .parts import PARTS_FAMILIES, PARTS_NEGATIVE_FAMILIES, make_parts
from .points import scan_points
from .rotational import ROTATIONAL_FAMILIES, ROTATIONAL_NEGATIVE_FAMILIES, make_rotational
from .shapes import NAMES, flat_plate, make, plate_with_hole, rolled_plate
from .sheet import stamped_sheet
from .stamps import STAMPS
from .truth import LatticeTruth, SyntheticShape

__all__ = [
    "SyntheticShape",
    "LatticeTruth",
    "NAMES",
    "FAMILIES",
    "NEGATIVE_FAMILIES",
    "CLOSED_FAMILIES",
    "NEARREGULAR_FAMILIES",
    "FLARED_FAMILIES",
    "FRIEZE_FAMILIES",
    "FRIEZE_NEGATIVE_FAMILIES",
    "DENSE_FRIEZE_FAMILIES",
    "STAMPS",
    "BENDS",
    "make",
    "make_family",
    "make_closed",
    "decimate",
    "scan_points",
    "make_decimated",
    "frieze_row",
    "ROTATIONAL_FAMILIES",
    "ROTATIONAL_NEGATIVE_FAMILIES",
    "make_rotational",
    "PARTS_FAMILIES",
    "PARTS_NEGATIVE_FAMILIES",
    "make_parts",
    "stamped_sheet",
    "bend_sheet",
    "reduce_generators",
    "lattice_error",
    "lattice_drift",
    "flat_plate",
    "rolled_plate",
    "plate_with_hole",
]
