"""Rotational grids: equal elements at equal geodesic angles on circles about a centre.

A rotational grid is ``n`` elements (the order, 5-64) at angles ``theta_j +
2 pi k / n`` on one or more concentric geodesic circles (rings) of radius
``R_j`` about a centre: a rosette, the ribs of a shell, gear teeth, a bolt
circle. The flattening keeps geodesic polar coordinates about the centre
(nearly: it is a distance-preserving map), so the elements lie on circles
of the descriptor image. :func:`find_rotational` searches the pixels no
lattice owns:

1. centres: :func:`regrid.rotational_centre.find_centres` (the best order
   of the polar resampling's angular harmonics, coarse to fine);
2. rings: about the best centre, the radii where the comb of the order's
   harmonics holds at least :data:`_RING_SHARE` of its largest energy, in
   runs (a ring of blobs is a short run, a ring of ribs a long one); its
   radius is the middle of the run (of a blob ring: the peak of the angular
   contrast along the radius), its elements' angles the peak of the ring's
   profile folded over one step;
3. per ring, the patches (discs of 0.45 arc spacing, sampled in each
   element's own frame: radial and tangential axes) and their consensus
   (per-sample median), each node moved to its best match of the consensus
   nearby, and the null test of friezes (:mod:`regrid.frieze`): a node is
   an element when its patch, at least 80 % on the free surface,
   correlates with the consensus more than 0.4, more than 0.6 of the
   ring's median, and more than the 95th percentile of the same
   correlation half a step away in angle (between elements) and beyond
   the ring's radial extent (off the ring);
4. a ring needs :data:`ROTATIONAL_MIN_ELEMENTS` validated elements, at least
   :data:`~regrid.ring_checks.RING_FILL` of its nodes on the surface; its elements' median
   score exceeds the median null score by :data:`~regrid.frieze_rows.CONTRAST`, they stand out
   of the surface (:mod:`regrid.ring_checks`), and the centre holds no element
   like them (six equal neighbours about an equal element are a hexagonal
   lattice's node, not a rosette);
5. the centre is refitted to the validated elements (least squares over
   the rings), and the rings of one order about it are one grid: ``ij =
   [k, ring]``, labels on the annular sectors ``|dtheta| <= pi / n`` about
   the nodes.

:func:`with_rotational` runs the search on the pixels the lattices found
leave (none when a lattice covers the surface; on surfaces with one global
flattening, not on charts): a ring never reuses a lattice's cells, and
friezes lying on a ring found (its arcs) give way to it.
"""

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from .arbitration import owned_pixels
from .frieze_rows import CONTRAST, MIN_SCORE, MIN_SEEN, TYPICAL
from .image_sampling import bilinear
from .result import Grid, ValidatedElements
from .ring_checks import (MIN_ELEMENTS, RING_FILL, alone_on_ring, centred_on_peaks, frame_offsets, lattice_node,
                          one_element, prominent, relief_map, ring_consensus, ring_patches, ring_scores)
from .rotational_centre import ORDERS, PolarSampler, find_centres, ring_spectra, search_inputs
from .validation import null_threshold

__all__ = ["ROTATIONAL_MIN_ELEMENTS", "RotationalSearch", "find_rotational", "with_rotational"]

#: Fewest validated elements of a ring (an order below 5 is "no grid").
ROTATIONAL_MIN_ELEMENTS = MIN_ELEMENTS

_RING_SHARE = 0.3  # a ring's radii: comb energy at least this share of the largest
_WEAK_RING = 0.15  # a run whose peak is below this share of the largest is no ring
_FOLD = 16  # profile samples per angular step
_PATCH = 0.45  # patch radius, of the arc spacing
_SNAP = 0.2  # of the arc spacing (and of the step in angle): the reach of a node's snap
_RING_RMS = 0.07  # of the arc spacing: RMS offset of the elements from an even ring
_MAX_CANDIDATES = 4


@dataclass(frozen=True)
class RotationalSearch:
    """Output of :func:`find_rotational`.

    grids : tuple of (Grid, ValidatedElements), one per rotational grid
        (``Grid.kind == "rotational"``, ``ij`` ``[k, ring]``).
    reason : str, why none was reported ("" when one was).
    """

    grids: tuple
    reason: str


