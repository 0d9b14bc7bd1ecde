"""A row of alike thin parts standing on a closed slab, with exact truth (a file sorter, a rack, a fence).

Every parameter is drawn from the seed by :func:`make_parts`:

- the body: the closed slab of :mod:`regrid.synthetic.slab` (rounded
  edges), width ``2 B`` 40-80 mm, thickness 0.2-0.3 of the width, its
  length the row's plus a margin of 0.5-0.9 pitches at each end;
- ``"parts_family"``: 4-9 parts at a pitch of 15-40 mm along the slab's
  top centre line, all ``"post"`` (an upright tube of radius 0.06-0.1
  pitch, at most 0.12 of the slab's thickness, 0.6-1.6 ``B`` tall,
  capped flat) or all ``"arch"`` (a tube of that radius over the slab's
  width: two legs 0.6-0.8 ``B`` either side of the centre line joined by a
  bar 0.8-1.8 ``B`` up, with rounded corners); the tubes are open where
  they stand on the slab (attached, as a scan's parts are); plus 0-2
  distractor posts of 1.7-2.2 times the size off the row, at least a pitch
  from every part;
- ``"parts_negative_family"``: the same body and kinds of part, 4-6 of
  them, at uneven gaps (each 0.5-1.6 pitches) or, on odd seeds, at even
  gaps but each part's size drawn 0.6-1.6 times, drawn again until no 4
  parts are alike (sizes within 1.4 times) at even gaps (within 20 % of
  their mean): no row;
- ``"parts_rows_family"``: two parallel rows of alike posts, at
  ``y = +-(0.4-0.6) B`` on a slab 1.3 times as wide, each at its own pitch
  (the second 1.25-1.8 times the first, so the two are no lattice), 4-7
  posts in the first and as many in the second as fit its length (at least
  4), no distractors: two friezes;
- ``"parts_ring_family"``: 5-12 alike posts in a ring about the top's
  centre, at equal angles, radius 0.45-0.7 ``B`` (the chord between
  neighbours the pitch), on a slab as long as it is wide: a rotational grid;
- ``"parts_lattice_family"``: a rack: 2-4 rows of 4-7 alike posts on one
  lattice, the first generator the pitch along the slab, the second
  0.8-1.5 pitches across it and shifted 0-0.5 pitch along it (rectangular
  to staggered), on a slab wide enough for the rows: one lattice, not friezes;
- ``"parts_rings_family"``: two concentric rings of 5-8 alike posts each
  about the top's centre, the outer at 0.55-0.7 ``B``, 1.6-2 times the
  inner's radius, in line with the inner ring or half a step on (drawn):
  one rotational grid of two rings (``ij = [k, ring]``, inner ring 0);
- ``"parts_ring_negative_family"``: the same ring of alike posts at uneven
  angles (each gap 0.5-1.6 times the even step, rescaled to the whole
  turn), drawn again until some gap is at least 30 % off the even step and
  no 4 posts stand evenly along a near-straight chain (gaps within 20 % of
  their mean, each chord across the chain within 30 % of a gap of the sum
  of its gaps): no ring and no row;
- the whole bent (even seeds flat, odd ones) about the slab's width
  direction on a cylinder of radius 1.5-4 times its length, the top face
  isometrically (its arc lengths kept: the true pitch is the geodesic one).

Truth (positive families): one :class:`LatticeTruth` of ``kind="frieze"`` per row
(``kind="rotational"`` for the ring, its generator the chord from node 0 to 1, and
``params["rotational"]`` its ``order``, ``radius`` and ``centre_xyz``),
``generators`` ``[[pitch, 0]]``, ``nodes_flat`` the feet on the top face
(``(x, 0)`` in its own coordinates), ``nodes_xyz`` the same on the bent
surface, ``ij = [i, 0]``, ``structured`` the row's parts' vertices.
Scales are the pitch's and the slab's (no millimetre constants past the draws).
"""

import numpy as np

from .._checks import check_choice, check_int
from ..lattice import reduce_basis
from .slab import slab_surface
from .truth import LatticeTruth, SyntheticShape

__all__ = ["PARTS_FAMILIES", "PARTS_NEGATIVE_FAMILIES", "make_parts"]

