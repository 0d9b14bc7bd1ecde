"""Mesh refinement shared by scan completion and super-resolution."""

import numpy as np


__all__ = ["subdivide_midpoint"]


def subdivide_midpoint(V, F, attributes=(), *, split=None):
    """Split mesh edges at their midpoints, keeping the mesh conforming.

    ``split`` is a callable ``split(edges, lengths) -> (e,) bool`` over the
    unique edges ``(e, 2)`` (None splits all: one 1-to-4 subdivision). A face
    with three split edges becomes four triangles, with two three, with one
    two (red-green refinement). Per-vertex ``attributes`` (arrays (n, ...))
    are interpolated linearly at the new vertices.

    Returns ``(V_new, F_new, attributes_new, parent)``; ``parent`` (n_new, 2)
    holds the two end vertices of the edge each vertex was created on
    (``(i, i)`` for original vertices).
    """
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    m = len(F)
    H = np.stack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]], axis=1)  # (m, 3, 2)
    key = np.sort(H, axis=2).reshape(-1, 2)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(m, 3)
    if split is None:
        split = np.ones(len(uniq), dtype=bool)
    else:
        split = np.asarray(split(uniq, np.linalg.norm(V[uniq[:, 0]] - V[uniq[:, 1]], axis=1)), dtype=bool)
    new_index = np.full(len(uniq), -1, dtype=np.int64)
    new_index[split] = n + np.arange(np.count_nonzero(split))
    ends = uniq[split]
    V_new = np.concatenate([V, 0.5 * (V[ends[:, 0]] + V[ends[:, 1]])])
    attrs = []
    for a in attributes:
        a = np.asarray(a, dtype=float)
        attrs.append(np.concatenate([a, 0.5 * (a[ends[:, 0]] + a[ends[:, 1]])]))
    parent = np.concatenate([np.stack([np.arange(n), np.arange(n)], axis=1), ends])
    mid = new_index[inv]  # (m, 3): midpoint of edge k (between corner k and k+1) or -1
    count = (mid >= 0).sum(axis=1)
    out = [F[count == 0]]
    # 1-to-4
    f4 = count == 3
    a, b, c = F[f4, 0], F[f4, 1], F[f4, 2]
    mab, mbc, mca = mid[f4, 0], mid[f4, 1], mid[f4, 2]
    out += [np.stack(t, axis=1) for t in ((a, mab, mca), (mab, b, mbc), (mca, mbc, c), (mab, mbc, mca))]
    # 1-to-2: rotate so the split edge is edge 0 (corner k -> k+1)
    f2 = np.flatnonzero(count == 1)
    k = np.argmax(mid[f2] >= 0, axis=1)
    a = F[f2, k]
    b = F[f2, (k + 1) % 3]
    c = F[f2, (k + 2) % 3]
    mm = mid[f2, k]
    out += [np.stack((a, mm, c), axis=1), np.stack((mm, b, c), axis=1)]
    # 1-to-3: rotate so the unsplit edge is edge 2 (corner k+2 -> k)
    f3 = np.flatnonzero(count == 2)
    k = np.argmin(mid[f3] >= 0, axis=1)  # unsplit edge index
    k = (k + 1) % 3  # first split edge after it
    a = F[f3, k]
    b = F[f3, (k + 1) % 3]
    c = F[f3, (k + 2) % 3]
    m0 = mid[f3, k]  # on a-b
    m1 = mid[f3, (k + 1) % 3]  # on b-c
    out += [np.stack((a, m0, c), axis=1), np.stack((m0, b, m1), axis=1), np.stack((m0, m1, c), axis=1)]
    F_new = np.concatenate([o.reshape(-1, 3) for o in out]).astype(np.int64)
    return V_new, F_new, attrs, parent
