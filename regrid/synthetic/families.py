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
from scipy.spatial import cKDTree

from .._checks import check_choice, check_int
from ..lattice import nearest_lattice_index
from .basis import lattice_index_keys, voronoi_cell
from .frieze import BUILDERS as _FRIEZE_BUILDERS
from .frieze import DENSE_FRIEZE_FAMILIES, FRIEZE_FAMILIES, FRIEZE_NEGATIVE_FAMILIES, frieze_truths
from .nearregular import nearregular_family
from .wall import tapered_wall_family
from .sheet import ElementLayer, assemble_shape, build_sheet
from .stamps import disc_samples
from .family_draws import (
    FAMILY_CALLER,
    SPACING_RANGE,
    STAMP_RADIUS_RANGE,
    draw_bend,
    draw_lattice,
    lattice_layer,
    lattice_record,
    nodes_inside_sheet,
    sheet_raster,
)
from .holes import holes_family

__all__ = ["FAMILIES", "NEGATIVE_FAMILIES", "NEARREGULAR_FAMILIES", "FRIEZE_FAMILIES", "FRIEZE_NEGATIVE_FAMILIES",
           "DENSE_FRIEZE_FAMILIES", "FLARED_FAMILIES", "make_family"]

FAMILIES = ("partial_family", "holes_family", "multi_family")
#: Families without a lattice (negatives): a detector must find no grid on them.
NEGATIVE_FAMILIES = ("bond_family",)
#: Families whose lattice is only nearly regular: local spacing and angle drift across the pattern.
NEARREGULAR_FAMILIES = ("nearregular_family", "tapered_wall_family")
#: Near-regular walls beyond the near-regular bars: a flared bowl wall with faint beads.
FLARED_FAMILIES = ("flared_wall_family",)

_WIDTH = (100.0, 160.0)
_HEIGHT = (80.0, 120.0)
_ELEVATION = (0.7, 1.3)
_SHAPES = ("bump", "square", "asymmetric")  # multi_family shapes; a sunk bump is a "dimple"
_DISTRACTOR_STAMPS = ("bump", "dimple", "square", "asymmetric")