PARTS_FAMILIES = ("parts_family", "parts_rows_family", "parts_ring_family", "parts_lattice_family",
                  "parts_rings_family")
PARTS_NEGATIVE_FAMILIES = ("parts_negative_family", "parts_ring_negative_family")
#: Every family, in the order that keys their random streams (a family added later comes last).
_STREAMS = ("parts_family", "parts_negative_family", "parts_rows_family", "parts_ring_family",
            "parts_ring_negative_family", "parts_lattice_family", "parts_rings_family")
KINDS = ("post", "arch")
_CALLER = "make_parts"
_PITCH = (15.0, 40.0)
_COUNT = (4, 9)
_NEGATIVE_COUNT = 6  # most parts of a negative (more cannot avoid 4 at near-even gaps)
_HALF_WIDTH = (20.0, 40.0)
_THICKNESS = (0.2, 0.3)  # of the width
_MARGIN = (0.5, 0.9)  # pitches beyond the end parts
_RADIUS = (0.06, 0.1)  # tube radius, of the pitch
_RADIUS_CAP = 0.12  # tube radius at most this share of the slab's thickness
_POST_HEIGHT = (0.6, 1.6)  # of B
_ARCH_LEGS = (0.6, 0.8)  # leg offset from the centre line, of B
_ARCH_HEIGHT = (0.8, 1.8)  # of B
_DISTRACTOR_SCALE = (1.7, 2.2)
_BEND_RADIUS = (1.5, 4.0)  # of the slab's length
_ROWS_Y = (0.4, 0.6)  # the two rows' offsets from the centre line, of B
_ROWS_PITCH = (1.25, 1.8)  # the second row's pitch, of the first's
_ROWS_COUNT = (4, 7)
_ROWS_WIDEN = 1.3  # the two-row slab's width against a one-row slab's
_RING_ORDER = (5, 12)
_RING_RADIUS = (0.45, 0.7)  # of B
_RINGS_ORDER = (5, 8)  # posts per ring of the concentric family
_RINGS_OUTER = (0.55, 0.7)  # the outer ring's radius, of B
_RINGS_RATIO = (1.6, 2.0)  # the outer ring's radius, of the inner's
_LATTICE_ROWS = (2, 4)
_LATTICE_COUNT = (4, 7)  # posts per row
_LATTICE_ACROSS = (0.8, 1.5)  # the rows' spacing, of the pitch
_LATTICE_SHIFT = (0.0, 0.5)  # each row's shift along the slab, of the pitch
_RING_GAPS = (0.5, 1.6)  # a ring negative's gaps, of the even step, before they are rescaled to the turn
_RING_UNEVEN = 0.3  # a ring negative has a gap at least this share off the even step
_NEGATIVE_EVEN = 0.2  # a negative has no 4 alike parts at gaps within this share of their mean
_NEGATIVE_STRAIGHT = 0.3  # ... along a chain this straight (chords within this share of a gap)


