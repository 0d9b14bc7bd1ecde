"""A closed slab with rounded edges: elements on a lattice on its top face only, the rest plain.

``"slab_family"`` (through :func:`regrid.synthetic.make_closed`) looks like a
scanned keyboard, tile set, tray or board: a closed surface of genus 0, the
boundary of a solid slab whose plan outline is a rounded rectangle (half
sizes ``A x B``, aspect ``A / B`` drawn in 1.2-3.5, a slab too narrow
for three rows widened to hold them, so 1.2-3.0 in practice; corner radius
1.2-2.5 fillet radii) and whose cross-section is a rectangle of thickness ``t`` (0.08-0.2
of the width ``2 B``) with its four corners rounded by fillets of radius
``f`` (0.3-0.5 ``t``): a flat top and bottom, a vertical side strip, and
rounded edges, so no edge is a crease. The top face's flat part carries
elements (bumps, dimples or square keys) on a lattice (square, hexagonal
or oblique, its first generator along the slab's length) in a rectangular
window of 6-14 spacings along and 3 or more across, inside a plain margin
of 1.0-1.6 longest spacings between the elements' support and the rounded
edge; the sides and the bottom are plain.

Triangulation: the rounded band (the lower fillet, the side and the upper
fillet) is swept by *rings*, the plan outline offset inwards by ``d`` at
the height ``z`` of a point ``(d, z)`` of the cross-section's profile, at
equal arc-length steps along the profile from the bottom face's rim to the
top face's, each ring with vertices at equal steps along it (jittered
along the ring, and but for the two rims along the profile), their count
following its length, consecutive rings zipped by the outline parameter
(which piece of the rounded rectangle, and how far along it). Each flat
face is the Delaunay triangulation of its rim and jittered hexagonal
samples at least 0.6 vertex spacings inside it. No seam: every vertex
once, the surface watertight and oriented outwards; every base vertex
lies on the slab exactly (:func:`slab_distance`).

Coordinates: the slab is centred at the origin, its length along x, the top
face at ``z = t / 2``; ``flat`` is the top face's own ``(x, y)`` on its flat
part and NaN elsewhere (the fillets, the sides, the bottom). The truth's
``ij`` are the nodes' indices in its (reduced) generators from ``origin``.
"""

import numpy as np
from scipy.spatial import Delaunay

from .basis import reduce_generators
from .cup import zip_rings

_KINDS = ("square", "hexagonal", "oblique")
_STAMPS = ("bump", "dimple", "square")
_SPACING = (8.0, 12.0)  # first generator (along the slab), mm
_OBLIQUE = ((1.0, 1.25), (62.0, 84.0))  # second / first generator length, angle (degrees)
_ALONG = (6, 14)  # spacings along the slab
_ACROSS = 3  # spacings across, at least
_ASPECT = (1.2, 3.5)  # half length / half width
_THICKNESS = (0.08, 0.2)  # of the width
_FILLET = (0.3, 0.5)  # of the thickness
_CORNER = (1.2, 2.5)  # plan corner radius, in fillet radii
_MARGIN = (1.0, 1.6)  # plain margin between the elements' support and the rounded edge, in longest spacings
_RADIUS = (0.25, 0.33)  # stamp support radius, of the shortest spacing
_ELEVATION = (0.07, 0.12)  # of the shortest spacing


