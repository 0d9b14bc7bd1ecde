"""Decimated variants: a shape at a few thousand vertices with long thin triangles, its truth carried over.

Meshes published on the web are often decimated: a few thousand vertices,
two to four edges across an element, triangles stretched along the flat
directions. :func:`decimate` gives such a variant of a shape with a planar
``flat`` chart (every :func:`regrid.synthetic.make_family` shape and the
named shapes of :func:`regrid.synthetic.make`): it keeps a *subset* of the
vertices, picked on a stretched grid, and triangulates them again
(Delaunay in the flat domain), so every kept vertex is exactly where it was
and its truth (``flat``, ``base``, ``normals``, ``structured`` and the
lattices' masks) is that of the original vertex; the nodes are unchanged.
"""

from dataclasses import replace

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from .. import mesh as _mesh
from .._checks import check_choice, check_int, raise_parameter_error
from .closed import build_closed
from .families import FAMILIES, NEARREGULAR_FAMILIES, NEGATIVE_FAMILIES, make_family
from .triangulate import compact_mesh, keep_largest_component

__all__ = ["decimate", "make_decimated"]

_CALLER = "decimate"
_ASPECT = (3.0, 6.0)  # drawn: cell length / cell width of the stretched grid
_DENSITY = (2.0, 4.0)  # drawn: kept vertices per area on the elements / on the plain parts
_EDGES_PER_ELEMENT = (2.0, 4.0)  # make_decimated: element diameter / mean edge length, drawn
_VERTICES = (2_000, 10_000)  # make_decimated: vertex counts it may choose
_PROBE = 4_000  # make_decimated: the first decimation, which measures edges per element


def _inside(points, flat, F, tree, k=12):
    """Whether each point lies in a triangle of the flat mesh ``flat, F`` (``tree``: of the face centroids)."""
    _, near = tree.query(points, k=min(k, len(F)))
    A, B, C = flat[F[near, 0]], flat[F[near, 1]], flat[F[near, 2]]
    p = points[:, None, :]
    d = (B[..., 0] - A[..., 0]) * (C[..., 1] - A[..., 1]) - (B[..., 1] - A[..., 1]) * (C[..., 0] - A[..., 0])
    l1 = ((B[..., 0] - p[..., 0]) * (C[..., 1] - p[..., 1]) - (B[..., 1] - p[..., 1]) * (C[..., 0] - p[..., 0])) / d
    l2 = ((C[..., 0] - p[..., 0]) * (A[..., 1] - p[..., 1]) - (C[..., 1] - p[..., 1]) * (A[..., 0] - p[..., 0])) / d
    tol = -1e-9
    return np.any((l1 >= tol) & (l2 >= tol) & (1 - l1 - l2 >= tol), axis=1)


def _pick(flat, cell_along, cell_across, direction, offset, candidates):
    """(n,) mask: of the `candidates` (mask), the one nearest the centre of each occupied cell of a stretched grid."""
    ids = np.flatnonzero(candidates)
    c, s = np.cos(direction), np.sin(direction)
    P = flat[ids]
    u = np.c_[(P[:, 0] * c + P[:, 1] * s) / cell_along, (-P[:, 0] * s + P[:, 1] * c) / cell_across] + offset
    cell = np.floor(u)
    d = np.sum((u - cell - 0.5) ** 2, axis=1)
    key = cell[:, 0] * 1e7 + cell[:, 1]
    order = np.lexsort((d, key))
    first = np.r_[True, key[order][1:] != key[order][:-1]] if len(order) else np.zeros(0, bool)
    chosen = np.zeros(len(flat), bool)
    chosen[ids[order[first]]] = True
    return chosen