def _ring_bands(sampler, c_half, reach, order):
    """Rings about `c_half` (half-resolution pixels): (radius, half extent, weight) of each run, in those pixels."""
    radii = np.arange(2.0, max(reach, 3.0), 0.5)
    vals, cover = sampler.rings(c_half[None], radii)
    P = ring_spectra(vals, cover, radii)[0]
    # the comb's energy per ring, times r^2: a rib of constant width fills a share ~1 / r of its
    # step, so its harmonics' energy falls off as 1 / r^2 along it
    a = P[:, order::order].sum(axis=1) * radii ** 2
    if not np.any(a > 0):
        return []
    on = a >= _RING_SHARE * a.max()
    out, r = [], 0
    while r < len(radii):
        if not on[r]:
            r += 1
            continue
        s = r
        while r + 1 < len(radii) and (on[r + 1] or (r + 2 < len(radii) and on[r + 2])):
            r += 1
        run = slice(s, r + 1)
        if a[run].max() >= max(_WEAK_RING, _RING_SHARE) * a.max():
            R = 0.5 * float(radii[r] + radii[s])
            half = 0.5 * float(radii[r] - radii[s])
            if 2.0 * half <= 2.0 * np.pi * R / order:  # a ring of blobs: its peak (a rib's: its middle)
                m = s + int(np.argmax(a[run]))
                R = float(radii[m])
                if 0 < m < len(radii) - 1 and (den := a[m - 1] - 2 * a[m] + a[m + 1]) < 0:
                    R += 0.5 * float(np.clip((a[m - 1] - a[m + 1]) / den, -1.0, 1.0)) * 0.5
            out.append((R, half + 0.5, float(a[run].sum())))
        r += 1
    return out


def _ring_phase(sampler, c_half, R, extent, order):
    """Angle (radians, uv) of element 0 of a ring: the peak of its profile folded over one step."""
    radii = np.linspace(max(R - 0.5 * extent, 1.0), R + 0.5 * extent, 5)
    M = order * _FOLD
    vals, _ = sampler.rings(c_half[None], radii, M)
    g = vals[0].mean(axis=0).reshape(order, _FOLD).mean(axis=0)
    d = np.abs(g - np.median(g))
    m = int(np.argmax(d))
    y0, y1, y2 = d[m - 1], d[m], d[(m + 1) % _FOLD]
    den = y0 - 2 * y1 + y2
    sub = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    return 2.0 * np.pi * (m + float(np.clip(sub, -0.5, 0.5))) / M


def _ring_radius(image, f, centre, R, extent, theta0, order):
    """The radius (uv) of a ring of blobs: the peak of the radial profile through its elements.

    The comb's energy grows outwards across a blob (it looks narrower in
    angle there): its peak lies beyond the blobs' centres.
    """
    px = float(image.pixel_size)
    r = np.arange(max(R - extent - 2 * px, px), R + extent + 2 * px, 0.25 * px)
    theta = theta0 + 2.0 * np.pi * np.arange(order) / order
    theta = np.r_[theta, theta + np.pi / order]  # the elements, and between them
    uv = centre + r[:, None, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)[None]
    (p,) = bilinear([f], image.uv_to_pixel(uv))
    prof = np.abs(p[:, :order].mean(axis=1) - p[:, order:].mean(axis=1))  # the angular contrast at each radius
    m = int(np.argmax(prof))
    if 0 < m < len(r) - 1 and (den := prof[m - 1] - 2 * prof[m] + prof[m + 1]) < 0:
        return float(r[m] + 0.5 * np.clip((prof[m - 1] - prof[m + 1]) / den, -1.0, 1.0) * 0.25 * px)
    return float(r[m])


