"""Parameterised shape families: every parameter drawn from the seed, with exact truth.

A family is a recipe, not a shape: :func:`make_family` draws the sheet size,
the bend, the lattice(s), the element shapes and the layout (pattern region,
holes, regions) from ``np.random.SeedSequence(seed)``, so a test can run a
family over several seeds and be judged on neighbours of its test shapes.
The same seed gives the same mesh; the drawn layout does not depend on
``n_vertices`` (only the triangulation does).

Drawn for every family (see :data:`FAMILIES` for the layouts):

- sheet ``W`` in [100, 160] mm, ``H`` in [80, 120] mm;
- bend among ``"flat"``, ``"cylinder"`` (radius 0.8-1.6 max(W, H)),
  ``"sine_roll"`` (amplitude 0.15-0.4 rad, wavelength 0.5-0.8 W, radius
  1-2 W) and ``"cone"`` (apex distance 1-2 H, sine of the half angle
  0.55-0.85), all exact isometries;
- elevation 0.7-1.3 mm;
- per lattice: ``|t1|`` (the spacing) 8-14 mm, angle between the generators
  60-90 degrees, ``|t2| / |t1|`` in [1, min(1.25, 1 / (2 cos angle))] (so
  the drawn basis is already Lagrange-Gauss reduced), orientation of ``t1``
  0-180 degrees, origin at a random phase, stamp radius 0.25-0.35 ``|t1|``.
"""

from dataclasses import replace

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ..lattice import nearest_lattice_index
from ._checks import _check_choice, _check_int
from .basis import _ij_keys, _lattice_nodes, _voronoi_cell, reduce_generators
from .bends import _bend_defaults
from .cuts import _inside_star, _star_polygon, _star_radius, _StarCuts
from .frieze import BUILDERS as _FRIEZE_BUILDERS
from .frieze import FRIEZE_FAMILIES, FRIEZE_NEGATIVE_FAMILIES, frieze_truths
from .nearregular import _nearregular_family
from .wall import _tapered_wall_family
from .sheet import _build_sheet, _Layer, _shape
from .stamps import _disc_samples

__all__ = ["FAMILIES", "NEGATIVE_FAMILIES", "NEARREGULAR_FAMILIES", "FRIEZE_FAMILIES", "FRIEZE_NEGATIVE_FAMILIES",
           "make_family"]

FAMILIES = ("partial_family", "holes_family", "multi_family")
#: Families without a lattice (negatives): a detector must find no grid on them.
NEGATIVE_FAMILIES = ("bond_family",)
#: Families whose lattice is only nearly regular: local spacing and angle drift across the pattern.
NEARREGULAR_FAMILIES = ("nearregular_family", "tapered_wall_family")

_CALLER = "make_family"
_WIDTH = (100.0, 160.0)
_HEIGHT = (80.0, 120.0)
_SPACING = (8.0, 14.0)
_ANGLE = (60.0, 90.0)
_RATIO = 1.25
_RADIUS = (0.25, 0.35)
_ELEVATION = (0.7, 1.3)
_BENDS = ("flat", "cylinder", "sine_roll", "cone")
_SHAPES = ("bump", "square", "asymmetric")  # multi_family shapes; a sunk bump is a "dimple"
_DISTRACTOR_STAMPS = ("bump", "dimple", "square", "asymmetric")

_PATTERN_FRACTION = (0.4, 0.8)
_MAX_DISTRACTORS = 8
_HOLE_FRACTION = (0.30, 0.45)
_N_HOLES = (6, 12)
_MIN_TOUCHING = 3
_HOLE_VERTICES = 1024  # outline polygon vertices per hole (~0.1 mm segments)
_REGION_FRACTION = (0.25, 0.5)
_MIN_NODES = 9  # lattice nodes per region of multi_family, at least 3 rows across in every direction
_CELL = 0.4  # raster cell (mm) of the layout checks
_BOND_GAP = (1.1, 2.3)  # bond_family: element gaps along a course, in course spacings
_BOND_STAMPS = ("square", "bump")


