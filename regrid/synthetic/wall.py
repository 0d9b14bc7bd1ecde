"""A tapered wall: an open band of a cone with staggered rows of beads, the same count in every row.

The real case is a porcelain mug: rows of beads 6 mm apart, 10.1 degrees
apart around, on a wall whose radius grows from 38 to 48 mm, so the spacing
along a row drifts by about +-12 % from the bottom row to the top. A cone is
developable, so the truth is exact in its development: ``flat`` holds the
developed coordinates (apex at the origin, the band's centre line along
``+y``), true geodesic coordinates of the wall.

Geometry: a cone of half angle ``alpha`` (``sin alpha`` = radius growth
per slant length) whose band spans ``Theta`` around the axis between slant
distances ``rho_bot`` and ``rho_top`` from the apex. A point at slant
distance ``rho`` and angle ``theta`` around the axis develops to ``rho (sin
phi, cos phi)`` with ``phi = theta sin alpha``, and lies at radius ``rho
sin alpha``, height ``(rho - rho_bot) cos alpha``.

The lattice: rows ``k = 0 .. K`` at slant distances ``rho_k = rho_0 + k s``,
each with ``n`` beads ``Dtheta`` apart around the axis, odd rows shifted by
half a step (staggered). As a warp of a regular centred rectangular lattice
``q = i t1 + j t2``, ``t1 = (a, 0)``, ``t2 = (a / 2, s)`` (``a`` the pitch
along the median row): ``rho = rho_0 + q_y``, ``phi = phi_0 + q_x Dtheta
sin alpha / a``, with the exact Jacobian, so the truth fields are those of
``"nearregular_family"`` (:mod:`regrid.synthetic.nearregular`).
"""

import numpy as np
from scipy.spatial import Delaunay

from .. import mesh as _mesh
from .basis import reduce_generators
from .nearregular import warped_cells, warped_truth, with_lattice
from .sheet import ElementLayer, stamp_displacement
from .triangulate import compact_mesh
from .truth import SyntheticShape

_RADIUS = (30.0, 60.0)  # bottom row radius (mm)
_ROWS = (8, 13)  # rows of beads
_ROW_SPACING = (5.0, 9.0)  # slant distance between rows (mm)
_PITCH = (0.9, 1.4)  # pitch along the median row / row spacing
_PITCH_DRIFT = (0.08, 0.12)  # (r_top - r_bottom) / (2 r_median) over the rows, drawn 0.005 inside
_SPAN = (150.0, 220.0)  # degrees around the axis
_BEAD = (0.25, 0.33)  # bead radius / shortest local generator at the bottom row
_ELEVATION = (0.08, 0.15)  # bead height / row spacing
#: ``"flared_wall_family"``: a bowl's flared wall with faint beads (the Threshold bead bowl scan: radius 40 to
#: 84 mm over the bead rows, relief ~0.3 mm on 6 mm rows).
_FLARED_DRIFT = (0.2, 0.3)
_FLARED_ELEVATION = (0.03, 0.05)
_JITTER = 0.3
_HEX_AREA = np.sqrt(3.0) / 2.0


class ConeWarp:
    """The map of the regular lattice plane ``q`` onto the developed band (see the module docstring)."""

    def __init__(self, rho0, phi0, kappa):
        self.rho0, self.phi0, self.kappa = float(rho0), float(phi0), float(kappa)

    def __call__(self, Q):
        Q = np.asarray(Q, dtype=float).reshape(-1, 2)
        rho = self.rho0 + Q[:, 1]
        phi = self.phi0 + self.kappa * Q[:, 0]
        return np.c_[rho * np.sin(phi), rho * np.cos(phi)]

    def jacobian(self, Q):
        Q = np.asarray(Q, dtype=float).reshape(-1, 2)
        rho = self.rho0 + Q[:, 1]
        phi = self.phi0 + self.kappa * Q[:, 0]
        J = np.empty((len(Q), 2, 2))
        J[:, 0, 0] = rho * self.kappa * np.cos(phi)
        J[:, 1, 0] = -rho * self.kappa * np.sin(phi)
        J[:, 0, 1] = np.sin(phi)
        J[:, 1, 1] = np.cos(phi)
        return J

    def inverse(self, X):
        X = np.asarray(X, dtype=float).reshape(-1, 2)
        rho = np.hypot(X[:, 0], X[:, 1])
        phi = np.arctan2(X[:, 0], X[:, 1])
        return np.c_[(phi - self.phi0) / self.kappa, rho - self.rho0]

    def record(self):
        return {"rho0": self.rho0, "phi0": self.phi0, "kappa": self.kappa}