def decimate(shape, n_vertices, *, seed=0):
    """A decimated variant of `shape`: about `n_vertices` of its vertices, long thin triangles, the same truth.

    Parameters
    ----------
    shape : SyntheticShape
        A shape whose ``flat`` is a planar chart of the whole mesh (finite
        everywhere: :func:`make_family` and :func:`make` shapes; closed
        shapes are not supported).
    n_vertices : int
        Target vertex count (within 3 %), ``100 <= n_vertices <= len(shape.V) / 2``.
    seed : int, default=0
        Seed of the stretch (aspect 3-6, direction 0-180 degrees), of the
        density on the elements (2-4 times that on the plain parts) and of
        the grid's phase.

    Returns
    -------
    SyntheticShape
        The same shape on a subset of its vertices: ``V``, ``flat``,
        ``base``, ``normals`` and ``structured`` (and each lattice's
        ``structured``) are those of the kept vertices, ``F`` their new
        triangulation (Delaunay in ``flat``, the triangles outside the
        original domain dropped, the largest component kept), nodes and
        generators unchanged. ``params["decimation"]`` records ``seed``,
        ``aspect``, ``direction_deg``, ``density``, the cell size and the
        measured ``element_edge`` (mean length of the edges with both ends
        in an element's support), ``edges_per_element`` (element diameter
        ``2 stamp_radius`` over ``element_edge``), ``mean_edge`` and
        ``median_aspect`` (longest edge over the height on it, per
        triangle, on the base surface).

    Raises
    ------
    InvalidParameterError
        For a shape without a planar ``flat``, or a bad `n_vertices` or `seed`.

    Notes
    -----
    Each kept vertex is one of the originals, picked as the one nearest the
    centre of its cell of a grid stretched ``aspect`` times along a random
    direction (cells ``density`` times smaller on the elements: a
    quadric-error decimation keeps more of the relief), plus every few
    vertices of the outline (about one per cell width); the triangles of a
    stretched point set are stretched too, as a publisher's decimation
    leaves them on flat parts; a band one cell long along the outline is
    kept dense too. Triangles reaching outside the original domain are
    dropped, so the domain shrinks where cells are coarse next to a concave
    outline. Measured (seeds 0-3, from 20000 vertices, 2000-9000 kept):
    manifold, the count within 3 %, the area within 1.1 % and the same
    holes on every family but ``"holes_family"``, whose star tips cost
    4.2 % of the area at 2000 vertices, 2.8 % at 3000 (once a neck, merging
    a hole with the outline), 1.5 % at 5000 and 0.3 % at 9000.

    Examples
    --------
    >>> from regrid import synthetic
    >>> s = synthetic.make_family("nearregular_family", seed=0, n_vertices=4000)
    >>> d = synthetic.decimate(s, 1500, seed=0)
    >>> abs(len(d.V) - 1500) <= 45, d.params["decimation"]["median_aspect"] > 2
    (True, True)
    """
    flat = np.asarray(getattr(shape, "flat", np.zeros((0, 2))), dtype=float)
    if flat.ndim != 2 or len(flat) != len(shape.V) or not np.all(np.isfinite(flat)):
        raise_parameter_error("shape", _CALLER, "a SyntheticShape with a planar flat chart (finite everywhere)",
                              shape.name)
    n_vertices = check_int(n_vertices, "n_vertices", _CALLER, min=100, max=len(shape.V) // 2)
    seed = check_int(seed, "seed", _CALLER, min=0)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 27]))
    aspect = float(rng.uniform(*_ASPECT))
    direction = float(rng.uniform(0.0, np.pi))
    offset = rng.uniform(size=2)
    density = float(rng.uniform(*_DENSITY))
    relief = _relief(shape)
    F0 = np.asarray(shape.F)
    loops = _mesh.boundary_loops(F0)
    rim = cKDTree(flat[np.concatenate(loops)]) if loops else cKDTree(flat[:1] + np.inf)
    area = float(np.sum(np.abs(_mesh.face_areas(np.c_[flat, np.zeros(len(flat))], F0))))
    h = np.sqrt(area / n_vertices)  # cell area per kept vertex
    for _ in range(8):  # the cell size from the area, then corrected from the count
        along, across = h * np.sqrt(aspect), h / np.sqrt(aspect)
        # dense on the elements and along the outline (long triangles there would cut its concave parts)
        dense = relief | (rim.query(flat, distance_upper_bound=along)[0] <= along)
        keep = _pick(flat, along, across, direction, offset, ~dense)
        keep |= _pick(flat, along / np.sqrt(density), across / np.sqrt(density), direction, offset, dense)
        keep[_outline_samples(flat, loops, across * 1.5)] = True
        n = int(np.count_nonzero(keep))
        if abs(n - n_vertices) <= 0.01 * n_vertices:
            break
        h *= np.sqrt(n / n_vertices)
    idx = np.flatnonzero(keep)
    P = flat[idx]
    F = Delaunay(P).simplices.astype(np.int64)
    a, b = P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]
    area2 = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    F[area2 < 0] = F[area2 < 0][:, [0, 2, 1]]
    # inside the original domain: the centroid and points along every edge
    tree = cKDTree(flat[F0].mean(axis=1))
    t = np.array([0.25, 0.5, 0.75])
    probes = [P[F].mean(axis=1)] + [P[F[:, i]] + tt * (P[F[:, (i + 1) % 3]] - P[F[:, i]]) for i in range(3) for tt in t]
    ok = np.abs(area2) > 1e-6 * across * along
    for q in probes:
        ok &= _inside(q, flat, F0, tree)
    F = _manifold(F[ok], len(P))
    sub, F, _ = keep_largest_component(*compact_mesh(idx, F))
    return _subset(shape, sub, F, seed=seed, aspect=aspect, direction=direction, cell=(along, across),
                   density=density)


