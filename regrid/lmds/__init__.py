"""Surface flattening by landmark MDS (paper section 3.1).

The surface is sampled at ``m`` farthest-point landmarks, the ``m x n``
fast-marching distance matrix from them is computed once, the landmarks are
embedded in the plane by classical scaling followed by SMACOF (least-squares
MDS, eq. 2-3), and every other vertex is placed by the landmark-MDS
interpolation formula of de Silva & Tenenbaum (the paper's formula after
eq. 3), optionally refined by a few local stress-majorisation steps against
its nearest landmarks.

Extensions over the paper, all aimed at keeping the planar metric equal to the
intrinsic one on real scans:

* distances are computed on a *denoised copy* of the surface (outlier spikes
  replaced, a few Taubin steps), so that measurement noise does not inflate
  geodesic lengths; the coordinates returned are for the original vertices;
* interior holes are closed by virtual triangles (rings shrunk towards the
  hole's centre) used only for the distances, so geodesics cross windows
  instead of bending around them;
* landmark pairs whose geodesic runs along the (outer) boundary are dropped
  from the stress, the topologically constrained MDS of Rosman et al. (paper
  ref. [38]), which removes the distortion of sheets with bites out of their
  edge; the remaining pairs are fitted by weighted SMACOF.

Modules, by job: :mod:`.mds` (classical scaling, its eigen-solver, SMACOF),
:mod:`.surface` (cleaning, denoising, hole closing), :mod:`.constraint` (the
boundary test), :mod:`.anchored` (anchor rows and bounded fronts on large
meshes), :mod:`.coarse` (the clustered copy of a fine mesh),
:mod:`.interpolation` (placing every vertex) and :mod:`.flattening`
(:func:`flatten`, a sequence of named steps).
"""

from .flattening import MIN_LANDMARKS, FlatteningPrefix, flatten, flatten_prefix, flattenable_vertices, flattening_distortion
from .interpolation import interpolate
from .mds import classical_scaling, smacof

__all__ = ["flatten", "flatten_prefix", "FlatteningPrefix", "flattening_distortion", "flattenable_vertices", "classical_scaling", "smacof", "interpolate", "MIN_LANDMARKS"]
