"""Closed and periodic surfaces with exact lattice truth: tubes, capped cylinders, tyres and patterned tori.

A lattice on a cylinder (or on the tread band of a tyre) wraps: going once
around the surface is a lattice vector, the *wrap*. These shapes are built
from a periodic triangulation (no seam: every vertex once, the triangles
across the cut joined), so a lattice detector must find the wrap itself.

- ``"tube_family"``: an open tube (an annulus: two boundary loops) of radius
  ``C / 2 pi`` and length 6-9 lattice spacings, elements on an oblique
  lattice whose wrap ``a t1 + b t2`` (``a`` in 12-18, ``b`` in 1-4, so the
  lattice runs helically) is the circumference.
- ``"capped_family"``: the same tube closed by two plain flat caps (a closed
  surface of genus 0); the caps carry no element.
- ``"tyre_family"``: a torus (closed, genus 1) of tube radius ``r`` and
  centre-line radius 3-4 ``r``, tread elements on the outer band of the
  cross-section (half-width 20-26 degrees, 2.3-3 lattice spacings wide) on
  a lattice in the two angle directions, wrapping around the circumference,
  two rows across at least (a phase that leaves room for one row is moved
  half a row across). The band's metric varies with the distance from the axis; the truth's
  generators are those at the band's mean radius, within 1.7 % of the local
  lattice anywhere on it.
- ``"torus_family"``: a torus patterned all over: elements on a lattice in
  the two angle directions (``na`` around the axis, ``nb`` around the tube,
  each row around the tube shifted by ``k / nb`` of a cell, so both wraps
  are lattice vectors). A torus is not developable: the spacing around the
  axis grows from the inner to the outer equator (by ``(R + r) / (R - r)``,
  1.7-2x), so no flattening carries one lattice; each small chart sees a
  nearly regular one. The truth's generators are the lattice's at the inner
  equator (the shortest spacing), so a match tolerance in their units is a
  fraction of the local spacing everywhere; ``params["wrap"]`` is None.
- ``"cup_family"``: a solid cup's closed surface with a handle (genus 1;
  see :mod:`regrid.synthetic.cup`): inner floor, inner wall, rounded rim,
  outer wall and underside, a surface of revolution with filleted corners,
  and a tube from the wall's plain band above the rows to the one below;
  6-10 staggered rows of round beads on the middle band of the outer wall
  only, the same count in every row (so the rows close around the wall:
  ``params["wrap"]``), the wall a cone (two thirds of the draws: the pitch
  along a row drifting 8.5-11.5 % from the bottom row to the top, as on
  ``"tapered_wall_family"``) or a cylinder. Near-regular truth
  (``local_generators``, ``drift``, ``ij``); ``flat`` is the outer wall's
  development (NaN elsewhere).
- ``"slab_family"``: a closed slab (genus 0; see :mod:`regrid.synthetic.slab`)
  like a scanned keyboard, tile set or tray: a rounded rectangle in plan
  (aspect 1.2-3), 0.08-0.2 of its width thick, every edge rounded by a
  fillet of 0.3-0.5 of the thickness (no crease); bumps, dimples or square
  keys on a square, hexagonal or oblique lattice on the top face only,
  6-14 spacings along and 3 or more across, inside a plain margin of at
  least one spacing; the sides and the bottom plain. Regular truth (with
  ``ij``); ``flat`` is the top face's ``(x, y)`` (NaN off its flat part);
  no wrap.

Negatives (``elements``, :data:`ELEMENTS`): the same surface with no element
(``"plain"``, every family), with about as many elements as the lattice has
at random (Poisson-disc) positions in the same region, pairwise at least 0.8
of the lattice's shortest spacing apart (``"random"``; tubes, capped tubes,
tyres, tori and slabs), or an irregular bond (``"bond"``; tubes, capped tubes and
tyres): courses around the surface one shortest spacing apart, elements at
random positions along each (gaps of 1.1-2.3 spacings, as ``bond_family``),
periodic across the courses only. Their truth has no lattice (``lattices ==
()``, ``generators`` None) and ``elements_flat`` holds the element centres.

Coordinates: ``flat`` holds the periodic parameter coordinates (arc length
around, arc length along; on a torus arc length around at the mean radius,
or at the centre line for ``"torus_family"``, and along the tube), the seam
at 0 (``"cup_family"``: the development of its outer wall, see
:mod:`regrid.synthetic.cup`); ``params["wrap"]`` is the wrap in the truth's
(reduced) generators and ``params["wrap_vector"]`` in flat mm.
"""