def make_parts(name, *, seed, n_vertices=50_000):
    """Generate one shape of a parts family; every parameter is drawn from `seed` (see the module notes).

    Parameters
    ----------
    name : str
        One of :data:`PARTS_FAMILIES` or :data:`PARTS_NEGATIVE_FAMILIES`.
    seed : int
    n_vertices : int, default=50000
        About this many vertices in all (slab and parts at one spacing).

    Returns
    -------
    SyntheticShape
        With one ``kind="frieze"`` truth in ``lattices`` for the positive family, none for a negative.

    Examples
    --------
    >>> s = make_parts("parts_family", seed=0, n_vertices=6000)
    >>> s.lattices[0].kind, len(s.lattices[0].ij) == s.params["n_parts"]
    ('frieze', True)
    """
    check_choice(name, "name", _CALLER, PARTS_FAMILIES + PARTS_NEGATIVE_FAMILIES)
    seed = check_int(seed, "seed", _CALLER, min=0)
    n_vertices = check_int(n_vertices, "n_vertices", _CALLER, min=500)
    s_draw, s_tri = np.random.SeedSequence([seed, _STREAMS.index(name), 23]).spawn(2)
    rng, rt = np.random.default_rng(s_draw), np.random.default_rng(s_tri)
    p = _draw(rng, name, seed)
    slab = {"half_length": p["half_length"], "half_width": p["B"], "thickness": p["thickness"],
            "fillet": 0.4 * p["thickness"], "corner_radius": 0.8 * p["B"]}
    slab["corner_radius"] = min(slab["corner_radius"], 0.9 * min(slab["half_length"], p["B"]))
    h = _spacing(p, slab, n_vertices)
    area_slab = 4 * slab["half_length"] * p["B"] * 2 + 2 * (2 * slab["half_length"] + 2 * p["B"]) * p["thickness"]
    base, _, F, flat = slab_surface(slab, max(int(area_slab / (np.sqrt(3) / 2 * h * h)), 300), rt)
    base = base - [0.0, 0.0, 0.5 * p["thickness"]]  # the top face at z = 0
    pieces_V, pieces_F, owner = [base], [F], [np.full(len(base), -1)]
    count = len(base)
    for k, part in enumerate(p["parts"]):
        Vp, Fp = _part(part, h)
        pieces_V.append(Vp)
        pieces_F.append(Fp + count)
        owner.append(np.full(len(Vp), k))
        count += len(Vp)
    V = _bend(np.concatenate(pieces_V), p["bend_radius"])
    F = np.concatenate(pieces_F).astype(np.int64)
    owner = np.concatenate(owner)
    flat = np.r_[flat, np.full((len(V) - len(flat), 2), np.nan)]
    feet = np.array([[q["x"], q["y"], 0.0] for q in p["parts"]])
    row = [k for k, q in enumerate(p["parts"]) if q["row"]]
    lattices = []
    ring = name in ("parts_ring_family", "parts_rings_family")
    for r, pitch in enumerate(p["pitches"] if name in PARTS_FAMILIES and name != "parts_lattice_family" else ()):
        mine = [k for k in row if p["parts"][k]["row"] == r + 1]
        ij = np.array(p["ring_ij"], np.int64) if "ring_ij" in p else np.c_[np.arange(len(mine)),
                                                                           np.zeros(len(mine), np.int64)]
        step = feet[mine[1], :2] - feet[mine[0], :2] if ring else np.array([pitch, 0.0])
        lattices.append(LatticeTruth(generators=step[None, :], origin=feet[mine[0], :2].copy(),
                                     nodes_flat=feet[mine, :2], nodes_xyz=_bend(feet[mine], p["bend_radius"]),
                                     structured=np.isin(owner, mine), stamp=p["kind"], stamp_radius=p["radius"],
                                     sign=1, ij=ij,
                                     kind="rotational" if ring else "frieze"))
    if name == "parts_lattice_family":  # one lattice of every post, its truth in the reduced basis
        G0 = np.array(p["lattice_generators"])
        G = reduce_basis(G0)
        ij = np.rint(np.array(p["lattice_ij"]) @ G0 @ np.linalg.inv(G)).astype(np.int64)
        lattices = [LatticeTruth(generators=G, origin=feet[0, :2] - ij[0] @ G, nodes_flat=feet[:, :2],
                                 nodes_xyz=_bend(feet, p["bend_radius"]), structured=owner >= 0, stamp="post",
                                 stamp_radius=p["radius"], sign=1, ij=ij, kind="lattice")]
    lattices = tuple(lattices)
    nodes_flat = lattices[0].nodes_flat if lattices else feet[row, :2]
    nodes_xyz = lattices[0].nodes_xyz if lattices else _bend(feet[row], p["bend_radius"])
    E = np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]
    edge = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    params = {"family": name, "seed": seed, "n_vertices": n_vertices,
              **{k: v for k, v in p.items() if k != "parts"}, "parts": [dict(q) for q in p["parts"]],
              "n_parts": len(row)}
    if ring:  # what regrid.evaluation.score_rotational reads
        params["rotational"] = {"order": p["order"], "radius": p["ring_radius"],
                                "centre_xyz": _bend(np.zeros((1, 3)), p["bend_radius"])[0]}
    return SyntheticShape(name=name, V=V, F=F, flat=flat, generators=lattices[0].generators if lattices else None,
                          nodes_flat=nodes_flat if lattices else np.zeros((0, 2)),
                          nodes_xyz=nodes_xyz if lattices else np.zeros((0, 3)),
                          structured=np.isin(owner, row) if lattices else np.zeros(len(V), bool),
                          elevation=float(p["height"]), edge_length=edge, base=V, params=params,
                          elements_flat=feet[:, :2], stamp_radius=float(p["radius"]), lattices=lattices)


