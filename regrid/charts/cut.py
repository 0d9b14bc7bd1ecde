"""An annulus cut open: the shortest edge path between its two boundary loops becomes a seam of two copies."""

import numpy as np

from .. import mesh as _mesh


def cut_annulus(V, F):
    """Cut an annulus open along the shortest edge path between its two boundary loops.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles of an annulus (two boundary loops).

    Returns
    -------
    (V_cut, F_cut, original, seam) or None
        ``V_cut`` (n + k, 3): the vertices, then a copy of each of the k path
        vertices, moved by 1e-4 of the mean edge towards the faces it takes
        (so a duplicate merge does not join the cut again); ``F_cut`` the faces,
        those on the right of the path (walked from the first loop to the
        second) using the copies; ``original`` (n + k,) the vertex of ``V, F``;
        ``seam`` (k, 2) the two vertices of ``V_cut`` of each path vertex (left,
        right). None unless ``V, F`` has exactly two boundary loops and the
        path splits each vertex's fan in two.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    loops = _mesh.boundary_loops(F)
    if len(loops) != 2:
        return None
    E = _mesh.unique_edges(F)
    w = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    G = csr_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n))
    dist, pred, _ = dijkstra(G, indices=loops[0], min_only=True, return_predecessors=True)
    end = int(loops[1][np.argmin(dist[loops[1]])])
    if not np.isfinite(dist[end]):
        return None
    path = [end]
    while pred[path[-1]] >= 0:
        path.append(int(pred[path[-1]]))
    path = np.array(path[::-1], dtype=np.int64)  # first loop -> second loop
    if len(path) < 2:
        return None
    cut = {(int(a), int(b)) for a, b in zip(path[:-1], path[1:])}
    cut |= {(b, a) for a, b in cut}
    # faces around each path vertex: a Python loop over the path only (tens of vertices)
    order = np.argsort(F.ravel(), kind="stable")
    starts = np.searchsorted(F.ravel()[order], np.arange(n + 1))
    F_cut = F.copy()
    h = float(w.mean())
    V_cut, original, seam = [np.asarray(V, float)], [np.arange(n)], []
    for i, v in enumerate(path):
        faces = order[starts[v]:starts[v + 1]] // 3
        # left face: the one where the path's edge at v runs in the face's order
        a, b = (v, path[i + 1]) if i + 1 < len(path) else (path[i - 1], v)
        group = _fan_groups(F, faces, int(v), cut)
        if len(set(group.values())) != 2:
            return None
        left = next(f for f in faces if _runs(F[f], a, b))
        right = [f for f in faces if group[f] != group[left]]
        copy = n + i
        for f in right:
            F_cut[f][F_cut[f] == v] = copy
        c = np.asarray(V)[F[right]].mean(axis=(0, 1))
        V_cut.append(np.asarray(V)[v] + 1e-4 * h * (c - V[v]) / max(np.linalg.norm(c - V[v]), 1e-300))
        original.append([v])
        seam.append((int(v), copy))
    return np.vstack(V_cut), F_cut, np.concatenate(original), np.array(seam, dtype=np.int64)


def _runs(face, a, b):
    """Whether the directed edge a -> b is one of the face's edges in its orientation."""
    k = int(np.flatnonzero(face == a)[0]) if a in face else -1
    return k >= 0 and int(face[(k + 1) % 3]) == b


def _fan_groups(F, faces, v, cut):
    """Faces around vertex v grouped by the edges (v, u) they share that are not cut: {face: group}."""
    parent = {int(f): int(f) for f in faces}

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    by_edge = {}
    for f in faces:
        for u in F[f]:
            if u != v and (v, int(u)) not in cut:
                by_edge.setdefault(int(u), []).append(int(f))
    for fs in by_edge.values():
        for g in fs[1:]:
            parent[find(g)] = find(fs[0])
    return {int(f): find(int(f)) for f in faces}
