"""A closed cup with a handle: beads in staggered rows on the outer wall, the rest plain.

``"cup_family"`` (through :func:`regrid.synthetic.make_closed`) is a solid
cup's surface: a surface of revolution of a closed profile (the inner floor
from the axis outwards, the inner wall up, a rounded rim, the outer wall
down, the underside back to the axis; the corners rounded by circular
fillets), plus a handle: a tube of radius 4-6 mm swept along a planar cubic
Bezier curve that leaves the wall along its normal from a root in the plain
band above the rows, reaches 20-30 mm out and comes back to a root in the
plain band below, stitched into a round hole (1.5 tube radii) at each root.
The surface is watertight, consistently oriented outwards and of genus 1.
The outer wall is a cone (tapered, the radius growing upwards) or a
cylinder; its middle band carries staggered rows of round beads, the same
count in every row, so the lattice closes around the wall (the *wrap*) and,
on a taper, the pitch along a row grows with the radius (as on
``"tapered_wall_family"``, whose truth fields it shares).

Triangulation: rings of vertices at arc-length steps along the profile
(each vertex jittered along the profile and around the axis), each ring's
count following its circumference, consecutive rings zipped by angle, a fan
at each pole; the handle's rings likewise along its curve, each end zipped
to the boundary of its root hole. The handle's vertices come last (from
``params["handle"]["first_vertex"]`` on).

Coordinates: ``flat`` is the outer wall's development, NaN elsewhere. On a
cone, ``rho (sin phi, cos phi)`` (``rho`` the slant distance from the
apex, ``phi = theta sin alpha``, ``theta`` in ``(-pi, pi]`` around the axis:
the seam at ``theta = pi``); on a cylinder ``(R theta, z)``. The wrap (going
once around) is ``params["wrap"]``, in lattice indices of the truth's
generators; ``params["wrap_vector"]`` is ``wrap @ generators`` (on a
cylinder the circumference, on a cone the median row's, along the row).
"""

import numpy as np

from ..lattice import nearest_lattice_index
from .. import mesh as _mesh
from .basis import reduce_generators
from .nearregular import in_median_basis, warped_truth, with_lattice
from .sheet import ElementLayer, stamp_displacement
from .truth import SyntheticShape
from .wall import ConeWarp

_ROWS = (6, 10)
_ROW_SPACING = (5.0, 8.0)  # slant distance between rows (mm)
_PITCH = (0.9, 1.4)  # pitch along the median row / row spacing
_TAPER = (0.085, 0.115)  # pitch drift on a tapered wall; a third of the draws are cylinders
_RADIUS = (30.0, 45.0)  # bottom row radius (mm)
_BEAD = (0.25, 0.33)  # of the shortest spacing
_ELEVATION = (0.08, 0.15)  # of the row spacing
_PLAIN = (1.3, 2.5)  # plain band below and above the rows, in longest spacings (plus the bead radius)
_THICKNESS = (3.0, 5.0)  # wall thickness (mm)
_BASE = (4.0, 8.0)  # bottom thickness (mm)
_HANDLE_RADIUS = (4.0, 6.0)  # the handle tube's radius (mm)
_HANDLE_REACH = (20.0, 30.0)  # the handle's farthest distance from the wall (mm)
_HOLE = 1.5  # root hole radius on the wall / tube radius (the strip between them joins the two)
_ROOT_GAP = 2.0  # plain wall between a root hole and the beads (mm)


class _ShiftWarp:
    """The untapered wall: the lattice plane shifted onto ``(R theta, z)``; the identity's Jacobian."""

    def __init__(self, offset):
        self.offset = np.asarray(offset, dtype=float)

    def __call__(self, Q):
        return np.asarray(Q, dtype=float).reshape(-1, 2) + self.offset

    def jacobian(self, Q):
        return np.tile(np.eye(2), (len(np.asarray(Q).reshape(-1, 2)), 1, 1))

    def inverse(self, X):
        return np.asarray(X, dtype=float).reshape(-1, 2) - self.offset

    def record(self):
        return {"offset": self.offset.tolist()}


# --------------------------------------------------------------------------
# the profile: a polyline in the (r, z) half plane with filleted corners


