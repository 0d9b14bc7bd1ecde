"""Rings of parts: alike parts whose feet stand at equal angles on one circle, or on concentric circles.

:func:`feet_rings` takes the feet of one group of alike parts (a bolt
circle's posts, a crown's points, two rings of pins on a flange) with the
geodesic distances between them and returns the rotational grids they
make, or none:

1. the plane: the feet's best plane (principal axes);
2. the centre: the algebraic circle fit of every foot in that plane; for
   feet on concentric rings, each at equal angles, the fit's centre is
   their common centre (the fit is unique and the set is symmetric under
   the ring's rotation);
3. the rings: all the feet in one ring when they pass step 4 as one;
   else the feet sorted by their distance to that centre, split where one
   distance exceeds the one before by more than the tolerance, and the
   centre fitted again to all of those rings at once (one radius per ring,
   linear least squares);
4. the checks, each ring on its own: every foot within the tolerance of its
   ring's radius, every angular gap within the tolerance of ``2 pi / k``,
   the geodesic distances between neighbours within the tolerance of their
   median; ``k`` in :data:`RING_ORDERS`. Every foot must lie in a ring
   that passes, or there is no grid;
5. the grids: rings of the same order are one grid (``ij = [k, ring]``,
   rings inner first), ``k`` counted from the inner ring's first foot in
   angle order, each outer ring's from its own foot nearest that angle at
   its own phase (rings may be staggered); rings of different orders are
   grids of their own.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["RING_ORDERS", "FeetRings", "feet_rings"]

#: Fewest and most alike parts of a ring (the orders of a rotational grid: an order below 5 is no grid).
RING_ORDERS = (5, 64)


@dataclass(frozen=True)
class FeetRings:
    """One rotational grid of feet (:func:`feet_rings`): rings of one order about one centre.

    members : (m,) indices of the feet, ring by ring (inner first), each ring in its ``k`` order;
    ij : (m, 2) ``[k, ring]``; uv : (m, 2) the feet in their plane about the centre;
    centre_xyz : (3,) the centre in space (in the feet's plane, not on the surface);
    radii : (rings,) each ring's radius; order : feet per ring;
    angle_gaps : (m,) each foot's angle to the next in its ring (radians);
    geodesic_gaps : (m,) the geodesic distance to the next in its ring.
    """

    members: np.ndarray
    ij: np.ndarray
    uv: np.ndarray
    centre_xyz: np.ndarray
    radii: np.ndarray
    order: int
    angle_gaps: np.ndarray
    geodesic_gaps: np.ndarray


def feet_rings(X, D, *, min_elements, tolerance):
    """The rotational grids of feet `X` ((k, 3)) when every foot stands in a ring, else ``[]`` (module notes).

    Parameters
    ----------
    X : (k, 3) the feet; D : (k, k) geodesic distances between them.
    min_elements : int
        Fewest feet of a ring (and at least ``RING_ORDERS[0]``).
    tolerance : float
        Relative tolerance of radii, angular gaps and geodesic gaps.

    Returns
    -------
    list of FeetRings
        One per order, the most feet first.

    Examples
    --------
    >>> t = 2 * np.pi * np.arange(6) / 6
    >>> ring = np.c_[np.cos(t), np.sin(t), np.zeros(6)]
    >>> X = np.r_[ring, 2 * ring]
    >>> D = np.linalg.norm(X[:, None] - X[None], axis=2)
    >>> [(g.order, len(g.radii)) for g in feet_rings(X, D, min_elements=4, tolerance=0.12)]
    [(6, 2)]
    """
    X = np.asarray(X, float)
    D = np.asarray(D, float)
    k = len(X)
    low = max(RING_ORDERS[0], int(min_elements))
    if k < low:
        return []
    mid = X.mean(axis=0)
    basis = np.linalg.svd(X - mid)[2][:2]
    P = (X - mid) @ basis.T
    centre = _circle_centre(P)
    if centre is None:
        return []
    whole = _ring(P - centre, D, np.arange(k), tolerance) if k <= RING_ORDERS[1] else None
    if whole is not None:  # every foot in one ring
        checked = [whole]
    else:
        r = np.hypot(*(P - centre).T)
        order = np.argsort(r)
        cuts = np.flatnonzero(r[order][1:] > (1.0 + tolerance) * r[order][:-1]) + 1
        rings = np.split(order, cuts)
        if len(rings) < 2 or any(not low <= len(ring) <= RING_ORDERS[1] for ring in rings):
            return []
        centre = _concentric_centre(P, rings)
        checked = [_ring(P - centre, D, ring, tolerance) for ring in rings]
        if any(c is None for c in checked):
            return []
    centre_xyz = mid + centre @ basis
    out = []
    for n in sorted({len(c[0]) for c in checked}, reverse=True):
        same = [c for c in checked if len(c[0]) == n]  # inner first: rings are sorted by radius
        out.append(_grid(P - centre, same, centre_xyz, n))
    return out


def _circle_centre(P):
    """The centre of the algebraic (least-squares) circle through the points `P` ((k, 2)), or None."""
    a, b, d = np.linalg.lstsq(np.c_[P, np.ones(len(P))], -(P * P).sum(axis=1), rcond=None)[0]
    centre = -0.5 * np.array([a, b])
    return centre if float(centre @ centre - d) > 0 else None


def _concentric_centre(P, rings):
    """One centre for the rings (index arrays into `P`), each with a radius of its own: ``|p|^2 = 2 p.c + e_j``."""
    A = np.zeros((len(P), 2 + len(rings)))
    A[:, :2] = 2.0 * P
    for j, ring in enumerate(rings):
        A[ring, 2 + j] = 1.0
    return np.linalg.lstsq(A, (P * P).sum(axis=1), rcond=None)[0][:2]


def _ring(uv, D, ring, tolerance):
    """``(ring in angle order, radius, angle gaps, geodesic gaps)`` when the feet `ring` pass step 4, else None."""
    n = len(ring)
    rr = np.hypot(*uv[ring].T)
    R = float(rr.mean())
    if not R > 0 or np.abs(rr / R - 1.0).max() > tolerance:
        return None
    theta = np.arctan2(uv[ring, 1], uv[ring, 0])
    by_angle = np.argsort(theta)
    gaps = np.diff(np.r_[theta[by_angle], theta[by_angle[0]] + 2.0 * np.pi])
    if np.abs(gaps * n / (2.0 * np.pi) - 1.0).max() > tolerance:
        return None
    ring = ring[by_angle]
    geo = D[ring, np.roll(ring, -1)]
    if not np.all(np.isfinite(geo) & (geo > 0)) or np.abs(geo / np.median(geo) - 1.0).max() > tolerance:
        return None
    return ring, R, gaps, geo


def _grid(uv, rings, centre_xyz, n):
    """The FeetRings of `rings` (step 4's tuples, inner first, each of `n` feet): ``k`` aligned across rings."""
    step = 2.0 * np.pi / n
    start = float(np.arctan2(*uv[rings[0][0][0], ::-1]))
    members, ij, agaps, ggaps = [], [], [], []
    for j, (ring, _, gaps, geo) in enumerate(rings):
        rel = np.mod(np.arctan2(uv[ring, 1], uv[ring, 0]) - start, 2.0 * np.pi)
        phase = np.angle(np.mean(np.exp(1j * n * rel))) / n  # the ring's own phase
        phase += step if phase < -0.25 * step else 0.0  # in [-step/4, 3 step/4): a staggered ring half a step on
        first = int(np.argmin(np.mod(np.rint((rel - phase) / step), n)))
        roll = np.roll(np.arange(n), -first)
        members.append(ring[roll])
        ij.append(np.c_[np.arange(n), np.full(n, j)])
        agaps.append(gaps[roll])
        ggaps.append(geo[roll])
    members = np.concatenate(members)
    return FeetRings(members=members, ij=np.concatenate(ij).astype(np.int64), uv=uv[members].copy(),
                     centre_xyz=np.asarray(centre_xyz, float), radii=np.array([c[1] for c in rings]), order=n,
                     angle_gaps=np.concatenate(agaps), geodesic_gaps=np.concatenate(ggaps))