_PATTERN_FRACTION = (0.4, 0.8)
_MAX_DISTRACTORS = 8
_REGION_FRACTION = (0.25, 0.5)
_MIN_NODES = 9  # lattice nodes per region of multi_family, at least 3 rows across in every direction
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
        - ``"flared_wall_family"`` (:data:`FLARED_FAMILIES`): as
          ``"tapered_wall_family"``, but a bowl's flared wall with faint
          beads: the pitch along a row drifts by 20.5-29.5 % and the beads
          stand 0.03-0.05 row spacings high.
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
        - ``"staggered_family"``: three to five parallel rows (within 10
          degrees of the longer side) of one element (stamp and radius as
          above) at one pitch of 8-14 mm, 1.0-1.4 pitches apart across, each
          shifted along from the row before by its own amount (of the pitch,
          consecutive shifts at least 0.3 apart modulo one, so no three rows
          form a lattice; a keyboard's rows), each row 4-12 elements through
          its own node; ``params["shifts"]`` holds the shifts; one frieze
          truth per row.
        - ``"keys_family"`` (:data:`DENSE_FRIEZE_FAMILIES`, not yet found at
          the bars, see docs/limitations.md): a keyboard's rows: four or five rows of square
          keys (``"square"``, half-side 0.38-0.44 of the pitch, so packed
          nearly edge to edge) at one pitch of 8-14 mm, 1.0-1.1 pitches apart
          across, each row shifted from the one before by 0.2-0.8 of the
          pitch (no two neighbouring rows' keys in line), consecutive shifts
          at least 0.25 apart modulo one (a keyboard steps by a quarter and
          a half key), each row 8-14 keys
          through its own node; one frieze truth per row.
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
    every = FAMILIES + NEGATIVE_FAMILIES + NEARREGULAR_FAMILIES + FRIEZE_FAMILIES[:2] + FRIEZE_NEGATIVE_FAMILIES \
        + FLARED_FAMILIES + FRIEZE_FAMILIES[2:] + DENSE_FRIEZE_FAMILIES  # appended: the families before keep their seeds
    check_choice(name, "name", FAMILY_CALLER, every)
    seed = check_int(seed, "seed", FAMILY_CALLER, min=0)
    n_vertices = check_int(n_vertices, "n_vertices", FAMILY_CALLER, min=100)
    build = {"partial_family": _partial_family, "holes_family": holes_family, "multi_family": _multi_family,
             "bond_family": _bond_family, "nearregular_family": None, "tapered_wall_family": None,
             "flared_wall_family": None, **_FRIEZE_BUILDERS}[name]
    # one child per family, so one seed gives unrelated shapes in different
    # families (child k does not depend on how many are spawned)
    family_seq = np.random.SeedSequence(seed).spawn(len(every))[every.index(name)]
    s_draw, s_layout, s_tri = family_seq.spawn(3)
    params = {"family": name, "seed": seed, "n_vertices": n_vertices}
    rng = np.random.default_rng(s_draw)
    if name in ("tapered_wall_family", "flared_wall_family"):  # not a bent sheet: a band of a cone
        return tapered_wall_family(params, rng, s_tri, flared=name == "flared_wall_family")
    W = float(rng.uniform(*_WIDTH))
    H = float(rng.uniform(*_HEIGHT))
    bend, bend_params = draw_bend(rng, W, H)
    elevation = float(rng.uniform(*_ELEVATION))
    params.update(size=(W, H), bend=bend, bend_params=bend_params, elevation=elevation)
    if name == "nearregular_family":
        return nearregular_family(params, rng, s_tri)
    layers, missing = build(params, rng, np.random.default_rng(s_layout))
    sheet = build_sheet(
        (W, H), n_vertices, s_tri, layers, missing=missing, bend=bend, bend_params=bend_params, elevation=elevation,
    )
    shape = assemble_shape(name, sheet, params=params, elevation=elevation, stamp_radius=layers[0].radius)
    rows = frieze_truths(sheet)
    if rows:  # friezes: one LatticeTruth (kind "frieze") per row, the first at the top level
        shape = replace(shape, lattices=tuple(rows), generators=rows[0].generators, nodes_flat=rows[0].nodes_flat,
                        nodes_xyz=rows[0].nodes_xyz, structured=np.logical_or.reduce([r.structured for r in rows]))
    return shape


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
    lat = draw_lattice(rng, (W, H), shapes=("bump", "dimple"), signed=False)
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
    phi = _field(region, sheet_raster((W, H)).reshape(-1, 2))
    region["threshold"] = float(np.quantile(phi, fraction))
    region["fraction_target"] = fraction
    region["fraction"] = float(np.mean(phi < region["threshold"]))

    centres, ij = nodes_inside_sheet(lat, (W, H))
    keep = _field(region, centres) < region["threshold"]
    centres, ij = centres[keep], ij[keep]

    # distractors: off-lattice elements in the plain part
    n_drawn = int(rng.integers(0, _MAX_DISTRACTORS + 1))
    G, o = lat["generators"], lat["origin"]
    dmin = float(np.linalg.norm(G, axis=1).max())
    node_keys = set(lattice_index_keys(ij).tolist())
    tree = cKDTree(centres) if len(centres) else None
    disc = disc_samples()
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
        if np.isin(lattice_index_keys(nearest_lattice_index(support, G, o)), list(node_keys)).any():
            continue  # inside a true node's Voronoi cell: would touch the structured part
        placed.append({"centre": c.tolist(), "stamp": stamp, "stamp_radius": r, "angle_deg": angle})

    layers = [lattice_layer(lat, centres)]
    for p in placed:
        layers.append(ElementLayer([p["centre"]], stamp=p["stamp"], radius=p["stamp_radius"],
                                   angle=np.radians(p["angle_deg"])))
    params.update(lattices=[lattice_record(lat, len(centres))], region=region, n_distractors_drawn=n_drawn,
                  n_distractors=len(placed), distractors=placed)
    return layers, []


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
    P = sheet_raster((W, H)).reshape(-1, 2)
    for attempt in range(300):
        lats = [draw_lattice(rng, (W, H), shapes=_SHAPES, signed=True) for _ in range(n_lat)]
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
            centres, _ = nodes_inside_sheet(lat, (W, H))
            cell = voronoi_cell(lat["generators"])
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
    params.update(lattices=[lattice_record(lat, len(c)) for lat, c in zip(lats, chosen)], n_lattices=n_lat,
                  regions=layout)
    return [lattice_layer(lat, c) for lat, c in zip(lats, chosen)], []


# --------------------------------------------------------------------------
# bond_family: an irregular bond (a negative: courses, but no lattice)


def _bond_family(params, rng, rl):
    W, H = params["size"]
    spacing = float(rng.uniform(*SPACING_RANGE))
    orientation = float(rng.uniform(0.0, 180.0))
    stamp = _BOND_STAMPS[int(rng.integers(len(_BOND_STAMPS)))]
    radius = float(rng.uniform(*STAMP_RADIUS_RANGE) * spacing)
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
    return [ElementLayer(centres, stamp=stamp, radius=radius, angle=a)], []