def _filleted(points, radii):
    """Segments of the polyline `points` with corner ``k`` rounded by an arc of radius ``radii[k]``.

    Returns a list of ``("line", p0, p1)`` and ``("arc", centre, radius, a0,
    a1)`` (angles in radians, the arc running from ``a0`` to ``a1``).
    """
    P = np.asarray(points, dtype=float)
    segs, start = [], P[0]
    for k in range(1, len(P) - 1):
        u = (P[k] - P[k - 1]) / np.linalg.norm(P[k] - P[k - 1])
        v = (P[k + 1] - P[k]) / np.linalg.norm(P[k + 1] - P[k])
        turn = np.arctan2(u[0] * v[1] - u[1] * v[0], u @ v)  # signed turning angle
        f = radii[k]
        d = f * np.tan(abs(turn) / 2)
        a, b = P[k] - d * u, P[k] + d * v
        left = np.sign(turn)
        c = a + f * left * np.array([-u[1], u[0]])
        a0 = np.arctan2(*(a - c)[::-1])
        segs.append(("line", start, a))
        segs.append(("arc", c, f, a0, a0 + turn))
        start = b
    segs.append(("line", start, P[-1]))
    return segs


def _segment_length(seg):
    if seg[0] == "line":
        return float(np.linalg.norm(seg[2] - seg[1]))
    return float(seg[2] * abs(seg[4] - seg[3]))


def _profile_at(segs, s):
    """Points (k, 2), unit tangents (k, 2) and segment index (k,) at arc lengths `s` along the profile."""
    lengths = np.array([_segment_length(g) for g in segs])
    ends = np.cumsum(lengths)
    idx = np.minimum(np.searchsorted(ends, s, side="right"), len(segs) - 1)
    local = s - (ends[idx] - lengths[idx])
    P, T = np.empty((len(s), 2)), np.empty((len(s), 2))
    for k, g in enumerate(segs):
        m = idx == k
        if not np.any(m):
            continue
        t = local[m] / lengths[k]
        if g[0] == "line":
            P[m] = g[1] + t[:, None] * (g[2] - g[1])
            T[m] = (g[2] - g[1]) / lengths[k]
        else:
            _, c, f, a0, a1 = g
            a = a0 + t * (a1 - a0)
            P[m] = c + f * np.c_[np.cos(a), np.sin(a)]
            T[m] = np.sign(a1 - a0) * np.c_[-np.sin(a), np.cos(a)]
    return P, T, idx


# --------------------------------------------------------------------------
# the surface of revolution


def zip_rings(a, ta, b, tb):
    """Triangles joining ring `a` (vertex ids, angles `ta`) to ring `b`: a closed strip, ``len(a) + len(b)``."""
    oa, ob = np.argsort(ta), np.argsort(tb)
    a, ta, b, tb = a[oa], ta[oa], b[ob], tb[ob]
    j0 = int(np.argmin(np.abs(np.angle(np.exp(1j * (tb - ta[0]))))))
    b, tb = np.roll(b, -j0), np.roll(tb, -j0)
    A = ta[0] + np.mod(ta - ta[0], 2 * np.pi)
    B = A[0] + np.angle(np.exp(1j * (tb[0] - A[0]))) + np.mod(tb - tb[0], 2 * np.pi)
    A, B = np.r_[A, A[0] + 2 * np.pi], np.r_[B, B[0] + 2 * np.pi]
    ma, mb = len(a), len(b)
    a, b = np.r_[a, a[0]], np.r_[b, b[0]]
    tris, i, j = [], 0, 0
    while i < ma or j < mb:  # a merge of two short sorted lists (a ring's vertices); no faster vector form
        if j == mb or (i < ma and A[i + 1] <= B[j + 1]):
            tris.append((a[i], a[i + 1], b[j]))
            i += 1
        else:
            tris.append((a[i], b[j + 1], b[j]))
            j += 1
    return tris