def draw_slab(rng):
    """The lattice, the element window and the slab's dimensions drawn from `rng`."""
    kind = _KINDS[int(rng.integers(len(_KINDS)))]
    s1 = float(rng.uniform(*_SPACING))
    if kind == "square":
        s2, alpha = s1, 90.0
    elif kind == "hexagonal":
        s2, alpha = s1, 60.0
    else:
        s2, alpha = s1 * float(rng.uniform(*_OBLIQUE[0])), float(rng.uniform(*_OBLIQUE[1]))
    a = np.radians(alpha)
    G = np.array([[s1, 0.0], [s2 * np.cos(a), s2 * np.sin(a)]])
    row = float(G[1, 1])  # distance between rows
    short, long_ = float(np.linalg.norm(reduce_generators(G), axis=1).min()), max(s1, s2)
    stamp = _STAMPS[int(rng.integers(len(_STAMPS)))]
    radius = float(rng.uniform(*_RADIUS)) * short
    elevation = float(rng.uniform(*_ELEVATION)) * short
    n_along = int(rng.integers(_ALONG[0], _ALONG[1] + 1))
    aspect = float(rng.uniform(*_ASPECT))
    tau, phi = float(rng.uniform(*_THICKNESS)), float(rng.uniform(*_FILLET))
    margin_x, margin_y = (float(rng.uniform(*_MARGIN)) * long_ for _ in range(2))
    X = 0.5 * n_along * s1  # the window's half length (nodes at its ends)
    # A = X + radius + margin_x + f with f = 2 phi tau B = 2 phi tau A / aspect
    A = (X + radius + margin_x) / (1.0 - 2.0 * phi * tau / aspect)
    B = A / aspect
    n_across = int(np.floor(2.0 * (B - 2.0 * phi * tau * B - radius - margin_y) / row))
    if n_across < _ACROSS:  # too narrow for three rows: as wide as they need
        n_across = _ACROSS
        B = (radius + margin_y + 0.5 * n_across * row) / (1.0 - 2.0 * phi * tau)
        A = X + radius + margin_x + 2.0 * phi * tau * B  # the same margin along, with this fillet
    t = 2.0 * tau * B
    f = phi * t
    Y = 0.5 * n_across * row
    return {"kind": kind, "alpha_deg": alpha, "unreduced_generators": G.tolist(), "stamp": stamp,
            "stamp_radius": radius, "elevation": elevation, "n_along": n_along, "n_across": n_across,
            "half_length": float(A), "half_width": float(B), "aspect": float(A / B), "thickness": float(t),
            "fillet": float(f), "corner_radius": float(f * rng.uniform(*_CORNER)), "window": [float(X), float(Y)],
            "margin": [float(A - f - X - radius), float(B - f - Y - radius)]}


# --------------------------------------------------------------------------
# the profile (inward offset d from the plan outline, height z) and the rings


def _profile(c, s):
    """Offset ``d``, height ``z``, the unit outward normal ``(n_d, n_z)`` and the length of the profile at `s`.

    The profile runs from the bottom face's centre line (``d = B``) outwards,
    round the fillets and up the side, and inwards along the top face, by
    arc length `s`; ``n_d`` is the normal's component along the plan
    outline's outward normal (0 on the flat faces, 1 on the side).
    """
    B, t, f = c["half_width"], c["thickness"], c["fillet"]
    h, q = 0.5 * t, 0.5 * np.pi * f
    lengths = np.array([B - f, q, t - 2 * f, q, B - f])
    ends = np.cumsum(lengths)
    s = np.clip(np.asarray(s, float), 0.0, ends[-1])
    d, z, nd, nz = (np.empty_like(s) for _ in range(4))
    k = np.minimum(np.searchsorted(ends, s, side="right"), 4)
    loc = s - (ends[k] - lengths[k])
    m = k == 0  # the bottom, outwards
    d[m], z[m], nd[m], nz[m] = B - loc[m], -h, 0.0, -1.0
    m = k == 1  # the lower fillet: centre (f, -h + f)
    a = loc[m] / f
    d[m], z[m], nd[m], nz[m] = f - f * np.sin(a), -h + f - f * np.cos(a), np.sin(a), -np.cos(a)
    m = k == 2  # the side
    d[m], z[m], nd[m], nz[m] = 0.0, -h + f + loc[m], 1.0, 0.0
    m = k == 3  # the upper fillet: centre (f, h - f)
    a = loc[m] / f
    d[m], z[m], nd[m], nz[m] = f - f * np.cos(a), h - f + f * np.sin(a), np.cos(a), np.sin(a)
    m = k == 4  # the top, inwards
    d[m], z[m], nd[m], nz[m] = f + loc[m], h, 0.0, 1.0
    return d, z, nd, nz, float(ends[-1])


