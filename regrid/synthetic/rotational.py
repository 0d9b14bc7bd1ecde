"""Rotational repetition on a bent sheet, with exact truth: rosettes, ribs, teeth and their negatives.

A rotational pattern is ``n`` equal elements at equal geodesic angles
``theta_0 + 2 pi k / n`` on a geodesic circle of radius ``R`` about a centre
(concentric rings of one order are one pattern). The sheet is bent by an
isometry (``"cylinder"``, ``"sine_roll"``, ``"cone"``) or is a dome
(``"sphere_cap"``, the exponential map about the sheet's centre: the
pattern is centred there, where geodesic polar coordinates are the flat
ones). Every parameter is drawn from the seed by :func:`make_rotational`:

- ``"rosette_family"``: one or two rings of order 6-32 (``"bump"``,
  ``"square"`` or ``"asymmetric"``, turned with the ring), arc spacing of the
  inner ring 7-12 mm, stamp radius 0.25-0.33 of it, a second ring 1.1-1.5
  arc spacings further out (aligned or staggered by half a step);
- ``"ribs_family"``: 12-32 radial ribs (a scallop shell): each a chain of
  overlapping bumps from ``R_in`` to ``R_out`` (1.6-2.4 ``R_in``);
- ``"teeth_family"``: a ring of 16-48 teeth (``"square"``, turned with the
  ring) near the rim of the sheet;
- negatives: ``"annulus_bumps_family"`` (bumps at random angles and radii
  in an annulus: no order) and ``"single_boss_family"`` (one element).

Truth: one :class:`LatticeTruth` with ``kind="rotational"``, ``generators``
the (1, 2) chord from element ``[0, 0]`` to ``[1, 0]``, ``ij = [k, ring]``,
and ``structured`` the annular sectors ``|dtheta| <= pi / n``, ``|r - R| <=
w`` about the nodes (``w`` half an arc spacing, half a rib's length plus its
radius, at most half the gap between rings); ``params["rotational"]`` holds
``centre`` (flat) and ``centre_xyz`` (on the bent base), ``order``, ``radius`` (per ring) and ``step_deg``.
Every scale is one of the element spacing's (no millimetre constants past
the draws).
"""

from dataclasses import replace

import numpy as np

from .._checks import check_choice, check_int
from .bends import apply_bend, bend_parameters
from .family_draws import draw_bend
from .sheet import ElementLayer, assemble_shape, build_sheet
from .truth import LatticeTruth

__all__ = ["ROTATIONAL_FAMILIES", "ROTATIONAL_NEGATIVE_FAMILIES", "make_rotational"]

#: Families of one rotational pattern (truth ``kind="rotational"``).
ROTATIONAL_FAMILIES = ("rosette_family", "ribs_family", "teeth_family")
#: Negatives for the rotational search: random bumps in an annulus, a single element.
ROTATIONAL_NEGATIVE_FAMILIES = ("annulus_bumps_family", "single_boss_family")

_CALLER = "make_rotational"
_SIDE = (100.0, 140.0)
_ELEVATION = (0.7, 1.3)
_ARC = (7.0, 12.0)  # arc spacing of the (inner) ring
_RADIUS = (0.25, 0.33)  # stamp radius, of the arc spacing
_STAMPS = ("bump", "square", "asymmetric")
_BENDS = ("sphere_cap", "cylinder", "sine_roll", "cone")
_RING_GAP = (1.1, 1.5)  # of the inner arc spacing
_FIT = 0.42  # outermost element reach, of the sheet's shorter side


def _sheet(rng, bends):
    W = float(rng.uniform(*_SIDE))
    H = float(W * rng.uniform(0.85, 1.0))
    bend = bends[int(rng.integers(len(bends)))]
    if bend == "sphere_cap":
        p = bend_parameters(bend, (W, H), {"radius": float(rng.uniform(1.0, 1.6) * max(W, H))}, _CALLER)
    else:
        while True:
            b, p = draw_bend(rng, W, H)
            if b == bend:
                break
    return W, H, bend, p


def _centre(rng, W, H, bend, reach):
    """The pattern's centre: the sheet's on a dome, else within the room `reach` leaves."""
    c = np.array([W, H]) / 2.0
    if bend == "sphere_cap":
        return c
    room = np.maximum(np.array([W, H]) / 2.0 - reach - 2.0, 0.0)
    return c + rng.uniform(-1.0, 1.0, 2) * np.minimum(room, 0.1 * min(W, H))


def _ring(centre, n, R, phase):
    theta = phase + 2.0 * np.pi * np.arange(n) / n
    return centre + R * np.c_[np.cos(theta), np.sin(theta)], theta


