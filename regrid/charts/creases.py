"""Crease and panel splitting: the faces of a surface grouped into the smooth pieces its creases separate,
or into the flat panels of a box-like object and the rest."""

import numpy as np

from .. import mesh as _mesh

#: Adjacent faces whose normals differ by more than this meet at a crease
#: (a cylinder's rim against a flat cap: 90 degrees). Smooth stamps bend
#: the normal by a few degrees per edge on the 50K-vertex test shapes.
CREASE_DEGREES = 50.0
#: Pieces between creases smaller than this share of the area are dropped.
_MIN_PIECE = 0.05
#: A flat panel's core: faces whose normals, on the surface smoothed at the descriptor's radius (so
#: elements do not count), lie within this angle of the panel's mean normal. A 30K cylinder's widest
#: such strip is 2.8 % of its area (tube_family seeds 0-3), a tyre's 2.6 %, a cup's 3.9 %; the top
#: of a scanned keyboard 31 %, of a tile set 24 %, of a file sorter's base 21 % (``../shared/scans``).
PANEL_DEGREES = 5.0
#: A panel is split off when its core holds at least this share of the area (the scans' plain mug,
#: pitcher, boot and bead bowl: at most 4.3 %; a toy peg board 8 %).
_MIN_PANEL = 0.15
#: The panel grown from its core: connected faces within this angle of its normal (a keyboard's
#: slightly cambered top: 39 % of the area against its core's 31 %).
_PANEL_GROW_DEGREES = 15.0
#: Before the surface is smoothed (umbrella steps over the descriptor's radius: 0.4 s at 50K), a
#: cheap test: a panel's faces, within 10 degrees of one normal as they are, hold at least this
#: share of the area. Measured (20K, seeds 0-1): tube, tyre, torus, cup 4.8-8.2 %; the scans' plain
#: mug, pitcher, boot and bead bowl 4.1-8.2 %; the keyboard 32 %, the tile set 38 %, the slab family 41 %.
_RAW_PANEL = 0.10
_RAW_DEGREES = 10.0
_MAX_PANELS = 6  # a box's faces
_DIRECTIONS = 256  # candidate panel normals: the normals of this many faces, evenly spread by index
_SAMPLE = 8192  # faces the candidates are scored on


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


def split_into_panels(V, F):
    """Faces grouped into the flat panels of a box-like surface and the pieces between them, largest first.

    A keyboard, a tile set or a tray is a closed slab whose pattern lies on
    one large flat face, joined to the others by rounded edges that are no
    creases. Its panels are found on the surface smoothed at the
    descriptor's radius (:func:`regrid.mesh.smoothing_steps`): the dominant
    normal direction of the faces not yet in a panel, its core (the largest
    connected set of faces within :data:`PANEL_DEGREES` of it), a panel when
    the core holds :data:`_MIN_PANEL` of the area, grown to the connected
    faces within :data:`_PANEL_GROW_DEGREES`. What the panels leave (the
    sides, the rims) falls into its connected pieces (under 5 % dropped).
    A surface whose faces, unsmoothed, are nowhere :data:`_RAW_PANEL` of the
    area within 10 degrees of one normal has no panel, and is not smoothed.

    Returns
    -------
    list of (k,) int64 ndarrays of face indices; empty when the surface has no flat panel.
    """
    F = np.asarray(F, dtype=np.int64)
    area = _mesh.face_areas(V, F)
    total = float(area.sum())
    raw = _mesh.face_normals(V, F)
    cos_raw = np.cos(np.radians(_RAW_DEGREES))
    if area[raw @ _dominant_normal(raw, area, cos_raw) >= cos_raw].sum() < _RAW_PANEL * total:
        return []
    Vs = _mesh.umbrella_smooth(np.asarray(V, float), F, _mesh.smoothing_steps(V, F))
    N = _mesh.face_normals(Vs, F)
    free = np.ones(len(F), bool)
    panels = []
    for _ in range(_MAX_PANELS):
        idx = np.flatnonzero(free)
        if len(idx) == 0:
            break
        n0 = _dominant_normal(N[idx], area[idx], np.cos(np.radians(PANEL_DEGREES)))
        core = _largest_piece(F, idx[N[idx] @ n0 >= np.cos(np.radians(PANEL_DEGREES))], area, len(V))
        if area[core].sum() < _MIN_PANEL * total:
            break
        grown = idx[N[idx] @ n0 >= np.cos(np.radians(_PANEL_GROW_DEGREES))]
        panel = _piece_holding(F, grown, core[0], len(V))
        panels.append(panel)
        free[panel] = False
    if not panels:
        return []
    rest = np.flatnonzero(free)
    if len(rest):
        _, lab = _mesh.connected_components(F[rest], len(V))
        face_lab = lab[F[rest, 0]]
        order = np.argsort(face_lab, kind="stable")
        panels += np.split(rest[order], np.flatnonzero(np.diff(face_lab[order])) + 1)
    pieces = [p for p in panels if area[p].sum() >= _MIN_PIECE * total]
    return sorted(pieces, key=lambda p: -float(area[p].sum()))


def _dominant_normal(N, area, cos):
    """The unit normal that the most area of faces with normals `N` lies within ``arccos(cos)`` of.

    The candidates (:data:`_DIRECTIONS` face normals) are scored on a sample of
    the faces (every k-th, at most :data:`_SAMPLE`), the best refined on all.
    """
    every = max(len(N) // _SAMPLE, 1)
    Ns, As = N[::every], area[::every]
    cand = Ns[np.linspace(0, len(Ns) - 1, min(_DIRECTIONS, len(Ns))).astype(np.int64)]
    mass = np.array([As[Ns @ c >= cos].sum() for c in cand])
    n0 = cand[int(np.argmax(mass))]
    for _ in range(3):  # the area-weighted mean of the faces about it
        near = N @ n0 >= cos
        m = (N[near] * area[near, None]).sum(axis=0)
        n0 = m / np.linalg.norm(m) if np.linalg.norm(m) > 0 else n0
    return n0


def _largest_piece(F, faces, area, n_vertices):
    """The largest (by area) connected piece of `faces`."""
    if len(faces) == 0:
        return faces
    _, lab = _mesh.connected_components(F[faces], n_vertices)
    face_lab = lab[F[faces, 0]]
    return faces[face_lab == int(np.argmax(np.bincount(face_lab, weights=area[faces])))]


def _piece_holding(F, faces, face, n_vertices):
    """The connected piece of `faces` that holds `face`."""
    _, lab = _mesh.connected_components(F[faces], n_vertices)
    face_lab = lab[F[faces, 0]]
    return faces[face_lab == lab[F[face, 0]]]
