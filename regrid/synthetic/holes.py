"""holes_family: a stamped sheet cut by holes, some crossing its outline, that remove a target share of it.

The layout (:func:`_hole_layout`) places the crossing holes, then the
interior ones where a clearance map fits them, scales them to the target
area and checks gaps, crossings and the soundness of the remaining sheet.
"""

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .cuts import StarCuts, inside_star, star_polygon, star_radius
from .family_draws import LAYOUT_CELL, draw_lattice, lattice_layer, lattice_record, nodes_inside_sheet, sheet_raster


_HOLE_FRACTION = (0.30, 0.45)
_N_HOLES = (6, 12)
_MIN_TOUCHING = 3
_HOLE_VERTICES = 1024  # outline polygon vertices per hole (~0.1 mm segments)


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
        r = star_radius(theta, r0_nominal, terms)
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
        if inside_star(hole["centre"][None], o["centre"], o["poly"])[0] or \
                inside_star(o["centre"][None], hole["centre"], hole["poly"])[0]:
            return False
    return True


def _make_hole(centre, r0, terms):
    centre = np.asarray(centre, dtype=float)
    poly = star_polygon(centre, r0, terms, _HOLE_VERTICES)
    d = np.linalg.norm(poly - centre, axis=1)
    return {"centre": centre, "r0": float(r0), "terms": terms, "poly": poly, "rmax": float(d.max()),
            "rmin": float(d.min())}


def _removed(holes, P):
    out = np.zeros(len(P), bool)
    for h in holes:
        d = P - h["centre"]
        cand = np.flatnonzero(np.einsum("ij,ij->i", d, d) <= h["rmax"] ** 2)
        out[cand] |= inside_star(P[cand], h["centre"], h["poly"])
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
    grid = sheet_raster(size)
    P = grid.reshape(-1, 2)
    coarse_cell = 1.0
    coarse = sheet_raster(size, coarse_cell)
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
    return bool(_sheet_is_sound(material, LAYOUT_CELL, 0.5 * gap))


def holes_family(params, rng, rl):
    W, H = params["size"]
    lat = draw_lattice(rng, (W, H), shapes=("bump", "dimple"), signed=False)
    target = float(rng.uniform(_HOLE_FRACTION[0] + 0.005, _HOLE_FRACTION[1] - 0.005))  # measured: within 0.004
    n_holes = int(rng.integers(_N_HOLES[0], _N_HOLES[1] + 1))
    n_touch = int(rng.integers(_MIN_TOUCHING, n_holes // 2 + 2))
    gap = max(0.5 * lat["spacing"], 4.0)
    holes, frac, attempts = _hole_layout((W, H), target, n_holes, n_touch, gap, rl)
    # the cut is rebuilt from the recorded numbers, so params reproduce it exactly
    records = [{"centre": h["centre"].tolist(), "r0": h["r0"], "terms": h["terms"], "profile": h["kind"],
                "touches_outline": bool(h["touches_outline"])} for h in holes]
    polys = [star_polygon(r["centre"], r["r0"], r["terms"], _HOLE_VERTICES) for r in records]
    cut = StarCuts([r["centre"] for r in records], polys)
    centres, _ = nodes_inside_sheet(lat, (W, H))
    params.update(
        lattices=[lattice_record(lat, len(centres))], removed_fraction_target=target, removed_fraction=frac,
        n_holes_drawn=n_holes, n_holes=len(holes), n_touching=int(sum(r["touches_outline"] for r in records)),
        gap=gap, outline_vertices=_HOLE_VERTICES, layout_attempts=attempts, holes=records,
    )
    return [lattice_layer(lat, centres)], [cut]