from dataclasses import replace

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from .._checks import check_choice, check_int
from ..lattice import lattice_coordinates, nearest_lattice_index, rotation_matrix, round_to_lattice
from .basis import reduce_generators
from .cup import build_cup
from .slab import draw_slab, slab_nodes, slab_surface
from .stamps import poisson_disc, relief_sign, stamp_height
from .truth import LatticeTruth, SyntheticShape

__all__ = ["CLOSED_FAMILIES", "ELEMENTS", "make_closed"]

CLOSED_FAMILIES = ("tube_family", "capped_family", "tyre_family", "torus_family", "cup_family", "slab_family")
#: What a closed shape carries: its lattice, nothing, or its elements at random places (negatives).
ELEMENTS = ("lattice", "plain", "random", "bond")
_BOND_GAP = (1.1, 2.3)  # "bond": gaps along a course, in spacings
_CALLER = "make_closed"
_STAMPS = ("bump", "dimple", "square")


def make_closed(name, *, seed, n_vertices=50_000, elements="lattice"):
    """A closed or periodic surface of :data:`CLOSED_FAMILIES`, every parameter drawn from `seed`.

    Parameters
    ----------
    name : str
        One of :data:`CLOSED_FAMILIES`.
    seed : int
        Seed of every random choice (``>= 0``).
    n_vertices : int, default=50000
        Target vertex count (within a few percent); at least 500, for
        ``"cup_family"`` 2000 (its handle needs a few vertices across).
    elements : {"lattice", "plain", "random", "bond"}, default="lattice"
        The elements: on their lattice, none (the same surface plain),
        about as many at random positions (not for ``"cup_family"``), or
        in courses at random positions along them (tubes and tyres only,
        not ``"slab_family"``);
        all but the first are negatives, with no lattice in their truth.
        The surface's parameters and triangulation are the same for a seed.

    Returns
    -------
    SyntheticShape
        With one :class:`LatticeTruth`; ``params["wrap"]`` the wrap in the
        truth's generators, ``params["wrap_vector"]`` in flat mm. A negative
        has ``lattices == ()``, ``params["elements"]`` its kind.

    Examples
    --------
    >>> from regrid import synthetic
    >>> s = synthetic.make_closed("tube_family", seed=0, n_vertices=4000)
    >>> s.params["topology"], len(s.params["wrap"])
    ('annulus', 2)
    >>> t = synthetic.make_closed("tube_family", seed=0, n_vertices=4000, elements="random")
    >>> t.lattices, len(t.elements_flat) > 0
    ((), True)
    """
    check_choice(name, "name", _CALLER, CLOSED_FAMILIES)
    seed = check_int(seed, "seed", _CALLER, min=0)
    n_vertices = check_int(n_vertices, "n_vertices", _CALLER, min=2_000 if name == "cup_family" else 500)
    allowed = {"cup_family": ELEMENTS[:2], "torus_family": ELEMENTS[:3], "slab_family": ELEMENTS[:3]}.get(
        name, ELEMENTS)
    check_choice(elements, "elements", _CALLER, allowed)
    return build_closed(name, seed, n_vertices, elements=elements)


def build_closed(name, seed, n_vertices, aspect=1.0, elements="lattice"):
    """:func:`make_closed` after its checks; ``aspect`` (``"cup_family"`` only) stretches the triangles."""
    seq = np.random.SeedSequence([seed, CLOSED_FAMILIES.index(name), 9]).spawn(3)
    rng, rt = np.random.default_rng(seq[0]), np.random.default_rng(seq[1])
    if name == "cup_family":
        shape = build_cup(name, seed, n_vertices, rng, rt, aspect, plain=elements == "plain")
        return shape if elements == "lattice" else _negative(shape, elements, shape.V, np.zeros((0, 2)))
    make = {"tyre_family": _tyre, "torus_family": _torus, "slab_family": _slab}.get(name)
    negative = None if elements == "lattice" else (elements, np.random.default_rng(seq[2]))
    if make is not None:
        return make(name, seed, n_vertices, rng, rt, negative)
    return _tube(name, seed, n_vertices, rng, rt, negative, capped=name == "capped_family")


