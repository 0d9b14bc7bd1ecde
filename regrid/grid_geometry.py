"""Lattice geometry of a grid on the descriptor image: node generators, spacing, unit edges, local lattices.

Shared by the phase, refinement and validation stages: the generators of
each node from its neighbours (:func:`node_generators`,
:func:`local_generators`, :func:`local_lattice`), the lattice's drift over a
grid (:func:`lattice_drift`, :func:`generator_spread`), its deep holes and
spacing, and the unit edges of an index set. The grid stages' input checks,
element signal and image sampling, once here, have their own modules
(:mod:`regrid.grid_checks`, :mod:`regrid.element_signal`,
:mod:`regrid.image_sampling`) and are re-exported from this one for the
modules that import them from it.
"""

import numpy as np
from scipy.spatial import cKDTree

from .element_signal import CLIP, HOLE_VALUE, cell_mean, element_evidence, element_signal, gaussian_blur, normalized_blur
from .grid_checks import check_descriptor_image, check_grid, check_vectors
from .image_sampling import bilinear, nanmedian_first_axis, parabolic_peak, quadratic_peak, sample_image

__all__ = [
    "deep_holes", "lattice_spacing", "unit_edges", "local_lattice", "lattice_drift", "local_generators",
    "node_generators", "lattice_index", "generator_spread",
    # re-exported from their own modules
    "CLIP", "HOLE_VALUE", "check_descriptor_image", "check_vectors", "check_grid",
    "gaussian_blur", "normalized_blur", "cell_mean", "element_evidence", "element_signal",
    "nanmedian_first_axis", "bilinear", "sample_image", "quadratic_peak", "parabolic_peak",
]


def deep_holes(G):
    """(2, 2) uv offsets from a node of the two Voronoi vertices of the lattice per cell.

    They are the points farthest from every node (the circumcentres of the
    two triangles of the cell), where an off-lattice (null) sample is least
    influenced by the elements. ``G`` is a reduced basis, or (k, 2, 2) one
    per node (then (2, k, 2)).
    """
    G = np.asarray(G, float)
    t1, t2 = G[..., 0, :], G[..., 1, :]
    # an acute pair of the reduced basis spans the Delaunay triangles
    t2 = np.where(((t1 * t2).sum(-1) < 0)[..., None], -t2, t2)
    # circumcentre c of the triangle (0, t1, t2): 2 [t1; t2] c = [|t1|^2, |t2|^2]
    M = 2.0 * np.stack([t1, t2], axis=-2)
    c = np.linalg.solve(M, np.stack([(t1 * t1).sum(-1), (t2 * t2).sum(-1)], axis=-1)[..., None])[..., 0]
    return np.stack([c, t1 + t2 - c])


def node_generators(ij, uv, G):
    """Each node's own generators (k, 2, 2): its local lattice, or `G` where it has none.

    The local lattice of :func:`local_generators`, kept where it spans at
    least half the area of `G`'s cell and no generator is more than half
    again as long as `G`'s (a node among few neighbours is fitted poorly);
    a lattice that drifts (a near-regular pattern) has its cells, and so its
    off-lattice points, turned and stretched node by node.
    """
    G = np.asarray(G, float)
    k = len(ij)
    out = np.broadcast_to(G, (k, 2, 2)).copy()
    if k < 3:
        return out
    B = local_generators(ij, uv)
    long = np.linalg.norm(B, axis=2).max(axis=1) if k else np.zeros(0)
    ok = (np.all(np.isfinite(B), axis=(1, 2)) & (_span(B) >= 0.5 * abs(np.linalg.det(G)))
          & (long <= 1.5 * np.linalg.norm(G, axis=1).max()))
    out[ok] = B[ok]
    return out


def lattice_index(points, ij, nodes, G):
    """Lattice indices (p, 2) of `points` read off the local lattice of their nearest node.

    ``ij``, ``nodes``: a grid's nodes; each point takes its nearest node's
    index plus the rounded steps of that node's own generators
    (:func:`node_generators`) to it, so the indices of a lattice that
    drifts stay those of its nodes where one affine lattice would slip by a
    row far from its origin.
    """
    points = np.asarray(points, float).reshape(-1, 2)
    ij = np.asarray(ij, np.int64).reshape(-1, 2)
    nodes = np.asarray(nodes, float).reshape(-1, 2)
    if len(points) == 0 or len(nodes) == 0:
        return np.zeros((len(points), 2), np.int64)
    k = cKDTree(nodes).query(points)[1]
    B = node_generators(ij, nodes, G)
    step = np.linalg.solve(np.transpose(B[k], (0, 2, 1)), (points - nodes[k])[..., None])[..., 0]
    return ij[k] + np.rint(step).astype(np.int64)


