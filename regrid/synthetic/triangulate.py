"""Irregular Delaunay triangulation of the flat sheet minus the cuts.

Jittered hexagonal samples plus straight boundary samples and the sampled cut
outlines are triangulated with :class:`scipy.spatial.Delaunay` (an irregular
triangulation, never grid connectivity); triangles inside a cut are dropped.
"""

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from .. import mesh as _mesh
from .cuts import cut_area_fraction, cuts_sdf

# Interior samples: hexagonal lattice jittered uniformly in a disc of this
# radius (fraction of the spacing); boundary samples are jittered along the
# boundary by _BOUNDARY_JITTER of their spacing.
_JITTER = 0.3
_BOUNDARY_JITTER = 0.2
# Interior samples closer than this (fraction of the spacing) to a boundary or
# a cut outline are dropped; the outline samples replace them.
_BAND = 0.5
# Net vertices per unit boundary length (in 1/spacing) that the band/outline
# replacement adds: outline samples (1) minus dropped band samples (~0.58).
_BOUNDARY_GAIN = 0.42
_HEX_AREA = np.sqrt(3.0) / 2.0
# Boundary and outline samples closer than this (fraction of the spacing) to a
# point where a star cut's outline crosses the sheet boundary are dropped.
_JUNCTION = 0.7


def _spacing_for(size, n_vertices, cuts):
    """Sample spacing so that the triangulation has about ``n_vertices`` vertices."""
    W, H = size
    frac = cut_area_fraction(size, cuts)
    area = W * H * (1.0 - frac)
    perimeter = 2 * (W + H)
    for cut in cuts:  # the outline length of the cuts, approximately
        if len(cut) == 0:
            continue
        perimeter += cut.perimeter()
    # n = area / (HEX h^2) + GAIN * perimeter / h  ->  quadratic in x = 1/h
    a = area / _HEX_AREA
    b = _BOUNDARY_GAIN * perimeter
    x = (-b + np.sqrt(b * b + 4 * a * n_vertices)) / (2 * a)
    return 1.0 / x


def triangulate_sheet(size, n_vertices, seed, cuts=()):
    """Irregular Delaunay triangulation of the rectangle minus the cuts.

    ``seed`` (int or SeedSequence) drives the sampling. The sample spacing is
    first predicted from the area and boundary length, then corrected once
    from the actual sample count (sampling is cheap; Delaunay runs once).

    Returns ``(P, F, h)``: (n, 2) points, (m, 3) CCW triangles (no
    unreferenced points; components are not filtered here) and the spacing.
    """
    cuts = [c for c in cuts if len(c)]
    h = _spacing_for(size, n_vertices, cuts)
    P = _sample_points(size, h, np.random.default_rng(seed), cuts)
    if abs(len(P) - n_vertices) > 0.01 * n_vertices:
        h *= np.sqrt(len(P) / n_vertices)
        P = _sample_points(size, h, np.random.default_rng(seed), cuts)
    F = Delaunay(P).simplices.astype(np.int64)
    a = P[F[:, 1]] - P[F[:, 0]]
    b = P[F[:, 2]] - P[F[:, 0]]
    area2 = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    F[area2 < 0] = F[area2 < 0][:, [0, 2, 1]]
    keep = np.abs(area2) > 1e-3 * h * h  # boundary slivers of collinear samples
    if cuts:
        centroid = P[F].mean(axis=1)
        keep &= cuts_sdf(cuts, centroid, 2 * h) >= 0
    F = F[keep]
    return compact_mesh(P, F) + (h,)


def _sample_points(size, h, rng, cuts):
    """Jittered hexagonal samples at spacing ``h``, straight boundary samples, cut outlines."""
    W, H = size
    dy = h * _HEX_AREA
    nrow = int(np.ceil(H / dy)) + 2
    ncol = int(np.ceil(W / h)) + 2
    jj, ii = np.meshgrid(np.arange(nrow), np.arange(ncol), indexing="ij")
    off = rng.uniform(0, h, size=2)
    x = (ii + 0.5 * (jj % 2)).ravel() * h - off[0]
    y = jj.ravel() * dy - off[1] * _HEX_AREA
    rad = _JITTER * h * np.sqrt(rng.uniform(size=x.size))
    ang = rng.uniform(0, 2 * np.pi, size=x.size)
    P = np.stack([x + rad * np.cos(ang), y + rad * np.sin(ang)], axis=1)
    m = _BAND * h
    P = P[(P[:, 0] > m) & (P[:, 0] < W - m) & (P[:, 1] > m) & (P[:, 1] < H - m)]

    # boundary samples, exactly on the rectangle edges (straight edges)
    edges = []
    for (x0, y0), (x1, y1) in (((0, 0), (W, 0)), ((W, 0), (W, H)), ((W, H), (0, H)), ((0, H), (0, 0))):
        L = np.hypot(x1 - x0, y1 - y0)
        n = max(1, int(round(L / h)))
        t = np.arange(n, dtype=float)
        t[1:] += rng.uniform(-_BOUNDARY_JITTER, _BOUNDARY_JITTER, size=n - 1)
        t /= n
        edges.append(np.stack([x0 + t * (x1 - x0), y0 + t * (y1 - y0)], axis=1))
    B = np.concatenate(edges)

    if cuts:
        reach = 2 * h
        P = P[cuts_sdf(cuts, P, reach) >= m]
        B = B[cuts_sdf(cuts, B, reach) >= m]
        outlines = []
        for k, cut in enumerate(cuts):
            O = cut.outline(h)
            O = O[(O[:, 0] > m) & (O[:, 0] < W - m) & (O[:, 1] > m) & (O[:, 1] < H - m)]
            others = [c for q, c in enumerate(cuts) if q != k]
            if others:
                O = O[cuts_sdf(others, O, reach) >= m]
            # the outline of a union of overlapping same-family cuts: keep samples
            # not strictly inside another cut of the family
            O = O[cut.sdf(O, reach=reach) >= -1e-9 * h]
            outlines.append(O)
        junctions = [c.junctions((W, H)) for c in cuts if hasattr(c, "junctions")]
        if junctions:
            # where an outline crosses the sheet boundary (star cuts only), the
            # crossing point is a sample and the boundary and outline samples
            # next to it give way, so the corner of the sheet there is exact
            J = np.concatenate(junctions)
            J = J[cuts_sdf(cuts, J, reach) >= -1e-9 * h]
            if len(J):
                tree = cKDTree(J)
                B = B[tree.query(B)[0] >= _JUNCTION * h]
                outlines = [O[tree.query(O)[0] >= _JUNCTION * h] if len(O) else O for O in outlines]
                outlines.append(J)
        return np.concatenate([B, P] + outlines)
    return np.concatenate([B, P])


def compact_mesh(P, F, *arrays):
    used = np.zeros(len(P), bool)
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    out = (P[used], remap[F].astype(np.int64))
    return out + tuple(a[used] for a in arrays) if arrays else out


def keep_largest_component(P, F):
    """Keep the largest connected component; returns ``(P, F, kept_vertex_mask)``."""
    P_kept, F_kept, old_index = _mesh.largest_submesh(P, F)
    mask = np.zeros(len(P), bool)
    mask[old_index] = True
    return P_kept, F_kept.astype(np.int64), mask