def _random_heights(negative, P, lo, hi, periods, spacing, stamp, radius, scale_x=None):
    """Element heights of a negative at the vertices `P` (flat), and its element centres.

    ``"plain"``: none. ``"random"``: Poisson-disc centres in the box
    ``[lo, hi]`` (pairwise at least ``0.8 spacing`` apart, kept that far
    from the box's far end along a periodic axis so that none overlaps
    across the seam); ``"bond"``: courses along x `spacing` apart, centres
    along each at gaps of :data:`_BOND_GAP` spacings from a random start
    (the gap across the seam too). Each vertex's offset is taken to its
    nearest centre over the periods (``periods``: one per axis, None where
    not periodic), its x offset times ``scale_x`` (true arc length on a torus).
    """
    kind, rng = negative
    if kind == "plain":
        return np.zeros(len(P)), np.zeros((0, 2))
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if kind == "bond":
        rows = lo[1] + 0.5 * ((hi[1] - lo[1]) % spacing) + spacing * np.arange(int((hi[1] - lo[1]) // spacing) + 1)
        centres = []
        for y in rows:
            x = rng.uniform(0.0, spacing) + np.cumsum(rng.uniform(*_BOND_GAP, size=int(periods[0] / spacing) + 2)
                                                      * spacing)
            x = x[x <= x[0] + periods[0] - _BOND_GAP[0] * spacing] % periods[0]
            centres.append(np.c_[x, np.full(len(x), y)])
        centres = np.concatenate(centres)
    else:
        hi = hi - [0.8 * spacing if per else 0.0 for per in periods]
        centres = poisson_disc(lo, hi, spacing, rng)
    shifts = [(dx, dy) for dx in ((-1, 0, 1) if periods[0] else (0,)) for dy in ((-1, 0, 1) if periods[1] else (0,))]
    copies = np.concatenate([centres + [dx * (periods[0] or 0.0), dy * (periods[1] or 0.0)] for dx, dy in shifts])
    _, k = cKDTree(copies).query(P)
    off = P - copies[k]
    if scale_x is not None:
        off[:, 0] *= scale_x
    return stamp_height(stamp, off, radius, 0.0), centres


def _negative(shape, kind, V, centres):
    """`shape` with its surface `V` and no lattice: the truth of a negative (no node, nothing structured)."""
    return replace(shape, V=V, generators=None, nodes_flat=np.zeros((0, 2)), nodes_xyz=np.zeros((0, 3)),
                   structured=np.zeros(len(V), bool), node_heights=np.zeros(0), elements_flat=centres,
                   lattices=(), params={**shape.params, "elements": kind, "wrap": None, "wrap_vector": None})


def _draw_lattice(rng):
    """Generators (rows, lattice frame), stamp, stamp radius and elevation."""
    s1 = float(rng.uniform(8.0, 12.0))
    s2 = s1 * float(rng.uniform(1.0, 1.25))
    alpha = np.radians(float(rng.uniform(62.0, 88.0)))
    G = np.array([[s1, 0.0], [s2 * np.cos(alpha), s2 * np.sin(alpha)]])
    stamp = _STAMPS[int(rng.integers(len(_STAMPS)))]
    radius = float(rng.uniform(0.25, 0.33)) * s1
    elevation = float(rng.uniform(0.07, 0.12)) * s1
    return G, stamp, radius, elevation


def _rotate_to(G, w):
    """Rotate the rows of `G` so that the vector `w` (lattice frame) points along +x."""
    return G @ rotation_matrix(-np.arctan2(w[1], w[0])).T


def _periodic_delaunay(P, period_x, period_y=None):
    """Triangles of points `P` periodic in x (and y): each periodic triangle once, indices into P."""
    n = len(P)
    shifts = [(dx, dy) for dx in (-1, 0, 1) for dy in ((-1, 0, 1) if period_y else (0,))]
    tiles = np.concatenate([P + np.array([dx * period_x, dy * (period_y or 0.0)]) for dx, dy in shifts])
    tri = Delaunay(tiles).simplices
    c = tiles[tri].mean(axis=1)
    keep = (c[:, 0] >= 0) & (c[:, 0] < period_x)
    if period_y:
        keep &= (c[:, 1] >= 0) & (c[:, 1] < period_y)
    F = tri[keep] % n
    a, b, d = P[F[:, 0]], P[F[:, 1]], P[F[:, 2]]
    # counter-clockwise in the parameter plane (unwrapped per triangle)
    e1, e2 = b - a, d - a
    for k, per in ((0, period_x), (1, period_y)):
        if per:
            e1[:, k] -= per * np.round(e1[:, k] / per)
            e2[:, k] -= per * np.round(e2[:, k] / per)
    flip = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return F.astype(np.int64)


def _hex_points(width, height, h, rng, *, open_ends):
    """Jittered hexagonal samples of [0, width) x [0, height], periodic in x (rows exact at the ends)."""
    n_rows = max(2, int(round(height / (h * np.sqrt(3) / 2)))) + 1
    m = max(6, int(round(width / h)))
    ys = np.linspace(0.0, height, n_rows) if open_ends else np.arange(n_rows - 1) * height / (n_rows - 1)
    pts = []
    for r, y in enumerate(ys):
        x = (np.arange(m) + 0.5 * (r % 2)) * width / m
        end = open_ends and (r == 0 or r == len(ys) - 1)
        jx = 0.0 if end else rng.uniform(-0.15, 0.15, m) * width / m
        jy = 0.0 if end else rng.uniform(-0.15, 0.15, m) * (ys[1] - ys[0])
        pts.append(np.c_[(x + jx) % width, np.full(m, y) + jy])
    return np.concatenate(pts), m


def _nearest_periodic(P, G, origin, period):
    """Nearest lattice point of each point of `P` (periodic in x with `period`): (ij, offset)."""
    base = np.floor(lattice_coordinates(P, G, origin))
    best = np.full(len(P), np.inf)
    ij = np.zeros((len(P), 2))
    off = np.zeros((len(P), 2))
    for di in (-1, 0, 1, 2):
        for dj in (-1, 0, 1, 2):
            c = base + np.array([di, dj])
            d = P - (origin + c @ G)
            d[:, 0] -= period * np.round(d[:, 0] / period)
            n = np.einsum("ij,ij->i", d, d)
            better = n < best
            best[better], ij[better], off[better] = n[better], c[better], d[better]
    return ij.astype(np.int64), off


def _lattice_in_strip(G, origin, period, y0, y1):
    """Lattice points with 0 <= x < period and y0 <= y <= y1 (one per periodic class)."""
    corners = np.array([[0, y0], [period, y0], [0, y1], [period, y1]], float) - origin
    coef = lattice_coordinates(corners, G)
    lo, hi = np.floor(coef.min(0)) - 1, np.ceil(coef.max(0)) + 1
    i, j = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
    ij = np.c_[i.ravel(), j.ravel()]
    P = origin + ij @ G
    keep = (P[:, 0] >= 0) & (P[:, 0] < period) & (P[:, 1] >= y0) & (P[:, 1] <= y1)
    return ij[keep], P[keep]


def _wrap_in(G_reduced, w):
    """Integer coordinates of the flat vector `w` in the basis `G_reduced`."""
    return [int(x) for x in round_to_lattice(w, G_reduced)]


def _tube(name, seed, n_vertices, rng, rt, negative=None, *, capped):
    G0, stamp, radius, elevation = _draw_lattice(rng)
    a, b = int(rng.integers(12, 19)), int(rng.integers(1, 5))
    w = a * G0[0] + b * G0[1]
    G = _rotate_to(G0, w)
    C = float(np.linalg.norm(w))
    R = C / (2 * np.pi)
    L = float(rng.uniform(6.0, 9.0)) * float(np.linalg.norm(G0[0]))
    origin = np.array([rng.uniform(0, C), rng.uniform(0, L)])
    # the cylinder side takes its share of the vertices; caps the rest
    side_area, cap_area = C * L, 2 * np.pi * R * R if capped else 0.0
    h = np.sqrt(2.0 * (side_area + cap_area) / (np.sqrt(3.0) * n_vertices))
    P, _ = _hex_points(C, L, h, rt, open_ends=True)
    F = _periodic_delaunay(P, C)
    theta = P[:, 0] / R
    base = np.c_[R * np.cos(theta), R * np.sin(theta), P[:, 1]]
    normals = np.c_[np.cos(theta), np.sin(theta), np.zeros(len(P))]
    # stamps: offset from the nearest lattice point; only whole elements on the side
    ij, off = _nearest_periodic(P, G, origin, C)
    node_ij, node_flat = _lattice_in_strip(G, origin, C, radius, L - radius)
    keys = {tuple(k) for k in node_ij.tolist()}
    canon = _canonical(ij, G, origin, C)
    is_node = np.array([tuple(k) in keys for k in canon.tolist()], bool)
    angle = float(np.arctan2(G[0, 1], G[0, 0]))
    height = np.where(is_node, stamp_height(stamp, off, radius, angle), 0.0)
    if negative is not None:
        height, centres = _random_heights(negative, P, (0.0, radius), (C, L - radius), (C, None),
                                          float(np.linalg.norm(G0[0])), stamp, radius)
    V = base + elevation * height[:, None] * normals
    flat = P.copy()
    n_side = len(P)
    if capped:
        V, F, flat, base, normals = _add_caps(V, F, flat, base, normals, R, L, h, rt)
    nodes_xyz = np.c_[R * np.cos(node_flat[:, 0] / R), R * np.sin(node_flat[:, 0] / R), node_flat[:, 1]]
    structured = np.zeros(len(V), bool)
    structured[:n_side] = is_node
    Gr = reduce_generators(G)
    params = {"family": name, "seed": seed, "n_vertices": n_vertices, "radius": R, "length": L,
              "circumference": C, "stamp": stamp, "stamp_radius": radius, "elevation": elevation,
              "wrap": _wrap_in(Gr, np.array([C, 0.0])), "wrap_vector": [C, 0.0],
              "topology": "sphere" if capped else "annulus"}
    shape = _closed_shape(name, V, F, flat, base, normals, Gr, origin, node_flat, nodes_xyz, structured,
                          stamp, radius, elevation, params)
    return shape if negative is None else _negative(shape, negative[0], V, centres)


def _canonical(ij, G, origin, period):
    """Lattice indices shifted by whole wraps so that their point has 0 <= x < period."""
    P = origin + ij @ G
    k = np.floor(P[:, 0] / period)
    w = np.linalg.solve(G.T, np.array([period, 0.0]))
    return np.rint(ij - k[:, None] * w[None]).astype(np.int64)


def _add_caps(V, F, flat, base, normals, R, L, h, rng):
    """Close the tube with two plain flat discs sharing its end rings."""
    Vs, Fs = [V], [F]
    flats, bases, norms = [flat], [base], [normals]
    n = len(V)
    ring_ids = {0.0: np.flatnonzero(np.isclose(flat[:, 1], 0.0)), L: np.flatnonzero(np.isclose(flat[:, 1], L))}
    for z, sign in ((0.0, -1.0), (L, 1.0)):
        ring = ring_ids[z]
        # interior: jittered hex samples at least h/2 inside the rim
        g = np.arange(-R, R + h, h)
        X, Y = np.meshgrid(g, g * np.sqrt(3) / 2)
        X = X + 0.5 * h * (np.arange(X.shape[0]) % 2)[:, None]
        Q = np.c_[X.ravel(), Y.ravel()] + rng.uniform(-0.15, 0.15, (X.size, 2)) * h
        Q = Q[np.hypot(Q[:, 0], Q[:, 1]) < R - 0.6 * h]
        rim = V[ring][:, :2] / np.linalg.norm(V[ring][:, :2], axis=1, keepdims=True) * R
        pts = np.r_[rim, Q]
        tri = Delaunay(pts).simplices
        ids = np.r_[ring, n + np.arange(len(Q))]
        Fc = ids[tri]
        e1, e2 = pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]]
        ccw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] > 0
        want = ccw if sign > 0 else ~ccw  # outward normal +z on top, -z at the bottom
        Fc[~want] = Fc[~want][:, [0, 2, 1]]
        Vq = np.c_[Q, np.full(len(Q), z)]
        Vs.append(Vq), Fs.append(Fc), bases.append(Vq)
        norms.append(np.tile([0.0, 0.0, sign], (len(Q), 1)))
        flats.append(np.full((len(Q), 2), np.nan))
        n += len(Q)
    return np.concatenate(Vs), np.concatenate(Fs), np.concatenate(flats), np.concatenate(bases), np.concatenate(norms)