def lattice_spacing(G):
    """(shortest, longest) generator length."""
    n = np.linalg.norm(G, axis=1)
    return float(n.min()), float(n.max())


def unit_edges(ij):
    """(e, 2) row pairs of nodes whose ij differ by (1, 0) or (0, 1), sorted."""
    ij = np.asarray(ij, np.int64)
    if len(ij) == 0:
        return np.zeros((0, 2), np.int64)
    lo = ij.min(axis=0) - 1
    span = ij.max(axis=0) - lo + 2
    key = (ij[:, 0] - lo[0]) * span[1] + (ij[:, 1] - lo[1])
    order = np.argsort(key)
    skey = key[order]
    pairs = []
    for step in ((1, 0), (0, 1)):
        nkey = key + step[0] * span[1] + step[1]
        pos = np.searchsorted(skey, nkey)
        pos = np.minimum(pos, len(skey) - 1)
        hit = skey[pos] == nkey
        pairs.append(np.stack([np.nonzero(hit)[0], order[pos[hit]]], axis=1))
    E = np.concatenate(pairs).astype(np.int64)
    E = np.sort(E, axis=1)
    if len(E):
        E = E[np.lexsort((E[:, 1], E[:, 0]))]
    return E


def local_lattice(query, ij, uv, *, sigma=1.5, reach=3, ridge=1e-6):
    """The lattice of the nodes ``(ij, uv)`` around each index of `query`: ``(uv, generators)``.

    A weighted affine fit ``uv = a + (ij - query) @ B`` per query index
    (`uv` may have any number of columns: node positions on the surface give
    its generators in 3-D),
    Gaussian weights over `sigma` cells and nodes beyond `reach` cells
    (Chebyshev) left out, so the fit follows a lattice whose spacing and
    angle drift smoothly. Returns the predicted position ``a`` (q, 2) and
    the local generators ``B`` (q, 2, d) (rows: the steps of i and j). A
    query whose neighbours lie on one line is extended along it (the tiny
    `ridge`, relative to the summed weights, keeps the fit defined); one
    with no neighbour gets NaN.

    Examples
    --------
    >>> ij = np.array([(i, j) for i in range(4) for j in range(4)])
    >>> uv, B = local_lattice([[4, 0]], ij, ij @ np.array([[2.0, 0.0], [0.0, 3.0]]))
    >>> bool(np.allclose(uv, [[8.0, 0.0]], atol=1e-4)), bool(np.allclose(B[0], [[2.0, 0.0], [0.0, 3.0]], atol=1e-4))
    (True, True)
    """
    q = np.asarray(query, float).reshape(-1, 2)
    ijf = np.asarray(ij, float).reshape(-1, 2)
    uv = np.asarray(uv, float).reshape(len(ijf), -1)
    out = np.full((len(q), 3, uv.shape[1]), np.nan)
    if len(ijf) == 0 or len(q) == 0:
        return out[:, 0], out[:, 1:]
    # each query's nodes within `reach` (Chebyshev), padded to one width
    near = cKDTree(ijf).query_ball_point(q, r=reach + 1e-9, p=np.inf)
    width = max(1, max(len(x) for x in near))
    idx = np.zeros((len(q), width), np.int64)
    have = np.zeros((len(q), width), bool)
    for t, x in enumerate(near):
        idx[t, :len(x)] = x
        have[t, :len(x)] = True
    rel = ijf[idx] - q[:, None, :]
    W = np.exp(-(rel**2).sum(-1) / (2 * sigma * sigma)) * have
    X = np.concatenate([np.ones(rel.shape[:2] + (1,)), rel], axis=-1)
    total = W.sum(axis=1)
    M = np.einsum("kl,kla,klb->kab", W, X, X) + ridge * total[:, None, None] * np.eye(3)[None]
    M[total <= 0] = np.eye(3)
    rhs = np.einsum("kl,kla,klc->kac", W, X, uv[idx])
    out = np.linalg.solve(M, rhs)
    out[total <= 0] = np.nan
    return out[:, 0], out[:, 1:]


def _span(B):
    """Area spanned by the two generator rows of each ``B`` (k, 2, d); 0 where undefined."""
    a, b = np.nan_to_num(B[:, 0]), np.nan_to_num(B[:, 1])
    return np.sqrt(np.maximum((a * a).sum(-1) * (b * b).sum(-1) - (a * b).sum(-1) ** 2, 0.0))


