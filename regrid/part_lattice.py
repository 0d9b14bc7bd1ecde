"""Alike parts whose feet stand on one 2D lattice: a rack of posts, a bed of pins, a crate's bottles.

Issue 23: a true 2D lattice is never reported as friezes. The parts stage
(:mod:`regrid.parts`) finds a group of alike parts and the geodesic
distances between their feet; :func:`feet_lattice` tells whether the feet
are the nodes of one lattice, before the group is searched for rows:

1. the feet are embedded in the plane by classical scaling of their
   geodesic distances (exact on a developable surface: a bent slab's top),
   and the embedding is trusted when it keeps the distances between
   neighbouring feet within :data:`~regrid.parts.ROW_GAP` of a pitch;
2. the first generator is the difference vector between feet that the most
   pairs of feet share (within ROW_GAP of its length; the shorter one on a
   tie), the second the most shared one at least 30 degrees off it;
3. each foot takes the nearest lattice indices, and origin and generators
   are fitted to them by least squares, twice; a foot is on the lattice
   when it lies within half of ROW_GAP of the shorter generator of its
   node (half: rows at one pitch whose shifts step unevenly by a tenth of
   it, a keyboard's, would fit ROW_GAP's lattice);
4. a lattice is the answer when at least :data:`LATTICE_SHARE` of the feet
   are on it, at distinct nodes, over at least two rows along each
   generator and at least two rows' worth of parts (``2 min_elements``).

Rows at one pitch whose shifts differ from row to row (a keyboard's) share
no second generator: few of their feet fit one lattice, and they stay rows.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .lattice import reduce_basis
from .lmds import classical_scaling

__all__ = ["LATTICE_SHARE", "PartLattice", "feet_lattice"]

#: Share of a group's feet on the lattice, at least (the rest, distractors, may still be rows).
LATTICE_SHARE = 0.9
_MIN_ANGLE = np.radians(30.0)  # the second generator's least angle to the first


@dataclass(frozen=True)
class PartLattice:
    """The lattice of a group's feet (:func:`feet_lattice`).

    members : (k,) int, the feet on it (rows of the distance matrix); ij : (k, 2) int, their nodes;
    uv : (k, 2), their plane coordinates; generators : (2, 2), reduced; origin : (2,);
    residual : RMS distance of the members from their nodes, of the shorter generator's length.
    """

    members: np.ndarray
    ij: np.ndarray
    uv: np.ndarray
    generators: np.ndarray
    origin: np.ndarray
    residual: float


def feet_lattice(D, *, min_elements, tolerance):
    """The :class:`PartLattice` of feet with geodesic distances `D`, or None (see the module docstring).

    Parameters
    ----------
    D : (k, k) float ndarray, symmetric, zero diagonal: geodesic distances between the feet.
    min_elements : int, fewest parts of a row (a lattice holds at least twice as many).
    tolerance : float, share of a length that distances and positions may be off (the rows' ROW_GAP).
    """
    D = np.asarray(D, float)
    k = len(D)
    if k < 2 * min_elements or not np.all(np.isfinite(D)):
        return None
    X = classical_scaling(0.5 * (D + D.T), 2)
    near = np.sort(D + np.diag(np.full(k, np.inf)), axis=1)[:, 0]
    pitch = float(np.median(near))
    if not pitch > 0:
        return None
    E = np.linalg.norm(X[:, None] - X[None], axis=2)
    close = (D > 0) & (D <= 2.5 * pitch)
    if np.abs(E[close] - D[close]).max(initial=0.0) > tolerance * pitch:
        return None  # the feet do not lie flat enough for one plane lattice
    G = _generators(X, pitch, tolerance)
    if G is None:
        return None
    origin = X[0].copy()
    for _ in range(2):
        ij = np.rint((X - origin) @ np.linalg.inv(G)).astype(np.int64)
        A = np.c_[np.ones(k), ij]
        fit = np.linalg.lstsq(A, X, rcond=None)[0]
        origin, G = fit[0], fit[1:]
    off = np.linalg.norm(X - origin - ij @ G, axis=1)
    short = float(np.linalg.norm(G, axis=1).min())
    on = off <= 0.5 * tolerance * short
    members = np.flatnonzero(on)
    nodes = {tuple(x) for x in ij[members]}
    if (len(members) < max(LATTICE_SHARE * k, 2 * min_elements) or len(nodes) < len(members)
            or len(np.unique(ij[members, 0])) < 2 or len(np.unique(ij[members, 1])) < 2):
        return None
    # the reduced basis, the nodes' indices in it, the first member at (0, 0)
    R = reduce_basis(G)
    ij_r = np.rint(ij[members] @ G @ np.linalg.inv(R)).astype(np.int64)
    ij_r -= ij_r.min(axis=0)
    uv = X[members]
    residual = float(np.sqrt(np.mean(off[members] ** 2)) / short)
    return PartLattice(members=members, ij=ij_r, uv=uv, generators=R, origin=(uv - ij_r @ R).mean(axis=0),
                       residual=residual)


def _generators(X, pitch, tolerance):
    """The two most shared difference vectors between feet (see the module docstring), or None."""
    d = (X[None] - X[:, None]).reshape(-1, 2)
    length = np.linalg.norm(d, axis=1)
    cand = d[(length >= 0.5 * pitch) & (length <= 2.5 * pitch)]
    if len(cand) == 0:
        return None
    lc = np.linalg.norm(cand, axis=1)
    count = cKDTree(d).query_ball_point(cand, r=tolerance * lc, return_length=True)
    order = np.lexsort((lc, -count))
    t1 = cand[order[0]]
    for i in order[1:]:
        t2 = cand[i]
        sin = abs(t1[0] * t2[1] - t1[1] * t2[0]) / (np.linalg.norm(t1) * np.linalg.norm(t2))
        if sin >= np.sin(_MIN_ANGLE) and count[i] >= 2:
            return np.array([t1, t2])
    return None