def _draw(rng, name, seed):
    """The body, the parts and the bend of one draw (see the module notes)."""
    if name == "parts_rows_family":
        return _draw_rows(rng, seed)
    if name == "parts_lattice_family":
        return _draw_lattice(rng, seed)
    if name in ("parts_ring_family", "parts_ring_negative_family"):
        return _draw_ring(rng, seed, even=name == "parts_ring_family")
    if name == "parts_rings_family":
        return _draw_rings(rng, seed)
    pitch = float(rng.uniform(*_PITCH))
    n = int(rng.integers(_COUNT[0], (_COUNT[1] if name in PARTS_FAMILIES else _NEGATIVE_COUNT) + 1))
    B = float(rng.uniform(*_HALF_WIDTH))
    thickness = float(rng.uniform(*_THICKNESS)) * 2 * B
    kind = KINDS[int(rng.integers(len(KINDS)))]
    radius = min(float(rng.uniform(*_RADIUS)) * pitch, _RADIUS_CAP * thickness)
    height = float(rng.uniform(*(_POST_HEIGHT if kind == "post" else _ARCH_HEIGHT))) * B
    legs = float(rng.uniform(*_ARCH_LEGS)) * B
    gaps = np.full(n - 1, pitch)
    scale = np.ones(n)
    while name in PARTS_NEGATIVE_FAMILIES:
        if seed % 2 == 0:  # uneven gaps
            gaps = pitch * rng.uniform(0.5, 1.6, n - 1)
        else:  # sizes of their own
            scale = rng.uniform(0.6, 1.6, n)
        if not _has_row(np.r_[0.0, np.cumsum(gaps)], scale):
            break
    x = np.r_[0.0, np.cumsum(gaps)]
    x -= 0.5 * x[-1]
    margin = float(rng.uniform(*_MARGIN)) * pitch + radius
    half_length = 0.5 * float(np.ptp(x)) + margin
    parts = [{"kind": kind, "x": float(xi), "y": 0.0, "radius": radius * s, "height": height * s,
              "legs": min(legs * s, 0.85 * B), "row": 1} for xi, s in zip(x, scale)]
    for _ in range(int(rng.integers(0, 3)) if name in PARTS_FAMILIES else 0):
        for _try in range(50):  # a bigger post off the row, a pitch from every part
            s = float(rng.uniform(*_DISTRACTOR_SCALE))
            q = {"kind": "post", "x": float(rng.uniform(-half_length + margin, half_length - margin)),
                 "y": float(rng.choice([-1, 1]) * rng.uniform(0.45, 0.7) * B), "radius": radius * s,
                 "height": 0.6 * B * s, "legs": 0.0, "row": 0}
            if min(np.hypot(q["x"] - r["x"], q["y"] - r["y"]) for r in parts) >= pitch and (
                    kind == "post" or abs(abs(q["y"]) - legs) > 4 * radius * s):
                parts.append(q)
                break
    bend = float(rng.uniform(*_BEND_RADIUS)) * 2 * half_length if seed % 2 else np.inf
    return {"pitch": pitch, "pitches": [pitch], "n": n, "B": B, "thickness": thickness, "kind": kind,
            "radius": radius, "height": height, "half_length": half_length, "bend_radius": bend, "parts": parts}


