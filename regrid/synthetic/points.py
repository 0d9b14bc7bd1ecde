"""A point cloud of a surface as a scanner delivers one: points on the surface about evenly spaced, no faces."""

import numpy as np

from .._checks import check_int, check_mesh
from ..mesh import face_areas

__all__ = ["scan_points"]

#: Uniform samples drawn per point kept: enough that nearly every voxel on the surface holds one.
_OVERSAMPLING = 6


def scan_points(V, F, *, n_points, seed=0):
    """About `n_points` points on the surface ``V, F``, one per voxel of a dense uniform sample.

    Parameters
    ----------
    V, F : (n, 3) float and (m, 3) int ndarrays
        The surface.
    n_points : int
        Points wanted (at least 3); the voxel edge is ``sqrt(area / n_points)``.
    seed : int, default=0

    Returns
    -------
    (k, 3) float64 ndarray
        ``k`` is within a few tenths of `n_points` (the voxels a curved
        surface crosses). The points keep the order in which they were drawn.

    Notes
    -----
    A structured-light or laser scanner samples a surface on its image grid:
    about evenly, with no two points much closer than the spacing. Uniform
    random points (a Poisson process) have clusters and gaps, and ball
    pivoting leaves the gaps as holes (a file sorter scan: 29 components,
    half its area); one point per voxel of ``_OVERSAMPLING * n_points``
    uniform samples spaces them like a scanner's (the same scan: one
    component, all of its area).

    Examples
    --------
    >>> from regrid import synthetic
    >>> s = synthetic.make("square", n_vertices=3000)
    >>> P = scan_points(s.V, s.F, n_points=2000)
    >>> bool(1500 < len(P) < 2600)
    True
    """
    V, F = check_mesh(V, F, "scan_points")
    n_points = check_int(n_points, "n_points", "scan_points", min=3)
    seed = check_int(seed, "seed", "scan_points", min=0)
    rng = np.random.default_rng(seed)
    area = face_areas(V, F)
    n = _OVERSAMPLING * n_points
    face = rng.choice(len(F), n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    a, b, c = V[F[face, 0]], V[F[face, 1]], V[F[face, 2]]
    dense = a + u[:, None] * (b - a) + v[:, None] * (c - a)
    voxel = np.sqrt(area.sum() / n_points)
    _, first = np.unique(np.floor(dense / voxel).astype(np.int64), axis=0, return_index=True)
    return dense[np.sort(first)]