def _torus_mesh(r, Rm, rho_x, n_vertices, rng):
    """A torus of tube radius `r` and centre-line radius `Rm`, triangulated without a seam.

    Periodic parameter plane ``x = rho_x theta`` in ``[0, 2 pi rho_x)``, ``y = r phi`` in
    ``[-pi r, pi r)`` (phi = 0 on the outer equator); samples in rows of
    constant ``y``, each row's count following its circumference (uniform in
    true area), jittered. Returns ``P`` (n, 2), ``F``, ``base`` (n, 3),
    ``normals`` (n, 3) and ``rr`` (n,), each vertex's distance from the axis.
    """
    C = 2 * np.pi * rho_x
    Cy = 2 * np.pi * r
    area = 4 * np.pi**2 * Rm * r
    h = np.sqrt(2.0 * area / (np.sqrt(3.0) * n_vertices))
    n_rows = int(round(Cy / (h * np.sqrt(3) / 2)))
    pts = []
    for k in range(n_rows):
        y = (k + 0.5) * Cy / n_rows - np.pi * r
        circ = 2 * np.pi * (Rm + r * np.cos(y / r))
        m = max(8, int(round(circ / h)))
        x = (np.arange(m) + rng.uniform(0, 1)) * C / m
        pts.append(np.c_[(x + rng.uniform(-0.15, 0.15, m) * C / m) % C,
                         np.full(m, y) + rng.uniform(-0.15, 0.15, m) * Cy / n_rows])
    P = np.concatenate(pts)
    P[:, 1] = (P[:, 1] + np.pi * r) % Cy - np.pi * r
    F = _periodic_delaunay(P + np.array([0.0, np.pi * r]), C, Cy)
    theta, ph = P[:, 0] / rho_x, P[:, 1] / r
    rr = Rm + r * np.cos(ph)
    base = np.c_[rr * np.cos(theta), rr * np.sin(theta), r * np.sin(ph)]
    normals = np.c_[np.cos(ph) * np.cos(theta), np.cos(ph) * np.sin(theta), np.sin(ph)]
    return P, F, base, normals, rr


