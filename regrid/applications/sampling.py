"""Evaluation helpers: closest points on a surface and area-uniform surface samples."""

import numpy as np
from scipy.spatial import cKDTree


__all__ = ["point_to_surface_distance", "sample_surface"]


def _closest_on_triangles(P, A, B, C):
    """Closest points on triangles (A, B, C) to points P, all (k, 3) (Ericson 5.1.5)."""
    ab, ac, ap = B - A, C - A, P - A
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = P - B
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = P - C
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
    Q = A + ab * v[:, None] + ac * w[:, None]
    # Edge regions and vertex regions, in order of priority reversed.
    with np.errstate(invalid="ignore", divide="ignore"):
        cond = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        Q = np.where(cond[:, None], B + (C - B) * t[:, None], Q)
        cond = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2 / (d2 - d6)
        Q = np.where(cond[:, None], A + ac * t[:, None], Q)
        cond = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1 / (d1 - d3)
        Q = np.where(cond[:, None], A + ab * t[:, None], Q)
    Q = np.where(((d6 >= 0) & (d5 <= d6))[:, None], C, Q)
    Q = np.where(((d3 >= 0) & (d4 <= d3))[:, None], B, Q)
    Q = np.where(((d1 <= 0) & (d2 <= 0))[:, None], A, Q)
    Q = np.where(np.isfinite(Q), Q, A)
    return Q


def point_to_surface_distance(points, V, F, *, n_candidates=16):
    """Distance of each point to the triangle mesh ``V, F`` (exact on the candidates).

    The candidates of a point are the `n_candidates` triangles with the
    nearest centroids; exact point-triangle distances are taken over them.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    k = int(min(n_candidates, len(F)))
    tree = cKDTree(V[F].mean(axis=1))
    _, cand = tree.query(P, k=k)
    cand = np.asarray(cand).reshape(len(P), k)
    best = np.full(len(P), np.inf)
    for j in range(k):
        f = F[cand[:, j]]
        Q = _closest_on_triangles(P, V[f[:, 0]], V[f[:, 1]], V[f[:, 2]])
        best = np.minimum(best, np.linalg.norm(P - Q, axis=1))
    return best


def sample_surface(V, F, n_points, *, face_mask=None, seed=0):
    """Area-uniform random points on the (masked) triangles; (n_points, 3)."""
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    if face_mask is not None:
        F = F[face_mask]
    rng = np.random.default_rng(seed)
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    f = rng.choice(len(F), size=int(n_points), p=area / area.sum())
    r1, r2 = rng.random(int(n_points)), rng.random(int(n_points))
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("ij,ijk->ik", w, V[F[f]])
