"""Cuts: holes cut into the flat triangulation, with signed distances and sampled outlines.

A cut family answers ``sdf(points, reach=...)`` (signed distance, negative
inside, capped at ``reach``), ``outline(h)`` (samples exactly on the outline,
spacing about ``h``; the triangulation keeps them so rims are clean),
``perimeter()`` and ``len()``. Kinds: discs, rotated rectangles (both
:class:`Cuts`) and star-shaped polygons (:class:`StarCuts`).
"""

import numpy as np
from scipy.spatial import cKDTree


class Cuts:
    """A family of equal-kind cuts: discs (per-cut radius) or rotated rectangles."""

    def __init__(self, kind, centres, *, radii=None, half=None, angle=0.0):
        self.kind = kind
        self.centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        self.radii = None if radii is None else np.asarray(radii, dtype=float).reshape(-1)
        self.half = None if half is None else np.asarray(half, dtype=float)
        self.angle = float(angle)
        if kind == "disc":
            self.extent = float(self.radii.max()) if len(self.centres) else 0.0
        else:
            self.extent = float(np.hypot(*self.half))
        self._tree = cKDTree(self.centres) if len(self.centres) > 8 else None

    def __len__(self):
        return len(self.centres)

    def perimeter(self):
        """Total outline length (overlaps and parts outside the sheet included)."""
        if self.kind == "disc":
            return float(np.sum(2 * np.pi * self.radii))
        return len(self) * 4.0 * float(np.sum(self.half))

    def _local_sdf(self, d, idx):
        if self.kind == "disc":
            return np.linalg.norm(d, axis=-1) - self.radii[idx]
        c, s = np.cos(self.angle), np.sin(self.angle)
        q = np.stack([d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c], axis=-1)
        e = np.abs(q) - self.half
        outside = np.linalg.norm(np.maximum(e, 0.0), axis=-1)
        inside = np.minimum(np.max(e, axis=-1), 0.0)
        return outside + inside

    def sdf(self, points, *, reach):
        """Signed distance (negative inside) to the union of cuts, capped at ``reach``."""
        points = np.asarray(points, dtype=float)
        out = np.full(len(points), float(reach))
        if len(self.centres) == 0 or len(points) == 0:
            return out
        if self._tree is None:
            for k in range(len(self.centres)):  # at most 8 cuts
                out = np.minimum(out, self._local_sdf(points - self.centres[k], np.full(len(points), k)))
            return out
        kq = min(4, len(self.centres))
        dist, idx = self._tree.query(points, k=kq, distance_upper_bound=self.extent + reach)
        dist = dist.reshape(len(points), kq)
        idx = idx.reshape(len(points), kq)
        ok = np.isfinite(dist)
        safe = np.where(ok, idx, 0)
        d = points[:, None, :] - self.centres[safe]
        val = np.where(ok, self._local_sdf(d, safe), reach)
        return np.minimum(out, val.min(axis=1))

    def outline(self, h):
        """Samples on the cut outlines, spacing about ``h``."""
        if len(self.centres) == 0:
            return np.zeros((0, 2))
        if self.kind == "disc":
            pts = []
            for c, r in zip(self.centres, self.radii):  # a few discs; each vectorised
                n = max(8, int(np.ceil(2 * np.pi * r / h)))
                t = np.arange(n) * (2 * np.pi / n)
                pts.append(c + r * np.stack([np.cos(t), np.sin(t)], axis=1))
            return np.concatenate(pts)
        a, b = self.half
        na = max(2, int(np.ceil(2 * a / h)))
        nb = max(2, int(np.ceil(2 * b / h)))
        ta = np.linspace(-a, a, na + 1)
        tb = np.linspace(-b, b, nb + 1)[1:-1]
        local = np.concatenate([
            np.stack([ta, np.full_like(ta, -b)], 1), np.stack([ta, np.full_like(ta, b)], 1),
            np.stack([np.full_like(tb, -a), tb], 1), np.stack([np.full_like(tb, a), tb], 1),
        ])
        c, s = np.cos(self.angle), np.sin(self.angle)
        R = np.array([[c, s], [-s, c]])  # local -> flat: p = q @ R
        return (self.centres[:, None, :] + (local @ R)[None, :, :]).reshape(-1, 2)


