"""Generated stamped and embossed surfaces with exact ground truth.

Every shape is built in a flat rectangle ``[0, W] x [0, H]`` (millimetres):
jittered hexagonal samples plus straight boundary samples are triangulated
with :class:`scipy.spatial.Delaunay` (an irregular triangulation, never grid
connectivity), elements ("stamps") are placed on a lattice of nodes, the sheet
is bent by an exact isometry (or, for ``"sphere_cap"``, the exponential map)
and the stamps displace the vertices along the normal of the bent base surface.
Holes (windows, perforations, missing parts) are cut out of the triangulation
with sampled outlines, so their rims are clean.

The ground truth (lattice generators, node positions in the flat domain and on
the surface, the structured-vertex mask, elevation, mean edge length) is exact
by construction; see :class:`SyntheticShape`.

Randomness comes from ``seed`` only. Independent random streams are used for
the triangulation, the missing parts, random element positions, element
heights and the two noises, so e.g. ``noise=0.7`` and ``noise=0`` with the
same seed give the same triangulation and differ only by the noise.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import Delaunay, cKDTree

from . import mesh as _mesh
from .errors import InvalidParameterError

__all__ = [
    "SyntheticShape",
    "NAMES",
    "STAMPS",
    "BENDS",
    "make",
    "stamped_sheet",
    "bend_sheet",
    "reduce_generators",
    "lattice_error",
    "flat_plate",
    "rolled_plate",
    "plate_with_hole",
]

STAMPS = ("bump", "dimple", "asymmetric", "square", "hole", "window", "none")
BENDS = ("flat", "cylinder", "sine_roll", "cone", "tilted_cylinder", "sphere_cap")
_HOLE_STAMPS = ("hole", "window")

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


@dataclass(frozen=True)
class SyntheticShape:
    """A generated surface and its exact ground truth.

    Attributes
    ----------
    name : str
        Shape name (one of :data:`NAMES`, or ``"stamped_sheet"``).
    V : (n, 3) float64 ndarray
        Final surface: bent, stamped, holes cut, noise added.
    F : (m, 3) int64 ndarray
        Triangles, counter-clockwise in the flat domain.
    flat : (n, 2) float64 ndarray
        True flat (intrinsic) coordinates of each vertex in mm, in
        ``[0, W] x [0, H]``; for ``"sphere_cap"`` the exponential-map
        coordinates about the sheet centre ``(W/2, H/2)`` (offset by it).
    generators : (2, 2) float64 ndarray or None
        True lattice generators (rows) in flat mm, Lagrange-Gauss reduced (see
        :func:`reduce_generators`); None when there is no lattice.
    nodes_flat : (k, 2) float64 ndarray
        True nodes (element centres) in flat coordinates, only those whose
        element lies (at least half) on the surface that remains.
    nodes_xyz : (k, 3) float64 ndarray
        The same nodes on the bent base surface (before stamps and noise),
        also when a node sits in a hole (window centre).
    structured : (n,) bool ndarray
        Vertex lies in the (closed) lattice Voronoi cell of a true node.
    elevation : float
        Stamp elevation in mm (> 0); for holes the nominal stamp scale.
    edge_length : float
        Mean edge length of ``V, F``.
    base : (n, 3) float64 ndarray
        The bent base surface without stamps and noise.
    params : dict
        Everything needed to regenerate: ``stamped_sheet(**params)``.
    node_heights : (k,) float64 ndarray
        Height multiplier of each true node's element (1 unless
        ``element_heights`` was given).
    normals : (n, 3) float64 ndarray
        Unit normals of the base surface (the stamp direction).
    elements_flat : (e, 2) float64 ndarray
        Centres of all stamped elements on the remaining surface, lattice or
        not (for ``"random_bumps"`` the random positions, where ``nodes_flat``
        is empty).
    stamp_radius : float
        Support radius of one element (mm): the stamp is zero beyond it.
    """

    name: str
    V: np.ndarray
    F: np.ndarray
    flat: np.ndarray
    generators: np.ndarray | None
    nodes_flat: np.ndarray
    nodes_xyz: np.ndarray
    structured: np.ndarray
    elevation: float
    edge_length: float
    base: np.ndarray
    params: dict
    node_heights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    elements_flat: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    stamp_radius: float = 0.0

    def truth(self):
        """JSON-serialisable ground truth.

        Returns
        -------
        dict
            ``name``, ``generators`` (list of 2 rows or None), ``nodes_flat``,
            ``nodes_xyz``, ``node_heights``, ``elevation``, ``edge_length``,
            ``stamp_radius``, ``n_vertices``, ``n_structured`` and ``params``
            (callables written as their ``repr``).
        """
        return {
            "name": self.name,
            "generators": None if self.generators is None else self.generators.tolist(),
            "nodes_flat": self.nodes_flat.tolist(),
            "nodes_xyz": self.nodes_xyz.tolist(),
            "node_heights": self.node_heights.tolist(),
            "elevation": float(self.elevation),
            "edge_length": float(self.edge_length),
            "stamp_radius": float(self.stamp_radius),
            "n_vertices": int(len(self.V)),
            "n_structured": int(np.count_nonzero(self.structured)),
            "params": _jsonable(self.params),
        }


# --------------------------------------------------------------------------
# parameter checks (one message format, see regrid/_checks.py)


def _fail(name, caller, constraint, value):
    raise InvalidParameterError(
        f"The '{name}' parameter of {caller} must be {constraint}. Got {value!r} instead."
    )


def _check_real(value, name, caller, *, lo=None, hi=None, lo_open=False):
    text = "a float"
    if lo is not None and hi is not None:
        text += f" in the range {'(' if lo_open else '['}{lo}, {hi}]"
    elif lo is not None:
        text += f" {'>' if lo_open else '>='} {lo}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        _fail(name, caller, text, value)
    v = float(value)
    if not np.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and v > hi):
        _fail(name, caller, text, value)
    return v


def _check_int(value, name, caller, *, lo=None, hi=None):
    text = "an int" + (f" >= {lo}" if lo is not None and hi is None else "")
    if lo is not None and hi is not None:
        text = f"an int in the range [{lo}, {hi}]"
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        _fail(name, caller, text, value)
    v = int(value)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        _fail(name, caller, text, value)
    return v


def _check_choice(value, name, caller, choices):
    if not isinstance(value, str) or value not in choices:
        _fail(name, caller, "one of " + ", ".join(repr(c) for c in choices), value)
    return value


def _check_pair(value, name, caller, *, positive=True):
    text = "a pair of positive floats" if positive else "a pair of finite floats"
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(name, caller, text, value)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)) or (positive and np.any(arr <= 0)):
        _fail(name, caller, text, value)
    return arr


def _check_generators(value, caller):
    text = "None or a (2, 2) array of two linearly independent lattice vectors (rows)"
    try:
        G = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail("generators", caller, text, value)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)):
        _fail("generators", caller, text, value)
    if abs(np.linalg.det(G)) <= 1e-9 * max(np.sum(G * G), 1e-300):
        _fail("generators", caller, text, value)
    return G


# --------------------------------------------------------------------------
# lattice utilities


def reduce_generators(generators):
    """Lagrange-Gauss reduce a 2D lattice basis.

    Parameters
    ----------
    generators : (2, 2) float array_like
        Two linearly independent lattice vectors (rows).

    Returns
    -------
    (2, 2) float64 ndarray
        Reduced basis ``t1, t2`` of the same lattice: ``|t1| <= |t2|``,
        ``|t1 . t2| <= |t1|^2 / 2``, with the sign convention ``t1`` pointing
        into the half plane ``x > 0`` (or along ``+y``), ``t1 . t2 >= 0`` and
        ``det [t1; t2] > 0`` when possible (``t2`` counter-clockwise from
        ``t1``; for a rectangular lattice ``t1 . t2 = 0`` and the determinant
        sign decides).

    Raises
    ------
    InvalidParameterError
        If `generators` is not a non-degenerate (2, 2) array.

    Examples
    --------
    >>> reduce_generators([[10.0, 0.0], [13.0, 10.0]]).tolist()
    [[10.0, 0.0], [3.0, 10.0]]
    """
    G = _check_generators(generators, "reduce_generators")
    a, b = G[0].copy(), G[1].copy()
    if a @ a > b @ b:
        a, b = b, a
    for _ in range(200):  # converges in O(log) steps; the bound guards bad floats
        mu = np.round((a @ b) / (a @ a))
        b = b - mu * a
        if b @ b < a @ a * (1.0 - 1e-12):
            a, b = b, a
        else:
            break
    if a[0] < 0 or (a[0] == 0 and a[1] < 0):
        a = -a
    # among b, -b, b - a, ... pick the shortest-equivalent with a . b >= 0
    if a @ b < 0:
        b = -b
    if a[0] * b[1] - a[1] * b[0] < 0:
        # flipping b changes the sign of a . b; only allowed when a . b == 0
        # or when b - a (reflected choice) is equally short.
        if abs(a @ b) <= 1e-12 * (a @ a):
            b = -b
        elif abs((b - a) @ (b - a) - b @ b) <= 1e-9 * (b @ b):
            b = a - b
    return np.array([a, b], dtype=np.float64)


def lattice_error(generators, reference):
    """Relative mismatch between two 2D lattices, invariant to the choice of basis.

    Parameters
    ----------
    generators : (2, 2) float array_like
        Basis (rows) of the lattice to judge, e.g. recovered generators.
    reference : (2, 2) float array_like
        Basis (rows) of the true lattice.

    Returns
    -------
    float
        ``max_i |g_i - nearest reference-lattice vector| / |g_i|`` over both
        reduced bases, each measured against the other lattice; 0 for the same
        lattice, lower is better. A sub-lattice (e.g. doubled generators)
        scores 0 one way but not the other, so it does not pass.

    Raises
    ------
    InvalidParameterError
        If either argument is not a non-degenerate (2, 2) array.

    Examples
    --------
    >>> lattice_error([[0.0, 10.0], [10.0, 10.0]], [[10.0, 0.0], [0.0, 10.0]])
    0.0
    """
    A = reduce_generators(generators)
    B = reduce_generators(reference)
    err = 0.0
    for X, Y in ((A, B), (B, A)):
        ij = _nearest_lattice_index(X, Y, np.zeros(2))
        d = np.linalg.norm(X - ij @ Y, axis=1) / np.linalg.norm(X, axis=1)
        err = max(err, float(d.max()))
    return err


def _lattice_nodes(generators, origin, lo, hi):
    """All lattice points ``origin + i t1 + j t2`` inside the box [lo, hi]; also (i, j)."""
    Binv = np.linalg.inv(generators)
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [lo[0], hi[1]], [hi[0], hi[1]]])
    c = (corners - origin) @ Binv
    i0, j0 = np.floor(c.min(axis=0)).astype(int) - 1
    i1, j1 = np.ceil(c.max(axis=0)).astype(int) + 1
    ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    ij = np.stack([ii.ravel(), jj.ravel()], axis=1)
    P = origin + ij @ generators
    inside = np.all((P >= lo - 1e-9) & (P <= hi + 1e-9), axis=1)
    return P[inside], ij[inside]


def _nearest_lattice_index(points, generators, origin):
    """(n, 2) int indices (i, j) of the lattice point nearest each point (reduced basis)."""
    Binv = np.linalg.inv(generators)
    c = (points - origin) @ Binv
    base = np.floor(c).astype(np.int64)
    best = np.full(len(points), np.inf)
    best_ij = base.copy()
    for di in (-1, 0, 1, 2):  # 16 candidate cells: enough for a reduced basis
        for dj in (-1, 0, 1, 2):
            ij = base + np.array([di, dj])
            d = points - (origin + ij @ generators)
            d2 = np.einsum("ij,ij->i", d, d)
            better = d2 < best
            best[better] = d2[better]
            best_ij[better] = ij[better]
    return best_ij


def _ij_keys(ij):
    ij = np.asarray(ij, dtype=np.int64)
    return (ij[:, 0] + (1 << 20)) * (1 << 21) + (ij[:, 1] + (1 << 20))


# --------------------------------------------------------------------------
# cuts: holes cut into the flat triangulation, with sampled outlines


class _Cuts:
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


def _cut_sdf(cuts, points, reach):
    out = np.full(len(points), float(reach))
    for cut in cuts:
        out = np.minimum(out, cut.sdf(points, reach=reach))
    return out


def _cut_area_fraction(size, cuts):
    """Fraction of the flat rectangle inside the cuts (quadrature on a fine grid)."""
    W, H = size
    if not any(len(c) for c in cuts):
        return 0.0
    nx = 256  # area error ~ perimeter * W / nx / 2 per cut edge: < 0.3 % of the sheet
    ny = max(2, int(round(nx * H / W)))
    x = (np.arange(nx) + 0.5) * (W / nx)
    y = (np.arange(ny) + 0.5) * (H / ny)
    P = np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1).reshape(-1, 2)
    return float(np.mean(_cut_sdf(cuts, P, 1.0) < 0))


def _spacing_for(size, n_vertices, cuts):
    """Sample spacing so that the triangulation has about ``n_vertices`` vertices."""
    W, H = size
    frac = _cut_area_fraction(size, cuts)
    area = W * H * (1.0 - frac)
    perimeter = 2 * (W + H)
    for cut in cuts:  # the outline length of the cuts, approximately
        if len(cut) == 0:
            continue
        if cut.kind == "disc":
            perimeter += float(np.sum(2 * np.pi * cut.radii))
        else:
            perimeter += len(cut) * 4.0 * float(np.sum(cut.half))
    # n = area / (HEX h^2) + GAIN * perimeter / h  ->  quadratic in x = 1/h
    a = area / _HEX_AREA
    b = _BOUNDARY_GAIN * perimeter
    x = (-b + np.sqrt(b * b + 4 * a * n_vertices)) / (2 * a)
    return 1.0 / x


def _triangulate(size, n_vertices, seed, cuts=()):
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
        keep &= _cut_sdf(cuts, centroid, 2 * h) >= 0
    F = F[keep]
    return _compact(P, F) + (h,)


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
        P = P[_cut_sdf(cuts, P, reach) >= m]
        B = B[_cut_sdf(cuts, B, reach) >= m]
        outlines = []
        for k, cut in enumerate(cuts):
            O = cut.outline(h)
            O = O[(O[:, 0] > m) & (O[:, 0] < W - m) & (O[:, 1] > m) & (O[:, 1] < H - m)]
            others = [c for q, c in enumerate(cuts) if q != k]
            if others:
                O = O[_cut_sdf(others, O, reach) >= m]
            # the outline of a union of overlapping same-family cuts: keep samples
            # not strictly inside another cut of the family
            O = O[cut.sdf(O, reach=reach) >= -1e-9 * h]
            outlines.append(O)
        return np.concatenate([B, P] + outlines)
    return np.concatenate([B, P])


def _compact(P, F, *arrays):
    used = np.zeros(len(P), bool)
    used[F.ravel()] = True
    remap = np.cumsum(used) - 1
    out = (P[used], remap[F].astype(np.int64))
    return out + tuple(a[used] for a in arrays) if arrays else out


def _keep_largest(P, F):
    """Keep the largest connected component; returns ``(P, F, kept_vertex_mask)``."""
    mask = _mesh.largest_component(F, len(P))
    keep_face = mask[F[:, 0]]
    remap = np.cumsum(mask) - 1
    return P[mask], remap[F[keep_face]].astype(np.int64), mask


# --------------------------------------------------------------------------
# bends: maps of the flat rectangle into 3D, with unit normals


def _bend_defaults(bend, size, bend_params, caller):
    W, H = size
    L = max(W, H)
    defaults = {
        "flat": {},
        "cylinder": {"radius": 0.7 * L},
        "tilted_cylinder": {"radius": 0.7 * L, "axis_angle": 30.0},
        "sine_roll": {"amplitude": 0.45, "wavelength": W / 2.0, "radius": float(W)},
        "cone": {"apex_distance": float(H), "wrap": 120.0},
        "sphere_cap": {"radius": 1.2 * L},
    }[bend]
    params = dict(defaults)
    if bend_params is not None:
        if not isinstance(bend_params, dict):
            _fail("bend_params", caller, "None or a dict", bend_params)
        unknown = sorted(set(bend_params) - set(defaults))
        if unknown:
            _fail("bend_params", caller, f"a dict with keys among {sorted(defaults)} for bend {bend!r}", bend_params)
        params.update(bend_params)
    for key, value in params.items():
        lo_open = key not in ("axis_angle", "amplitude")
        v = _check_real(value, "bend_params", caller, lo=None if key == "axis_angle" else 0.0, lo_open=lo_open)
        params[key] = v
    if bend in ("cylinder", "tilted_cylinder") and params["radius"] <= 0:
        _fail("bend_params", caller, "a dict with 'radius' > 0", bend_params)
    if bend == "cone":
        phi = 2 * np.arctan2(W / 2.0, params["apex_distance"])
        if np.radians(params["wrap"]) <= phi or params["wrap"] >= 360.0:
            _fail(
                "bend_params", caller,
                f"a dict whose cone 'wrap' (degrees) lies in ({np.degrees(phi):.4g}, 360)", bend_params,
            )
    return params


def bend_sheet(flat, *, size, bend="sine_roll", bend_params=None):
    """Map flat sheet coordinates onto a bent surface.

    Parameters
    ----------
    flat : (n, 2) float array_like
        Points of the flat rectangle ``[0, W] x [0, H]`` in mm.
    size : (2,) float tuple
        ``(W, H)``; the bends are centred on the sheet centre, which maps to
        the origin.
    bend : str, default="sine_roll"
        ``"flat"``: ``z = 0``. ``"cylinder"``: roll about an axis parallel to
        the flat y axis (``radius``). ``"tilted_cylinder"``: roll about an axis
        at ``axis_angle`` degrees to the flat x axis (``radius``, ``axis_angle``).
        ``"sine_roll"``: generalised cylinder whose profile has tangent angle
        ``theta(s) = amplitude sin(2 pi s / wavelength) + s / radius`` at arc
        length ``s`` (``amplitude`` in radians). ``"cone"``: the sheet is placed
        in a planar sector with apex ``apex_distance`` below the lower edge
        (flat y) and wrapped onto a cone so that it spans ``wrap`` degrees
        around the axis. ``"sphere_cap"``: exponential map about the sheet
        centre onto a sphere of ``radius`` (not an isometry). All others are
        exact isometries.
    bend_params : dict, default=None
        Overrides of the bend parameters named above; defaults: cylinder radius
        ``0.7 max(W, H)``, tilted axis 30 degrees, sine roll amplitude 0.45
        rad, wavelength ``W / 2``, radius ``W``, cone apex distance ``H`` and
        wrap 120 degrees, sphere radius ``1.2 max(W, H)``.

    Returns
    -------
    points : (n, 3) float64 ndarray
        Bent positions.
    normals : (n, 3) float64 ndarray
        Unit normals, oriented as ``d/dx x d/dy`` of the map (``+z`` for the
        flat sheet).

    Raises
    ------
    InvalidParameterError
        For an unknown `bend`, bad `size` or bad `bend_params`.

    Examples
    --------
    >>> P, N = bend_sheet([[55.0, 45.0]], size=(110.0, 90.0), bend="cylinder")
    >>> np.allclose(P, 0.0), np.allclose(N, [0.0, 0.0, 1.0])
    (True, True)
    """
    caller = "bend_sheet"
    size = tuple(_check_pair(size, "size", caller))
    _check_choice(bend, "bend", caller, BENDS)
    params = _bend_defaults(bend, size, bend_params, caller)
    flat = np.asarray(flat, dtype=np.float64).reshape(-1, 2)
    return _bend(flat, size, bend, params)


def _bend(flat, size, bend, p):
    W, H = size
    x = flat[:, 0] - W / 2.0
    y = flat[:, 1] - H / 2.0
    n = len(flat)
    if bend == "flat":
        P = np.stack([x, y, np.zeros(n)], axis=1)
        N = np.tile([0.0, 0.0, 1.0], (n, 1))
    elif bend == "cylinder":
        R = p["radius"]
        t = x / R
        P = np.stack([R * np.sin(t), y, R * (1 - np.cos(t))], axis=1)
        N = np.stack([-np.sin(t), np.zeros(n), np.cos(t)], axis=1)
    elif bend == "tilted_cylinder":
        R = p["radius"]
        beta = np.radians(p["axis_angle"])
        ea = np.array([np.cos(beta), np.sin(beta), 0.0])
        ep = np.array([-np.sin(beta), np.cos(beta), 0.0])
        a = x * ea[0] + y * ea[1]
        t = (x * ep[0] + y * ep[1]) / R
        P = a[:, None] * ea + (R * np.sin(t))[:, None] * ep + (R * (1 - np.cos(t)))[:, None] * np.array([0, 0, 1.0])
        N = -np.sin(t)[:, None] * ep + np.cos(t)[:, None] * np.array([0, 0, 1.0])
    elif bend == "sine_roll":
        X, Z, theta = _sine_profile(x, W, p)
        P = np.stack([X, y, Z], axis=1)
        N = np.stack([-np.sin(theta), np.zeros(n), np.cos(theta)], axis=1)
    elif bend == "cone":
        D = p["apex_distance"]
        ay = -H / 2.0 - D
        rho = np.hypot(x, y - ay)
        phi = np.arctan2(x, y - ay)
        s = 2 * np.arctan2(W / 2.0, D) / np.radians(p["wrap"])  # sin(alpha) of the cone
        ca = np.sqrt(1.0 - s * s)
        psi = phi / s
        g = np.stack([s * np.sin(psi), ca * np.ones(n), s * np.cos(psi)], axis=1)  # unit generator
        P = rho[:, None] * g
        e_psi = np.stack([np.cos(psi), np.zeros(n), -np.sin(psi)], axis=1)
        N = np.cross(e_psi, g)  # orientation fixed against the flat map below
        rho0 = D + H / 2.0
        P = P - rho0 * np.array([0.0, ca, s])
        # d/dx maps to +e_psi, d/dy to +g near the centre: normal = e_psi x g
    elif bend == "sphere_cap":
        R = p["radius"]
        rho = np.hypot(x, y)
        t = rho / R
        f = np.where(rho > 0, R * np.sin(t) / np.where(rho > 0, rho, 1.0), 1.0)
        U = np.stack([f * x, f * y, R * np.cos(t)], axis=1)
        N = U / R
        P = U - np.array([0.0, 0.0, R])
    else:  # pragma: no cover - checked by callers
        raise ValueError(bend)
    return P, N


def _sine_profile(x, W, p):
    """Profile (X(s), Z(s), theta(s)) of the sine roll at arc lengths ``x`` (centred)."""
    a, lam, R = p["amplitude"], p["wavelength"], p["radius"]
    lo = min(-W / 2.0, float(x.min()) if len(x) else 0.0) - 1.0
    hi = max(W / 2.0, float(x.max()) if len(x) else 0.0) + 1.0
    n = 1 << 18
    s = np.linspace(lo, hi, n + 1)
    th = a * np.sin(2 * np.pi * s / lam) + s / R
    ds = s[1] - s[0]
    c, si = np.cos(th), np.sin(th)
    X = np.concatenate([[0.0], np.cumsum(0.5 * (c[1:] + c[:-1]) * ds)])
    Z = np.concatenate([[0.0], np.cumsum(0.5 * (si[1:] + si[:-1]) * ds)])
    X0, Z0 = np.interp(0.0, s, X), np.interp(0.0, s, Z)
    return np.interp(x, s, X) - X0, np.interp(x, s, Z) - Z0, a * np.sin(2 * np.pi * x / lam) + x / R


# --------------------------------------------------------------------------
# stamps


def _cos2(t):
    """Smooth compact profile: 1 at 0, 0 with zero slope at |t| >= 1."""
    t = np.minimum(np.abs(t), 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * t))


_ASYM_MAIN = 0.7   # main cap radius (fraction of the stamp radius)
_ASYM_SIDE = 0.4   # side cap radius
_ASYM_OFFSET = 0.6  # side cap centre distance
_ASYM_ANGLE = np.radians(35.0)  # side cap direction from t1
_ASYM_HEIGHT = 0.6
_SQUARE_P = 6.0    # superellipse exponent of the rounded square
_WINDOW_HALF = (0.6, 0.8)  # window half sizes (fraction of the stamp radius): corners at the radius


def _stamp_height(stamp, d, r, angle):
    """Unit-elevation stamp profile at local offsets ``d`` (..., 2) from the element centre."""
    c, s = np.cos(angle), np.sin(angle)
    qx = d[..., 0] * c + d[..., 1] * s
    qy = -d[..., 0] * s + d[..., 1] * c
    rho = np.hypot(qx, qy)
    if stamp == "bump":
        return _cos2(rho / r)
    if stamp == "dimple":
        return -_cos2(rho / r)
    if stamp == "asymmetric":
        cx = _ASYM_OFFSET * r * np.cos(_ASYM_ANGLE)
        cy = _ASYM_OFFSET * r * np.sin(_ASYM_ANGLE)
        side = _cos2(np.hypot(qx - cx, qy - cy) / (_ASYM_SIDE * r))
        return _cos2(rho / (_ASYM_MAIN * r)) + _ASYM_HEIGHT * side
    if stamp == "square":
        p = _SQUARE_P
        q = (np.abs(qx) ** p + np.abs(qy) ** p) ** (1.0 / p) * 2.0 ** (0.5 - 1.0 / p) / r
        return _cos2(np.maximum(q - 0.5, 0.0) / 0.5)
    return np.zeros(d.shape[:-1])


def _poisson_disc(lo, hi, spacing, rng):
    """Dart-throwing positions in the box [lo, hi], pairwise at least ``0.8 spacing`` apart."""
    span = np.asarray(hi) - np.asarray(lo)
    if np.any(span < 0):
        return np.zeros((0, 2))
    expected = max(1, int(np.prod(span + spacing) / spacing**2))
    cand = lo + rng.uniform(size=(30 * expected, 2)) * span
    dmin2 = (0.8 * spacing) ** 2
    accepted = np.zeros((0, 2))
    for p in cand:  # a few thousand candidates; the accepted set stays small
        if len(accepted) == 0 or np.min(np.sum((accepted - p) ** 2, axis=1)) >= dmin2:
            accepted = np.vstack([accepted, p])
    return accepted


def _disc_samples(n=61):
    """Sunflower samples of the unit disc (quadrature for element area fractions)."""
    k = np.arange(n) + 0.5
    r = np.sqrt(k / n)
    t = k * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


# --------------------------------------------------------------------------
# missing parts


def _missing_cuts(size, fraction, rng, reserve):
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
    return _Cuts("disc", np.asarray(centres), radii=np.asarray(radii))


# --------------------------------------------------------------------------
# the generator


def stamped_sheet(
    *,
    size=(110.0, 90.0),
    n_vertices=50_000,
    generators=((10.0, 0.0), (0.0, 10.0)),
    origin=None,
    stamp="bump",
    stamp_radius=None,
    elevation=1.0,
    bend="sine_roll",
    bend_params=None,
    pattern_region=None,
    missing_fraction=0.0,
    noise=0.0,
    shot_noise=0.0,
    element_heights=None,
    random_spacing=10.0,
    seed=0,
    name="stamped_sheet",
):
    """Generate a bent sheet stamped with elements on a lattice.

    Parameters
    ----------
    size : (2,) float tuple, default=(110.0, 90.0)
        Flat sheet ``(W, H)`` in mm; the flat domain is ``[0, W] x [0, H]``.
    n_vertices : int, default=50000
        Target vertex count of the final mesh (within a few percent), holes
        and missing parts included: the sampling density adapts.
    generators : (2, 2) float tuple or None, default=((10.0, 0.0), (0.0, 10.0))
        Lattice vectors (rows) in flat mm; None places the elements at random
        Poisson-disc positions (no lattice, ``generators`` None in the truth).
    origin : (2,) float tuple, default=None
        One lattice node; None is the sheet centre.
    stamp : str, default="bump"
        Element: ``"bump"`` (cos^2 cap), ``"dimple"`` (negative bump),
        ``"asymmetric"`` (cap plus a smaller off-axis side cap, no point or
        mirror symmetry), ``"square"`` (raised rounded square, sides along
        ``t1``), ``"hole"`` (circular perforation of radius `stamp_radius`),
        ``"window"`` (rectangular hole ``1.2 x 1.6`` stamp radii, width along
        ``t1``) or ``"none"`` (plain sheet, no elements).
    stamp_radius : float, default=None
        Support radius of one element in mm; None is 0.3 x the shortest
        generator (or of `random_spacing`).
    elevation : float, default=1.0
        Stamp height in mm (> 0); for holes only the nominal scale of `noise`.
    bend : str, default="sine_roll"
        One of :data:`BENDS`; see :func:`bend_sheet`.
    bend_params : dict, default=None
        Bend parameters; see :func:`bend_sheet`.
    pattern_region : tuple or callable, default=None
        None (whole sheet), a box ``(xmin, ymin, xmax, ymax)`` in flat mm or a
        callable mapping (k, 2) flat points to a (k,) bool mask: only elements
        whose centre lies in the region are stamped.
    missing_fraction : float, default=0.0
        Fraction of the area removed, in [0, 0.5]: a half-disc bite out of one
        side (about 60 % of it) and two interior discs (more, smaller ones when
        two do not fit); the largest connected component is kept, and nodes
        whose element is mostly gone are dropped.
    noise : float, default=0.0
        Gaussian displacement along the base normal, std ``noise * elevation``.
    shot_noise : float, default=0.0
        Fraction of vertices (in [0, 0.5]) spiked along the normal by
        3-6 ``elevation``, random sign.
    element_heights : (2,) float tuple, default=None
        ``(lo, hi)``: per-element height multipliers drawn uniformly from
        ``[lo, hi]`` (stored in ``node_heights``); None is all 1.
    random_spacing : float, default=10.0
        Mean spacing (mm) of the random element positions when `generators`
        is None; pairwise distances are at least 0.8 of it.
    seed : int, default=0
        Seed of every random choice.
    name : str, default="stamped_sheet"
        Name stored in the result.

    Returns
    -------
    SyntheticShape
        The mesh and its exact ground truth.

    Raises
    ------
    InvalidParameterError
        For any out-of-range or wrongly typed parameter.

    Notes
    -----
    Elements sit at every lattice node ``origin + i t1 + j t2`` whose support
    disc (radius `stamp_radius`) fits in the flat domain and whose centre lies
    in `pattern_region`. The stamp displaces the base along its unit normal
    by ``elevation * height * profile``. The paper's test objects (section 5,
    "Results") are plasticine sheets stamped on square and oblique grids, a
    curved facade with windows and part of a ball.

    Examples
    --------
    >>> s = stamped_sheet(n_vertices=5000, bend="flat")
    >>> s.generators.tolist(), len(s.nodes_flat)
    ([[10.0, 0.0], [0.0, 10.0]], 99)
    """
    caller = "stamped_sheet"
    size_arr = _check_pair(size, "size", caller)
    W, H = float(size_arr[0]), float(size_arr[1])
    n_vertices = _check_int(n_vertices, "n_vertices", caller, lo=100)
    stamp = _check_choice(stamp, "stamp", caller, STAMPS)
    bend = _check_choice(bend, "bend", caller, BENDS)
    bparams = _bend_defaults(bend, (W, H), bend_params, caller)
    elevation = _check_real(elevation, "elevation", caller, lo=0.0, lo_open=True)
    missing_fraction = _check_real(missing_fraction, "missing_fraction", caller, lo=0.0, hi=0.5)
    noise = _check_real(noise, "noise", caller, lo=0.0)
    shot_noise = _check_real(shot_noise, "shot_noise", caller, lo=0.0, hi=0.5)
    random_spacing = _check_real(random_spacing, "random_spacing", caller, lo=0.0, lo_open=True)
    seed = _check_int(seed, "seed", caller, lo=0)
    if not isinstance(name, str):
        _fail("name", caller, "a str", name)
    G = None if generators is None else reduce_generators(_check_generators(generators, caller))
    if origin is None:
        o = np.array([W / 2.0, H / 2.0])
    else:
        o = _check_pair(origin, "origin", caller, positive=False)
    spacing = float(np.linalg.norm(G[0])) if G is not None else random_spacing
    if stamp_radius is None:
        r = 0.3 * spacing
    else:
        r = _check_real(stamp_radius, "stamp_radius", caller, lo=0.0, lo_open=True)
    if 2 * r >= min(W, H):
        _fail("stamp_radius", caller, f"a float < {min(W, H) / 2} (half the shorter side)", stamp_radius)
    heights_range = None
    if element_heights is not None:
        heights_range = _check_pair(element_heights, "element_heights", caller)
        if heights_range[0] > heights_range[1]:
            _fail("element_heights", caller, "a pair (lo, hi) with 0 < lo <= hi", element_heights)
    region_fn = None
    if pattern_region is not None:
        if callable(pattern_region):
            region_fn = pattern_region
        else:
            try:
                box = np.asarray(pattern_region, dtype=float)
            except (TypeError, ValueError):
                box = None
            if box is None or box.shape != (4,) or not np.all(np.isfinite(box)) or box[2] < box[0] or box[3] < box[1]:
                _fail("pattern_region", caller, "None, a box (xmin, ymin, xmax, ymax) or a callable", pattern_region)
            region_fn = lambda p, b=box: (p[:, 0] >= b[0]) & (p[:, 0] <= b[2]) & (p[:, 1] >= b[1]) & (p[:, 1] <= b[3])

    params = {
        "size": (W, H), "n_vertices": n_vertices,
        "generators": None if generators is None else np.asarray(generators, float).tolist(),
        "origin": None if origin is None else o.tolist(), "stamp": stamp, "stamp_radius": r,
        "elevation": elevation, "bend": bend, "bend_params": dict(bparams),
        "pattern_region": pattern_region if pattern_region is None or callable(pattern_region)
        else [float(v) for v in pattern_region],
        "missing_fraction": missing_fraction, "noise": noise, "shot_noise": shot_noise,
        "element_heights": None if heights_range is None else heights_range.tolist(),
        "random_spacing": random_spacing, "seed": seed, "name": name,
    }

    streams = np.random.SeedSequence(seed).spawn(6)
    seed_tri = streams[0]
    rng_missing, rng_elem, rng_height, rng_noise, rng_shot = (np.random.default_rng(s) for s in streams[1:])

    # ---- elements (flat) --------------------------------------------------
    lo = np.array([r, r])
    hi = np.array([W - r, H - r])
    if stamp == "none":
        centres = np.zeros((0, 2))
        ij = np.zeros((0, 2), dtype=np.int64)
    elif G is not None:
        centres, ij = _lattice_nodes(G, o, lo, hi)
    else:
        centres = _poisson_disc(lo, hi, random_spacing, rng_elem)
        ij = np.zeros((len(centres), 2), dtype=np.int64)
    if region_fn is not None and len(centres):
        inside = np.asarray(region_fn(centres.copy()), dtype=bool).reshape(-1)
        if inside.shape != (len(centres),):
            _fail("pattern_region", caller, "a callable returning one bool per point", pattern_region)
        centres, ij = centres[inside], ij[inside]
    heights = np.ones(len(centres))
    if heights_range is not None:
        heights = rng_height.uniform(heights_range[0], heights_range[1], size=len(centres))
    angle = float(np.arctan2(G[0, 1], G[0, 0])) if G is not None else 0.0

    # ---- cuts and triangulation -----------------------------------------
    cuts = []
    if stamp == "hole":
        cuts.append(_Cuts("disc", centres, radii=np.full(len(centres), r)))
    elif stamp == "window":
        cuts.append(_Cuts("rect", centres, half=np.array(_WINDOW_HALF) * r, angle=angle))
    missing = None
    if missing_fraction > 0:
        missing = _missing_cuts((W, H), missing_fraction, rng_missing, reserve=max(2.0 * r, 0.05 * min(W, H)))
        cuts.append(missing)
    flat, F, h = _triangulate((W, H), n_vertices, seed_tri, cuts)
    flat, F, _ = _keep_largest(flat, F)

    # ---- which elements remain ------------------------------------------
    if len(centres):
        samples = centres[:, None, :] + r * _disc_samples()[None, :, :]
        S = samples.reshape(-1, 2)
        present = np.ones(len(S), bool)
        if missing is not None:
            present &= missing.sdf(S, reach=1.0) >= 0
        # samples farther than ~2 spacings from any remaining vertex are gone
        # (islands removed with the smaller components); hole interiors count
        # as present, so test the hole samples against the element outline.
        dist, _ = cKDTree(flat).query(S, distance_upper_bound=3 * h)
        far = ~np.isfinite(dist)
        if stamp in _HOLE_STAMPS:
            far &= cuts[0].sdf(S, reach=3 * h) >= 0  # inside a hole: not evidence of loss
        present &= ~far
        alive = present.reshape(len(centres), -1).mean(axis=1) >= 0.5
    else:
        alive = np.zeros(0, bool)

    # ---- bend and stamp -----------------------------------------------------
    base, normals = _bend(flat, (W, H), bend, bparams)
    if len(F):
        fn = _mesh.face_normals(base, F, normalize=False)
        if np.sum(fn * normals[F[:, 0]]) < 0:  # orientation safety net
            normals = -normals
    V = base.copy()
    if len(centres) and stamp not in _HOLE_STAMPS:
        etree = cKDTree(centres)
        vtree = cKDTree(flat)
        pairs = vtree.sparse_distance_matrix(etree, r, output_type="ndarray")
        vi = pairs["i"].astype(np.int64)
        ei = pairs["j"].astype(np.int64)
        prof = _stamp_height(stamp, flat[vi] - centres[ei], r, angle) * heights[ei]
        disp = np.bincount(vi, weights=prof, minlength=len(flat)) * elevation
        V += disp[:, None] * normals
    if noise > 0:
        V += (rng_noise.normal(size=len(V)) * noise * elevation)[:, None] * normals
    if shot_noise > 0:
        k = int(round(shot_noise * len(V)))
        idx = rng_shot.choice(len(V), size=k, replace=False)
        amp = rng_shot.uniform(3.0, 6.0, size=k) * rng_shot.choice([-1.0, 1.0], size=k) * elevation
        V[idx] += amp[:, None] * normals[idx]

    # ---- truth --------------------------------------------------------------
    if G is not None and len(centres):
        nodes_flat = centres[alive]
        node_heights = heights[alive]
        # closed Voronoi cells: a vertex on a cell border (the sheet border often is
        # one) belongs to a true node when any of the equidistant lattice points is one
        vij = _nearest_lattice_index(flat, G, o)
        d_lattice = np.linalg.norm(flat - (o + vij @ G), axis=1)
        if len(nodes_flat):
            d_node, _ = cKDTree(nodes_flat).query(flat)
            structured = d_node <= d_lattice + 1e-9 * np.linalg.norm(G[0])
        else:
            structured = np.zeros(len(flat), bool)
    else:
        nodes_flat = np.zeros((0, 2))
        node_heights = np.zeros(0)
        structured = np.zeros(len(flat), bool)
    nodes_xyz = _bend(nodes_flat, (W, H), bend, bparams)[0] if len(nodes_flat) else np.zeros((0, 3))
    elements_flat = centres[alive] if len(centres) else np.zeros((0, 2))

    return SyntheticShape(
        name=name,
        V=V,
        F=F,
        flat=flat,
        generators=G,
        nodes_flat=nodes_flat,
        nodes_xyz=nodes_xyz,
        structured=structured,
        elevation=elevation,
        edge_length=_mesh.mean_edge_length(base, F),
        base=base,
        params=params,
        node_heights=node_heights,
        normals=normals,
        elements_flat=elements_flat,
        stamp_radius=r,
    )


# --------------------------------------------------------------------------
# named shapes


def _rotated(generators, degrees):
    t = np.radians(degrees)
    R = np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])  # row vectors: v @ R rotates CCW
    return tuple(map(tuple, (np.asarray(generators, float) @ R).tolist()))


_SQUARE = dict(size=(110.0, 90.0), generators=((10.0, 0.0), (0.0, 10.0)), stamp="bump", bend="sine_roll")

_SHAPES = {
    # square 10 mm lattice of bumps (radius 3, elevation 1) on a sine roll
    "square": dict(_SQUARE),
    # oblique lattice t1=(11,0), t2=(4,9.5) rotated by 15 degrees, asymmetric stamps, on a cone
    "oblique": dict(
        size=(110.0, 90.0), generators=_rotated(((11.0, 0.0), (4.0, 9.5)), 15.0), stamp="asymmetric",
        bend="cone",
    ),
    # colosseum-like facade: 160 x 80 mm on a 120-degree cylinder arc, 9 x 3
    # rectangular windows (9 x 12 mm) on a 16 x 24 mm lattice
    "wall": dict(
        size=(160.0, 80.0), generators=((16.0, 0.0), (0.0, 24.0)), stamp="window", stamp_radius=7.5,
        bend="cylinder", bend_params={"radius": 160.0 / (2 * np.pi / 3)},
    ),
    # square 10 mm lattice of bumps through the exponential map onto a sphere (R = 132 mm)
    "sphere_cap": dict(_SQUARE, bend="sphere_cap"),
    # square 10 mm lattice of bumps on the left 55 % of the sheet only
    "partial": dict(_SQUARE, pattern_region=(0.0, 0.0, 0.55 * 110.0, 90.0)),
    # bumps at Poisson-disc positions (spacing about 10 mm): no lattice
    "random_bumps": dict(_SQUARE, generators=None, random_spacing=10.0, stamp_radius=3.0),
    # square lattice with 35 % of the area missing (a side bite and two holes)
    "missing": dict(_SQUARE, missing_fraction=0.35),
    # square lattice with Gaussian normal noise of std 0.7 x elevation
    "gaussian_noise": dict(_SQUARE, noise=0.7),
    # square lattice with 1 % of the vertices spiked by 3-6 x elevation
    "shot_noise": dict(_SQUARE, shot_noise=0.01),
    # flat-ish (cylinder R = 300 mm) 160 x 120 mm plate with round holes on a 6.25 mm square lattice
    "perforated": dict(
        size=(160.0, 120.0), generators=((6.25, 0.0), (0.0, 6.25)), stamp="hole", bend="cylinder",
        bend_params={"radius": 300.0},
    ),
    # sine-rolled sheet without any element (negative case)
    "plain": dict(_SQUARE, stamp="none", generators=None),
}

NAMES = tuple(_SHAPES)


def make(name, *, n_vertices=50_000, seed=0, **overrides):
    """Generate one of the named test shapes.

    Parameters
    ----------
    name : str
        One of :data:`NAMES`:

        - ``"square"``: 110 x 90 mm, square lattice ``t1=(10,0), t2=(0,10)``,
          bumps of radius 3 mm and elevation 1 mm, ``"sine_roll"`` bend.
        - ``"oblique"``: lattice ``(11,0), (4,9.5)`` rotated by 15 degrees,
          ``"asymmetric"`` stamps, ``"cone"`` bend.
        - ``"wall"``: 160 x 80 mm on a 120-degree cylinder arc (R = 76.4 mm),
          lattice ``(16,0), (0,24)``, 9 x 12 mm rectangular windows (holes).
        - ``"sphere_cap"``: the square lattice of bumps mapped by the
          exponential map onto a sphere of radius 132 mm (non-developable).
        - ``"partial"``: the square lattice on the left 55 % of the sheet.
        - ``"random_bumps"``: the same bumps at Poisson-disc positions;
          ``generators`` None, ``structured`` all False.
        - ``"missing"``: ``"square"`` with about 35 % of the area removed.
        - ``"gaussian_noise"``: ``"square"`` with normal noise 0.7 elevation.
        - ``"shot_noise"``: ``"square"`` with 1 % spikes of 3-6 elevations.
        - ``"perforated"``: 160 x 120 mm plate on a cylinder of radius 300 mm
          with round holes (radius 1.875 mm) on a 6.25 mm square lattice.
        - ``"plain"``: the sine-rolled sheet with no elements (negative case).
    n_vertices : int, default=50000
        Target vertex count.
    seed : int, default=0
        Seed.
    **overrides
        Any :func:`stamped_sheet` parameter, replacing the shape's value.

    Returns
    -------
    SyntheticShape

    Raises
    ------
    InvalidParameterError
        For an unknown `name` or bad overrides.

    Examples
    --------
    >>> make("square", n_vertices=5000).generators.tolist()
    [[10.0, 0.0], [0.0, 10.0]]
    """
    _check_choice(name, "name", "make", NAMES)
    kwargs = dict(_SHAPES[name])
    kwargs.update(overrides)
    kwargs["n_vertices"] = n_vertices
    kwargs["seed"] = seed
    kwargs.setdefault("name", name)
    return stamped_sheet(**kwargs)


# --------------------------------------------------------------------------
# plain helper geometry for other modules' tests


def flat_plate(*, size=(100.0, 80.0), n_vertices=10_000, seed=0):
    """Irregular Delaunay triangulation of a flat rectangle (``z = 0``).

    Parameters
    ----------
    size : (2,) float tuple, default=(100.0, 80.0)
        ``(W, H)``; the plate is ``[0, W] x [0, H]``.
    n_vertices : int, default=10000
        Target vertex count.
    seed : int, default=0
        Seed.

    Returns
    -------
    V : (n, 3) float64 ndarray
    F : (m, 3) int64 ndarray
        Counter-clockwise seen from ``+z``.

    Raises
    ------
    InvalidParameterError
        For bad parameters.

    Examples
    --------
    >>> V, F = flat_plate(n_vertices=2000)
    >>> bool(np.all(V[:, 2] == 0))
    True
    """
    caller = "flat_plate"
    W, H = _check_pair(size, "size", caller)
    n_vertices = _check_int(n_vertices, "n_vertices", caller, lo=10)
    seed = _check_int(seed, "seed", caller, lo=0)
    P, F, _ = _triangulate((W, H), n_vertices, seed)
    return np.column_stack([P, np.zeros(len(P))]), F


def rolled_plate(*, size=(100.0, 80.0), radius=40.0, n_vertices=10_000, seed=0):
    """A flat plate rolled isometrically onto a cylinder.

    Parameters
    ----------
    size : (2,) float tuple, default=(100.0, 80.0)
        Flat ``(W, H)``; the roll axis is parallel to the flat y axis.
    radius : float, default=40.0
        Cylinder radius, ``> W / (2 pi)`` so the roll does not close.
    n_vertices : int, default=10000
        Target vertex count.
    seed : int, default=0
        Seed.

    Returns
    -------
    V : (n, 3) float64 ndarray
        Rolled vertices; geodesic distances equal flat distances.
    F : (m, 3) int64 ndarray
    flat : (n, 2) float64 ndarray
        Flat (unrolled) coordinates in ``[0, W] x [0, H]``.

    Raises
    ------
    InvalidParameterError
        For bad parameters.

    Examples
    --------
    >>> V, F, flat = rolled_plate(n_vertices=2000)
    >>> V.shape == (len(flat), 3)
    True
    """
    caller = "rolled_plate"
    W, H = _check_pair(size, "size", caller)
    radius = _check_real(radius, "radius", caller, lo=W / (2 * np.pi), lo_open=True)
    n_vertices = _check_int(n_vertices, "n_vertices", caller, lo=10)
    seed = _check_int(seed, "seed", caller, lo=0)
    P, F, _ = _triangulate((W, H), n_vertices, seed)
    V, _ = _bend(P, (W, H), "cylinder", {"radius": radius})
    return V, F, P


def plate_with_hole(*, size=(100.0, 80.0), hole_center=None, hole_radius=15.0, n_vertices=10_000, seed=0):
    """A flat plate with one circular hole (clean sampled rim).

    Parameters
    ----------
    size : (2,) float tuple, default=(100.0, 80.0)
        ``(W, H)``; the plate is ``[0, W] x [0, H]``, ``z = 0``.
    hole_center : (2,) float tuple, default=None
        Hole centre; None is the plate centre. The hole must lie inside.
    hole_radius : float, default=15.0
        Hole radius.
    n_vertices : int, default=10000
        Target vertex count.
    seed : int, default=0
        Seed.

    Returns
    -------
    V : (n, 3) float64 ndarray
    F : (m, 3) int64 ndarray

    Raises
    ------
    InvalidParameterError
        For bad parameters or a hole not strictly inside the plate.

    Examples
    --------
    >>> V, F = plate_with_hole(n_vertices=2000)
    >>> bool(np.min(np.hypot(V[:, 0] - 50, V[:, 1] - 40)) > 14.9)
    True
    """
    caller = "plate_with_hole"
    W, H = _check_pair(size, "size", caller)
    c = np.array([W / 2, H / 2]) if hole_center is None else _check_pair(hole_center, "hole_center", caller, positive=False)
    hole_radius = _check_real(hole_radius, "hole_radius", caller, lo=0.0, lo_open=True)
    n_vertices = _check_int(n_vertices, "n_vertices", caller, lo=10)
    seed = _check_int(seed, "seed", caller, lo=0)
    if not (hole_radius < c[0] < W - hole_radius and hole_radius < c[1] < H - hole_radius):
        _fail("hole_center", caller, f"a point at least hole_radius={hole_radius} inside the plate", hole_center)
    cuts = [_Cuts("disc", c[None, :], radii=[hole_radius])]
    P, F, _ = _triangulate((W, H), n_vertices, seed, cuts)
    P, F, _ = _keep_largest(P, F)
    return np.column_stack([P, np.zeros(len(P))]), F


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    return repr(obj)