def _sector_points(rho0, rho1, half, h, rng):
    """Jittered hexagonal samples of the annular sector ``rho0 <= rho <= rho1, |phi| <= half`` plus its outline."""
    xs = rho1 * np.sin(half)
    y0 = rho0 * np.cos(half)
    dy = h * _HEX_AREA
    rows = np.arange(int(np.ceil((rho1 - y0) / dy)) + 2)
    cols = np.arange(int(np.ceil(2 * xs / h)) + 2)
    jj, ii = np.meshgrid(rows, cols, indexing="ij")
    off = rng.uniform(0, h, size=2)
    x = (ii + 0.5 * (jj % 2)).ravel() * h - xs - off[0]
    y = jj.ravel() * dy + y0 - off[1] * _HEX_AREA
    rad = _JITTER * h * np.sqrt(rng.uniform(size=x.size))
    ang = rng.uniform(0, 2 * np.pi, size=x.size)
    P = np.c_[x + rad * np.cos(ang), y + rad * np.sin(ang)]
    rho = np.hypot(P[:, 0], P[:, 1])
    phi = np.arctan2(P[:, 0], P[:, 1])
    m = 0.5 * h
    keep = (rho > rho0 + m) & (rho < rho1 - m) & (rho * np.sin(half - np.abs(phi)) > m) & (np.abs(phi) < half)
    P = P[keep]
    outline = []
    for r in (rho0, rho1):  # the arcs, corners included
        n = max(2, int(round(2 * half * r / h)))
        t = np.linspace(-half, half, n + 1)
        outline.append(r * np.c_[np.sin(t), np.cos(t)])
    n = max(1, int(round((rho1 - rho0) / h)))
    r = np.linspace(rho0, rho1, n + 1)[1:-1]
    for t in (-half, half):  # the straight sides, corners excluded
        outline.append(r[:, None] * np.array([np.sin(t), np.cos(t)]))
    return np.concatenate(outline + [P])


def _sector_mesh(rho0, rho1, half, n_vertices, rng_seed):
    """Irregular Delaunay triangulation of an annular sector with about `n_vertices` vertices: (P, F, h)."""
    area = half * (rho1**2 - rho0**2)
    perimeter = 2 * half * (rho0 + rho1) + 2 * (rho1 - rho0)
    a, b = area / _HEX_AREA, 0.42 * perimeter  # n = area / (HEX h^2) + 0.42 perimeter / h
    h = 2 * a / (-b + np.sqrt(b * b + 4 * a * n_vertices))
    P = _sector_points(rho0, rho1, half, h, np.random.default_rng(rng_seed))
    if abs(len(P) - n_vertices) > 0.01 * n_vertices:
        h *= np.sqrt(len(P) / n_vertices)
        P = _sector_points(rho0, rho1, half, h, np.random.default_rng(rng_seed))
    F = Delaunay(P).simplices.astype(np.int64)
    e1, e2 = P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]
    area2 = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    F[area2 < 0] = F[area2 < 0][:, [0, 2, 1]]
    c = P[F].mean(axis=1)
    # the inner arc is concave: the hull's triangles across it have their centroid inside rho0
    keep = (np.abs(area2) > 1e-3 * h * h) & (np.hypot(c[:, 0], c[:, 1]) > rho0)
    P, F = compact_mesh(P, F[keep])
    return P, F, h


def _on_cone(flat, sin_a, rho_bot):
    """Developed points on the cone: (positions, outward unit normals)."""
    rho = np.hypot(flat[:, 0], flat[:, 1])
    theta = np.arctan2(flat[:, 0], flat[:, 1]) / sin_a
    cos_a = np.sqrt(1.0 - sin_a * sin_a)
    r = rho * sin_a
    X = np.c_[r * np.cos(theta), r * np.sin(theta), (rho - rho_bot) * cos_a]
    N = np.c_[cos_a * np.cos(theta), cos_a * np.sin(theta), np.full(len(flat), -sin_a)]
    return X, N