def _revolve(segs, n_vertices, rng, extra_area=0.0, aspect=1.0):
    """Mesh the surface of revolution of the profile `segs` (both ends on the axis).

    ``extra_area`` (mm^2) is surface to be added later at the same spacing
    (it takes its share of `n_vertices`); ``aspect`` stretches the
    triangles along the profile (rings ``sqrt(aspect)`` times farther
    apart, vertices on a ring as many times closer). Returns ``s`` (n,) arc length
    along the profile, ``theta`` (n,), ``F`` (outward), ``h`` the vertex
    spacing.
    """
    L = float(sum(_segment_length(g) for g in segs))
    fine = np.linspace(0.0, L, 4001)
    r_fine = _profile_at(segs, fine)[0][:, 0]
    area = 2 * np.pi * float(np.sum(0.5 * (r_fine[1:] + r_fine[:-1]) * np.diff(fine)))
    n_vertices = n_vertices * area / (area + extra_area)
    h = np.sqrt(2.0 * area / (np.sqrt(3.0) * n_vertices))
    for _ in range(4):  # the spacing from the area, then corrected from the count
        n_rings = max(3, int(round(L / (h * np.sqrt(3.0 * aspect) / 2.0))))
        ds = L / n_rings
        s_ring = np.arange(1, n_rings) * ds
        r_ring = _profile_at(segs, s_ring)[0][:, 0]
        counts = np.maximum(6, np.rint(2 * np.pi * r_ring * np.sqrt(aspect) / h)).astype(int)
        n = int(counts.sum()) + 2
        if abs(n - n_vertices) <= 0.01 * n_vertices:
            break
        h *= np.sqrt(n / n_vertices)
    s_all, theta_all, rings = [0.0], [0.0], []
    for sk, m in zip(s_ring, counts):
        start = len(s_all)
        step = 2 * np.pi / m
        t = np.mod((np.arange(m) + rng.uniform()) * step + rng.uniform(-0.25, 0.25, m) * step, 2 * np.pi) - np.pi
        s_all.extend(sk + rng.uniform(-0.2, 0.2, m) * ds)
        theta_all.extend(t)
        rings.append((np.arange(start, start + m), t))
    s_all.append(L)
    theta_all.append(0.0)
    last = len(s_all) - 1
    tris = []
    first = rings[0][0]
    tris += [(0, first[(k + 1) % len(first)], first[k]) for k in range(len(first))]
    for (a, ta), (b, tb) in zip(rings[:-1], rings[1:]):
        tris += zip_rings(a, ta, b, tb)
    end = rings[-1][0]
    tris += [(last, end[k], end[(k + 1) % len(end)]) for k in range(len(end))]
    F = np.array(tris, dtype=np.int64)[:, [0, 2, 1]]  # the strips run clockwise seen from outside
    return np.array(s_all), np.array(theta_all), F, h


def _on_revolution(segs, s, theta):
    """Positions and outward unit normals of profile points `s` turned by `theta` about the z axis."""
    P, T, idx = _profile_at(segs, s)
    N = np.c_[-T[:, 1], T[:, 0]]  # the profile runs with the solid on its right: left is outwards
    c, sn = np.cos(theta), np.sin(theta)
    X = np.c_[P[:, 0] * c, P[:, 0] * sn, P[:, 1]]
    Nx = np.c_[N[:, 0] * c, N[:, 0] * sn, N[:, 1]]
    return X, Nx, idx


# --------------------------------------------------------------------------
# the handle: a tube swept along a planar curve, stitched into two holes of the wall


def _bezier(P, t):
    """Points and unit tangents of the cubic Bezier curve with control points P (4, 3) at `t`."""
    t = t[:, None]
    X = (1 - t) ** 3 * P[0] + 3 * (1 - t) ** 2 * t * P[1] + 3 * (1 - t) * t**2 * P[2] + t**3 * P[3]
    D = 3 * (1 - t) ** 2 * (P[1] - P[0]) + 6 * (1 - t) * t * (P[2] - P[1]) + 3 * t**2 * (P[3] - P[2])
    return X, D / np.linalg.norm(D, axis=1, keepdims=True)


def _oriented_like(F, new):
    """`new` triangles flipped where needed so that, glued to the oriented `F`, every edge runs both ways.

    A sweep over the new triangles (a few thousand at most) fixes each one
    that shares an edge with an already oriented triangle, until all are
    fixed: the gluing is a strip between rings, so a sweep fixes its
    neighbours' ring and the sweeps are as many as the tube's rings.
    """
    seen = set(map(tuple, np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]).tolist()))
    out = new.copy()
    todo = list(range(len(new)))
    while todo:
        left = []
        for f in todo:
            a, b, c = out[f]
            edges = ((a, b), (b, c), (c, a))
            if any(e in seen for e in edges):  # an oriented neighbour runs the same way: flip
                out[f] = (a, c, b)
            elif not any((e[1], e[0]) in seen for e in edges):
                left.append(f)
                continue
            a, b, c = out[f]
            seen.update(((a, b), (b, c), (c, a)))
        if len(left) == len(todo):  # pragma: no cover - the new triangles touch the oriented ones
            raise RuntimeError("cup_family: the handle is not connected to the wall")
        todo = left
    return out