def _snap(image, f, w, centre, R, theta, ab, T, s, radial):
    """Radii and angles of the nodes moved to their best match of `T` within :data:`_SNAP` arc spacings."""
    o = np.linspace(-_SNAP, _SNAP, 5)
    dr = o * s if radial else np.zeros(1)
    dt = o * s / float(np.median(R))
    grid = np.stack(np.meshgrid(dr, dt, indexing="ij"), axis=-1).reshape(-1, 2)
    k = len(theta)
    Rs = (R[:, None] + grid[None, :, 0]).ravel()
    ts = (theta[:, None] + grid[None, :, 1]).ravel()
    C = ring_scores(image, f, w, centre, Rs, ts, ab, T)[0].reshape(k, len(dr), len(dt))
    best = np.array([np.unravel_index(np.argmax(c), c.shape) for c in C])
    sub = np.zeros((k, 2))
    for a, (i, j) in enumerate(best):  # parabolic sub-step along each axis
        for axis, x, line in ((0, i, C[a, :, j]), (1, j, C[a, i, :])):
            if 0 < x < len(line) - 1 and (den := line[x - 1] - 2 * line[x] + line[x + 1]) < 0:
                sub[a, axis] = float(np.clip(0.5 * (line[x - 1] - line[x + 1]) / den, -0.5, 0.5))
    step_r = dr[1] - dr[0] if len(dr) > 1 else 0.0
    return R + dr[best[:, 0]] + sub[:, 0] * step_r, theta + dt[best[:, 1]] + sub[:, 1] * (dt[1] - dt[0])


@dataclass
class _Ring:
    """One ring's nodes and verdicts (uv units)."""

    R: float
    extent: float
    theta0: float
    radius: np.ndarray = None
    theta: np.ndarray = None
    score: np.ndarray = None
    validated: np.ndarray = None
    threshold: float = 0.0
    contrast: float = 0.0
    template: np.ndarray = None
    ab: np.ndarray = None
    found: int = 0
    relief: float = 0.0
    failed: str = ""  # why the ring's elements were not kept, in words


def _validate_ring(image, f, w, centre, ring, order, others):
    """Nodes of `ring` snapped, scored against their nulls and validated (in place); `others`: (R, extent) of
    the other rings about the centre (no radial null within them)."""
    px = float(image.pixel_size)
    s = 2.0 * np.pi * ring.R / order
    ab = frame_offsets(_PATCH * s, px)
    theta = ring.theta0 + 2.0 * np.pi * np.arange(order) / order
    R = np.full(order, ring.R)
    radial = ring.extent <= 0.5 * s  # a rib is not localised along its length
    for _ in range(2):
        T = ring_consensus(image, f, w, centre, R, theta, ab)
        R, theta = _snap(image, f, w, centre, R, theta, ab, T, s, radial)
    T = ring_consensus(image, f, w, centre, R, theta, ab)
    score, seen = ring_scores(image, f, w, centre, R, theta, ab, T)
    between, b_seen = ring_scores(image, f, w, centre, R, theta + np.pi / order, ab, T)
    nulls, n_seen = [between], [b_seen]
    for sign in (1.0, -1.0):
        Rn = ring.R + sign * (ring.extent + 0.5 * s)
        if Rn > 0.5 * s and not any(abs(Rn - Ro) <= eo + 0.5 * s for Ro, eo in others):
            x, y = ring_scores(image, f, w, centre, np.full(order, Rn), theta, ab, T)
            nulls.append(x)
            n_seen.append(y)
    null, null_seen = np.concatenate(nulls), np.concatenate(n_seen)
    ok = null_seen >= 0.5
    thr = null_threshold(null[ok], MIN_SCORE)
    on = seen >= MIN_SEEN
    if np.any(on & (score >= thr)):  # as alike as a typical element, not merely more than noise
        thr = max(thr, TYPICAL * float(np.median(score[on & (score >= thr)])))
    validated = on & (score >= thr)
    null_median = max(float(np.median(null[ok])) if ok.any() else 0.0,
                      float(np.median(between[b_seen >= 0.5])) if np.any(b_seen >= 0.5) else 0.0)
    ring.radius, ring.theta, ring.score, ring.validated = R, theta, score, validated
    ring.threshold, ring.template, ring.ab = thr, T, ab
    ring.contrast = float(np.median(score[validated])) - null_median if validated.any() else 0.0
    ring.found = int(validated.sum())
    P, M = ring_patches(image, f, w, centre, R[validated], theta[validated], ab)
    ring.relief = float(np.median([np.std(p[m]) for p, m in zip(P, M)])) if validated.any() else 0.0
    failed = [why for bad, why in (
        (validated.sum() < RING_FILL * max(int(on.sum()), 1), f"only {ring.found} of its {int(on.sum())} places "
                                                               "on the surface hold one"),
        (ring.contrast < CONTRAST, "they barely stand out of the surface between them"),
        (_ring_rms(R, theta, validated, order) > _RING_RMS * s, "they lie at uneven angles")) if bad]
    if failed:
        ring.validated = np.zeros_like(validated)
        ring.failed = failed[0]
    return ring