class StarCuts:
    """Star-shaped polygonal cuts: holes with a radial profile about their centres.

    Parameters
    ----------
    centres : (n, 2) float array_like
        Hole centres.
    polygons : sequence of (M_k, 2) float arrays
        Outline of hole ``k``: vertex ``j`` lies at angle ``2 pi j / M_k``
        about ``centres[k]`` at a positive radius (counter-clockwise), so the
        polygon is star-shaped about its centre; see :func:`star_polygon`.

    Notes
    -----
    The signed distance is exact for the polygons: the distance is that to the
    nearest of the segments whose midpoints are the 4 nearest to the point
    (exact whenever ``reach`` exceeds the segment length, which is a small
    fraction of a millimetre here), and the sign comes from the sector test
    (the point's angle about the centre picks the one edge to test against).
    """

    kind = "star"

    def __init__(self, centres, polygons):
        self.centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        self.polygons = [np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons]
        if len(self.polygons) != len(self.centres):
            raise ValueError("one polygon per centre")
        if len(self.centres):
            A = np.concatenate(self.polygons)
            B = np.concatenate([np.roll(p, -1, axis=0) for p in self.polygons])
        else:
            A = B = np.zeros((0, 2))
        self._a, self._ab = A, B - A
        self._len2 = np.einsum("ij,ij->i", self._ab, self._ab)
        self._half = float(np.sqrt(self._len2.max())) / 2.0 if len(A) else 0.0
        self._tree = cKDTree(0.5 * (A + B)) if len(A) else None
        self.rmax = np.array([np.sqrt(np.max(np.sum((p - c) ** 2, axis=1)))
                              for p, c in zip(self.polygons, self.centres)])
        self.extent = float(self.rmax.max()) if len(self.rmax) else 0.0

    def __len__(self):
        return len(self.centres)

    def perimeter(self):
        """Total outline length."""
        return float(np.sum(np.sqrt(self._len2)))

    def inside(self, points, *, which=None):
        """(n,) bool: strictly inside one of the holes (or hole ``which`` only)."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.zeros(len(points), bool)
        ks = range(len(self.centres)) if which is None else [which]
        for k in ks:  # about a dozen holes, each vectorised over the points
            d = points - self.centres[k]
            cand = np.flatnonzero(np.einsum("ij,ij->i", d, d) <= self.rmax[k] ** 2)
            if len(cand):
                out[cand] |= inside_star(points[cand], self.centres[k], self.polygons[k])
        return out

    def distance(self, points, *, reach):
        """(n,) unsigned distance to the nearest outline, capped at ``reach``."""
        points = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.full(len(points), float(reach))
        if self._tree is None or len(points) == 0:
            return out
        kq = min(4, len(self._a))
        dist, idx = self._tree.query(points, k=kq, distance_upper_bound=float(reach) + self._half)
        dist = dist.reshape(len(points), kq)
        idx = idx.reshape(len(points), kq)
        ok = np.isfinite(dist)
        safe = np.where(ok, idx, 0)
        q = points[:, None, :] - self._a[safe]
        ab = self._ab[safe]
        s = np.clip(np.einsum("ijk,ijk->ij", q, ab) / self._len2[safe], 0.0, 1.0)
        r = q - s[..., None] * ab
        d = np.where(ok, np.sqrt(np.einsum("ijk,ijk->ij", r, r)), np.inf).min(axis=1)
        return np.minimum(out, d)

    def sdf(self, points, *, reach):
        """Signed distance (negative inside) to the union of holes, capped at ``reach``."""
        d = self.distance(points, reach=reach)
        return np.where(self.inside(points), -d, d)

    def junctions(self, size):
        """Points where the outlines cross the boundary of the rectangle ``[0, W] x [0, H]``."""
        W, H = size
        if not len(self._a):
            return np.zeros((0, 2))
        A, D = self._a, self._ab
        out = []
        for axis, value, span in ((0, 0.0, H), (0, W, H), (1, 0.0, W), (1, H, W)):
            a, d = A[:, axis] - value, D[:, axis]
            cross = (a * (a + d) < 0) | ((a == 0) & (d != 0))
            t = -a[cross] / d[cross]
            other = A[cross, 1 - axis] + t * D[cross, 1 - axis]
            ok = (other >= 0.0) & (other <= span)
            pts = np.empty((int(ok.sum()), 2))
            pts[:, axis] = value
            pts[:, 1 - axis] = other[ok]
            out.append(pts)
        return np.concatenate(out)

    def outline(self, h):
        """Samples on the hole outlines, equally spaced in arc length (about ``h``)."""
        if len(self.centres) == 0:
            return np.zeros((0, 2))
        pts = []
        for poly in self.polygons:  # a few holes; each vectorised
            closed = np.vstack([poly, poly[:1]])
            seg = np.linalg.norm(np.diff(closed, axis=0), axis=1)
            s = np.concatenate([[0.0], np.cumsum(seg)])
            n = max(8, int(np.ceil(s[-1] / h)))
            t = np.arange(n) * (s[-1] / n)
            pts.append(np.stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])], axis=1))
        return np.concatenate(pts)


def inside_star(points, centre, poly):
    """(n,) bool: strictly inside the star-shaped polygon (vertex ``j`` at angle ``2 pi j / M`` about ``centre``).

    The point's angle about the centre picks the one edge to test: the
    polygon is inside to the left of its counter-clockwise edges.
    """
    d = points - centre
    m = len(poly)
    t = np.mod(np.arctan2(d[:, 1], d[:, 0]), 2 * np.pi)
    j = np.minimum((t * (m / (2 * np.pi))).astype(np.int64), m - 1)
    v0, v1 = poly[j], poly[(j + 1) % m]
    e, q = v1 - v0, points - v0
    return e[:, 0] * q[:, 1] - e[:, 1] * q[:, 0] > 0


def star_radius(theta, r0, terms):
    """Radial profile ``r0 (1 + sum_k a_k cos(k theta + phase_k))``; ``terms`` rows ``(k, a_k, phase_k)``."""
    theta = np.asarray(theta, dtype=float)
    s = np.ones_like(theta)
    for k, a, ph in terms:
        s = s + a * np.cos(k * theta + ph)
    return r0 * s


def star_polygon(centre, r0, terms, n_vertices):
    """(n_vertices, 2) outline of a star-shaped hole: vertex ``j`` at angle ``2 pi j / n_vertices``."""
    theta = np.arange(n_vertices) * (2 * np.pi / n_vertices)
    r = star_radius(theta, r0, terms)
    return np.asarray(centre, dtype=float) + r[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)


def cuts_sdf(cuts, points, reach):
    out = np.full(len(points), float(reach))
    for cut in cuts:
        out = np.minimum(out, cut.sdf(points, reach=reach))
    return out


def cut_area_fraction(size, cuts):
    """Fraction of the flat rectangle inside the cuts (quadrature on a fine grid)."""
    W, H = size
    if not any(len(c) for c in cuts):
        return 0.0
    nx = 256  # area error ~ perimeter * W / nx / 2 per cut edge: < 0.3 % of the sheet
    ny = max(2, int(round(nx * H / W)))
    x = (np.arange(nx) + 0.5) * (W / nx)
    y = (np.arange(ny) + 0.5) * (H / ny)
    P = np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1).reshape(-1, 2)
    return float(np.mean(cuts_sdf(cuts, P, 1.0) < 0))


# --------------------------------------------------------------------------
# missing parts


def missing_part_cuts(size, fraction, rng, reserve):
    """A boundary bite (half disc) and two interior discs of total area ``fraction * W * H``."""
    W, H = size
    A = W * H * fraction
    centres, radii = [], []
    # the bite: a disc centred on a random side (60 % of the area)
    side = int(rng.integers(4))
    R = np.sqrt(2 * 0.6 * A / np.pi)
    L = W if side in (0, 2) else H
    other = H if side in (0, 2) else W
    R = min(R, 0.9 * other, 0.45 * L)
    t = rng.uniform(max(R, 0.25 * L), min(L - R, 0.75 * L)) if L - R > R else L / 2.0
    c = {0: (t, 0.0), 1: (W, t), 2: (t, H), 3: (0.0, t)}[side]
    centres.append(c)
    radii.append(R)
    bite_area = np.pi * R * R / 2.0
    # interior discs with the rest of the area, clear of everything by `reserve`:
    # two at first; when one does not fit, the remaining area is split into
    # twice as many smaller discs (a few rounds)
    rest = max(A - bite_area, 0.0)
    count = 2
    for _round in range(4):
        r = np.sqrt(rest / count / np.pi)
        if rest <= 0 or r <= 0 or W <= 2 * (r + reserve) or H <= 2 * (r + reserve):
            count *= 2
            continue
        placed = 0
        for _attempt in range(300 * count):  # rejection sampling of a few discs
            p = rng.uniform([r + reserve, r + reserve], [W - r - reserve, H - r - reserve])
            if all(np.hypot(*(p - np.asarray(q))) >= r + rq + reserve for q, rq in zip(centres, radii)):
                centres.append(tuple(p))
                radii.append(r)
                placed += 1
                if placed == count:
                    break
        rest -= placed * np.pi * r * r
        if placed == count:
            break
        count = 2 * (count - placed)
    return Cuts("disc", np.asarray(centres), radii=np.asarray(radii))