def _add_handle(mesh, roots, handle, h, rng, aspect=1.0):
    """Cut a hole around each root of the wall and join the two holes by a tube.

    ``mesh``: dict of ``V, F, base, normals, flat, structured, local`` (local:
    (n, 2) wall coordinates around the first root axis: arc length around
    and along the profile, NaN off the wall); ``roots``: two (point, outward
    normal, local coordinates) of the wall. Returns the new mesh dict (the
    handle's vertices appended) and the handle's record. ``aspect``
    stretches the tube's triangles along it, as :func:`_revolve` does.
    """
    V, F = mesh["V"], mesh["F"]
    cut = np.zeros(len(V), bool)
    for _, _, (u0, v0) in roots:
        du, dv = mesh["local"][:, 0] - u0, mesh["local"][:, 1] - v0
        d = np.hypot(du, dv)
        cut |= d < handle["hole_radius"]  # NaN (off the wall): False
        cut[np.nanargmin(d)] = True  # on a coarse mesh, the hole is at least one vertex's star
    for _ in range(len(V)):  # widen the holes where their outline pinches (a vertex on it twice)
        Fk = F[~cut[F].any(axis=1)]
        outline = _mesh.boundary_edges(Fk)
        pinch = np.bincount(outline.ravel(), minlength=len(V)) > 2
        if not pinch.any():
            break
        cut |= pinch
    F = Fk
    kept = np.zeros(len(V), bool)
    kept[F.ravel()] = True  # the cut vertices, and any left without a triangle
    F = (np.cumsum(kept) - 1)[F]
    out = {k: mesh[k][kept] for k in ("V", "base", "normals", "flat", "structured")}
    loops = _mesh.boundary_loops(F)
    if len(loops) != 2:  # pragma: no cover - the holes are discs of several vertex spacings
        raise RuntimeError("cup_family: a handle root is not one hole")
    (A, nA, _), (B, nB, _) = roots
    t = np.radians(handle["theta_deg"])
    bn = np.array([-np.sin(t), np.cos(t), 0.0])  # perpendicular to the handle's plane (the roots' half plane)
    r, lift, L = handle["radius"], 0.3 * handle["radius"], handle["reach"] / 0.75
    ctrl = np.array([A + lift * nA, A + L * nA, B + L * nB, B + lift * nB])
    fine = np.linspace(0.0, 1.0, 2001)
    Xf, _ = _bezier(ctrl, fine)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(Xf, axis=0), axis=1))]
    n_st = max(4, int(round(arc[-1] / (h * np.sqrt(3.0 * aspect) / 2.0)))) + 1
    C, T = _bezier(ctrl, np.interp(np.linspace(0.0, arc[-1], n_st), arc, fine))
    m = max(6, int(round(2 * np.pi * r * np.sqrt(aspect) / h)))
    n0 = len(out["V"])
    rings, pts, nrm = [], [], []
    for k in range(n_st):
        e1 = np.cross(T[k], bn)
        phi = 2 * np.pi * (np.arange(m) + rng.uniform()) / m + rng.uniform(-0.2, 0.2, m) * 2 * np.pi / m
        radial = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * bn
        rings.append((n0 + k * m + np.arange(m), np.mod(phi + np.pi, 2 * np.pi) - np.pi, e1))
        pts.append(C[k] + r * radial)
        nrm.append(radial)
    tris = []
    for k in range(n_st - 1):
        tris += zip_rings(rings[k][0], rings[k][1], rings[k + 1][0], rings[k + 1][1])
    Vall = np.concatenate([out["V"], *pts])
    first = int(np.argmin([np.linalg.norm(Vall[lp].mean(axis=0) - C[0]) for lp in loops]))
    for loop, k in ((loops[first], 0), (loops[1 - first], n_st - 1)):
        # the hole's outline in its own order (it need not be star-shaped about the root), turning the way
        # the ring's angles do, parameterised by arc length from the angle of its first vertex
        loop = np.asarray(loop)
        d = Vall[loop] - C[k]
        ang = np.arctan2(d @ bn, d @ rings[k][2])
        if np.sum(np.angle(np.exp(1j * np.diff(np.r_[ang, ang[0]])))) < 0:
            loop, ang = loop[::-1], ang[::-1]
        step = np.linalg.norm(Vall[np.roll(loop, -1)] - Vall[loop], axis=1)
        turn = ang[0] + 2 * np.pi * np.r_[0.0, np.cumsum(step)[:-1]] / step.sum()
        tris += zip_rings(loop, np.angle(np.exp(1j * turn)), rings[k][0], rings[k][1])
    Fh = _oriented_like(F, np.array(tris, dtype=np.int64))
    tube = np.concatenate(pts)
    out["V"] = Vall
    out["F"] = np.concatenate([F, Fh])
    out["base"] = np.concatenate([out["base"], tube])
    out["normals"] = np.concatenate([out["normals"], *nrm])
    out["flat"] = np.concatenate([out["flat"], np.full((len(tube), 2), np.nan)])
    out["structured"] = np.concatenate([out["structured"], np.zeros(len(tube), bool)])
    record = dict(handle, first_vertex=int(n0), n_removed=int(np.count_nonzero(~kept)), length=float(arc[-1]),
                  roots=[A.tolist(), B.tolist()], control_points=ctrl.tolist())
    return out, record