def _draw_rows(rng, seed):
    """Two rows of alike posts at their own pitches (``"parts_rows_family"``, see the module notes)."""
    p1 = float(rng.uniform(*_PITCH))
    p2 = p1 * float(rng.uniform(*_ROWS_PITCH))
    n1 = int(rng.integers(_ROWS_COUNT[0], _ROWS_COUNT[1] + 1))
    n2 = max(_ROWS_COUNT[0], int(np.floor((n1 - 1) * p1 / p2)) + 1)
    B = float(rng.uniform(*_HALF_WIDTH)) * _ROWS_WIDEN
    thickness = float(rng.uniform(*_THICKNESS)) * 2 * B / _ROWS_WIDEN
    radius = min(float(rng.uniform(*_RADIUS)) * p1, _RADIUS_CAP * thickness)
    height = float(rng.uniform(*_POST_HEIGHT)) * B / _ROWS_WIDEN
    y = float(rng.uniform(*_ROWS_Y)) * B
    parts = []
    for r, (pitch, n, side) in enumerate(((p1, n1, 1.0), (p2, n2, -1.0)), 1):
        x = pitch * np.arange(n)
        x -= 0.5 * x[-1]
        parts += [{"kind": "post", "x": float(xi), "y": side * y, "radius": radius, "height": height, "legs": 0.0,
                   "row": r} for xi in x]
    margin = float(rng.uniform(*_MARGIN)) * p1 + radius
    half_length = max(abs(q["x"]) for q in parts) + margin
    bend = float(rng.uniform(*_BEND_RADIUS)) * 2 * half_length if seed % 2 else np.inf
    return {"pitch": p1, "pitches": [p1, p2], "n": n1 + n2, "B": B, "thickness": thickness, "kind": "post",
            "radius": radius, "height": height, "half_length": half_length, "bend_radius": bend, "parts": parts}


def _draw_lattice(rng, seed):
    """A rack: rows of alike posts on one lattice (``"parts_lattice_family"``, see the module notes)."""
    pitch = float(rng.uniform(*_PITCH))
    rows = int(rng.integers(_LATTICE_ROWS[0], _LATTICE_ROWS[1] + 1))
    n = int(rng.integers(_LATTICE_COUNT[0], _LATTICE_COUNT[1] + 1))
    across = float(rng.uniform(*_LATTICE_ACROSS)) * pitch
    shift = float(rng.uniform(*_LATTICE_SHIFT)) * pitch
    margin = float(rng.uniform(*_MARGIN)) * pitch
    B = max(float(rng.uniform(*_HALF_WIDTH)), 0.5 * (rows - 1) * across + margin)
    thickness = float(rng.uniform(*_THICKNESS)) * 2 * min(B, _HALF_WIDTH[1])
    radius = min(float(rng.uniform(*_RADIUS)) * min(pitch, across), _RADIUS_CAP * thickness)
    height = float(rng.uniform(*_POST_HEIGHT)) * min(B, _HALF_WIDTH[1])
    ij = np.array([(i, j) for j in range(rows) for i in range(n)], np.int64)
    G0 = np.array([[pitch, 0.0], [shift, across]])
    xy = ij @ G0
    xy -= 0.5 * (xy.min(axis=0) + xy.max(axis=0))
    parts = [{"kind": "post", "x": float(x), "y": float(y), "radius": radius, "height": height, "legs": 0.0,
              "row": 1} for x, y in xy]
    half_length = float(np.abs(xy[:, 0]).max()) + margin + radius
    bend = float(rng.uniform(*_BEND_RADIUS)) * 2 * half_length if seed % 2 else np.inf
    return {"pitch": pitch, "pitches": [pitch], "n": len(parts), "B": B, "thickness": thickness, "kind": "post",
            "radius": radius, "height": height, "half_length": half_length, "bend_radius": bend, "parts": parts,
            "lattice_generators": G0.tolist(), "lattice_ij": ij.tolist(), "n_rows": rows, "per_row": n}


def _draw_ring(rng, seed, even=True):
    """Alike posts in a ring about the top's centre (``"parts_ring_family"``; at uneven angles when not
    `even`: ``"parts_ring_negative_family"``, see the module notes)."""
    n = int(rng.integers(_RING_ORDER[0], _RING_ORDER[1] + 1))
    B = float(rng.uniform(*_HALF_WIDTH))
    R = float(rng.uniform(*_RING_RADIUS)) * B
    pitch = 2.0 * R * np.sin(np.pi / n)
    thickness = float(rng.uniform(*_THICKNESS)) * 2 * B
    radius = min(float(rng.uniform(*_RADIUS)) * pitch, _RADIUS_CAP * thickness)
    height = float(rng.uniform(*_POST_HEIGHT)) * B
    phase = float(rng.uniform(0.0, 2.0 * np.pi / n))
    angles = phase + 2.0 * np.pi * np.arange(n) / n
    while not even:
        gaps = rng.uniform(*_RING_GAPS, n)
        gaps *= 2.0 * np.pi / gaps.sum()
        angles = phase + np.r_[0.0, np.cumsum(gaps[:-1])]
        if np.abs(gaps * n / (2.0 * np.pi) - 1.0).max() >= _RING_UNEVEN and not _ring_has_row(angles, R):
            break
    parts = [{"kind": "post", "x": float(R * np.cos(a)), "y": float(R * np.sin(a)), "radius": radius,
              "height": height, "legs": 0.0, "row": 1} for a in angles]
    bend = float(rng.uniform(*_BEND_RADIUS)) * 2 * B if seed % 2 else np.inf
    return {"pitch": pitch, "pitches": [pitch], "n": n, "B": B, "thickness": thickness, "kind": "post",
            "radius": radius, "height": height, "half_length": B, "bend_radius": bend, "parts": parts,
            "ring_radius": R, "order": n}