def _ring_pieces(a, b, rho):
    """The rounded rectangle of half sizes `a`, `b` and corner radius ``rho > 0``, counter-clockwise from ``(a, 0)``.

    Returns its length and a function of arc lengths giving its points,
    outward unit normals and *outline parameters* in [-pi, pi): the piece
    (half side, corner arc, side, ...) and the fraction along it, the same
    on every parallel rectangle, so rings are zipped by it.
    """
    sa, sb = a - rho, b - rho
    q = 0.5 * np.pi * rho
    # pieces: half right side, corner, top, corner, left, corner, bottom, corner, half right side
    lengths = np.array([sb, q, 2 * sa, q, 2 * sb, q, 2 * sa, q, sb])
    ends = np.cumsum(lengths)
    corners = [(sa, sb), (-sa, sb), (-sa, -sb), (sa, -sb)]
    sides = {0: (lambda x: (a, x), (1.0, 0.0)), 2: (lambda x: (sa - x, b), (0.0, 1.0)),
             4: (lambda x: (-a, sb - x), (-1.0, 0.0)), 6: (lambda x: (-sa + x, -b), (0.0, -1.0)),
             8: (lambda x: (a, -sb + x), (1.0, 0.0))}

    def at(u):
        u = np.mod(u, ends[-1])
        k = np.minimum(np.searchsorted(ends, u, side="right"), 8)
        loc = u - (ends[k] - lengths[k])
        P, N = np.empty((len(u), 2)), np.empty((len(u), 2))
        for piece in range(9):
            m = k == piece
            x = loc[m]
            if piece % 2 == 1:  # a corner arc
                ang = 0.5 * np.pi * (piece // 2) + x / rho
                N[m] = np.c_[np.cos(ang), np.sin(ang)]
                P[m] = np.asarray(corners[piece // 2]) + rho * N[m]
            else:
                px, py = sides[piece][0](x)
                P[m] = np.c_[np.broadcast_to(px, x.shape), np.broadcast_to(py, x.shape)]
                N[m] = sides[piece][1]
        w = (k + loc / lengths[k]) / 9.0 * 2 * np.pi - np.pi
        return P, N, w

    return float(ends[-1]), at


def _rounded_rect_distance(P, a, b, rho):
    """Signed distance of plane points `P` from the rounded rectangle (half sizes `a`, `b`, corner radius `rho`)."""
    q = np.abs(P) - np.array([a - rho, b - rho])
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(np.maximum(q[:, 0], q[:, 1]), 0.0) - rho


def _cap(rim_ids, rim, a, b, rho, h, first, rng):
    """A flat face's interior points and triangles: Delaunay of its rim (a ring) and jittered hex samples.

    The samples lie at least ``0.6 h`` inside the rim (half sizes `a`, `b`,
    corner radius `rho`), numbered from `first`. The rim's straight sides
    are bulged outwards by up to ``0.05 h`` for the triangulation only
    (their points are collinear), so its convex hull is the rim polygon and
    every rim edge is a triangle's. Returns the points (k, 2) and the
    triangles (vertex ids), counter-clockwise in the plane.
    """
    X, Y = np.meshgrid(np.arange(-a, a + h, h), np.arange(-b, b + h, h * np.sqrt(3) / 2))
    X = X + 0.5 * h * (np.arange(X.shape[0]) % 2)[:, None]
    Q = np.c_[X.ravel(), Y.ravel()] + rng.uniform(-0.15, 0.15, (X.size, 2)) * h
    Q = Q[_rounded_rect_distance(Q, a, b, rho) < -0.6 * h]
    along = np.c_[np.abs(rim[:, 1]) / (b - rho), np.abs(rim[:, 0]) / (a - rho)]
    on_x = (np.abs(np.abs(rim[:, 0]) - a) < 1e-9) & (along[:, 0] < 1)  # the right and left sides
    on_y = (np.abs(np.abs(rim[:, 1]) - b) < 1e-9) & (along[:, 1] < 1)  # the top and bottom sides
    bulge = np.where(on_x, 1 - along[:, 0] ** 2, 0.0) + np.where(on_y, 1 - along[:, 1] ** 2, 0.0)
    outward = np.c_[np.sign(rim[:, 0]) * on_x, np.sign(rim[:, 1]) * on_y]
    pts = np.r_[rim + 0.05 * h * bulge[:, None] * outward, Q]
    tri = Delaunay(pts).simplices
    e1, e2 = pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]]
    cw = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    tri[cw] = tri[cw][:, [0, 2, 1]]
    ids = np.r_[rim_ids, first + np.arange(len(Q))]
    return Q, ids[tri]


def _slab_mesh(c, n_vertices, rng):
    """The slab's base vertices, their outward unit normals, its triangles and its vertex spacing.

    The rounded band (the fillets and the side) is swept by rings from the
    bottom face's rim to the top face's, zipped by their outline
    parameters; the two flat faces are Delaunay-triangulated within their
    rims (:func:`_cap`). See the module docstring.
    """
    A, B, Rc, f, t = c["half_length"], c["half_width"], c["corner_radius"], c["fillet"], c["thickness"]
    s0 = B - f  # the bottom face's rim on the profile
    Lb = np.pi * f + t - 2 * f  # the band's profile length

    def ring_length(d):
        return 4 * (A - Rc) + 4 * (B - Rc) + 2 * np.pi * (Rc - d)

    def cap_area(inset):
        return 4 * (A - inset) * (B - inset) - (4 - np.pi) * max(Rc - inset, 0.0) ** 2

    d_fine = _profile(c, s0 + np.linspace(0.0, Lb, 401))[0]
    band_area = float(np.mean(ring_length(d_fine))) * Lb
    h = np.sqrt(2.0 * (2 * cap_area(f) + band_area) / (np.sqrt(3.0) * n_vertices))
    for _ in range(4):  # the spacing from the area, then corrected from the (estimated) count
        n_rings = max(2, int(round(Lb / (h * np.sqrt(3.0) / 2.0))))
        ds = Lb / n_rings
        s_ring = s0 + np.arange(n_rings + 1) * ds
        d_ring = _profile(c, s_ring)[0]
        counts = np.maximum(8, np.rint(ring_length(d_ring) / h)).astype(int)
        n = int(counts.sum()) + int(2 * cap_area(f + 0.6 * h) / (np.sqrt(3.0) / 2.0 * h * h))
        if abs(n - n_vertices) <= 0.01 * n_vertices:
            break
        h *= np.sqrt(n / n_vertices)
    pts, nrm, rings, count = [], [], [], 0
    for k, (sk, dk, m) in enumerate(zip(s_ring, d_ring, counts)):
        length, at = _ring_pieces(A - dk, B - dk, Rc - dk)
        step = length / m
        P, N, w = at((np.arange(m) + rng.uniform() + rng.uniform(-0.25, 0.25, m)) * step)
        rim = k in (0, n_rings)  # the rims stay on the flat faces' edges
        d, z, nd, nz, _ = _profile(c, np.full(m, sk) if rim else sk + rng.uniform(-0.2, 0.2, m) * ds)
        P = P - (d - dk)[:, None] * N  # along the ring's normal to the jittered offset
        pts.append(np.c_[P, z])
        nrm.append(np.c_[nd[:, None] * N, nz])
        rings.append((count + np.arange(m), w, P))
        count += m
    tris = []
    for (a, ta, _), (b, tb, _) in zip(rings[:-1], rings[1:]):
        tris += zip_rings(a, ta, b, tb)
    band = np.array(tris, dtype=np.int64)
    V, Nv = np.concatenate(pts), np.concatenate(nrm)
    if np.sum(np.cross(V[band[:, 1]] - V[band[:, 0]], V[band[:, 2]] - V[band[:, 0]]) * Nv[band].mean(axis=1)) < 0:
        band = band[:, [0, 2, 1]]
    faces, pts, nrm = [band], [V], [Nv]
    for (ids, _, rim), z, sign in ((rings[-1], 0.5 * t, 1.0), (rings[0], -0.5 * t, -1.0)):
        Q, Fc = _cap(ids, rim, A - f, B - f, Rc - f, h, count, rng)
        faces.append(Fc if sign > 0 else Fc[:, [0, 2, 1]])  # outwards: +z on top, -z at the bottom
        pts.append(np.c_[Q, np.full(len(Q), z)])
        nrm.append(np.tile([0.0, 0.0, sign], (len(Q), 1)))
        count += len(Q)
    return np.concatenate(pts), np.concatenate(nrm), np.concatenate(faces), h


def slab_distance(c, X):
    """Signed distance of points `X` (n, 3) from the slab of the draw `c` (negative inside).

    Parameters
    ----------
    c : dict
        The draw: a ``"slab_family"`` shape's ``params`` (``half_length``,
        ``half_width``, ``corner_radius``, ``fillet``, ``thickness``).
    X : (n, 3) float ndarray
        Points in the slab's frame (centred at the origin, length along x).

    Returns
    -------
    (n,) float64 ndarray

    Examples
    --------
    >>> from regrid import synthetic
    >>> from regrid.synthetic.slab import slab_distance
    >>> s = synthetic.make_closed("slab_family", seed=0, n_vertices=3000)
    >>> bool(abs(slab_distance(s.params, s.base)).max() < 1e-9), bool(slab_distance(s.params, [[0, 0, 0]])[0] < 0)
    (True, True)
    """
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    A, B, Rc, f, t = c["half_length"], c["half_width"], c["corner_radius"], c["fillet"], c["thickness"]
    q = np.abs(X[:, :2]) - np.array([A - Rc, B - Rc])
    plan = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(np.maximum(q[:, 0], q[:, 1]), 0.0) - Rc
    w = np.c_[plan + f, np.abs(X[:, 2]) - 0.5 * t + f]
    return np.linalg.norm(np.maximum(w, 0.0), axis=1) + np.minimum(np.maximum(w[:, 0], w[:, 1]), 0.0) - f


# --------------------------------------------------------------------------
# the family


def slab_surface(c, n_vertices, rng):
    """The plain slab of the draw `c`, about `n_vertices` vertices: ``base, normals, F, flat``.

    ``base`` (n, 3) on the slab exactly, ``normals`` its outward unit normals,
    ``F`` outward triangles (see the module docstring for the triangulation,
    jittered from `rng`), ``flat`` the top face's ``(x, y)``, NaN off its flat part.
    """
    base, normals, F, _ = _slab_mesh(c, n_vertices, rng)
    top = np.isclose(base[:, 2], 0.5 * c["thickness"]) & (normals[:, 2] > 1 - 1e-12)
    flat = np.full((len(base), 2), np.nan)
    flat[top] = base[top, :2]
    return base, normals, F, flat


def slab_nodes(c):
    """The lattice of the draw `c` on its top face: unreduced generators, origin and nodes (flat mm).

    The nodes are the lattice points in the window ``|x| <= X``, ``|y| <= Y``
    (``c["window"]``), rows ``j = 0 .. n_across`` from the origin at its
    corner ``(-X, -Y)``.
    """
    G0 = np.asarray(c["unreduced_generators"])
    X, Y = c["window"]
    origin = np.array([-X, -Y])
    i, j = np.meshgrid(np.arange(-c["n_across"] - 1, c["n_along"] + c["n_across"] + 2),
                       np.arange(c["n_across"] + 1), indexing="ij")
    Q = origin + np.c_[i.ravel(), j.ravel()] @ G0
    inside = (np.abs(Q[:, 0]) <= X + 1e-9) & (np.abs(Q[:, 1]) <= Y + 1e-9)
    return G0, origin, Q[inside]