def _ring_rms(R, theta, validated, order):
    """RMS distance (uv) of the validated nodes from the nearest even ring (one radius, angles ``theta_0 +
    2 pi k / n``): elements at merely roughly even angles are not a rotational grid."""
    if validated.sum() < 2:
        return 0.0
    k = np.arange(len(theta))[validated]
    rest = theta[validated] - 2.0 * np.pi * k / order
    dt = np.angle(np.exp(1j * (rest - np.angle(np.mean(np.exp(1j * rest))))))
    Rv = R[validated]
    return float(np.sqrt(np.mean((Rv - Rv.mean()) ** 2 + (Rv * dt) ** 2)))


def _refit_centre(centre, rings):
    """The centre and ring radii fitted (least squares) to the validated elements of `rings`."""
    pts = [centre + r.radius[r.validated, None] * np.c_[np.cos(r.theta), np.sin(r.theta)][r.validated] for r in rings]
    which = np.concatenate([np.full(len(p), j) for j, p in enumerate(pts)])
    P = np.concatenate(pts)
    c = np.asarray(centre, float).copy()
    radii = np.array([np.mean(np.linalg.norm(p - c, axis=1)) for p in pts])
    for _ in range(5):
        d = P - c
        L = np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        J = np.zeros((len(P), 2 + len(rings)))
        J[:, :2] = -d / L[:, None]
        J[np.arange(len(P)), 2 + which] = -1.0
        step, *_ = np.linalg.lstsq(J, -(L - radii[which]), rcond=None)
        c, radii = c + step[:2], radii + step[2:]
    return c, radii, P, which


def _as_grid(image, free, centre, rings, order, centre_score):
    """(Grid, ValidatedElements) of the validated rings about `centre` (uv); labels on annular sectors."""
    rings = sorted(rings, key=lambda r: r.R)
    c, radii, P, which = _refit_centre(centre, rings)
    ij, uv, score, ok = [], [], [], []
    for j, r in enumerate(rings):
        mine = centre + r.radius[:, None] * np.c_[np.cos(r.theta), np.sin(r.theta)]
        theta = np.arctan2(mine[:, 1] - c[1], mine[:, 0] - c[0])
        ideal = c + radii[j] * np.c_[np.cos(theta), np.sin(theta)]
        uv.append(np.where(r.validated[:, None], mine, ideal))
        ij.append(np.c_[np.arange(order), np.full(order, j)])
        score.append(r.score)
        ok.append(r.validated)
    ij, uv = np.concatenate(ij).astype(np.int64), np.concatenate(uv)
    score, ok = np.clip(np.concatenate(score), 0.0, 1.0), np.concatenate(ok)
    node_label = np.zeros(len(ij), np.int32)
    node_label[ok] = np.arange(1, int(ok.sum()) + 1, dtype=np.int32)
    label = _sector_labels(image, free, c, radii, rings, uv, ij, node_label, order)
    edges = np.array([(a, a + 1 if ij[a, 0] < order - 1 else a - order + 1) for a in range(len(ij))], np.int64)
    thr = float(min(r.threshold for r in rings))
    grid = Grid(generators=(uv[1] - uv[0])[None, :], origin=uv[0], ij=ij, uv=uv, score=score, edges=edges,
                confidence=float(np.clip(np.median(score[ok]), 0.0, 1.0)),
                info={"score_threshold": thr, "centre_score": float(centre_score),
                      "extent": [float(r.extent) for r in rings]},
                kind="rotational", centre=np.asarray(c, float), order=int(order), radii=np.asarray(radii, float))
    elements = ValidatedElements(label_image=label, validated=ok, node_label=node_label, score=score,
                                 template=np.zeros((1, 1)), info={"score_threshold": thr, "n_nodes": int(len(ij))},
                                 score_threshold=thr)
    return grid, elements