def make_family(name, *, seed, n_vertices=50_000):
    """Generate one shape of a parameterised family; every parameter is drawn from `seed`.

    Parameters
    ----------
    name : str
        One of :data:`FAMILIES`, :data:`NEGATIVE_FAMILIES` or
        :data:`NEARREGULAR_FAMILIES`:

        - ``"partial_family"``: one lattice (``"bump"`` or ``"dimple"``) on a
          region covering 40-80 % of the sheet (target drawn in
          [0.405, 0.795], met to 1e-4 on a 0.4 mm raster: ``region
          ["fraction"]``) whose border is a wavy curve:
          the sublevel set ``phi(p) < threshold`` of ``phi(p) = base(p) +
          sum_j a_j cos(2 pi k_j . p + phase_j)``, with ``base`` either
          ``n . (p - centre) / L`` (a band edge across the sheet, ``kind
          "band"``) or ``|p - c0| / L`` (``kind "blob"``), ``L = hypot(W,
          H)``, three waves of wavelength 0.35-0.9 L whose slopes add up to
          less than that of ``base`` (one region, one border); elements sit
          at the nodes inside the region. Plus 0-8 off-lattice distractor
          elements (half the lattice's stamp, half another of ``"bump"``,
          ``"dimple"``, ``"square"``, ``"asymmetric"``; radius 0.8-1.2 of the
          lattice's, random orientation) in the plain part, at least
          ``max(|t1|, |t2|)`` from every lattice node and from each other,
          their support outside every true node's Voronoi cell: stamped,
          in ``elements_flat``, never nodes.
        - ``"holes_family"``: one lattice (``"bump"`` or ``"dimple"``) on the
          whole sheet, with 6-12 star-shaped holes removing 30-45 % of the
          area (target drawn in [0.305, 0.445], met within 0.004 on a 0.4 mm
          raster: ``removed_fraction``; fewer holes than drawn, down to 6,
          where they do not fit), radial profile
          ``r(theta) = r0 (1 + sum_k a_k cos(k theta + phase_k))`` ("blob":
          2-4 terms of order 2-6; "star": one term of order 3-5 plus a small
          order-2 term), 3 or more of them crossing the sheet outline (merged
          with the boundary), the rest at least ``gap = max(0.5 |t1|, 4)`` mm
          inside; holes are pairwise ``gap`` apart and the remaining sheet is
          one piece without necks or tips thinner than ``gap`` (checked on a
          raster). Nodes whose element is mostly gone are dropped. Draws
          with 35-45 % removed, 3-6 holes biting into the outline: seeds 0,
          1, 2, 4, 7, 8, 9, 10 (of 0-11; measured).
        - ``"multi_family"``: two or three lattices, each with its own
          spacing, angle, orientation, shape (``"bump"``, ``"square"``,
          ``"asymmetric"``) and sign (a sunk bump is a ``"dimple"``), each on
          its own convex region covering 25-50 % of the sheet (target drawn
          in [0.26, 0.49], met within 0.01): parallel bands following one
          another along the longer side of the sheet, their borders within
          30 degrees of the shorter side, or a power (weighted Voronoi)
          diagram with one plain cell (the other layout after 80 failed
          draws); half of the draws separate the regions by a plain gap of
          1-1.5 times the largest spacing (narrowed, or dropped below half
          a spacing, where the regions would not fit). A node is an element
          only when its whole Voronoi cell lies in its lattice's region, so
          the per-lattice ``structured`` masks are disjoint; each lattice
          has at least 9 nodes, 3 rows across in every direction.
        - ``"bond_family"`` (one of :data:`NEGATIVE_FAMILIES`: no lattice):
          an irregular bond. Elements (``"square"`` or ``"bump"``, radius
          0.25-0.35 of the course spacing, squares aligned with the courses)
          sit in straight parallel courses (orientation 0-180 degrees) a
          constant spacing of 8-14 mm apart, at random positions along each
          course: gaps drawn uniformly in 1.1-2.3 spacings, each course
          starting at its own random offset. Periodic across the courses,
          random along them, so there is no 2D lattice; ``lattices`` is
          empty and ``structured`` all False.
        - ``"nearregular_family"`` (one of :data:`NEARREGULAR_FAMILIES`):
          one lattice whose local spacing and angle drift smoothly across
          the pattern (see :mod:`regrid.synthetic.nearregular`). Kind
          ``"square"``, ``"oblique"`` (angle 65-82 degrees, ``|t2| / |t1|``
          1.05-1.2), ``"hexagonal"`` or ``"staggered"`` (centred
          rectangular, cell height / pitch 1.2-2.4, not within 0.08 of
          sqrt(3)); shortest unwarped generator ``min(W, H) / 11-16``
          (5-11 mm), orientation 0-180 degrees; the nodes moved by a smooth
          warp (``z + a P(z) + b conj(Q(z))``, ``P, Q`` cubic polynomials)
          calibrated so that the drift of the local generators (see
          :func:`regrid.synthetic.lattice_drift`) meets targets drawn in
          6.5-11.5 % (``max(drift["length"])``) and 3.2-5.8 degrees
          (``drift["angle_deg"]``), met within 15 % and always inside
          6-12 % and 3-6 degrees. Elements ``"bead"`` (stamp ``"bump"``)
          or ``"lug"`` (``"square"``, each turned to its node's local
          ``t1``), radius 0.25-0.33 of the spacing, at the warped nodes
          whose support lies at least one (longest) spacing inside the
          outline. The truth's ``generators`` are the median of the local
          generators; the lattice also has ``ij``, ``local_generators``
          and ``drift`` (see :class:`LatticeTruth`), and ``structured``
          marks the warped Voronoi cells of the nodes (the vertex's
          unwarped position is nearest to a node's unwarped position).
        - ``"tapered_wall_family"`` (one of :data:`NEARREGULAR_FAMILIES`):
          not a bent sheet but an open band of a cone (a tapered mug wall,
          see :mod:`regrid.synthetic.wall`), 150-220 degrees around, with
          8-13 staggered rows of round beads (stamp ``"bump"``) 5-9 mm
          apart along the slant, the same count in every row, one angular
          step apart around the axis (the pitch along the median row
          0.9-1.4 row spacings); the bottom row at radius 30-60 mm, the
          top row's radius such that the pitch along a row drifts by
          8.5-11.5 % (``(r_top - r_bottom) / (r_top + r_bottom)``,
          ``params["lattices"][0]["row_pitch_drift"]``); bead radius
          0.25-0.33 of the shortest spacing, height 0.08-0.15 row
          spacings, a plain band of one (longest) spacing around.
          ``flat`` holds the exact development (apex at the origin), and
          the truth fields are those of ``"nearregular_family"``;
          ``params`` has no ``size`` or ``bend``.
        - ``"frieze_family"`` (one of :data:`FRIEZE_FAMILIES`): one row of
          4-12 elements (``"bump"``, ``"square"`` or ``"asymmetric"``,
          radius 0.25-0.35 of the pitch) at a pitch of 8-14 mm, within 25
          degrees of the sheet's longer side, across-offset up to 0.15
          ``min(W, H)`` from the centre, shortened until every element lies
          half a pitch inside the outline; plus 0-3 off-row distractors (half
          the row's stamp, half another), 2 pitches from every element.
          ``lattices`` holds one :class:`LatticeTruth` with ``kind
          "frieze"`` (see :mod:`regrid.synthetic.frieze`).
        - ``"friezes_family"``: two or three parallel rows (within 10 degrees
          of the longer side), neighbouring pitches in a ratio 1.25-1.7,
          1.3-1.8 largest pitches apart across; one frieze truth per row.
        - ``"band_bumps_family"`` and ``"single_element_family"`` (the
          :data:`FRIEZE_NEGATIVE_FAMILIES`): bumps along a band at random
          gaps (0.9-2.2 spacings, jittered up to 0.6 spacings across), and
          one element on a plain sheet; ``lattices`` is empty.
    seed : int
        Seed of every random choice (``>= 0``).
    n_vertices : int, default=50000
        Target vertex count (within a few percent).

    Returns
    -------
    SyntheticShape
        With one :class:`LatticeTruth` per lattice in ``lattices``; the
        top-level lattice fields are those of ``lattices[0]`` and
        ``structured`` is the union over lattices. ``params`` records every
        drawn parameter (``family``, ``seed``, ``n_vertices``, ``size``,
        ``bend``, ``bend_params``, ``elevation``, ``lattices`` and the
        family's layout: ``region`` and ``distractors``; ``holes``; or
        ``layout`` and ``regions``).

    Raises
    ------
    InvalidParameterError
        For an unknown `name` or a bad `seed` or `n_vertices`.

    Examples
    --------
    >>> s = make_family("multi_family", seed=0, n_vertices=3000)
    >>> len(s.lattices) >= 2, s.params["family"]
    (True, 'multi_family')
    """
    every = FAMILIES + NEGATIVE_FAMILIES + NEARREGULAR_FAMILIES + FRIEZE_FAMILIES + FRIEZE_NEGATIVE_FAMILIES
    _check_choice(name, "name", _CALLER, every)
    seed = _check_int(seed, "seed", _CALLER, lo=0)
    n_vertices = _check_int(n_vertices, "n_vertices", _CALLER, lo=100)
    build = {"partial_family": _partial_family, "holes_family": _holes_family, "multi_family": _multi_family,
             "bond_family": _bond_family, "nearregular_family": None, "tapered_wall_family": None,
             **_FRIEZE_BUILDERS}[name]
    # one child per family, so one seed gives unrelated shapes in different
    # families (child k does not depend on how many are spawned)
    family_seq = np.random.SeedSequence(seed).spawn(len(every))[every.index(name)]
    s_draw, s_layout, s_tri = family_seq.spawn(3)
    params = {"family": name, "seed": seed, "n_vertices": n_vertices}
    rng = np.random.default_rng(s_draw)
    if name == "tapered_wall_family":  # not a bent sheet: a band of a cone
        return _tapered_wall_family(params, rng, s_tri)
    W = float(rng.uniform(*_WIDTH))
    H = float(rng.uniform(*_HEIGHT))
    bend, bend_params = _draw_bend(rng, W, H)
    elevation = float(rng.uniform(*_ELEVATION))
    params.update(size=(W, H), bend=bend, bend_params=bend_params, elevation=elevation)
    if name == "nearregular_family":
        return _nearregular_family(params, rng, s_tri)
    layers, missing = build(params, rng, np.random.default_rng(s_layout))
    sheet = _build_sheet(
        (W, H), n_vertices, s_tri, layers, missing=missing, bend=bend, bend_params=bend_params, elevation=elevation,
    )
    shape = _shape(name, sheet, params=params, elevation=elevation, stamp_radius=layers[0].radius)
    rows = frieze_truths(sheet)
    if rows:  # friezes: one LatticeTruth (kind "frieze") per row, the first at the top level
        shape = replace(shape, lattices=tuple(rows), generators=rows[0].generators, nodes_flat=rows[0].nodes_flat,
                        nodes_xyz=rows[0].nodes_xyz, structured=np.logical_or.reduce([r.structured for r in rows]))
    return shape