def local_generators(ij, points, rows=None):
    """Each node's generators (k, 2, d) from its 3 x 3 lattice neighbourhood.

    A node whose neighbourhood does not span two directions (half the area
    of the wider fit) takes the fit over the nodes within three cells
    (:func:`local_lattice`); NaN for a node without neighbours. `rows`:
    only those nodes' generators (all by default).
    """
    ij = np.asarray(ij, np.int64).reshape(-1, 2)
    at = ij if rows is None else ij[np.asarray(rows, np.int64)]
    _, near = local_lattice(at, ij, points, sigma=1.0, reach=1)
    _, wide = local_lattice(at, ij, points, sigma=1.5, reach=3)
    return np.where((_span(near) >= 0.5 * _span(wide))[:, None, None], near, wide)


def lattice_drift(ij, points):
    """How a lattice's local generators vary over its nodes: ``(local, median, drift)``.

    ``local`` (k, 2, d): each node's generators (:func:`local_generators`).
    ``median`` (2, d): their per-coordinate median. ``drift``: ``length``
    (2,) half the range of each generator's length relative to its median
    length (a spacing drifting by +-6 % reads 0.06); ``angle_deg`` half the
    range of the angle between the two generators; ``turn_deg`` the largest
    angle of a node's first generator from the median's; ``max_length_dev`` the
    largest relative deviation of a length from its median and
    ``max_angle_dev_deg`` of the angle; ``nodes`` the count measured on (the
    same definition as the synthetic truth,
    :func:`regrid.synthetic.lattice_drift`). For an exact lattice every
    value is 0.

    Examples
    --------
    >>> ij = np.array([(i, j) for i in range(5) for j in range(5)])
    >>> _, median, drift = lattice_drift(ij, ij @ np.array([[2.0, 0.0], [1.0, 2.0]]))
    >>> bool(np.allclose(median, [[2.0, 0.0], [1.0, 2.0]], atol=1e-4)), np.round(drift["length"], 4).tolist()
    (True, [0.0, 0.0])
    """
    ij = np.asarray(ij, np.int64).reshape(-1, 2)
    points = np.asarray(points, float).reshape(len(ij), -1)
    local = local_generators(ij, points)
    ok = np.all(np.isfinite(local), axis=(1, 2)) & (_span(local) > 0)
    d = points.shape[1]
    if ok.sum() < 2:
        nan = float("nan")
        return local, np.full((2, d), np.nan), {"length": [nan, nan], "angle_deg": nan, "turn_deg": nan,
                                                 "max_length_dev": nan, "max_angle_dev_deg": nan,
                                                 "nodes": int(ok.sum())}
    median = np.median(local[ok], axis=0)
    return local, median, {**generator_spread(local[ok]), "nodes": int(ok.sum())}


def generator_spread(local):
    """How far per-node generators (k, 2, d), all in one basis, spread: the drift of :func:`lattice_drift`.

    ``length`` (2,) half the range of each generator's length relative to
    its median length; ``angle_deg`` half the range of the angle between the
    two generators; ``turn_deg`` the largest angle of a node's first
    generator from the median's; ``max_length_dev`` and
    ``max_angle_dev_deg`` the largest deviations from the medians. The one
    definition of the detection's drift and the synthetic truth's.
    """
    B = np.asarray(local, float)
    median = np.median(B, axis=0)
    lengths = np.linalg.norm(B, axis=2)  # (k, 2)
    rel = lengths / np.median(lengths, axis=0)[None] - 1.0
    cos = (B[:, 0] * B[:, 1]).sum(-1) / np.maximum(lengths[:, 0] * lengths[:, 1], 1e-300)
    angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    m0 = median[0] / max(float(np.linalg.norm(median[0])), 1e-300)
    turn = np.degrees(np.arccos(np.clip(B[:, 0] @ m0 / np.maximum(lengths[:, 0], 1e-300), -1.0, 1.0)))
    half = lambda x: 0.5 * float(np.ptp(x))  # noqa: E731
    return {
        "length": [half(rel[:, 0]), half(rel[:, 1])],
        "angle_deg": half(angle),
        "turn_deg": float(turn.max()),
        "max_length_dev": float(np.abs(rel).max()),
        "max_angle_dev_deg": float(np.abs(angle - np.median(angle)).max()),
    }


