"""Affine lattice fits to located nodes, and the node-by-node tracking of a drifting lattice.

The fits (:func:`fit_affine`, :func:`robust_affine`, :func:`local_affine`)
write ``uv = A[0] + ij @ A[1:]``; :func:`track_lattice` grows a set of
reliable nodes over their lattice neighbours, one step of the local
generators at a time. Used by :func:`regrid.refine_grid`.
"""

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .grid_geometry import local_generators

__all__ = ["apply_affine", "box_sum", "fit_affine", "local_affine", "robust_affine", "track_lattice"]


def box_sum(ij, values, half):
    """Sum of ``values`` over the nodes within ``half`` lattice steps (Chebyshev) of each node."""
    lo = ij.min(axis=0)
    shape = ij.max(axis=0) - lo + 1
    acc = np.zeros(shape)
    np.add.at(acc, (ij[:, 0] - lo[0], ij[:, 1] - lo[1]), values)
    box = ndimage.uniform_filter(acc, size=2 * half + 1, mode="constant") * (2 * half + 1) ** 2
    return box[ij[:, 0] - lo[0], ij[:, 1] - lo[1]]


def fit_affine(ij, uv, w):
    """Weighted least squares uv = a + ij @ B; returns (3, 2) rows a, B[0], B[1]."""
    X = np.column_stack([np.ones(len(ij)), ij.astype(float)])
    sw = np.sqrt(np.clip(w, 0.0, None))[:, None]
    sol, *_ = np.linalg.lstsq(X * sw, uv * sw, rcond=None)
    return sol


def apply_affine(A, ij):
    return A[0] + ij.astype(float) @ A[1:]


def robust_affine(ij, uv, w, scale):
    """Affine fit with the correlation weights and rejection of residuals > ``scale``."""
    w = np.asarray(w, float)
    if np.count_nonzero(w > 0) < 3 or np.linalg.matrix_rank(
            np.column_stack([np.ones(np.count_nonzero(w > 0)), ij[w > 0]])) < 3:
        w = np.ones(len(ij))
    A = fit_affine(ij, uv, w)
    for _ in range(3):
        res = np.linalg.norm(uv - apply_affine(A, ij), axis=1)
        cut = max(scale, 2.5 * 1.4826 * np.median(res[w > 0])) if np.any(w > 0) else scale
        wi = w * (res <= cut)
        if np.count_nonzero(wi > 0) < 3:
            break
        X = np.column_stack([np.ones(np.count_nonzero(wi > 0)), ij[wi > 0]])
        if np.linalg.matrix_rank(X) < 3:
            break
        A = fit_affine(ij, uv, wi)
    return A


def local_affine(ij, q, w, A, sigma=2.0, ridge=0.5):
    """Per-node prediction from an affine lattice fitted to its neighbours.

    Gaussian weights over ``sigma`` cells in ij times the reliability ``w``,
    the node itself left out; the linear part is pulled towards the global
    fit ``A`` with weight ``ridge`` so that a node with neighbours on one
    side only stays well determined.
    """
    ijf = ij.astype(float)
    out = np.empty((len(ij), 2))
    glob = apply_affine(A, ij)
    reg = np.diag([1e-9, ridge, ridge])
    for s in range(0, len(ij), 256):  # chunks of nodes bound the (chunk, k, 3, 3) memory
        sl = slice(s, min(s + 256, len(ij)))
        rel = ijf[None, :, :] - ijf[sl, None, :]  # (c, l, 2), design centred on each node
        W = np.exp(-(rel**2).sum(-1) / (2 * sigma * sigma)) * w[None, :]
        W[np.arange(sl.stop - sl.start), np.arange(sl.start, sl.stop)] = 0.0  # leave the node out
        X = np.concatenate([np.ones(rel.shape[:2] + (1,)), rel], axis=-1)  # (c, l, 3)
        M = np.einsum("kl,kla,klb->kab", W, X, X) + reg[None]
        rhs = np.einsum("kl,kla,lc->kac", W, X, q)
        # prior: the global lattice (linear part with weight ridge, intercept negligibly)
        rhs[:, 1:, :] += ridge * A[1:][None]
        rhs[:, 0, :] += 1e-9 * glob[sl]
        out[sl] = np.linalg.solve(M, rhs)[:, 0, :]
    return out


