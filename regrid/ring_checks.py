"""The checks a ring of :mod:`regrid.rotational` passes, and the patches they compare.

A ring's elements are compared in their own frames (radial and tangential
axes, :func:`ring_patches`), so that equal elements turned with their angle
match. A ring whose elements matched is still not a rotational grid when:

- a blob ring's nodes lie off the peaks of the relief (:func:`centred_on_peaks`):
  they sit on the flanks of other elements;
- its elements do not stand out of the surface (:func:`prominent`);
- its element recurs around it, off the ring (:func:`alone_on_ring`): a texture;
- alternate elements are unlike (:func:`one_element`): two interleaved rings
  of mirror images, such as a circle crossing a square tile's edges;
- the centre holds an element like the ring's (:func:`lattice_node`): six
  neighbours of a hexagonal lattice's node.
"""

import numpy as np
from scipy.spatial import cKDTree

from .element_signal import normalized_blur
from .frieze_rows import MIN_SEEN
from .image_sampling import bilinear, local_maxima, nanmedian_first_axis
from .validation import masked_correlation

__all__ = ["MIN_ELEMENTS", "RING_FILL", "alone_on_ring", "centred_on_peaks", "frame_offsets", "lattice_node",
           "one_element", "prominent", "relief_map", "relief_peaks", "ring_consensus", "ring_patches", "ring_scores"]

#: Fewest validated elements of a ring (an order below 5 is "no grid").
MIN_ELEMENTS = 5

RING_FILL = 0.8  # least share of a ring's nodes on the surface that validate

_PATCH_SAMPLES = 6  # patch samples along a radius
_ALONE_SHARE = 0.875  # least share of the alike elements about a ring that lie on it
_PROMINENCE = 2.5  # relief at the elements over its median on the free surface (3.1-8.9 on the test images)
#: Of the arc spacing: the farthest a blob ring's element lies from a peak of the relief (its centre
#: stands out most). Calibrated on the rotational families' seeds 0-5 (20K): at most 0.12; and the
#: chance ring of 6 on a brick bond (``bond_family`` seed 18): 0.62, on the flanks of its bricks.
#: Held out: ``bond_family`` seeds 1000-1019 (seed 1003's rings: 0.51-0.57, and a node in a gap 0.96).
_PEAK_REACH = 0.3


def frame_offsets(rho, px):
    """(m, 2) patch sample offsets (radial, tangential) in uv on a disc of radius `rho`."""
    n = _PATCH_SAMPLES
    step = max(rho / n, 0.5 * px)
    o = np.arange(-int(rho / step), int(rho / step) + 1) * step
    ab = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).reshape(-1, 2)
    return ab[np.hypot(ab[:, 0], ab[:, 1]) <= rho + 1e-9]


def ring_patches(image, f, w, centre, R, theta, ab):
    """Patch values and masks (k, m) of elements at radius `R`, angles `theta` (k,), in their own frames."""
    R = np.broadcast_to(np.asarray(R, float), np.shape(theta))
    er = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    et = np.stack([-np.sin(theta), np.cos(theta)], axis=-1)
    p = centre + R[:, None] * er
    uv = p[:, None, :] + ab[None, :, 0, None] * er[:, None, :] + ab[None, :, 1, None] * et[:, None, :]
    v, m = bilinear([f, w], image.uv_to_pixel(uv))
    M = m >= 0.999
    return np.where(M, v, 0.0), M


def ring_scores(image, f, w, centre, R, theta, ab, T):
    P, M = ring_patches(image, f, w, centre, R, theta, ab)
    ok = np.isfinite(T)
    M = M & ok[None]
    return masked_correlation(P, M, np.nan_to_num(T)), M.sum(axis=1) / max(int(ok.sum()), 1)


def ring_consensus(image, f, w, centre, R, theta, ab):
    P, M = ring_patches(image, f, w, centre, R, theta, ab)
    return nanmedian_first_axis(np.where(M, P, np.nan))


def relief_map(f, w, s, px):
    """Blurred |descriptor - its local mean| (a disc of about one arc spacing `s`): the prominence and
    candidate-element map, blind to the bend's slow change of the descriptor."""
    mean, _ = normalized_blur(f, w, max(s / px, 1.0))
    v, _ = normalized_blur(np.abs(f - mean), w, max(0.15 * s / px, 0.75))
    return np.where(w > 0, v, 0.0)


def relief_peaks(v, free, s, px):
    """(k, 2) pixels of the local maxima of the relief `v` on the `free` pixels, 0.8 arc spacings `s` apart."""
    peak = local_maxima(np.where(free, v, 0.0), size=max(3, 2 * int(0.4 * s / px) + 1), cval=0.0)
    return np.argwhere(peak & free)


