"""Descriptor images of elements on a known lattice, built from numpy.

Shared by the phase, refinement and validation tests: bumps (with a negative
ring), dimples, or holes with a rim, centred on a lattice with known phase;
pixel ``(row, col)`` has its centre at uv ``pixel_size * (col, row)``.
"""

import numpy as np
from scipy.spatial import cKDTree

from regrid.result import DescriptorImage, GridGenerators


def lattice_nodes(G, origin, extent, warp=0.0, warp_period=None):
    """ij and true uv of lattice nodes covering [0, extent]^2 (plus margin)."""
    G = np.asarray(G, float)
    corners = np.array([[0, 0], [extent[0], 0], [0, extent[1]], [extent[0], extent[1]]]) - origin
    coef = np.linalg.solve(G.T, corners.T).T
    lo = np.floor(coef.min(0)).astype(int) - 2
    hi = np.ceil(coef.max(0)).astype(int) + 2
    i, j = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
    ij = np.stack([i.ravel(), j.ravel()], 1)
    uv = origin + ij @ G
    if warp:
        L = warp_period
        uv = uv + warp * np.stack([np.sin(2 * np.pi * uv[:, 1] / L), np.sin(2 * np.pi * uv[:, 0] / L)], 1)
    return ij, uv


def make_image(G, origin, *, size=(128, 128), pixel_size=1.0, kind="bump", radius=0.15,
               warp=0.0, warp_period=None, noise=0.0, domain=None, pattern=None, seed=0, nodes=None):
    """DescriptorImage of elements on a lattice; uv extent = size * pixel_size."""
    rng = np.random.default_rng(seed)
    H, W = size
    px = pixel_size
    extent = (W * px, H * px)
    spacing = np.linalg.norm(G, axis=1).min()
    if nodes is None:
        _, uv = lattice_nodes(G, np.asarray(origin, float), extent, warp, warp_period)
    else:
        uv = np.asarray(nodes, float)
    rr, cc = np.mgrid[0:H, 0:W]
    puv = np.stack([cc.ravel() * px, rr.ravel() * px], 1)
    if pattern is not None:
        uv = uv[pattern(uv)]
    s = radius * spacing
    values = np.zeros((H, W))
    w = int(np.ceil(8 * s / px))  # the ring (sigma 2s) is negligible beyond 4 sigma
    for x, y in uv:  # one small window per element
        c0, r0 = int(round(x / px)), int(round(y / px))
        r_lo, r_hi, c_lo, c_hi = max(r0 - w, 0), min(r0 + w + 1, H), max(c0 - w, 0), min(c0 + w + 1, W)
        if r_lo >= r_hi or c_lo >= c_hi:
            continue
        D2 = (cc[r_lo:r_hi, c_lo:c_hi] * px - x) ** 2 + (rr[r_lo:r_hi, c_lo:c_hi] * px - y) ** 2
        values[r_lo:r_hi, c_lo:c_hi] += np.exp(-D2 / (2 * s * s)) - 0.35 * np.exp(-D2 / (8 * s * s))
    values = values.ravel()
    d2 = cKDTree(uv).query(puv)[0] ** 2 if len(uv) else np.full(len(puv), np.inf)
    if kind == "dimple":
        values = -values
    values = values.reshape(H, W)
    dom = np.ones((H, W), bool) if domain is None else domain(puv).reshape(H, W)
    if kind == "hole":
        holes = (np.sqrt(d2) < 2 * s).reshape(H, W)
        # a rim feature on the web around each hole
        values = np.exp(-((np.sqrt(d2) - 2 * s) ** 2) / (2 * (0.3 * s) ** 2)).reshape(H, W)
        covered = dom & ~holes
    else:
        covered = dom.copy()
    values = values + noise * rng.standard_normal((H, W))
    values = np.where(covered, values, 0.0)
    hole = (dom & ~covered).astype(float)
    return DescriptorImage(values=values, covered=covered, domain=dom, hole=hole,
                           face=np.full((H, W), -1, np.int64), bary=np.zeros((H, W, 3)),
                           origin=np.zeros(2), pixel_size=float(px)), uv


def gens(G, confidence=0.9):
    return GridGenerators(vectors=np.asarray(G, float), confidence=confidence, detected=True)


def perturb(G, scale=1.02, angle_deg=1.5):
    a = np.deg2rad(angle_deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return scale * np.asarray(G) @ R.T
