"""Crease splitting: the faces of a surface grouped into the smooth pieces its creases separate."""

import numpy as np

from .. import mesh as _mesh

#: Adjacent faces whose normals differ by more than this meet at a crease
#: (a cylinder's rim against a flat cap: 90 degrees). Smooth stamps bend
#: the normal by a few degrees per edge on the 50K-vertex test shapes.
CREASE_DEGREES = 50.0
#: Pieces between creases smaller than this share of the area are dropped.
_MIN_PIECE = 0.05


def split_at_creases(V, F, *, degrees=CREASE_DEGREES):
    """Faces grouped into the pieces that creases separate, largest first (pieces under 5 % dropped).

    Two faces sharing an edge are in one piece unless their normals differ by
    more than `degrees`. A closed part built of smooth panels (a cylinder
    with flat caps) falls apart into its panels, each then flattened or
    charted on its own, so no chart straddles the crease, whose sharp
    relief would dominate a chart's descriptor image.

    Returns
    -------
    list of (k,) int64 ndarrays of face indices.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    F = np.asarray(F, dtype=np.int64)
    m = len(F)
    N = _mesh.face_normals(V, F)
    H = np.r_[F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]
    face = np.tile(np.arange(m), 3)
    key = np.minimum(H[:, 0], H[:, 1]) * len(V) + np.maximum(H[:, 0], H[:, 1])
    order = np.argsort(key, kind="stable")
    ks = key[order]
    pair = np.flatnonzero(ks[1:] == ks[:-1])
    a, b = face[order[pair]], face[order[pair + 1]]
    smooth = np.einsum("ij,ij->i", N[a], N[b]) >= np.cos(np.radians(degrees))
    adj = coo_matrix((np.ones(int(smooth.sum())), (a[smooth], b[smooth])), shape=(m, m))
    n_pieces, label = connected_components(adj, directed=False)
    area = _mesh.face_areas(V, F)
    piece_area = np.bincount(label, weights=area, minlength=n_pieces)
    keep = np.flatnonzero(piece_area >= _MIN_PIECE * area.sum())
    keep = keep[np.argsort(-piece_area[keep])]
    return [np.flatnonzero(label == k) for k in keep]