def _draw_wall(rng, drift_range=_PITCH_DRIFT, elevation_range=_ELEVATION):
    """The cone, the band and the staggered rows (every drawn parameter); see :func:`make_family`."""
    r0 = float(rng.uniform(*_RADIUS))
    rows = int(rng.integers(_ROWS[0], _ROWS[1] + 1))
    s = float(rng.uniform(*_ROW_SPACING))
    drift = float(rng.uniform(drift_range[0] + 0.005, drift_range[1] - 0.005))
    # rows at radii r0 .. rK, (rK - r0) / (rK + r0) = drift (the median row's radius is their mean)
    rK = r0 * (1 + drift) / (1 - drift)
    sin_a = (rK - r0) / ((rows - 1) * s)
    r_mid = 0.5 * (r0 + rK)
    pitch = float(rng.uniform(*_PITCH)) * s  # along the median row
    dtheta = pitch / r_mid
    span = np.radians(float(rng.uniform(*_SPAN)))
    a0 = r0 * dtheta  # the shortest pitch (bottom row)
    shortest = min(a0, float(np.hypot(0.5 * a0, s)))
    bead = float(rng.uniform(*_BEAD)) * shortest
    longest = max(rK * dtheta, float(np.hypot(0.5 * rK * dtheta, s)))
    margin = longest + bead  # a plain surround of one (longest) spacing outside the elements
    n = int(np.floor((span - 2 * margin / r0) / dtheta - 0.5)) + 1  # beads per row, the stagger included
    elevation = float(rng.uniform(*elevation_range)) * s
    return {"bottom_row_radius": r0, "top_row_radius": rK, "n_rows": rows, "row_spacing": s,
            "pitch_drift": drift, "sin_half_angle": sin_a, "pitch": pitch, "step_deg": float(np.degrees(dtheta)),
            "span_deg": float(np.degrees(span)), "n_per_row": n, "stamp_radius": bead, "margin": margin,
            "elevation": elevation}


def tapered_wall_family(params, rng, s_tri, *, flared=False):
    """Build ``"tapered_wall_family"`` or, `flared`, ``"flared_wall_family"`` (see :func:`make_family`)."""
    w = _draw_wall(rng, _FLARED_DRIFT, _FLARED_ELEVATION) if flared else _draw_wall(rng)
    sin_a, s, pitch = w["sin_half_angle"], w["row_spacing"], w["pitch"]
    dtheta = np.radians(w["step_deg"])
    rho_row0 = w["bottom_row_radius"] / sin_a
    rho_bot = rho_row0 - w["margin"]
    rho_top = rho_row0 + (w["n_rows"] - 1) * s + w["margin"]
    half = 0.5 * np.radians(w["span_deg"]) * sin_a  # developed half angle
    # node (row k, m-th bead) = lattice point i t1 + j t2, j = k, i = m - floor(k / 2)
    G0 = np.array([[pitch, 0.0], [0.5 * pitch, s]])
    k, m = np.meshgrid(np.arange(w["n_rows"]), np.arange(w["n_per_row"]), indexing="ij")
    ij = np.c_[(m - k // 2).ravel(), k.ravel()]
    width = (w["n_per_row"] - 0.5) * dtheta  # the nodes' angular extent, the stagger included
    warp = ConeWarp(rho_row0, -0.5 * width * sin_a, dtheta * sin_a / pitch)
    G = reduce_generators(G0)  # the cells' nearest-node test needs a reduced basis
    ij_r = np.rint(ij @ G0 @ np.linalg.inv(G)).astype(np.int64)
    base_nodes = ij_r @ G
    centres = warp(base_nodes)
    flat, F, h = _sector_mesh(rho_bot, rho_top, half, params["n_vertices"], s_tri)
    base, normals = _on_cone(flat, sin_a, rho_bot)
    if len(F) and np.sum(_mesh.face_normals(base, F, normalize=False) * normals[F[:, 0]]) < 0:
        raise RuntimeError(f"{params['family']}: the triangles are not oriented outward")  # pragma: no cover
    layer = ElementLayer(centres, stamp="bump", radius=w["stamp_radius"])
    V = base + (w["elevation"] * stamp_displacement(flat, layer))[:, None] * normals
    nodes_xyz = _on_cone(centres, sin_a, rho_bot)[0]
    cells = warped_cells(flat, warp, G, np.zeros(2), ij_r)
    truth = warped_truth(warp, G, np.zeros(2), base_nodes, ij_r, nodes_xyz, cells, stamp="bump",
                         stamp_radius=w["stamp_radius"])
    row_pitch = np.linalg.norm(warp.jacobian(base_nodes) @ np.array([pitch, 0.0]), axis=1)
    w.update(rho_bottom=rho_bot, rho_top=rho_top, developed_half_angle_deg=float(np.degrees(half)),
             warp=warp.record(), n_elements=len(centres), kind="staggered", element="bead", stamp="bump",
             unwarped_generators=G.tolist(),
             row_pitch_drift=float(np.ptp(row_pitch) / (2 * np.median(row_pitch))))
    params.update(elevation=w["elevation"], lattices=[w], topology="disc")
    shape = SyntheticShape(name=params["family"], V=V, F=F, flat=flat, generators=truth.generators,
                           nodes_flat=truth.nodes_flat, nodes_xyz=nodes_xyz, structured=truth.structured,
                           elevation=w["elevation"], edge_length=_mesh.mean_edge_length(base, F), base=base,
                           params=params, normals=normals, stamp_radius=w["stamp_radius"])
    return with_lattice(shape, truth)
