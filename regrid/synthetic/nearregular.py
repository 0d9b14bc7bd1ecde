"""Near-regular lattices: the local spacing and angle drift smoothly across the pattern, with exact truth.

Real stamped parts are rarely perfectly periodic: a hand-cut die, a sheet
stretched while embossed or a pattern drawn on a tapered wall has a lattice
whose spacing and angle change slowly from one side to the other.
``"nearregular_family"`` (through :func:`regrid.synthetic.make_family`) is
a bent sheet whose lattice nodes are moved by a smooth *warp* ``w`` of the
flat domain: node ``(i, j)`` sits at ``w(origin + i t1 + j t2)``. In complex
notation, with ``z = (p - c) / R`` (``c`` the sheet centre, ``R`` half its
diagonal),

    ``w(z) = z + a (c2 z^2 + c3 z^3) + b conj(e2 z^2 + e3 z^3)``

(``c2, c3, e2, e3`` complex, drawn per seed). The holomorphic part changes
the local scale and orientation but no angle; the anti-holomorphic part
shears. The local generators at a node are the Jacobian of ``w`` applied to
``t1, t2``: ``dw = w_z v + w_zbar conj(v)`` for a vector ``v``, exactly.
``a`` and ``b`` are set (by a fixed-point iteration on the nodes) so that
the measured drift (:func:`lattice_drift`) meets the drawn targets.

Truth (:class:`LatticeTruth`, shared by :mod:`regrid.synthetic.wall` and
:mod:`regrid.synthetic.cup`, whose warps map the lattice plane onto a cone's
development): ``local_generators`` are the Jacobian at each node applied to
the unwarped generators, then changed by one unimodular matrix into the
basis in which their component-wise median, ``generators``, is
Lagrange-Gauss reduced (within 5 %: the median is not linear, and rhombic
lattices tie); ``ij`` are the nodes' indices in that basis; ``drift`` is
:func:`lattice_drift` of ``local_generators``; ``structured`` marks the
warped Voronoi cells (a vertex whose unwarped position's nearest lattice
point is a node). A detector reporting a drift should measure it the same
way: generators per node in one basis for all nodes, then
:func:`lattice_drift`.
"""

from dataclasses import replace

import numpy as np

from ..grid_geometry import generator_spread
from ..lattice import integer_change_of_basis, nearest_lattice_index, rotation_matrix
from .basis import lattice_nodes_in_box, reduce_generators
from .bends import apply_bend
from .sheet import ElementLayer, assemble_shape, build_sheet
from .truth import LatticeTruth

__all__ = ["lattice_drift"]

KINDS = ("square", "oblique", "hexagonal", "staggered")
ELEMENTS = {"bead": "bump", "lug": "square"}
_ACROSS = (11.0, 16.0)  # the sheet's shorter side in spacings (shortest unwarped generator): 5-11 mm
_RADIUS = (0.25, 0.33)  # of the spacing (the shortest unwarped generator)
_LENGTH_DRIFT = (0.06, 0.12)  # drift["length"] (larger of the two), targets drawn 0.005 inside
_ANGLE_DRIFT = (3.0, 6.0)  # drift["angle_deg"], targets drawn 0.2 degrees inside
_SQRT3 = float(np.sqrt(3.0))


def lattice_drift(local_generators):
    """Spread of per-node lattice generators: how far a near-regular lattice is from a regular one.

    Parameters
    ----------
    local_generators : (k, 2, 2) float array_like
        Generators (rows ``t1, t2``) at each of ``k >= 1`` nodes, all in one
        basis (row ``m`` of every node is the same lattice direction).

    Returns
    -------
    dict
        ``length``: per generator ``m``, ``(max_n |t_m| - min_n |t_m|) / (2
        median_n |t_m|)`` (a drift of +-6 % is 0.06); ``angle_deg``: half the
        range over the nodes of the angle (degrees, in (0, 180)) between
        ``t1`` and ``t2``; ``max_length_dev``: ``max_{n,m} | |t_m| / median_n
        |t_m| - 1 |``; ``max_angle_dev_deg``: ``max_n |angle_n - median
        angle|``. All 0 for a regular lattice.

    Examples
    --------
    >>> T = [[[10.0, 0.0], [0.0, 10.0]], [[11.0, 0.0], [0.0, 9.0]], [[12.0, 0.0], [0.0, 10.0]]]
    >>> d = lattice_drift(T)
    >>> [round(x, 3) for x in d["length"]], d["angle_deg"]
    ([0.091, 0.05], 0.0)
    """
    spread = generator_spread(np.asarray(local_generators, dtype=float).reshape(-1, 2, 2))
    return {k: spread[k] for k in ("length", "angle_deg", "max_length_dev", "max_angle_dev_deg")}