# --------------------------------------------------------------------------
# the family


def _draw_cup(rng):
    rows = int(rng.integers(_ROWS[0], _ROWS[1] + 1))
    s = float(rng.uniform(*_ROW_SPACING))
    tapered = bool(rng.uniform() < 2.0 / 3.0)
    drift = float(rng.uniform(*_TAPER)) if tapered else 0.0
    r0 = float(rng.uniform(*_RADIUS))
    rK = r0 * (1 + drift) / (1 - drift)
    sin_a = (rK - r0) / ((rows - 1) * s)
    r_mid = 0.5 * (r0 + rK)
    n = int(round(2 * np.pi * r_mid / (float(rng.uniform(*_PITCH)) * s)))
    pitch = 2 * np.pi * r_mid / n  # along the median row: n of them close the row
    a0 = r0 * 2 * np.pi / n
    shortest = min(a0, float(np.hypot(0.5 * a0, s)))
    bead = float(rng.uniform(*_BEAD)) * shortest
    longest = max(rK * 2 * np.pi / n, float(np.hypot(0.5 * rK * 2 * np.pi / n, s)))
    below = float(rng.uniform(*_PLAIN)) * longest + bead
    above = float(rng.uniform(*_PLAIN)) * longest + bead
    return {"n_rows": rows, "row_spacing": s, "tapered": tapered, "pitch_drift": drift, "bottom_row_radius": r0,
            "top_row_radius": rK, "sin_half_angle": sin_a, "n_per_row": n, "pitch": pitch,
            "step_deg": 360.0 / n, "stamp_radius": bead, "plain_below": below, "plain_above": above,
            "thickness": float(rng.uniform(*_THICKNESS)), "base": float(rng.uniform(*_BASE)),
            "bottom_fillet": float(rng.uniform(2.0, 4.0)), "floor_fillet": float(rng.uniform(3.0, 6.0)),
            "elevation": float(rng.uniform(*_ELEVATION)) * s, "phase": float(rng.uniform())}


def _draw_handle(rng, c):
    """The handle (tube radius, reach, angle) drawn after the cup; the plain bands widened to hold its roots."""
    radius = float(rng.uniform(*_HANDLE_RADIUS))
    hole = _HOLE * radius
    need = c["stamp_radius"] + 2 * (_ROOT_GAP + hole)
    c["plain_below"] = max(c["plain_below"], need + float(rng.uniform(0.0, 2.0)))
    c["plain_above"] = max(c["plain_above"], need + 0.5 * c["thickness"] + float(rng.uniform(0.0, 2.0)))
    return {"radius": radius, "hole_radius": hole, "reach": float(rng.uniform(*_HANDLE_REACH)),
            "theta_deg": float(rng.uniform(-180.0, 180.0))}