def _rosette(rng, W, H):
    for _ in range(200):
        n = int(rng.integers(6, 33))
        arc = float(rng.uniform(*_ARC))
        R = n * arc / (2.0 * np.pi)
        rings = 1 + int(rng.integers(2))
        gap = float(rng.uniform(*_RING_GAP)) * arc
        radii = [R] if rings == 1 else [R, R + gap]
        if radii[-1] + arc <= _FIT * min(W, H) and R >= 1.2 * arc:
            break
    stagger = 0.5 * float(rng.integers(2))
    phase = float(rng.uniform(0, 2 * np.pi))
    return {"order": n, "radius": radii, "phase": [phase + k * stagger * 2 * np.pi / n for k in range(len(radii))],
            "stamp": _STAMPS[int(rng.integers(len(_STAMPS)))], "stamp_radius": float(rng.uniform(*_RADIUS) * arc),
            "arc": arc, "extent": 0.0}


def _ribs(rng, W, H):
    for _ in range(200):
        n = int(rng.integers(12, 33))
        arc = float(rng.uniform(*_ARC))  # at the ribs' inner end
        R_in = n * arc / (2.0 * np.pi)
        R_out = R_in * float(rng.uniform(1.6, 2.4))
        if R_out + 0.5 * arc <= _FIT * min(W, H):
            break
        n = max(12, n - 4)
    rho = float(rng.uniform(0.22, 0.3) * arc)
    return {"order": n, "radius": [0.5 * (R_in + R_out)], "phase": [float(rng.uniform(0, 2 * np.pi))],
            "stamp": "bump", "stamp_radius": rho, "arc": arc, "extent": 0.5 * (R_out - R_in), "rib": (R_in, R_out)}


def _teeth(rng, W, H):
    arc = float(rng.uniform(*_ARC))
    R = _FIT * min(W, H) - arc
    n = int(np.clip(round(2 * np.pi * R / arc), 16, 48))
    arc = 2 * np.pi * R / n
    return {"order": n, "radius": [R], "phase": [float(rng.uniform(0, 2 * np.pi))], "stamp": "square",
            "stamp_radius": float(rng.uniform(*_RADIUS) * arc), "arc": arc, "extent": 0.0}


def _layers(pattern, centre):
    """The element layers of a drawn pattern (one per ring; a rib is a chain of bumps)."""
    n, layers = pattern["order"], []
    for R, phase in zip(pattern["radius"], pattern["phase"]):
        nodes, theta = _ring(centre, n, R, phase)
        if "rib" in pattern:
            R_in, R_out = pattern["rib"]
            rho = pattern["stamp_radius"]
            steps = np.linspace(R_in, R_out, max(2, int(np.ceil((R_out - R_in) / (0.6 * rho))) + 1))
            chain = np.concatenate([_ring(centre, n, r, phase)[0] for r in steps])
            layers.append(ElementLayer(chain, stamp="bump", radius=rho))
        else:
            layers.append(ElementLayer(nodes, stamp=pattern["stamp"], radius=pattern["stamp_radius"], angle=theta))
    return layers


def _truth(sheet, pattern, centre):
    """The rotational :class:`LatticeTruth` of a built sheet (see the module notes)."""
    flat = sheet["flat"]
    n, radii = pattern["order"], np.asarray(pattern["radius"], float)
    d = flat - centre
    r = np.hypot(d[:, 0], d[:, 1])
    theta = np.arctan2(d[:, 1], d[:, 0])
    structured = np.zeros(len(flat), bool)
    nodes, ij = [], []
    for j, (R, phase) in enumerate(zip(radii, pattern["phase"])):
        w = max(0.5 * 2 * np.pi * R / n, pattern["extent"] + pattern["stamp_radius"])
        if len(radii) > 1:
            w = min(w, 0.5 * float(np.min(np.abs(np.delete(radii, j) - R))))
        dt = np.angle(np.exp(1j * n * (theta - phase))) / n
        structured |= (np.abs(r - R) <= w) & (np.abs(dt) <= np.pi / n)
        p, _ = _ring(centre, n, R, phase)
        nodes.append(p)
        ij.append(np.c_[np.arange(n), np.full(n, j)])
    nodes, ij = np.concatenate(nodes), np.concatenate(ij).astype(np.int64)
    xyz = apply_bend(nodes, sheet["size"], sheet["bend"], sheet["bend_params"])[0]
    chord = nodes[1] - nodes[0]
    sign = -1 if pattern["stamp"] == "dimple" else 1
    return LatticeTruth(generators=chord[None, :], origin=nodes[0], nodes_flat=nodes, nodes_xyz=xyz,
                        structured=structured, stamp=pattern["stamp"], stamp_radius=pattern["stamp_radius"],
                        sign=sign, ij=ij, kind="rotational")