def _on_torus(flat, r, Rm, rho_x):
    """Points of the parameter plane (see :func:`_torus_mesh`) on the torus."""
    t, p = flat[:, 0] / rho_x, flat[:, 1] / r
    rho = Rm + r * np.cos(p)
    return np.c_[rho * np.cos(t), rho * np.sin(t), r * np.sin(p)]


def _tyre(name, seed, n_vertices, rng, rt, negative=None):
    r = 40.0
    Rm = float(rng.uniform(3.0, 4.0)) * r
    half = np.radians(float(rng.uniform(20.0, 26.0)))
    # the band's mean radius from the axis (area-weighted) sets the flat scale
    phi = np.linspace(-half, half, 201)
    rho = Rm + r * np.cos(phi)
    mean_rho = float(np.sum(rho * rho) / np.sum(rho))
    C = 2 * np.pi * mean_rho  # flat circumference at the mean radius
    band = 2 * half * r
    s1 = band / float(rng.uniform(2.3, 3.0))
    s2 = s1 * float(rng.uniform(1.0, 1.2))
    alpha = np.radians(float(rng.uniform(62.0, 88.0)))
    G0 = np.array([[s1, 0.0], [s2 * np.cos(alpha), s2 * np.sin(alpha)]])
    a0 = C / s1
    # wrap a t1 + b t2 along the circumference: pick b, then a and rescale the lattice to fit exactly
    b = int(rng.integers(0, 3))
    w0 = np.round(a0) * G0[0] + b * G0[1]
    a = int(np.round(a0))
    G0 = G0 * (C / np.linalg.norm(w0))
    w = a * G0[0] + b * G0[1]
    G = _rotate_to(G0, w)
    stamp = _STAMPS[int(rng.integers(len(_STAMPS)))]
    s_short = float(np.linalg.norm(G0, axis=1).min())
    radius = float(rng.uniform(0.25, 0.33)) * s_short
    elevation = float(rng.uniform(0.07, 0.12)) * s_short
    P, F, base, normals, rr = _torus_mesh(r, Rm, mean_rho, n_vertices, rt)
    origin = np.array([rt.uniform(0, C), rt.uniform(-0.3, 0.3) * s1])
    node_ij, node_flat = _lattice_in_strip(G, origin, C, -half * r + radius, half * r - radius)
    if len(node_flat) < 1.5 * a:
        # one row around: a frieze, not a lattice; half a row across puts two rows on the band
        origin = origin + np.array([0.0, 0.5 * abs(np.linalg.det(G)) / np.linalg.norm(G[0])])
        node_ij, node_flat = _lattice_in_strip(G, origin, C, -half * r + radius, half * r - radius)
    # element offsets in true arc lengths: the x offset scales with the local radius
    ij, off = _nearest_periodic(P, G, origin, C)
    off = off * np.c_[rr / mean_rho, np.ones(len(P))]
    keys = {tuple(k) for k in node_ij.tolist()}
    canon = _canonical(ij, G, origin, C)
    is_node = np.array([tuple(k) in keys for k in canon.tolist()], bool) & (np.abs(P[:, 1]) <= half * r + s1)
    angle = float(np.arctan2(G[0, 1], G[0, 0]))
    height = np.where(is_node, stamp_height(stamp, off, radius, angle), 0.0)
    if negative is not None:
        height, centres = _random_heights(negative, P, (0.0, -half * r + radius), (C, half * r - radius), (C, None),
                                          s_short, stamp, radius, scale_x=rr / mean_rho)
    V = base + elevation * height[:, None] * normals
    nodes_xyz = _on_torus(node_flat, r, Rm, mean_rho)
    Gr = reduce_generators(G)
    params = {"family": name, "seed": seed, "n_vertices": n_vertices, "tube_radius": r, "centre_radius": Rm,
              "band_half_angle_deg": float(np.degrees(half)), "mean_radius": mean_rho, "circumference": C,
              "stamp": stamp, "stamp_radius": radius, "elevation": elevation,
              "wrap": _wrap_in(Gr, np.array([C, 0.0])), "wrap_vector": [C, 0.0], "topology": "torus"}
    shape = _closed_shape(name, V, F, P, base, normals, Gr, origin, node_flat, nodes_xyz, is_node,
                          stamp, radius, elevation, params)
    return shape if negative is None else _negative(shape, negative[0], V, centres)