def make_decimated(name, *, seed, n_fine=40_000):
    """A decimated family shape: 2K-10K vertices, 2-4 edges across an element, long thin triangles.

    Parameters
    ----------
    name : str
        A :func:`make_family` family (:data:`FAMILIES`, :data:`NEGATIVE_FAMILIES`
        or :data:`NEARREGULAR_FAMILIES`), or ``"cup_family"``.
    seed : int
        Seed of the family draw, of the edges per element (drawn in [2, 4])
        and of the stretch.
    n_fine : int, default=40000
        Vertices of the family shape that is decimated (at least 4000;
        the decimated count is at most half of it). Not used for
        ``"cup_family"``.

    Returns
    -------
    SyntheticShape
        :func:`decimate` of ``make_family(name, seed=seed, n_vertices=n_fine)``
        at the vertex count in [2000, min(10000, n_fine / 2)] that gives the drawn edges per
        element (``params["decimation"]["edges_per_element_target"]``; met
        within about 10 % unless the count hits a bound, then the bound).
        ``"cup_family"`` has no planar chart: it is built again at that
        count with its rings stretched along the profile (aspect 3-6: rings
        ``sqrt(aspect)`` times farther apart, their vertices as many times
        closer), the same draw as ``make_closed("cup_family", seed=seed)``
        otherwise, so its truth is exact.

    Raises
    ------
    InvalidParameterError
        For an unknown `name` or a bad `seed` or `n_fine`.

    Examples
    --------
    >>> from regrid import synthetic
    >>> d = synthetic.make_decimated("nearregular_family", seed=1, n_fine=4_000)
    >>> abs(len(d.V) - 2000) <= 60, d.params["decimation"]["n_fine"]
    (True, 4000)
    """
    check_choice(name, "name", "make_decimated", FAMILIES + NEGATIVE_FAMILIES + NEARREGULAR_FAMILIES + ("cup_family",))
    seed = check_int(seed, "seed", "make_decimated", min=0)
    n_fine = check_int(n_fine, "n_fine", "make_decimated", min=4_000)
    target = float(np.random.default_rng(np.random.SeedSequence([seed, 28])).uniform(*_EDGES_PER_ELEMENT))
    if name == "cup_family":
        aspect = float(np.random.default_rng(np.random.SeedSequence([seed, 27])).uniform(*_ASPECT))
        probe = build_closed(name, seed, _PROBE, aspect)
        epe = _measured(probe.V, probe.F, probe.stamp_radius, probe.base, _relief(probe))["edges_per_element"]
        n = int(np.clip(round(len(probe.V) * (target / epe) ** 2), *_VERTICES))
        out = probe if n == _PROBE else build_closed(name, seed, n, aspect)
        out.params["decimation"] = dict(_measured(out.V, out.F, out.stamp_radius, out.base, _relief(out)), seed=seed,
                                        aspect=aspect, stretched="along the profile")
    else:
        shape = make_family(name, seed=seed, n_vertices=n_fine)
        n_probe = min(_PROBE, len(shape.V) // 2)
        probe = decimate(shape, n_probe, seed=seed)
        epe = probe.params["decimation"]["edges_per_element"]
        # the mean edge scales as 1 / sqrt(vertex count)
        n = int(np.clip(round(len(probe.V) * (target / epe) ** 2), _VERTICES[0], min(_VERTICES[1], len(shape.V) // 2)))
        out = probe if n == n_probe else decimate(shape, n, seed=seed)
        out.params["decimation"]["n_fine"] = n_fine
    out.params["decimation"]["edges_per_element_target"] = target
    return out


def _outline_samples(flat, loops, spacing):
    """Ids of outline vertices about `spacing` apart along each boundary loop (every loop keeps 3 at least)."""
    out = []
    for loop in loops:
        L = np.asarray(loop)
        seg = np.linalg.norm(flat[np.roll(L, -1)] - flat[L], axis=1)
        arc = np.r_[0.0, np.cumsum(seg)[:-1]]
        total = float(seg.sum())
        k = max(3, int(round(total / spacing)))
        marks = np.searchsorted(arc, np.arange(k) * total / k)
        out.append(L[np.unique(np.minimum(marks, len(L) - 1))])
    return np.concatenate(out) if out else np.zeros(0, np.int64)


def _manifold(F, n):
    """Drop triangles at bow-tie vertices (more than two outline edges) until there are none.

    At a bow-tie the triangles with two outline edges (ears) go first; a
    bow-tie without ears loses all its triangles.
    """
    for _ in range(20):
        E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        _, inv, counts = np.unique(E[:, 0] * n + E[:, 1], return_inverse=True, return_counts=True)
        on_outline = counts[inv] == 1
        deg = np.bincount(E[on_outline].ravel(), minlength=n)
        touch = (deg[F] > 2).any(axis=1)
        if not touch.any():
            return F
        ears = touch & (on_outline.reshape(3, -1).sum(axis=0) >= 2)
        F = F[~(ears if ears.any() else touch)]
    return F


def _relief(shape):
    """(n,) bool: vertices the elements displace (their support), where decimation keeps more vertices."""
    h = np.einsum("ij,ij->i", shape.V - shape.base, shape.normals)
    return np.abs(h) > 1e-9 * shape.elevation


def _subset(shape, vertices, F, *, seed, aspect, direction, cell, density):
    """`shape` restricted to the original `vertices` with the new triangles `F` (indices into `vertices`)."""
    V = shape.V[vertices]
    lattices = tuple(replace(lat, structured=np.asarray(lat.structured)[vertices]) for lat in shape.lattices)
    params = dict(shape.params)
    params["decimation"] = dict(
        _measured(V, F, shape.stamp_radius, shape.base[vertices], _relief(shape)[vertices]), seed=seed,
        n_vertices=int(len(vertices)), aspect=aspect, direction_deg=float(np.degrees(direction)),
        cell=[float(c) for c in cell], density=density)
    return replace(shape, V=V, F=F, flat=shape.flat[vertices], base=shape.base[vertices],
                   normals=shape.normals[vertices], structured=np.asarray(shape.structured)[vertices],
                   edge_length=_mesh.mean_edge_length(V, F), params=params, lattices=lattices)


def _measured(V, F, stamp_radius, base, relief):
    """``mean_edge``, ``element_edge`` (mean length of the edges on elements: both ends in an element's
    support), ``edges_per_element`` (element diameter / element_edge) and ``median_aspect`` of a mesh."""
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    length = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    on = relief[E[:, 0]] & relief[E[:, 1]]
    element_edge = float(length[on].mean()) if np.count_nonzero(on) >= 10 else float(length.mean())
    return {"mean_edge": float(length.mean()), "element_edge": element_edge,
            "edges_per_element": float(2 * stamp_radius / element_edge) if stamp_radius else None,
            "median_aspect": _median_aspect(base, F)}


def _median_aspect(P, F):
    """Median over the triangles (points P, 3D) of longest edge / height on it."""
    e = np.stack([np.linalg.norm(P[F[:, (i + 1) % 3]] - P[F[:, i]], axis=1) for i in range(3)], axis=1)
    area = 0.5 * np.linalg.norm(np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]), axis=1)
    longest = e.max(axis=1)
    return float(np.median(longest / (2 * area / longest)))