def _cup_profile(c):
    """The cup's profile (segments) and the outer wall's straight part: (segs, wall index, z of the rows)."""
    sin_a = c["sin_half_angle"]
    cos_a = np.sqrt(1.0 - sin_a * sin_a)
    tan_a = sin_a / cos_a
    slant = (c["n_rows"] - 1) * c["row_spacing"]
    # the outer wall: straight from z = 0 (before the fillet) to the rim, rows in its middle
    z_row0 = (c["plain_below"] + c["bottom_fillet"]) * cos_a
    z_top = z_row0 + (slant + c["plain_above"] + c["thickness"]) * cos_a
    r_z0 = c["bottom_row_radius"] - z_row0 * tan_a  # outer radius at z = 0

    def outer(z):
        return r_z0 + z * tan_a

    def inner(z):
        return outer(z) - c["thickness"] / cos_a

    b = c["base"]
    pts = [(0.0, b), (inner(b), b), (inner(z_top), z_top), (outer(z_top), z_top), (outer(0.0), 0.0), (0.0, 0.0)]
    rim = 0.45 * c["thickness"]
    radii = [0.0, c["floor_fillet"], rim, rim, c["bottom_fillet"], 0.0]
    return _filleted(pts, radii), 6, {"z_row0": z_row0, "z_top": z_top, "r_z0": r_z0, "cos_a": cos_a}