def _median_basis(local):
    """Median generators of (k, 2, 2) local generators in a reduced basis, and the change of basis.

    Returns ``(M, U)``: ``U`` unimodular, ``M`` the component-wise median of
    ``U @ local[n]`` over the nodes, Lagrange-Gauss reduced within 5 %
    (``|t1| <= 1.05 |t2|``, ``|t1 . t2| <= 1.05 |t1|^2 / 2``): the basis is
    changed until the median of the changed local generators is; the median
    is not linear, and for a rhombic lattice two reduced bases tie, so
    the tolerance keeps the first found.
    """
    U = np.eye(2)
    for _ in range(6):
        med = np.median(np.einsum("ab,nbi->nai", U, local), axis=0)
        n1, n2 = np.linalg.norm(med, axis=1)
        if n1 <= 1.05 * n2 and abs(med[0] @ med[1]) <= 1.05 * 0.5 * n1 * n1:
            break
        U = integer_change_of_basis(reduce_generators(med), med) @ U
    return np.median(np.einsum("ab,nbi->nai", U, local), axis=0), U


def _draw_base(rng, kind):
    """Unrotated generators (rows) of one lattice kind, shortest generator 1; and the drawn shape parameters."""
    if kind == "square":
        return np.array([[1.0, 0.0], [0.0, 1.0]]), {}
    if kind == "hexagonal":
        return np.array([[1.0, 0.0], [0.5, 0.5 * _SQRT3]]), {}
    if kind == "oblique":
        angle = float(rng.uniform(65.0, 82.0))
        ratio = float(rng.uniform(1.05, min(1.2, 0.5 / np.cos(np.radians(angle)))))
        t = np.radians(angle)
        return np.array([[1.0, 0.0], [ratio * np.cos(t), ratio * np.sin(t)]]), {"angle_deg": angle, "ratio": ratio}
    # staggered: a centred rectangular lattice, rows `across` apart, each shifted by half the pitch
    while True:
        aspect = float(rng.uniform(1.2, 2.4))  # cell height / pitch (rows are aspect / 2 pitches apart)
        if abs(aspect - _SQRT3) > 0.08:  # not (nearly) hexagonal
            break
    G = np.array([[1.0, 0.0], [0.5, 0.5 * aspect]])
    G = G / np.linalg.norm(reduce_generators(G), axis=1).min()
    return G, {"aspect": aspect}


class _Warp:
    """``w(z) = z + a P(z) + b conj(Q(z))`` of the flat domain, ``z = (p - c) / R`` (see the module)."""

    def __init__(self, centre, scale, hol, anti, a, b):
        self.c = np.asarray(centre, dtype=float)
        self.R = float(scale)
        self.hol = np.asarray(hol, dtype=complex)  # coefficients of z^2, z^3
        self.anti = np.asarray(anti, dtype=complex)
        self.a, self.b = float(a), float(b)

    def _z(self, P):
        q = (np.asarray(P, dtype=float).reshape(-1, 2) - self.c) / self.R
        return q[:, 0] + 1j * q[:, 1]

    @staticmethod
    def _poly(coef, z):
        return coef[0] * z**2 + coef[1] * z**3

    @staticmethod
    def _dpoly(coef, z):
        return 2 * coef[0] * z + 3 * coef[1] * z**2

    def __call__(self, P):
        z = self._z(P)
        w = z + self.a * self._poly(self.hol, z) + self.b * np.conj(self._poly(self.anti, z))
        return self.c + self.R * np.c_[w.real, w.imag]

    def jacobian(self, P):
        """(k, 2, 2) real Jacobians ``dw/dp`` at points P."""
        z = self._z(P)
        A = 1.0 + self.a * self._dpoly(self.hol, z)  # w_z
        B = self.b * np.conj(self._dpoly(self.anti, z))  # w_zbar
        # dw = A v + B conj(v) for v = vx + i vy
        J = np.empty((len(z), 2, 2))
        J[:, 0, 0] = A.real + B.real
        J[:, 0, 1] = -A.imag + B.imag
        J[:, 1, 0] = A.imag + B.imag
        J[:, 1, 1] = A.real - B.real
        return J

    def inverse(self, X, iterations=12):
        """Points p with ``w(p) = X`` (Newton's method from p = X; the warp is a small perturbation)."""
        X = np.asarray(X, dtype=float).reshape(-1, 2)
        P = X.copy()
        for _ in range(iterations):
            r = self(P) - X
            P = P - np.linalg.solve(self.jacobian(P), r[:, :, None])[:, :, 0]
        return P

    def record(self):
        return {"centre": self.c.tolist(), "scale": self.R, "a": self.a, "b": self.b,
                "holomorphic": [[c.real, c.imag] for c in self.hol],
                "antiholomorphic": [[c.real, c.imag] for c in self.anti]}