# --------------------------------------------------------------------------
# common draws


def _draw_bend(rng, W, H):
    bend = _BENDS[int(rng.integers(len(_BENDS)))]
    L = max(W, H)
    if bend == "cylinder":
        p = {"radius": float(rng.uniform(0.8, 1.6) * L)}
    elif bend == "sine_roll":
        p = {"amplitude": float(rng.uniform(0.15, 0.4)), "wavelength": float(rng.uniform(0.5, 0.8) * W),
             "radius": float(rng.uniform(1.0, 2.0) * W)}
    elif bend == "cone":
        D = float(rng.uniform(1.0, 2.0) * H)
        s = float(rng.uniform(0.55, 0.85))  # sine of the cone's half angle (1: flat)
        p = {"apex_distance": D, "wrap": float(np.degrees(2 * np.arctan2(W / 2.0, D)) / s)}
    else:
        p = {}
    return bend, _bend_defaults(bend, (W, H), p, _CALLER)


def _draw_lattice(rng, size, *, shapes, signed):
    """One lattice: a :class:`_Layer`-ready dict of generators, origin, stamp, polarity, radius."""
    W, H = size
    spacing = float(rng.uniform(*_SPACING))
    angle = float(rng.uniform(*_ANGLE))
    c = np.cos(np.radians(angle))
    ratio = float(rng.uniform(1.0, min(_RATIO, 0.5 / c) if c > 0.5 / _RATIO else _RATIO))
    orientation = float(rng.uniform(0.0, 180.0))
    a, b = np.radians(orientation), np.radians(orientation + angle)
    drawn = np.array([[np.cos(a), np.sin(a)], [ratio * np.cos(b), ratio * np.sin(b)]]) * spacing
    G = reduce_generators(drawn)
    origin = np.array([W / 2.0, H / 2.0]) + rng.uniform(size=2) @ G
    shape = shapes[int(rng.integers(len(shapes)))]
    sign = int(rng.choice([-1, 1])) if signed else 1
    if shape == "bump" and sign < 0:
        stamp, polarity = "dimple", 1.0
    else:
        stamp, polarity = shape, float(sign)
    radius = float(rng.uniform(*_RADIUS) * spacing)
    return {
        "spacing": spacing, "angle_deg": angle, "ratio": ratio, "orientation_deg": orientation,
        "drawn_generators": drawn, "generators": G, "origin": origin, "stamp": stamp, "polarity": polarity,
        "sign": -1 if stamp == "dimple" else int(np.sign(polarity)), "stamp_radius": radius,
    }