def _annulus_bumps(rng, W, H, centre):
    """Bumps at random angles and radii in an annulus (angular gaps 0.6-2 mean gaps): no order."""
    arc = float(rng.uniform(*_ARC))
    R = float(rng.uniform(0.22, 0.32) * min(W, H))
    pts, t = [], float(rng.uniform(0, 2 * np.pi))
    end = t + 2 * np.pi - 0.6 * arc / R
    while t < end:
        rr = R + float(rng.uniform(-0.5, 0.5)) * arc
        pts.append(centre + rr * np.array([np.cos(t), np.sin(t)]))
        t += float(rng.uniform(0.6, 2.0)) * arc / R
    return {"arc": arc, "radius": R, "n_elements": len(pts)}, [ElementLayer(np.array(pts), stamp="bump",
                                                                      radius=float(rng.uniform(*_RADIUS) * arc))]


def make_rotational(name, *, seed, n_vertices=50_000):
    """Generate one shape of a rotational family; every parameter is drawn from `seed` (see the module notes).

    Parameters
    ----------
    name : str
        One of :data:`ROTATIONAL_FAMILIES` or :data:`ROTATIONAL_NEGATIVE_FAMILIES`.
    seed : int
    n_vertices : int, default=50000

    Returns
    -------
    SyntheticShape
        With one ``kind="rotational"`` truth in ``lattices`` for a positive
        family, none for a negative.

    Examples
    --------
    >>> s = make_rotational("rosette_family", seed=0, n_vertices=3000)
    >>> s.lattices[0].kind, s.params["rotational"]["order"] == len(s.lattices[0].ij) // len(s.params["rotational"]["radius"])
    ('rotational', True)
    """
    every = ROTATIONAL_FAMILIES + ROTATIONAL_NEGATIVE_FAMILIES
    check_choice(name, "name", _CALLER, every)
    seed = check_int(seed, "seed", _CALLER, min=0)
    n_vertices = check_int(n_vertices, "n_vertices", _CALLER, min=100)
    s_draw, s_tri = np.random.SeedSequence([seed, every.index(name)]).spawn(2)
    rng = np.random.default_rng(s_draw)
    bends = ("flat", "cylinder", "cone") if name == "teeth_family" else _BENDS
    W, H, bend, bend_params = _sheet(rng, bends)
    elevation = float(rng.uniform(*_ELEVATION))
    params = {"family": name, "seed": seed, "n_vertices": n_vertices, "size": (W, H), "bend": bend,
              "bend_params": bend_params, "elevation": elevation}
    pattern = None
    if name in ROTATIONAL_FAMILIES:
        pattern = {"rosette_family": _rosette, "ribs_family": _ribs, "teeth_family": _teeth}[name](rng, W, H)
        reach = pattern["radius"][-1] + pattern["extent"] + pattern["arc"]
        centre = _centre(rng, W, H, bend, reach)
        layers = _layers(pattern, centre)
        params["rotational"] = {"centre": centre.tolist(), "order": pattern["order"], "radius": pattern["radius"],
                                "step_deg": 360.0 / pattern["order"], "stamp": pattern["stamp"],
                                "arc": pattern["arc"], "rings": len(pattern["radius"])}
    elif name == "annulus_bumps_family":
        centre = _centre(rng, W, H, bend, 0.45 * min(W, H))
        params["annulus"], layers = _annulus_bumps(rng, W, H, centre)
    else:
        arc = float(rng.uniform(*_ARC))
        p = rng.uniform([0.3 * W, 0.3 * H], [0.7 * W, 0.7 * H])
        layers = [ElementLayer([p], stamp=_STAMPS[int(rng.integers(3))], radius=float(rng.uniform(*_RADIUS) * arc))]
        params["single"] = {"centre": p.tolist()}
    sheet = build_sheet((W, H), n_vertices, s_tri, layers, missing=[], bend=bend, bend_params=bend_params,
                         elevation=elevation)
    shape = assemble_shape(name, sheet, params=params, elevation=elevation, stamp_radius=layers[0].radius)
    if pattern is None:
        return shape
    truth = _truth(sheet, pattern, centre)
    params["rotational"]["centre_xyz"] = apply_bend(centre[None], (W, H), bend, bend_params)[0][0].tolist()
    return replace(shape, lattices=(truth,), generators=truth.generators, nodes_flat=truth.nodes_flat,
                   nodes_xyz=truth.nodes_xyz, structured=truth.structured)