def _draw_coefficients(rng):
    mag = rng.uniform(0.5, 1.0, size=2)
    return mag * np.exp(1j * rng.uniform(0.0, 2 * np.pi, size=2))


def _local(warp, G, base_nodes):
    """Local generators (k, 2, 2) in the basis G: row m of node n is ``J(p_n) t_m``."""
    J = warp.jacobian(base_nodes)
    return np.einsum("nij,mj->nmi", J, G)


def _warped_nodes(warp, G, origin, lo, hi, reach):
    """Base nodes whose warped position lies in the box [lo, hi]: (base positions, ij, warped positions)."""
    P, ij = lattice_nodes_in_box(G, origin, lo - reach, hi + reach)
    X = warp(P)
    inside = np.all((X >= lo) & (X <= hi), axis=1)
    return P[inside], ij[inside], X[inside]


def _calibrate(warp, G, origin, lo, hi, reach, length_target, angle_target):
    """Set the warp's ``a, b`` so that the nodes' drift meets the targets (fixed-point iteration).

    Returns the measured drift (:func:`lattice_drift` in the median basis).
    """
    for _ in range(40):
        P, _, _ = _warped_nodes(warp, G, origin, lo, hi, reach)
        local = _local(warp, G, P)
        _, U = _median_basis(local)
        d = lattice_drift(np.einsum("ab,nbi->nai", U, local))
        length, angle = max(d["length"]), d["angle_deg"]
        if abs(length / length_target - 1) < 1e-3 and abs(angle / angle_target - 1) < 1e-3:
            break
        warp.a *= length_target / max(length, 1e-9)
        warp.b *= angle_target / max(angle, 1e-9)
    return d


def in_median_basis(warp, G, base_nodes):
    """``(M, U, local)``: median generators, the change of basis from `G` and the local generators in it."""
    local = _local(warp, G, base_nodes)
    M, U = _median_basis(local)
    return M, U, np.einsum("ab,nbi->nai", U, local)


def warped_cells(flat, warp, G, origin, ij):
    """Vertices in the warped Voronoi cell of a node ``origin + ij @ G``: their unwarped position is
    nearest (of the lattice ``G``, reduced) to a node's unwarped position."""
    vij = nearest_lattice_index(warp.inverse(flat), G, origin)
    keys = set(map(tuple, ij.tolist()))
    return np.fromiter((tuple(k) in keys for k in vij.tolist()), dtype=bool, count=len(flat))


def warped_truth(warp, G, origin, base_nodes, ij, nodes_xyz, structured, *, stamp, stamp_radius):
    """The :class:`LatticeTruth` of the lattice ``origin + ij @ G`` moved by `warp`."""
    M, U, local = in_median_basis(warp, G, base_nodes)
    return LatticeTruth(
        generators=M, origin=warp(origin)[0], nodes_flat=warp(base_nodes), nodes_xyz=nodes_xyz,
        structured=structured, stamp=stamp, stamp_radius=stamp_radius, sign=1,
        ij=np.rint(ij @ np.linalg.inv(U)).astype(np.int64), local_generators=local, drift=lattice_drift(local),
    )


def with_lattice(shape, truth):
    """`shape` with `truth` as its one lattice (top-level fields included)."""
    return replace(shape, generators=truth.generators, nodes_flat=truth.nodes_flat, nodes_xyz=truth.nodes_xyz,
                   structured=truth.structured, node_heights=np.ones(len(truth.nodes_flat)),
                   elements_flat=truth.nodes_flat, lattices=(truth,))