def _torus(name, seed, n_vertices, rng, rt, negative=None):
    r = 40.0
    Rm = float(rng.uniform(3.0, 4.0)) * r
    nb = int(rng.integers(14, 19))  # elements around the tube, 14-18 mm apart
    s_b = 2 * np.pi * r / nb
    na = int(round(2 * np.pi * Rm / (s_b * float(rng.uniform(0.9, 1.2)))))  # around the axis
    k = int(round(float(rng.uniform(0.2, 0.5)) * nb))  # row shift, in nb-ths of a cell
    # angle lattice (theta, phi): (2 pi / na, 0) and (2 pi k / (na nb), 2 pi / nb); both wraps are lattice vectors
    A = np.array([[2 * np.pi / na, 0.0], [2 * np.pi * k / (na * nb), 2 * np.pi / nb]])
    G = A * np.array([Rm, r])  # in the parameter plane, x = Rm theta, y = r phi
    inner = reduce_generators(A * np.array([Rm - r, r]))  # the local lattice at the inner equator
    s_short = float(np.linalg.norm(inner, axis=1).min())
    stamp = _STAMPS[int(rng.integers(len(_STAMPS)))]
    radius = float(rng.uniform(0.25, 0.33)) * s_short
    elevation = float(rng.uniform(0.07, 0.12)) * s_short
    P, F, base, normals, rr = _torus_mesh(r, Rm, Rm, n_vertices, rt)
    origin = np.array([rt.uniform(0, 2 * np.pi * Rm), rt.uniform(-np.pi, np.pi) * r])
    # nearest lattice point over both periods, offsets in true arc lengths
    C, Cy = 2 * np.pi * Rm, 2 * np.pi * r
    coef = np.floor(lattice_coordinates(P, G, origin))
    best, off = np.full(len(P), np.inf), np.zeros((len(P), 2))
    for di in (-1, 0, 1, 2):
        for dj in (-1, 0, 1, 2):
            d = P - (origin + (coef + [di, dj]) @ G)
            d -= np.array([C, Cy]) * np.round(d / np.array([C, Cy]))
            d[:, 0] *= rr / Rm
            n2 = np.einsum("ij,ij->i", d, d)
            better = n2 < best
            best[better], off[better] = n2[better], d[better]
    angle = float(np.arctan2(G[0, 1], G[0, 0]))
    height = stamp_height(stamp, off, radius, angle)
    if negative is not None:  # as dense as the lattice in the parameter plane
        height, centres = _random_heights(negative, P, (0.0, -np.pi * r), (C, np.pi * r), (C, Cy),
                                          float(np.linalg.norm(reduce_generators(G), axis=1).min()), stamp, radius,
                                          scale_x=rr / Rm)
    V = base + elevation * height[:, None] * normals
    i, j = np.meshgrid(np.arange(na), np.arange(nb), indexing="ij")
    node_flat = origin + np.c_[i.ravel(), j.ravel()] @ G
    node_flat[:, 0] %= C
    node_flat[:, 1] = (node_flat[:, 1] + np.pi * r) % Cy - np.pi * r
    nodes_xyz = _on_torus(node_flat, r, Rm, Rm)
    params = {"family": name, "seed": seed, "n_vertices": n_vertices, "tube_radius": r, "centre_radius": Rm,
              "na": na, "nb": nb, "row_shift": k, "stamp": stamp, "stamp_radius": radius,
              "elevation": elevation, "wrap": None, "topology": "torus"}
    shape = _closed_shape(name, V, F, P, base, normals, inner, origin, node_flat, nodes_xyz,
                          np.ones(len(V), bool), stamp, radius, elevation, params)
    return shape if negative is None else _negative(shape, negative[0], V, centres)