def _sector_labels(image, free, c, radii, rings, uv, ij, node_label, order):
    """Label image: each validated node's annular sector (``|dtheta| <= pi / n``, ``|r - R| <= w``)."""
    H, W = free.shape
    rr, cc = np.mgrid[0:H, 0:W]
    d = image.pixel_to_uv(np.c_[rr.ravel(), cc.ravel()].astype(float)) - c
    r = np.hypot(d[:, 0], d[:, 1])
    t = np.arctan2(d[:, 1], d[:, 0])
    label = np.zeros(H * W, np.int32)
    for j, ring in enumerate(rings):
        w = max(0.5 * 2.0 * np.pi * radii[j] / order, ring.extent)
        if len(radii) > 1:
            w = min(w, 0.5 * float(np.min(np.abs(np.delete(radii, j) - radii[j]))))
        rows = np.flatnonzero(ij[:, 1] == j)
        node_t = np.arctan2(uv[rows, 1] - c[1], uv[rows, 0] - c[0])
        band = (np.abs(r - radii[j]) <= w) & free.ravel()
        diff = np.angle(np.exp(1j * (t[band, None] - node_t[None, :])))
        k = np.argmin(np.abs(diff), axis=1)
        inside = np.abs(diff[np.arange(len(k)), k]) <= np.pi / order
        idx = np.flatnonzero(band)[inside]
        label[idx] = node_label[rows[k[inside]]]
    return label.reshape(H, W)


def _try_centre(image, f, w, free, sampler, dist, cand):
    """The rotational grid about one candidate centre, or None; and the most elements a ring validated."""
    half = float(2.0 * image.pixel_size)  # uv per pixel of the centre search
    c_half = (np.asarray(cand.rc, float) - 0.5) / 2.0
    at = tuple(np.clip(np.rint(c_half).astype(int), 0, np.array(dist.shape) - 1))
    bands = _ring_bands(sampler, c_half, float(dist[at]), cand.order)
    centre = image.pixel_to_uv(np.asarray(cand.rc, float)[None])[0]
    rings = []
    for R, extent, _ in bands:
        theta0 = _ring_phase(sampler, c_half, R, extent, cand.order)
        R, extent = R * half, extent * half
        if 2.0 * extent <= 2.0 * np.pi * R / cand.order:
            R = _ring_radius(image, f, centre, R, extent, theta0, cand.order)
        rings.append(_Ring(R=R, extent=extent, theta0=theta0))
    most = 0
    for ring in rings:
        others = [(o.R, o.extent) for o in rings if o is not ring]
        _validate_ring(image, f, w, centre, ring, cand.order, others)
        most = max(most, ring.found)
    good = [r for r in rings if r.validated.sum() >= ROTATIONAL_MIN_ELEMENTS]
    if not good:
        best = max(rings, key=lambda r: r.found, default=None)
        if best is not None and best.failed and best.found >= ROTATIONAL_MIN_ELEMENTS:
            return None, most, f"the best ring about a centre holds {best.found} alike elements, but {best.failed}"
        return None, most, ""
    v = relief_map(f, w, min(2.0 * np.pi * r.R / cand.order for r in good), float(image.pixel_size))
    good = [r for r in good if centred_on_peaks(image, v, free, centre, r)]
    if not good:
        return None, most, "the ring's elements are not centred on the relief (the flanks of other elements)"
    if not prominent(image, v, centre, good, free):
        return None, most, "the elements of the best ring do not stand out of the surface"
    good = [r for r in good if alone_on_ring(image, f, w, v, free, centre, r, [(o.R, o.extent) for o in good if o is not r])]
    if not good:
        return None, most, "the ring's element recurs around it (a texture, not a ring)"
    if not all(one_element(image, f, w, centre, r) for r in good):
        return None, most, "alternate elements of the ring are unlike (two interleaved rings of mirror images)"
    if any(lattice_node(image, f, w, centre, r) for r in good):
        return None, most, "the centre holds an element like its ring's (a lattice node's neighbours)"
    return _as_grid(image, free, centre, good, cand.order, cand.score), most, ""


def _same_pattern(a, b):
    """Whether two rotational grids share their order and centre (within half the shorter arc spacing)."""
    s = min(2.0 * np.pi * float(np.min(g.radii)) / g.order for g in (a, b))
    return a.order == b.order and float(np.linalg.norm(a.centre - b.centre)) <= 0.5 * s