def _draw_rings(rng, seed):
    """Two concentric rings of alike posts, of one order, about the top's centre (``"parts_rings_family"``)."""
    n = int(rng.integers(_RINGS_ORDER[0], _RINGS_ORDER[1] + 1))
    B = float(rng.uniform(*_HALF_WIDTH))
    R2 = float(rng.uniform(*_RINGS_OUTER)) * B
    R1 = R2 / float(rng.uniform(*_RINGS_RATIO))
    pitch = 2.0 * R1 * np.sin(np.pi / n)  # the inner ring's chord
    thickness = float(rng.uniform(*_THICKNESS)) * 2 * B
    radius = min(float(rng.uniform(*_RADIUS)) * pitch, _RADIUS_CAP * thickness)
    height = float(rng.uniform(*_POST_HEIGHT)) * B
    phase = float(rng.uniform(0.0, 2.0 * np.pi / n))
    stagger = 0.5 * float(rng.integers(0, 2))  # the outer ring in line with the inner, or half a step on
    parts, ij = [], []
    for j, (R, shift) in enumerate(((R1, 0.0), (R2, stagger))):
        for k in range(n):
            a = phase + 2.0 * np.pi * (k + shift) / n
            parts.append({"kind": "post", "x": float(R * np.cos(a)), "y": float(R * np.sin(a)), "radius": radius,
                          "height": height, "legs": 0.0, "row": 1})
            ij.append([k, j])
    bend = float(rng.uniform(*_BEND_RADIUS)) * 2 * B if seed % 2 else np.inf
    return {"pitch": pitch, "pitches": [pitch], "n": 2 * n, "B": B, "thickness": thickness, "kind": "post",
            "radius": radius, "height": height, "half_length": B, "bend_radius": bend, "parts": parts,
            "ring_radius": R1, "ring_radii": [R1, R2], "order": n, "stagger": stagger, "ring_ij": ij}


def _ring_has_row(angles, R):
    """Whether some 4 of the posts at `angles` on a circle of radius `R` stand evenly along a near-straight chain.

    The chain runs along the circle (any 4 posts, from any of them round): its 3 gaps (chords) within
    :data:`_NEGATIVE_EVEN` of their mean, and the chords across 2 and 3 gaps within
    :data:`_NEGATIVE_STRAIGHT` of a gap of the sums of the gaps they span.
    """
    from itertools import combinations

    P = R * np.c_[np.cos(angles), np.sin(angles)]
    for c in combinations(range(len(P)), 4):
        for start in range(4):
            Q = P[list(np.roll(c, -start))]
            g = np.linalg.norm(np.diff(Q, axis=0), axis=1)
            s = np.r_[0.0, np.cumsum(g)]
            D = np.linalg.norm(Q[:, None] - Q[None], axis=2)
            across = [abs(D[i, j] - (s[j] - s[i])) for i in range(4) for j in range(i + 2, 4)]
            if np.abs(g / g.mean() - 1).max() <= _NEGATIVE_EVEN and max(across) <= _NEGATIVE_STRAIGHT * g.mean():
                return True
    return False


def _has_row(x, scale, tolerance=_NEGATIVE_EVEN):
    """Whether some 4 of the parts at `x` with sizes `scale` are alike and evenly spaced, within `tolerance`.

    A negative draw has no such 4 (a row the detector would be right to report): its gaps and sizes
    are drawn again until it has none.
    """
    from itertools import combinations

    for c in combinations(range(len(x)), 4):
        g = np.diff(x[list(c)])
        s = scale[list(c)]
        if np.abs(g / g.mean() - 1).max() <= tolerance and s.max() / s.min() <= 1 + 2 * tolerance:
            return True
    return False