def _lattice_layer(lat, centres):
    G = lat["generators"]
    return _Layer(centres, stamp=lat["stamp"], radius=lat["stamp_radius"], angle=float(np.arctan2(G[0, 1], G[0, 0])),
                  polarity=lat["polarity"], generators=G, origin=lat["origin"])


def _lattice_record(lat, n_nodes):
    out = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in lat.items() if k != "polarity"}
    out["n_elements"] = int(n_nodes)
    return out


def _raster(size, cell=_CELL):
    """Cell centres (nx, ny, 2) of a raster of the flat sheet (equal-area cells)."""
    W, H = size
    nx, ny = int(np.ceil(W / cell)), int(np.ceil(H / cell))
    x = (np.arange(nx) + 0.5) * (W / nx)
    y = (np.arange(ny) + 0.5) * (H / ny)
    return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)


def _box_nodes(lat, size):
    """Lattice nodes whose support disc fits in the sheet, and their (i, j)."""
    W, H = size
    r = lat["stamp_radius"]
    return _lattice_nodes(lat["generators"], lat["origin"], np.array([r, r]), np.array([W - r, H - r]))


# --------------------------------------------------------------------------
# partial_family: a lattice on a wavy-bordered region, plus distractors


def _field(region, P):
    """The region field ``phi`` at points P (k, 2); see :func:`make_family`."""
    P = np.asarray(P, dtype=float).reshape(-1, 2)
    L = region["scale"]
    if region["kind"] == "band":
        phi = (P - np.asarray(region["centre"])) @ np.asarray(region["normal"]) / L
    else:
        phi = np.linalg.norm(P - np.asarray(region["centre"]), axis=1) / L
    for kx, ky, amp, phase in region["waves"]:
        phi = phi + amp * np.cos(2 * np.pi * (P[:, 0] * kx + P[:, 1] * ky) + phase)
    return phi


def _partial_family(params, rng, rl):
    W, H = params["size"]
    lat = _draw_lattice(rng, (W, H), shapes=("bump", "dimple"), signed=False)
    fraction = float(rng.uniform(_PATTERN_FRACTION[0] + 0.005, _PATTERN_FRACTION[1] - 0.005))  # measured: within 1e-4
    kind = ("band", "blob")[int(rng.integers(2))]
    L = float(np.hypot(W, H))
    if kind == "band":
        t = rng.uniform(0, 2 * np.pi)
        region = {"kind": kind, "centre": [W / 2.0, H / 2.0], "normal": [float(np.cos(t)), float(np.sin(t))]}
    else:
        region = {"kind": kind, "centre": [float(rng.uniform(0.3, 0.7) * W), float(rng.uniform(0.3, 0.7) * H)]}
    waves = []
    for _ in range(3):
        lam = rng.uniform(0.35, 0.9) * L
        psi = rng.uniform(0, 2 * np.pi)
        slope = rng.uniform(0.08, 0.22)  # |grad| of the wave in units of |grad base| = 1 / L: < 0.66 in all
        waves.append([float(np.cos(psi) / lam), float(np.sin(psi) / lam), float(slope * lam / (2 * np.pi * L)),
                      float(rng.uniform(0, 2 * np.pi))])
    region.update(scale=L, waves=waves)
    phi = _field(region, _raster((W, H)).reshape(-1, 2))
    region["threshold"] = float(np.quantile(phi, fraction))
    region["fraction_target"] = fraction
    region["fraction"] = float(np.mean(phi < region["threshold"]))

    centres, ij = _box_nodes(lat, (W, H))
    keep = _field(region, centres) < region["threshold"]
    centres, ij = centres[keep], ij[keep]

    # distractors: off-lattice elements in the plain part
    n_drawn = int(rng.integers(0, _MAX_DISTRACTORS + 1))
    G, o = lat["generators"], lat["origin"]
    dmin = float(np.linalg.norm(G, axis=1).max())
    node_keys = set(_ij_keys(ij).tolist())
    tree = cKDTree(centres) if len(centres) else None
    disc = _disc_samples()
    placed = []
    for _ in range(400 * max(n_drawn, 1)):
        if len(placed) == n_drawn:
            break
        others = [s for s in _DISTRACTOR_STAMPS if s != lat["stamp"]]
        stamp = lat["stamp"] if rl.uniform() < 0.5 else str(rl.choice(others))
        r = float(lat["stamp_radius"] * rl.uniform(0.8, 1.2))
        c = rl.uniform([r, r], [W - r, H - r])
        angle = float(rl.uniform(0, 360.0))
        if _field(region, c[None, :])[0] < region["threshold"]:
            continue
        if tree is not None and tree.query(c)[0] < dmin:
            continue
        if any(np.hypot(*(c - np.asarray(p["centre"]))) < dmin for p in placed):
            continue
        support = c + r * disc
        if np.isin(_ij_keys(nearest_lattice_index(support, G, o)), list(node_keys)).any():
            continue  # inside a true node's Voronoi cell: would touch the structured part
        placed.append({"centre": c.tolist(), "stamp": stamp, "stamp_radius": r, "angle_deg": angle})

    layers = [_lattice_layer(lat, centres)]
    for p in placed:
        layers.append(_Layer([p["centre"]], stamp=p["stamp"], radius=p["stamp_radius"],
                             angle=np.radians(p["angle_deg"])))
    params.update(lattices=[_lattice_record(lat, len(centres))], region=region, n_distractors_drawn=n_drawn,
                  n_distractors=len(placed), distractors=placed)
    return layers, []