def find_rotational(image_2x, *, exclude=None, max_grids=1):
    """Rotational grids (rings of equal elements at equal angles about a centre); see the module notes.

    Parameters
    ----------
    image_2x : DescriptorImage
        The descriptor image the elements are validated and labelled on.
    exclude : (H, W) bool ndarray, default=None
        Pixels already owned by a grid: no element there.
    max_grids : int, default=1
        Most rotational grids (each found leaves its sectors out of the next search).

    Returns
    -------
    RotationalSearch
    """
    domain = np.asarray(image_2x.domain, bool)
    free = domain if exclude is None else domain & ~np.asarray(exclude, bool)
    grids, most, why = [], 0, ""
    while len(grids) < max_grids:
        f2, w2, dist = search_inputs(image_2x, free)
        sampler = PolarSampler(f2, w2, float(dist.max()) if dist.size else 0.0)
        w = (np.asarray(image_2x.covered, bool) & free).astype(float)
        f = np.where(w > 0, np.asarray(image_2x.values, float), 0.0)
        found = None
        for cand in find_centres(image_2x, free)[:_MAX_CANDIDATES]:
            # the order, or a divisor of it: elements of two or three lobes put most energy on a multiple
            for order in [cand.order] + [cand.order // k for k in (2, 3, 4)
                                         if cand.order % k == 0 and cand.order // k >= ORDERS[0]]:
                found, n, reason = _try_centre(image_2x, f, w, free, sampler, dist, replace(cand, order=order))
                most, why = max(most, n), why or reason
                if found is not None:
                    break
            if found is not None:
                break
        if found is None or any(_same_pattern(found[0], g) for g, _ in grids):
            break  # (the rest of an earlier pattern's elements: its ribs' ends)
        grids.append(found)
        free = free & ~(found[1].label_image > 0)
    if grids:
        return RotationalSearch(tuple(grids), "")
    if why:
        reason = why
    elif most >= 2:
        reason = f"the best ring about a centre holds {most} elements (a rotational grid needs {ROTATIONAL_MIN_ELEMENTS})"
    else:
        reason = "no ring of repeated elements about a centre"
    return RotationalSearch((), reason)


def with_rotational(found, image_2x, first, kinds, reason, max_grids):
    """`found` with the rotational grids found on the pixels its lattices leave; and the reason.

    Searched only when ``"rotational"`` is in `kinds`, fewer than `max_grids`
    grids were found and no lattice covers the surface (``full_support``),
    on the pixels no lattice owns. A frieze with half its elements or more
    on a ring's elements is an arc of the ring: it is dropped; the cells of
    the friezes kept are no ring's (the search runs again without them
    where a ring took some).
    """
    if "rotational" not in kinds.split(",") or len(found) >= max_grids:
        return found, reason
    _, generators = first
    lattices = [f for f in found if f[0].kind == "lattice"]
    if lattices and generators is not None and generators.full_support:
        return found, reason
    owned = [owned_pixels(image_2x, g, e) for g, e, _ in lattices]
    exclude = np.any(owned, axis=0) if owned else np.zeros(image_2x.values.shape, bool)
    search = find_rotational(image_2x, exclude=exclude, max_grids=max_grids - len(found))
    if not search.grids:
        return found, (f"{reason}; {search.reason}" if reason else search.reason) if not found else reason
    kept = _friezes_off_rings(found, search.grids)
    friezes = [e.label_image > 0 for g, e, _ in kept if g.kind == "frieze"]
    rings = np.any([e.label_image > 0 for _, e in search.grids], axis=0)
    if friezes and np.any(rings & np.any(friezes, axis=0)):  # a ring never takes a frieze's cells
        search = find_rotational(image_2x, exclude=exclude | np.any(friezes, axis=0),
                                 max_grids=max_grids - len(found))
        kept = _friezes_off_rings(found, search.grids) if search.grids else found
    out = kept + [(g, e, None) for g, e in search.grids]
    return out[:max_grids], reason if not out else ""


def _friezes_off_rings(found, grids):
    """`found` without its friezes that have half their elements or more on the elements of `grids`."""
    nodes = np.concatenate([g.uv[e.validated] for g, e in grids])
    chord = min(float(np.linalg.norm(g.generators[0])) for g, _ in grids)
    kept = []
    for f in found:
        if f[0].kind == "frieze":
            mine = f[0].uv[f[1].validated]
            if len(mine) and np.mean(cKDTree(nodes).query(mine)[0] <= 0.35 * chord) >= 0.5:
                continue
        kept.append(f)
    return kept