def track_lattice(matcher, C, thr, ij, pos, good, retry, short, dev_max, min_domain_fraction):
    """Grow the reliable nodes over their lattice neighbours; ``(ij, pos, good, usable)`` extended.

    Rows of the input come first, in their order; tracked nodes beyond the
    input's index set are appended; an input node that is not reliable is a
    candidate only where `retry` says so. A candidate is searched again whenever
    more of its lattice neighbours have become reliable since its last
    search (its prediction is then better determined). An input node that is
    not reliable keeps its position, a tracked one its first prediction.
    """
    ij = np.asarray(ij, np.int64)
    pos = np.asarray(pos, float).copy()
    good = np.asarray(good, bool).copy()
    if good.sum() < 3:
        return ij, pos, good, matcher.domain_fraction(pos) >= min_domain_fraction
    row = {tuple(x): k for k, x in enumerate(ij.tolist())}
    IJ, P, Gd = list(map(tuple, ij.tolist())), list(pos), list(good)
    # reliable neighbours at a candidate's last search (never again: 5)
    support_seen = [0 if r else 5 for r in np.asarray(retry, bool).tolist()]
    steps = ((1, 0), (-1, 0), (0, 1), (0, -1))
    front = {}
    for k in np.flatnonzero(good):
        for s in steps:
            key = (IJ[k][0] + s[0], IJ[k][1] + s[1])
            front[key] = front.get(key, 0) + 1
    while True:
        cand = [key for key, count in front.items()
                if not (key in row and Gd[row[key]]) and count > (support_seen[row[key]] if key in row else 0)]
        if not cand:
            break
        keys = np.array(cand, np.int64)
        ok_rows = np.flatnonzero(Gd)
        pred = _step_prediction(keys, np.array(IJ)[ok_rows], np.array(P)[ok_rows])
        frac = matcher.domain_fraction(pred)
        q, c, border = matcher.search(pred, C)
        far = np.linalg.norm(q - pred, axis=1) > dev_max
        d_near = _nearest_distance(np.array(P)[ok_rows], q)
        ok = (frac >= min_domain_fraction) & (c >= thr) & ~border & ~far & (d_near > 0.5 * short)
        # two candidates may find the same element: the better one is kept
        ok &= _first_of_close(q, np.where(ok, c, -np.inf), 0.5 * short)
        for t, key in enumerate(cand):
            r = row.get(key)
            if r is None:
                r = row[key] = len(IJ)
                IJ.append(key)
                P.append(q[t] if ok[t] else pred[t])
                Gd.append(False)
                support_seen.append(0)
            support_seen[r] = front[key]
            if ok[t]:
                P[r] = q[t]
                Gd[r] = True
                for s in steps:
                    nb = (key[0] + s[0], key[1] + s[1])
                    front[nb] = front.get(nb, 0) + 1
        if not np.any(ok):
            break
    IJ, P, Gd = np.array(IJ, np.int64), np.array(P, float), np.array(Gd, bool)
    return IJ, P, Gd, matcher.domain_fraction(P) >= min_domain_fraction


def _step_prediction(query, ij, uv):
    """Each query index predicted one lattice step from its neighbours among the nodes ``(ij, uv)``.

    Every node's local generators come from its 3 x 3 neighbourhood, or a
    wider one where those neighbours do not span the plane
    (:func:`regrid.grid_geometry.local_generators`); a query is the mean of
    ``uv_n + step @ B_n`` over its 4-neighbours n. One step of the local
    lattice follows a lattice whose spacing drifts: an affine fit over several cells, extrapolated to a
    front, is off by its curvature (a quarter of a cell was measured on a
    warped sheet at +-10 % strain).
    """
    ij = np.asarray(ij, np.int64)
    row = {tuple(x): k for k, x in enumerate(ij.tolist())}
    steps = ((1, 0), (-1, 0), (0, 1), (0, -1))
    pairs = [(t, row[(a - da, b - db)], da, db) for t, (a, b) in enumerate(np.asarray(query, np.int64).tolist())
             for da, db in steps if (a - da, b - db) in row]
    out = np.zeros((len(query), 2))
    count = np.zeros(len(query))
    if not pairs:
        return out
    t, k, da, db = (np.array(x) for x in zip(*pairs))
    used, inverse = np.unique(k, return_inverse=True)  # only the front's neighbours need generators
    B = local_generators(ij, uv, rows=used)[inverse]
    np.add.at(out, t, uv[k] + da[:, None] * B[:, 0] + db[:, None] * B[:, 1])
    np.add.at(count, t, 1.0)
    return out / np.maximum(count, 1)[:, None]


def _nearest_distance(points, query):
    if len(points) == 0:
        return np.full(len(query), np.inf)
    return cKDTree(points).query(query)[0]


def _first_of_close(q, score, radius):
    """Mask of the points of `q` that no better-scoring point lies within `radius` of."""
    keep = np.isfinite(score)
    if keep.sum() < 2:
        return keep
    idx = np.flatnonzero(keep)
    order = idx[np.argsort(-score[idx])]
    tree = cKDTree(q[order])
    out = np.zeros(len(q), bool)
    taken = np.zeros(len(order), bool)
    for a in range(len(order)):
        if taken[a]:
            continue
        out[order[a]] = True
        for b in tree.query_ball_point(q[order[a]], radius):
            if b > a:
                taken[b] = True
    return out