def build_cup(name, seed, n_vertices, rng, rt, aspect=1.0, plain=False):
    c = _draw_cup(rng)
    handle = _draw_handle(rng, c)
    segs, wall, geo = _cup_profile(c)
    sin_a, cos_a, n = c["sin_half_angle"], geo["cos_a"], c["n_per_row"]
    # the handle's roots: on the wall's plain bands, above the top row and below the bottom one
    s_wall = sum(_segment_length(g) for g in segs[:wall])
    top = segs[wall][1][1]  # z where the straight wall starts (below the rim's fillet)
    offset = c["stamp_radius"] + _ROOT_GAP + handle["hole_radius"]
    z_rows = (geo["z_row0"], geo["z_row0"] + (c["n_rows"] - 1) * c["row_spacing"] * cos_a)
    s_roots = np.array([s_wall + (top - z_rows[1]) / cos_a - offset, s_wall + (top - z_rows[0]) / cos_a + offset])
    th = np.radians(handle["theta_deg"])
    P_roots, N_roots, _ = _on_revolution(segs, s_roots, np.full(2, th))
    gap = float(np.linalg.norm(P_roots[0] - P_roots[1]))
    extra = 2 * np.pi * handle["radius"] * (gap + 2 * handle["reach"]) - 2 * np.pi * handle["hole_radius"] ** 2
    s, theta, F, h = _revolve(segs, n_vertices, rt, extra_area=extra, aspect=aspect)
    base, normals, seg_of = _on_revolution(segs, s, theta)
    on_wall = seg_of == wall
    pitch, rs = c["pitch"], c["row_spacing"]
    # the lattice plane: node (row k, m-th bead) = i t1 + j t2, j = k, i = m - floor(k / 2)
    G0 = np.array([[pitch, 0.0], [0.5 * pitch, rs]])
    G = reduce_generators(G0)
    k, m = np.meshgrid(np.arange(c["n_rows"]), np.arange(n), indexing="ij")
    ij0 = np.c_[(m - k // 2).ravel(), k.ravel()]
    Q = ij0 @ G0
    period = n * pitch  # the wrap in the lattice plane: n t1
    Q[:, 0] = np.mod(Q[:, 0] + c["phase"] * pitch, period) - c["phase"] * pitch  # one period, the seam at +-pi
    ij0[:, 0] = np.rint((Q[:, 0] - 0.5 * pitch * ij0[:, 1]) / pitch).astype(int)
    X3 = base[on_wall]
    r_v = np.hypot(X3[:, 0], X3[:, 1])
    th_v = np.arctan2(X3[:, 1], X3[:, 0])
    start = -np.pi + c["phase"] * 2 * np.pi / n  # the angle of Q_x = 0
    warp, flat_wall, to_xyz = _wall_development(c, geo, X3, r_v, th_v, start, period)
    flat = np.full((len(s), 2), np.nan)
    flat[on_wall] = flat_wall
    ij_r = np.rint(ij0 @ G0 @ np.linalg.inv(G)).astype(np.int64)
    centres = warp(Q)
    # stamps in the development, the nodes repeated one wrap either side across the seam
    copies = np.concatenate([warp(Q + [dx, 0.0]) for dx in (-period, 0.0, period)])
    layer = ElementLayer(copies, stamp="bump", radius=c["stamp_radius"])
    height = np.zeros(len(s))
    height[on_wall] = 0.0 if plain else stamp_displacement(flat_wall, layer)
    V = base + (c["elevation"] * height)[:, None] * normals
    # structured: the wall vertices whose nearest lattice point (in the plane, any wrap) is in a row
    vij = nearest_lattice_index(warp.inverse(flat_wall), G, np.zeros(2)) @ G @ np.linalg.inv(G0)
    row = np.rint(vij[:, 1]).astype(int)
    structured = np.zeros(len(s), bool)
    structured[on_wall] = (row >= 0) & (row < c["n_rows"])
    local = np.full((len(s), 2), np.nan)
    local[on_wall] = np.c_[r_v * np.angle(np.exp(1j * (th_v - th))), s[on_wall]]
    mesh, handle = _add_handle(
        {"V": V, "F": F, "base": base, "normals": normals, "flat": flat, "structured": structured, "local": local},
        [(P_roots[0], N_roots[0], (0.0, s_roots[0])), (P_roots[1], N_roots[1], (0.0, s_roots[1]))], handle, h, rt,
        aspect)
    V, F, base, normals, flat, structured = (mesh[k] for k in ("V", "F", "base", "normals", "flat", "structured"))
    truth = warped_truth(warp, G, np.zeros(2), Q, ij_r, to_xyz(centres), structured, stamp="bump",
                         stamp_radius=c["stamp_radius"])
    # the wrap n t1 (lattice plane) in the truth's indices (those of the median basis)
    _, U, _ = in_median_basis(warp, G, Q)
    wrap = [int(x) for x in np.rint(np.array([n, 0]) @ G0 @ np.linalg.inv(G) @ np.linalg.inv(U))]
    c.update(warp=warp.record(), kind="staggered", element="bead", stamp="bump", unwarped_generators=G.tolist(),
             n_elements=len(Q), wall_z=[0.0, geo["z_top"]])
    params = {"family": name, "seed": seed, "n_vertices": n_vertices, "elevation": c["elevation"],
              "lattices": [c], "topology": "torus", "handle": handle, "wrap": wrap,
              "wrap_vector": (np.array(wrap) @ truth.generators).tolist(),
              "profile": [[g[0]] + [np.asarray(x).tolist() if np.ndim(x) else float(x) for x in g[1:]]
                          for g in segs]}
    shape = SyntheticShape(name=name, V=V, F=F, flat=flat, generators=truth.generators,
                           nodes_flat=truth.nodes_flat, nodes_xyz=truth.nodes_xyz, structured=structured,
                           elevation=c["elevation"], edge_length=_mesh.mean_edge_length(V, F), base=base,
                           params=params, normals=normals, stamp_radius=c["stamp_radius"])
    return with_lattice(shape, truth)


def _wall_development(c, geo, X3, r_v, th_v, start, period):
    """The wall's development: the warp from the lattice plane, the wall vertices in it, and its map to 3D.

    A tapered wall unrolls as a cone (:class:`ConeWarp`), a straight one as
    a cylinder (:class:`_ShiftWarp`). ``X3`` are the wall vertices, ``r_v``
    and ``th_v`` their radius and angle, ``start`` the angle of the lattice
    plane's origin and ``period`` the wrap's length in it.
    """
    sin_a, cos_a = c["sin_half_angle"], geo["cos_a"]
    if c["tapered"]:
        z_apex = -geo["r_z0"] / np.tan(np.arcsin(sin_a))
        rho_row0 = c["bottom_row_radius"] / sin_a
        warp = ConeWarp(rho_row0, start * sin_a, 2 * np.pi * sin_a / period)
        rho_v = np.hypot(r_v, X3[:, 2] - z_apex)
        flat_wall = rho_v[:, None] * np.c_[np.sin(th_v * sin_a), np.cos(th_v * sin_a)]

        def to_xyz(D):
            rho, phi = np.hypot(D[:, 0], D[:, 1]), np.arctan2(D[:, 0], D[:, 1])
            t = phi / sin_a
            return np.c_[rho * sin_a * np.cos(t), rho * sin_a * np.sin(t), z_apex + rho * cos_a]
    else:
        R = c["bottom_row_radius"]
        warp = _ShiftWarp([R * start, geo["z_row0"]])
        flat_wall = np.c_[R * th_v, X3[:, 2]]

        def to_xyz(D):
            t = D[:, 0] / R
            return np.c_[R * np.cos(t), R * np.sin(t), D[:, 1]]
    return warp, flat_wall, to_xyz