# --------------------------------------------------------------------------
# holes_family: a lattice on a sheet with star-shaped holes


def _draw_profile(rng, rho_tip, r0_nominal):
    """Radial profile terms ``[(k, a_k, phase_k)]`` and its kind; tips of the sheet kept blunt."""
    if rng.uniform() < 0.4:
        kind = "star"
        terms = [[int(rng.integers(3, 6)), float(rng.uniform(0.15, 0.3)), float(rng.uniform(0, 2 * np.pi))],
                 [2, float(rng.uniform(0.0, 0.06)), float(rng.uniform(0, 2 * np.pi))]]
    else:
        kind = "blob"
        ks = np.sort(rng.choice(np.arange(2, 7), size=int(rng.integers(2, 5)), replace=False))
        terms = [[int(k), float(rng.uniform(0.03, 0.2)), float(rng.uniform(0, 2 * np.pi))] for k in ks]
        total = sum(t[1] for t in terms)
        if total > 0.35:
            for t in terms:
                t[1] *= 0.35 / total
    # where the outline is concave (a tip of the sheet pokes into the hole), its
    # radius of curvature must stay above rho_tip: shrink the waviness until so
    theta = np.linspace(0, 2 * np.pi, 2048, endpoint=False)
    for _ in range(30):
        r = _star_radius(theta, r0_nominal, terms)
        r1 = sum(-k * a * np.sin(k * theta + ph) for k, a, ph in terms) * r0_nominal
        r2 = sum(-k * k * a * np.cos(k * theta + ph) for k, a, ph in terms) * r0_nominal
        kappa = (r * r + 2 * r1 * r1 - r * r2) / (r * r + r1 * r1) ** 1.5
        if -kappa.min() <= 1.0 / rho_tip:
            break
        for t in terms:
            t[1] *= 0.85
    return kind, terms


def _outside_depth(poly, W, H):
    """How far (mm) the polygon reaches outside the sheet (negative: its clearance inside)."""
    return float(np.max(np.maximum.reduce([-poly[:, 0], poly[:, 0] - W, -poly[:, 1], poly[:, 1] - H])))


def _holes_clear(hole, others, gap):
    """The hole is at least ``gap`` from each of the others, neither inside the other."""
    for o in others:
        if np.hypot(*(hole["centre"] - o["centre"])) > hole["rmax"] + o["rmax"] + gap:
            continue
        if "tree" not in o:
            o["tree"] = cKDTree(o["poly"])
        if o["tree"].query(hole["poly"], distance_upper_bound=gap)[0].min() < gap:
            return False
        if _inside_star(hole["centre"][None], o["centre"], o["poly"])[0] or \
                _inside_star(o["centre"][None], hole["centre"], hole["poly"])[0]:
            return False
    return True


def _make_hole(centre, r0, terms):
    centre = np.asarray(centre, dtype=float)
    poly = _star_polygon(centre, r0, terms, _HOLE_VERTICES)
    d = np.linalg.norm(poly - centre, axis=1)
    return {"centre": centre, "r0": float(r0), "terms": terms, "poly": poly, "rmax": float(d.max()),
            "rmin": float(d.min())}


def _removed(holes, P):
    out = np.zeros(len(P), bool)
    for h in holes:
        d = P - h["centre"]
        cand = np.flatnonzero(np.einsum("ij,ij->i", d, d) <= h["rmax"] ** 2)
        out[cand] |= _inside_star(P[cand], h["centre"], h["poly"])
    return out


def _sheet_is_sound(material, cell, rho):
    """One piece, and no neck or tip thinner than ``2 rho`` (morphological opening on the raster)."""
    if ndimage.label(material)[1] != 1:
        return False
    m = np.pad(material, 1)  # the outside of the sheet is not material
    eroded = ndimage.distance_transform_edt(m, sampling=cell) > rho
    if not eroded.any():
        return False
    opened = m & (ndimage.distance_transform_edt(~eroded, sampling=cell) <= rho)
    removed = m & ~opened
    if not removed.any():
        return True
    # material farther than 1.6 rho from the opened set: a neck, or a tip sharper than ~45 degrees
    return float(ndimage.distance_transform_edt(~opened, sampling=cell)[removed].max()) <= 1.6 * rho


def _rotated_terms(terms, delta):
    """Profile terms of the same hole turned by ``-delta`` (radians)."""
    return [[k, a, float(np.mod(ph + k * delta, 2 * np.pi))] for k, a, ph in terms]