def alone_on_ring(image, f, w, v, free, centre, ring, others):
    """Whether the ring's element is found on the ring: of the alike candidates about it, a share of
    :data:`_ALONE_SHARE` on it.

    Candidates: the local maxima of the relief `v` within 1.2 arc spacings
    of the ring's elements but off its band (and off the other rings'
    bands), at least a quarter of the relief at its elements; alike when
    their patch, turned to their own angle, scores the ring's threshold
    and is half as tall as its elements' (not a faint echo). Random bumps that
    happen to circle a point have others around them.
    """
    n = len(ring.theta)
    s = 2.0 * np.pi * ring.R / n
    px = float(image.pixel_size)
    rc = relief_peaks(v, free, s, px)
    d = image.pixel_to_uv(rc.astype(float)) - centre
    r = np.hypot(d[:, 0], d[:, 1])
    el = centre + ring.radius[ring.validated, None] * np.c_[np.cos(ring.theta), np.sin(ring.theta)][ring.validated]
    off = (np.abs(r - ring.R) > ring.extent + 0.3 * s) & (cKDTree(el).query(d + centre)[0] <= 1.2 * s)
    for Ro, eo in others:
        off &= np.abs(r - Ro) > eo + 0.3 * s
    er = np.clip(np.rint(image.uv_to_pixel(el)).astype(int), 0, np.array(v.shape) - 1)
    off &= v[rc[:, 0], rc[:, 1]] >= 0.25 * float(np.median(v[er[:, 0], er[:, 1]]))
    if not off.any():
        return True
    theta = np.arctan2(d[off, 1], d[off, 0])
    score, seen = ring_scores(image, f, w, centre, r[off], theta, ring.ab, ring.template)
    P, M = ring_patches(image, f, w, centre, r[off], theta, ring.ab)
    relief = np.array([np.std(p[m]) if m.sum() >= 4 else 0.0 for p, m in zip(P, M)])
    alike = int(np.count_nonzero((score >= ring.threshold) & (seen >= 0.5) & (relief >= 0.5 * ring.relief)))
    n_ok = int(ring.validated.sum())
    return n_ok / (n_ok + alike) >= _ALONE_SHARE


def centred_on_peaks(image, v, free, centre, ring):
    """Whether `ring` still holds an element pattern once its blob nodes off the relief's peaks are dropped.

    A blob ring's element stands out most at its centre: a validated node
    farther than :data:`_PEAK_REACH` arc spacings from every local maximum
    of the relief `v` is dropped (in place); the ring is kept with
    :data:`MIN_ELEMENTS` nodes left and :data:`RING_FILL` of
    the ones it had. A ring of ribs (longer radially than half its arc
    spacing) is not localised along its ribs and is kept as it is.
    """
    n = len(ring.theta)
    s = 2.0 * np.pi * ring.R / n
    if ring.extent > 0.5 * s:
        return True
    rc = relief_peaks(v, free, s, float(image.pixel_size))
    if len(rc) == 0:
        return False
    idx = np.flatnonzero(ring.validated)
    el = centre + ring.radius[idx, None] * np.c_[np.cos(ring.theta[idx]), np.sin(ring.theta[idx])]
    near = cKDTree(image.pixel_to_uv(rc.astype(float))).query(el)[0] <= _PEAK_REACH * s
    before = len(idx)
    ring.validated = ring.validated.copy()
    ring.validated[idx[~near]] = False
    kept = int(near.sum())
    return kept >= MIN_ELEMENTS and kept >= RING_FILL * before


def prominent(image, v, centre, rings, free):
    """Whether the rings' elements stand out of the surface: the relief `v` at the elements (median) at
    least :data:`_PROMINENCE` times its median over the free surface."""
    uv = np.concatenate([centre + r.radius[r.validated, None] * np.c_[np.cos(r.theta), np.sin(r.theta)][r.validated]
                         for r in rings])
    rc = np.clip(np.rint(image.uv_to_pixel(uv)).astype(int), 0, np.array(v.shape) - 1)
    return float(np.median(v[rc[:, 0], rc[:, 1]])) >= _PROMINENCE * float(np.median(v[free]))


def one_element(image, f, w, centre, ring):
    """Whether every residue class of the ring's nodes (``k mod m``, m = 2 or 3 dividing the order) holds
    the same element: the consensus of each class correlates with the others' at the ring's threshold.

    A circle about the middle of a square tile crosses its four edges at
    eight nearly even angles, alternate crossings mirror images: seven of
    the eight match the consensus at 0.72 on the tile-set scan
    (``mosaic.obj``), while its two classes correlate at -0.10 (0.98-1.00 on
    the rotational families' seeds 0-5 at 20K). Held out: the families' test
    seeds 10-14 keep every ring (``tests/regrid/test_rotational.py``, slow).
    """
    k = np.flatnonzero(ring.validated)
    P, M = ring_patches(image, f, w, centre, ring.radius[k], ring.theta[k], ring.ab)
    n = len(ring.theta)
    for m in (2, 3):
        if n % m or n // m < 2:
            continue
        T = [nanmedian_first_axis(np.where(M[k % m == q], P[k % m == q], np.nan)) for q in range(m)
             if np.any(k % m == q)]
        for a in range(len(T)):
            for b in range(a + 1, len(T)):
                ok = np.isfinite(T[a]) & np.isfinite(T[b])
                if masked_correlation(T[a][None], ok[None], np.nan_to_num(T[b]))[0] < ring.threshold:
                    return False
    return True


def lattice_node(image, f, w, centre, ring):
    """Whether the centre holds an element like the ring's (in any of the ring's frames): a lattice node."""
    n = len(ring.theta)
    score, seen = ring_scores(image, f, w, centre, np.zeros(n), ring.theta, ring.ab, ring.template)
    P, M = ring_patches(image, f, w, centre, 0.0, ring.theta[:1], ring.ab)
    relief = float(np.std(P[0][M[0]])) if M[0].sum() >= 4 else 0.0
    # as tall an element as the ring's, not a faint echo of their skirts
    return bool(np.any((score >= ring.threshold) & (seen >= MIN_SEEN)) and relief >= 0.5 * ring.relief)