def _spacing(p, slab, n_vertices):
    """The vertex spacing that gives about `n_vertices` over the slab and the parts."""
    A, B, t = slab["half_length"], p["B"], p["thickness"]
    area = 8 * A * B + 4 * (A + B) * t
    for q in p["parts"]:
        area += 2 * np.pi * q["radius"] * (_path(q, 1.0)[1] + 0.5 * q["radius"])
    return float(np.sqrt(2.0 * area / (np.sqrt(3.0) * n_vertices)))


def _path(q, h):
    """Points along a part's centre line at about `h` apart (in its plane x = const), and its length."""
    r = q["radius"]
    if q["kind"] == "post":
        L = q["height"]
        s = np.linspace(0.0, L, max(2, int(np.ceil(L / h)) + 1))
        return np.c_[np.full(len(s), q["x"]), np.full(len(s), q["y"]), s], L
    a, H = q["legs"], q["height"]
    c = max(min(0.3 * H, 0.5 * a), 2.0 * r)  # corner radius
    leg, bar, arc = H - c, 2 * (a - c), 0.5 * np.pi * c
    L = 2 * leg + bar + 2 * arc
    s = np.linspace(0.0, L, max(8, int(np.ceil(L / h)) + 1))
    y, z = np.empty_like(s), np.empty_like(s)
    for k, v in enumerate(s):
        if v <= leg:
            y[k], z[k] = -a, v
        elif v <= leg + arc:
            t = (v - leg) / c
            y[k], z[k] = -a + c - c * np.cos(t), leg + c * np.sin(t)
        elif v <= leg + arc + bar:
            y[k], z[k] = -a + c + (v - leg - arc), H
        elif v <= leg + 2 * arc + bar:
            t = (v - leg - arc - bar) / c
            y[k], z[k] = a - c + c * np.sin(t), leg + c * np.cos(t)
        else:
            y[k], z[k] = a, L - v
    return np.c_[np.full(len(s), q["x"]), y + q["y"], z], L


def _part(q, h):
    """A part's tube about its centre line: vertices and outward triangles (a post capped on top)."""
    P, _ = _path(q, h)
    r = q["radius"]
    m = max(8, int(round(2 * np.pi * r / h)))
    T = np.gradient(P, axis=0)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    X = np.array([1.0, 0.0, 0.0])  # the path lies in the plane x = const
    N = np.cross(X, T)
    phi = 2 * np.pi * np.arange(m) / m
    rings = P[:, None, :] + r * (np.cos(phi)[None, :, None] * N[:, None, :] + np.sin(phi)[None, :, None] * X)
    V = rings.reshape(-1, 3)
    k = len(P)
    a = (np.arange(k - 1)[:, None] * m + np.arange(m)[None, :]).ravel()
    b = (np.arange(k - 1)[:, None] * m + (np.arange(m)[None, :] + 1) % m).ravel()
    F = np.r_[np.c_[a, b, a + m], np.c_[b, b + m, a + m]]
    if q["kind"] == "post":  # a flat cap on top
        centre = len(V)
        V = np.r_[V, P[-1:]]
        top = (k - 1) * m + np.arange(m)
        F = np.r_[F, np.c_[top, np.roll(top, -1), np.full(m, centre)]]
    normal = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    out = V[F].mean(axis=1) - P[np.clip(np.rint(np.arange(len(F)) % ((k - 1) * m) // m).astype(int), 0, k - 1)]
    if np.einsum("ij,ij->i", normal, out).sum() < 0:
        F = F[:, [0, 2, 1]]
    return V, F


def _bend(X, R):
    """Points bent about the y axis on a cylinder of radius `R` through the top face (z = 0), kept isometric."""
    X = np.asarray(X, float)
    if not np.isfinite(R):
        return X.copy()
    x, y, z = X[:, 0], X[:, 1], X[:, 2]
    return np.c_[(R + z) * np.sin(x / R), y, (R + z) * np.cos(x / R) - R]
