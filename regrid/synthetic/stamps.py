"""Stamps: unit-elevation element profiles, random element positions, disc quadrature."""

import numpy as np

STAMPS = ("bump", "dimple", "asymmetric", "square", "hole", "window", "none")
HOLE_STAMPS = ("hole", "window")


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
WINDOW_HALF = (0.6, 0.8)  # window half sizes (fraction of the stamp radius): corners at the radius


def stamp_height(stamp, d, r, angle):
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


def poisson_disc(lo, hi, spacing, rng):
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


def disc_samples(n=61):
    """Sunflower samples of the unit disc (quadrature for element area fractions)."""
    k = np.arange(n) + 0.5
    r = np.sqrt(k / n)
    t = k * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


def relief_sign(stamp, polarity=1.0):
    """+1 for a raised element, -1 for a sunk one (dimples; holes and windows count as sunk)."""
    if stamp in HOLE_STAMPS:
        return -1
    return int(-np.sign(polarity)) if stamp == "dimple" else int(np.sign(polarity))