def _hole_layout(size, target, n_holes, n_touch, gap, rng):
    """Place the holes: ``n_touch`` crossing the outline, the rest inside; area ``target`` of the sheet.

    The crossing holes are placed first and their removed area measured; the
    interior ones are then sized to remove the rest and placed, largest
    first, where a clearance map says a bounding disc fits; a last uniform
    scaling meets the target. A layout breaking a rule (gaps, crossing,
    soundness) is drawn again, with one hole fewer every 8 failures (down to
    6) and one more crossing hole, larger, every 60.
    """
    W, H = size
    grid = _raster(size)
    P = grid.reshape(-1, 2)
    coarse_cell = 1.0
    coarse = _raster(size, coarse_cell)
    A = target * W * H
    for attempt in range(300):
        n = max(_N_HOLES[0], n_holes - attempt // 8)  # fewer, larger holes when they do not fit ...
        k_touch = min(n_touch + attempt // 60, n - 2)  # ... and more of the area on the outline
        weights = rng.uniform(0.6, 1.4, size=n)
        weights[:k_touch] *= 1.3 + 0.2 * (attempt // 60)
        unit = A / float(0.55 * weights[:k_touch].sum() + weights[k_touch:].sum())
        holes = _outline_holes(rng, weights[:k_touch] * unit, gap, W, H)
        if len(holes) != k_touch:
            continue
        rest = A - float(np.mean(_removed(holes, P))) * W * H
        if rest < 0.15 * A:
            continue
        order = k_touch + np.argsort(-weights[k_touch:])
        unit = rest / float(weights[k_touch:].sum())
        holes = _interior_holes(rng, holes, weights[order] * unit, gap, coarse, coarse_cell, W, H)
        if len(holes) != n:
            continue
        holes, frac = _scaled_to_target(holes, P, target)
        if abs(frac - target) > 0.004:
            continue
        if not _layout_is_valid(holes, grid, gap, W, H):
            continue
        return holes, frac, attempt + 1
    raise RuntimeError("holes_family: no hole layout found")  # pragma: no cover - not reached for seeds 0-399


def _outline_holes(rng, areas, gap, W, H):
    """Holes of the given `areas` crossing the outline of the ``W x H`` sheet, each tried 50 times.

    Stops at the first hole that does not fit (the list is then shorter than `areas`).
    """
    perimeter = 2 * (W + H)
    holes = []
    for area in areas:
        kind, terms = _draw_profile(rng, 0.65 * gap, np.sqrt(area / np.pi))
        r0 = np.sqrt(area / (np.pi * (1.0 + 0.5 * sum(a * a for _, a, _ in terms))))
        for _ in range(50):
            u = rng.uniform(0, perimeter)
            if u < W:
                p, inward = np.array([u, 0.0]), np.array([0.0, 1.0])
            elif u < W + H:
                p, inward = np.array([W, u - W]), np.array([-1.0, 0.0])
            elif u < 2 * W + H:
                p, inward = np.array([u - W - H, H]), np.array([0.0, -1.0])
            else:
                p, inward = np.array([0.0, u - 2 * W - H]), np.array([1.0, 0.0])
            t = _rotated_terms(terms, rng.uniform(0, 2 * np.pi))
            probe = _make_hole(p, r0, t)
            hole = _make_hole(p + rng.uniform(-0.2, 0.45) * probe["rmin"] * inward, r0, t)
            if _outside_depth(hole["poly"], W, H) >= 1.0 and _holes_clear(hole, holes, gap):
                hole.update(kind=kind, touches_outline=True)
                holes.append(hole)
                break
        else:
            break
    return holes


def _interior_holes(rng, holes, areas, gap, coarse, coarse_cell, W, H):
    """`holes` and interior holes of the given `areas` (largest first), each where a clearance map fits it.

    Stops at the first hole that does not fit in 40 draws.
    """
    Pc = coarse.reshape(-1, 2)
    blocked = _removed(holes, Pc).reshape(coarse.shape[:2])
    for area in areas:
        kind, terms = _draw_profile(rng, 0.65 * gap, np.sqrt(area / np.pi))
        r0 = np.sqrt(area / (np.pi * (1.0 + 0.5 * sum(a * a for _, a, _ in terms))))
        clearance = ndimage.distance_transform_edt(np.pad(~blocked, 1), sampling=coarse_cell)[1:-1, 1:-1].ravel()
        placed = False
        for _ in range(40):
            t = _rotated_terms(terms, rng.uniform(0, 2 * np.pi))
            probe = _make_hole((0.0, 0.0), r0, t)
            need = (probe["rmax"] if _ < 20 else probe["rmin"]) + gap + coarse_cell
            cand = np.flatnonzero(clearance >= need)
            if len(cand) == 0:
                continue
            hole = _make_hole(Pc[cand[int(rng.integers(len(cand)))]], r0, t)
            if _outside_depth(hole["poly"], W, H) <= -gap and _holes_clear(hole, holes, gap):
                hole.update(kind=kind, touches_outline=False)
                holes.append(hole)
                blocked |= _removed([hole], Pc).reshape(coarse.shape[:2])
                placed = True
                break
        if not placed:
            break
    return holes


def _scaled_to_target(holes, P, target):
    """The holes scaled uniformly about their centres (up to 6 times) until they remove `target` of the points `P`.

    Returns the holes and the fraction they remove.
    """
    for _ in range(6):
        frac = float(np.mean(_removed(holes, P)))
        if abs(frac - target) <= 0.004:
            break
        s = float(np.clip(np.sqrt(target / max(frac, 1e-9)), 0.9, 1.1))
        holes = [dict(_make_hole(h["centre"], h["r0"] * s, h["terms"]), kind=h["kind"],
                      touches_outline=h["touches_outline"]) for h in holes]
    return holes, frac


def _layout_is_valid(holes, grid, gap, W, H):
    """Whether the holes keep their crossing / interior rule and their gaps, and leave a sound sheet."""
    if not all((_outside_depth(h["poly"], W, H) >= 1.0) if h["touches_outline"]
               else (_outside_depth(h["poly"], W, H) <= -gap) for h in holes):
        return False
    if not all(_holes_clear(h, holes[:i], gap) for i, h in enumerate(holes)):
        return False
    material = ~_removed(holes, grid.reshape(-1, 2)).reshape(grid.shape[:2])
    return bool(_sheet_is_sound(material, _CELL, 0.5 * gap))


def _holes_family(params, rng, rl):
    W, H = params["size"]
    lat = _draw_lattice(rng, (W, H), shapes=("bump", "dimple"), signed=False)
    target = float(rng.uniform(_HOLE_FRACTION[0] + 0.005, _HOLE_FRACTION[1] - 0.005))  # measured: within 0.004
    n_holes = int(rng.integers(_N_HOLES[0], _N_HOLES[1] + 1))
    n_touch = int(rng.integers(_MIN_TOUCHING, n_holes // 2 + 2))
    gap = max(0.5 * lat["spacing"], 4.0)
    holes, frac, attempts = _hole_layout((W, H), target, n_holes, n_touch, gap, rl)
    # the cut is rebuilt from the recorded numbers, so params reproduce it exactly
    records = [{"centre": h["centre"].tolist(), "r0": h["r0"], "terms": h["terms"], "profile": h["kind"],
                "touches_outline": bool(h["touches_outline"])} for h in holes]
    polys = [_star_polygon(r["centre"], r["r0"], r["terms"], _HOLE_VERTICES) for r in records]
    cut = _StarCuts([r["centre"] for r in records], polys)
    centres, _ = _box_nodes(lat, (W, H))
    params.update(
        lattices=[_lattice_record(lat, len(centres))], removed_fraction_target=target, removed_fraction=frac,
        n_holes_drawn=n_holes, n_holes=len(holes), n_touching=int(sum(r["touches_outline"] for r in records)),
        gap=gap, outline_vertices=_HOLE_VERTICES, layout_attempts=attempts, holes=records,
    )
    return [_lattice_layer(lat, centres)], [cut]


# --------------------------------------------------------------------------
# multi_family: two or three lattices on separate regions


def _region_margins(layout, P):
    """(k, n) signed distance-like margin of points P to each lattice region (>= 0 inside)."""
    P = np.asarray(P, dtype=float).reshape(-1, 2)
    if layout["layout"] == "bands":
        u = P @ np.asarray(layout["normal"])
        return np.stack([np.minimum(u - lo, hi - u) for lo, hi in layout["intervals"]], axis=1)
    Q = np.asarray(layout["sites"])
    w = np.asarray(layout["weights"])
    score = -np.sum((P[:, None, :] - Q[None, :, :]) ** 2, axis=2) + w[None, :]
    n = len(Q) - 1  # the last site is the plain cell
    out = np.empty((len(P), n))
    for i in range(n):
        m = np.full(len(P), np.inf)
        for j in range(len(Q)):
            if j != i:
                m = np.minimum(m, (score[:, i] - score[:, j]) / (2 * np.linalg.norm(Q[i] - Q[j])))
        out[:, i] = m - 0.5 * layout["gap"]
    return out


def _bands(size, fractions, gap, rng, P):
    W, H = size
    beta = float(rng.uniform(-30.0, 30.0)) + (0.0 if W >= H else 90.0)  # bands across the longer side
    nrm = np.array([np.cos(np.radians(beta)), np.sin(np.radians(beta))])
    us = np.sort(P @ nrm)
    N = len(us)

    def cut(lead):
        start = float(us[min(int(round(lead * N)), N - 1)])
        out = []
        for k, f in enumerate(fractions):
            at = np.searchsorted(us, start) / N + f
            if at > 1.0:
                return None
            end = float(us[min(int(round(at * N)), N - 1)])
            out.append([start, end])
            start = end + gap
        return out

    first = cut(0.0)
    if first is None:
        return None
    slack = 1.0 - np.searchsorted(us, first[-1][1]) / N
    intervals = cut(float(rng.uniform(0.0, max(slack, 0.0))))
    if intervals is None:
        return None
    return {"layout": "bands", "direction_deg": beta, "normal": nrm.tolist(), "intervals": intervals, "gap": gap}


def _power(size, fractions, gap, rng, P):
    W, H = size
    n = len(fractions)
    sites = []
    for _ in range(2000):
        q = rng.uniform([0.0, 0.0], [W, H])
        if all(np.hypot(*(q - s)) >= 0.3 * min(W, H) for s in sites):
            sites.append(q)
            if len(sites) == n + 1:
                break
    if len(sites) < n + 1:
        return None
    layout = {"layout": "voronoi", "sites": np.array(sites).tolist(), "weights": [0.0] * (n + 1), "gap": gap}
    coarse = P[:: max(1, len(P) // 20000)]
    target = np.asarray(fractions)
    w = np.zeros(n + 1)
    dbar = float(np.mean([np.hypot(*(a - b)) for a in sites for b in sites if a is not b]))
    for _ in range(120):
        layout["weights"] = w.tolist()
        f = np.mean(_region_margins(layout, coarse) >= 0, axis=0)
        if np.max(np.abs(f - target)) < 0.002:
            break
        step = dbar * (target - f) * W * H / np.sqrt(np.pi * np.maximum(f, 0.05) * W * H)
        w[:n] += 0.7 * step
    layout["weights"] = w.tolist()
    return layout


def _min_width(P):
    """Smallest extent of a point set over all directions (1-degree steps)."""
    t = np.radians(np.arange(180))
    u = P @ np.stack([np.cos(t), np.sin(t)])
    return float(np.min(u.max(axis=0) - u.min(axis=0)))


def _draw_fractions(rng, n, size, layout_kind, gap_factor, lats):
    """Region fractions in [0.25, 0.5] that fit with the gaps, and the gap (mm).

    The gap is ``gap_factor`` times the largest spacing, narrowed (down to
    half the largest spacing, else no gap) where the regions would not fit.
    """
    W, H = size
    spacing = max(float(np.linalg.norm(lat["generators"][0])) for lat in lats)
    budget = 1.0 if layout_kind == "bands" else 0.95
    # a gap strip spans the sheet at most: about max(W, H) long per shared border
    per_mm = (n - 1) * max(W, H) / (W * H) * (1.0 if layout_kind == "bands" else 1.5)
    gap = gap_factor * spacing
    lo, hi = _REGION_FRACTION[0] + 0.01, _REGION_FRACTION[1] - 0.01  # targets; measured within 0.01
    room = budget - n * lo - 0.02
    if gap > 0 and room - gap * per_mm < 0.0:
        gap = room / per_mm
        gap = gap if gap >= 0.5 * spacing else 0.0
    room -= gap * per_mm
    if room < 0:
        return None
    for _ in range(100):
        extra = rng.uniform(0.0, min(hi - lo, room), size=n)
        if extra.sum() <= room:
            return lo + extra, float(gap)
    return None  # pragma: no cover - 100 rejections of a uniform draw


def _multi_family(params, rng, rl):
    W, H = params["size"]
    n_lat = int(rng.integers(2, 4))
    layout_kind = ("bands", "voronoi")[int(rng.integers(2))]
    has_gap = bool(rng.integers(2))
    gap_factor = float(rng.uniform(1.0, 1.5))
    params.update(gap_drawn=has_gap, gap_factor=gap_factor)
    P = _raster((W, H)).reshape(-1, 2)
    for attempt in range(300):
        lats = [_draw_lattice(rng, (W, H), shapes=_SHAPES, signed=True) for _ in range(n_lat)]
        kind = layout_kind if attempt < 80 else ("voronoi" if layout_kind == "bands" else "bands")
        fractions = _draw_fractions(rl, n_lat, (W, H), kind, gap_factor if has_gap else 0.0, lats)
        if fractions is None:
            continue
        fractions, gap = fractions
        layout = (_bands if kind == "bands" else _power)((W, H), fractions, gap, rl, P)
        if layout is None:
            continue
        measured = np.mean(_region_margins(layout, P) >= 0, axis=0)
        if np.max(np.abs(measured - fractions)) > 0.01:
            continue  # the power diagram's weights did not converge
        chosen = []
        for i, lat in enumerate(lats):
            centres, _ = _box_nodes(lat, (W, H))
            cell = _voronoi_cell(lat["generators"])
            corners = (centres[:, None, :] + cell[None, :, :]).reshape(-1, 2)
            inside = (_region_margins(layout, corners)[:, i] > 1e-6).reshape(len(centres), -1).all(axis=1)
            chosen.append(centres[inside])
        if min(len(c) for c in chosen) < _MIN_NODES:
            continue
        longest = [float(np.linalg.norm(lat["generators"], axis=1).max()) for lat in lats]
        if any(_min_width(c) < 1.5 * g for c, g in zip(chosen, longest)):
            continue  # a strip one or two rows wide is hardly a 2D lattice
        break
    else:  # pragma: no cover - not reached for seeds 0-399
        raise RuntimeError("multi_family: no layout found")
    layout["fractions_target"] = fractions.tolist()
    layout["fractions"] = measured.tolist()
    layout["attempts"] = attempt + 1
    layout["layout_drawn"] = layout_kind
    params.update(lattices=[_lattice_record(lat, len(c)) for lat, c in zip(lats, chosen)], n_lattices=n_lat,
                  regions=layout)
    return [_lattice_layer(lat, c) for lat, c in zip(lats, chosen)], []


# --------------------------------------------------------------------------
# bond_family: an irregular bond (a negative: courses, but no lattice)


def _bond_family(params, rng, rl):
    W, H = params["size"]
    spacing = float(rng.uniform(*_SPACING))
    orientation = float(rng.uniform(0.0, 180.0))
    stamp = _BOND_STAMPS[int(rng.integers(len(_BOND_STAMPS)))]
    radius = float(rng.uniform(*_RADIUS) * spacing)
    a = np.radians(orientation)
    along = np.array([np.cos(a), np.sin(a)])
    across = np.array([-np.sin(a), np.cos(a)])
    centre = np.array([W / 2.0, H / 2.0])
    reach = 0.5 * float(np.hypot(W, H))
    n_courses = int(np.ceil(reach / spacing))
    shift = float(rng.uniform(0.0, spacing))
    centres = []
    for k in range(-n_courses, n_courses + 1):
        # positions along the course: a random start, then random gaps
        t = -reach - float(rl.uniform(0.0, _BOND_GAP[1] * spacing))
        while t <= reach:
            centres.append(centre + t * along + (k * spacing + shift) * across)
            t += float(rl.uniform(*_BOND_GAP)) * spacing
    centres = np.array(centres)
    fits = np.all((centres >= radius) & (centres <= np.array([W, H]) - radius), axis=1)
    centres = centres[fits]
    params.update(lattices=[], bond={"spacing": spacing, "orientation_deg": orientation, "stamp": stamp,
                                     "stamp_radius": radius, "gap": list(_BOND_GAP),
                                     "n_elements": int(len(centres))})
    return [_Layer(centres, stamp=stamp, radius=radius, angle=a)], []