def _slab(name, seed, n_vertices, rng, rt, negative=None):
    """``"slab_family"``: the slab of :mod:`regrid.synthetic.slab`, its elements on the top face only."""
    c = draw_slab(rng)
    base, normals, F, flat = slab_surface(c, n_vertices, rt)
    G0, origin, node_flat = slab_nodes(c)
    G = reduce_generators(G0)
    ij = np.rint(round_to_lattice(node_flat - origin, G)).astype(np.int64).reshape(-1, 2)
    top = np.isfinite(flat).all(axis=1)
    P = flat[top]
    stamp, radius = c["stamp"], c["stamp_radius"]
    height = np.zeros(len(base))
    if negative is None:
        _, k = cKDTree(node_flat).query(P)
        height[top] = stamp_height(stamp, P - node_flat[k], radius, 0.0)
    else:  # in the lattice's window, as dense as it
        height[top], centres = _random_heights(negative, P, origin, -origin, (None, None),
                                               float(np.linalg.norm(G, axis=1).min()), stamp, radius)
    V = base + c["elevation"] * height[:, None] * normals
    keys = {tuple(x) for x in ij.tolist()}
    structured = np.zeros(len(base), bool)
    structured[top] = [tuple(x) in keys for x in nearest_lattice_index(P, G, origin).tolist()]
    nodes_xyz = np.c_[node_flat, np.full(len(node_flat), 0.5 * c["thickness"])]
    params = {"family": name, "seed": seed, "n_vertices": n_vertices, "topology": "sphere", "wrap": None,
              "wrap_vector": None, "n_elements": int(len(node_flat)), **c}
    shape = _closed_shape(name, V, F, flat, base, normals, G, origin, node_flat, nodes_xyz, structured,
                          stamp, radius, c["elevation"], params, ij=ij)
    return shape if negative is None else _negative(shape, negative[0], V, centres)


def _closed_shape(name, V, F, flat, base, normals, G, origin, node_flat, nodes_xyz, structured,
                  stamp, radius, elevation, params, ij=None):
    E = np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]
    edge = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    sign = relief_sign(stamp)
    lat = LatticeTruth(generators=G, origin=origin, nodes_flat=node_flat, nodes_xyz=nodes_xyz,
                       structured=structured, stamp=stamp, stamp_radius=radius, sign=sign, ij=ij)
    return SyntheticShape(name=name, V=V, F=F, flat=flat, generators=G, nodes_flat=node_flat,
                          nodes_xyz=nodes_xyz, structured=structured, elevation=elevation, edge_length=edge,
                          base=base, params=params, node_heights=np.ones(len(node_flat)), normals=normals,
                          elements_flat=node_flat, stamp_radius=radius, lattices=(lat,))