def _draw_nearregular(rng, size):
    """Every drawn parameter of one near-regular lattice on a sheet of `size`, the warp calibrated.

    Returns a dict: ``kind``, ``element``, ``stamp``, ``spacing``, ``shape``
    (the kind's drawn shape), ``orientation_deg``, ``generators`` (the
    unwarped ones, reduced), ``origin``, ``stamp_radius``, ``targets``,
    ``warp`` (:class:`_Warp`), ``margin``, and the nodes: ``base_nodes``,
    ``ij`` (in the unwarped generators), ``centres`` (warped).
    """
    W, H = size
    kind = KINDS[int(rng.integers(len(KINDS)))]
    element = tuple(ELEMENTS)[int(rng.integers(len(ELEMENTS)))]
    spacing = min(W, H) / float(rng.uniform(*_ACROSS))
    unit, shape = _draw_base(rng, kind)
    orientation = float(rng.uniform(0.0, 180.0))
    t = np.radians(orientation)
    rot = rotation_matrix(t)
    G = reduce_generators(spacing * unit @ rot.T)
    origin = np.array([W / 2.0, H / 2.0]) + rng.uniform(size=2) @ G
    radius = float(rng.uniform(*_RADIUS) * spacing)
    targets = {"length": float(rng.uniform(_LENGTH_DRIFT[0] + 0.005, _LENGTH_DRIFT[1] - 0.005)),
               "angle_deg": float(rng.uniform(_ANGLE_DRIFT[0] + 0.2, _ANGLE_DRIFT[1] - 0.2))}
    centre = np.array([W / 2.0, H / 2.0])
    R = 0.5 * float(np.hypot(W, H))
    # a plain surround of one (longest) spacing at least between the elements and the outline
    margin = float(np.linalg.norm(G, axis=1).max()) + radius
    lo, hi = np.array([margin, margin]), np.array([W - margin, H - margin])
    reach = 0.3 * max(W, H)
    for attempt in range(50):  # new warp shapes until the shear alone does not overshoot the length drift
        warp = _Warp(centre, R, _draw_coefficients(rng), _draw_coefficients(rng), targets["length"] / 5.0,
                     np.radians(targets["angle_deg"]) / 5.0)
        d = _calibrate(warp, G, origin, lo, hi, reach, targets["length"], targets["angle_deg"])
        if (_LENGTH_DRIFT[0] <= max(d["length"]) <= _LENGTH_DRIFT[1]
                and _ANGLE_DRIFT[0] <= d["angle_deg"] <= _ANGLE_DRIFT[1]):
            break
    else:  # pragma: no cover - not reached for the tested seeds
        raise RuntimeError("nearregular_family: no warp meets the drift targets")
    base_nodes, ij, centres = _warped_nodes(warp, G, origin, lo, hi, reach)
    return {"kind": kind, "element": element, "stamp": ELEMENTS[element], "spacing": spacing, "shape": shape,
            "orientation_deg": orientation, "generators": G, "origin": origin, "stamp_radius": radius,
            "targets": targets, "warp": warp, "warp_attempts": attempt + 1, "margin": margin,
            "base_nodes": base_nodes, "ij": ij, "centres": centres}


def _element_angles(local):
    """Orientation (radians) of each node's local ``t1``: lugs are aligned with the local lattice."""
    return np.arctan2(local[:, 0, 1], local[:, 0, 0])


def nearregular_family(params, rng, s_tri):
    """Build ``"nearregular_family"``: the drawn sheet (``params``) carrying one warped lattice."""
    W, H = params["size"]
    lat = _draw_nearregular(rng, (W, H))
    warp, G, origin = lat["warp"], lat["generators"], lat["origin"]
    _, _, local = in_median_basis(warp, G, lat["base_nodes"])
    layer = ElementLayer(lat["centres"], stamp=lat["stamp"], radius=lat["stamp_radius"], angle=_element_angles(local))
    sheet = build_sheet((W, H), params["n_vertices"], s_tri, [layer], missing=[], bend=params["bend"],
                        bend_params=params["bend_params"], elevation=params["elevation"])
    if not sheet["alive"][0].all():  # pragma: no cover - no cuts, and the elements are inside the sheet
        raise RuntimeError("nearregular_family: an element is off the sheet")
    params.update(lattices=[{
        "kind": lat["kind"], "element": lat["element"], "stamp": lat["stamp"], "spacing": lat["spacing"],
        "shape": lat["shape"], "orientation_deg": lat["orientation_deg"], "unwarped_generators": G.tolist(),
        "unwarped_origin": origin.tolist(), "stamp_radius": lat["stamp_radius"], "drift_target": lat["targets"],
        "warp": warp.record(), "warp_attempts": lat["warp_attempts"], "margin": lat["margin"],
        "n_elements": len(lat["centres"]),
    }])
    shape = assemble_shape(params["family"], sheet, params=params, elevation=params["elevation"],
                           stamp_radius=lat["stamp_radius"])
    nodes_xyz = apply_bend(lat["centres"], (W, H), params["bend"], params["bend_params"])[0]
    cells = warped_cells(sheet["flat"], warp, G, origin, lat["ij"])
    truth = warped_truth(warp, G, origin, lat["base_nodes"], lat["ij"], nodes_xyz, cells, stamp=lat["stamp"],
                         stamp_radius=lat["stamp_radius"])
    return with_lattice(shape, truth)
