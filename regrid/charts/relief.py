"""The relief region: where a surface's relief is, and the pieces of it that are charted.

Only the structured region is charted (:func:`structured_region`: strong
relief over the universal noise threshold, ridges left out, with a margin
of the descriptor's radius): a tyre's tread band, not the plain rest of the
torus; a cup's band of beads, not its rim, foot or handle. Each of its
components is a piece (:func:`region_pieces`).
"""

from dataclasses import dataclass

import numpy as np

from .. import mesh as _mesh

_HIGH_PASS_STEPS = 20  # umbrella steps of the smooth part removed from the descriptor for the relief


#: Where the relief is concentrated (a tyre's tread band) charts cover only
#: the structured region, when it holds at most this share of the area:
#: then most of the surface is plain and charting it would cost the most.
#: A patterned surface keeps all of it (on a tube of square stamps, 30K
#: seed 7, the region misses a channel between two element columns: 73 %).
_REGION_SHARE = 0.5
#: A component of the structured region is charted when it holds at least
#: this share of the strong-relief vertices (lone noise vertices are not).
_REGION_MIN_STRONG = 0.05
#: Plain parts enclosed by the structured region are charted with it when
#: they hold less than this share of the area (the gaps between elements).
_REGION_FILL = 0.05


def descriptor_relief(F, descriptor):
    """Per-vertex relief: the descriptor's high-pass (the descriptor minus 20 umbrella steps of itself)."""
    d = np.nan_to_num(np.asarray(descriptor, float))
    return np.abs(d - _mesh.umbrella_smooth(d[:, None], F, _HIGH_PASS_STEPS)[:, 0])


def structured_region(V, F, relief):
    """The vertices near strong relief, or None where that is (almost) the whole surface.

    Parameters
    ----------
    V, F : (n, 3) float and (m, 3) int ndarrays
        The mesh: vertex positions and triangles.
    relief : (n,) float ndarray
        Per-vertex relief, e.g. the descriptor's high-pass (:func:`descriptor_relief`).

    Returns
    -------
    (n,) bool ndarray or None
        The region to chart; None to chart the whole surface.

    Notes
    -----
    A vertex has *strong* relief when its `relief` exceeds the universal
    threshold of the plain surface's noise, ``sigma sqrt(2 ln n)`` with
    ``sigma = median(relief) / 0.6745`` (Donoho & Johnstone: pure Gaussian
    noise on `n` vertices stays below it; the median is the plain surface's
    as long as the elements cover less than half of it). The region is every
    vertex within the descriptor's smoothing radius (4 % of sqrt(area), the
    scale the relief is measured at, so whole elements and a plain border)
    of a strong vertex, in edge rings; its components holding under
    :data:`_REGION_MIN_STRONG` of the strong vertices (noise) are dropped,
    and plain parts it encloses that hold under :data:`_REGION_FILL` of the
    area (gaps between elements) are added. None when the region holds at
    least :data:`_REGION_SHARE` of the area or there is no strong vertex;
    empty (nothing to chart) when the only strong relief is fewer than
    :data:`_FEW_RIDGES` ridges (:data:`_RIDGE`: rims, creases, fillets).

    On the tyre-like torus (``tyre_family``) the tread band holds every
    strong vertex: plain vertices reach 0.72-1.06 of the threshold, element
    peaks 1.1-4.6 times it (30K vertices, seeds 0-5).
    """
    from scipy.sparse.csgraph import connected_components

    n = len(V)
    relief = np.asarray(relief, float)
    used = np.zeros(n, bool)
    used[np.asarray(F).ravel()] = True
    sigma = float(np.median(relief[used])) / 0.6745
    strong = used & (relief > sigma * np.sqrt(2.0 * np.log(max(int(used.sum()), 2))))
    if not strong.any():
        return None
    A = _mesh.vertex_adjacency(F, n).tocsr()
    radius = _mesh.smoothing_radius(V, F)
    on_ridge, n_ridges = _ridges(V, A, strong, radius)
    only_ridges = not (strong & ~on_ridge).any()
    if not only_ridges:
        strong &= ~on_ridge
    rings = int(np.ceil(radius / max(_mesh.mean_edge_length(V, F), 1e-300)))
    region = strong.copy()
    for _ in range(rings):
        region |= (A @ region.astype(np.float64)) > 0
    vertex_area = np.zeros(n)
    fa = _mesh.face_areas(V, F)
    for k in range(3):
        np.add.at(vertex_area, np.asarray(F)[:, k], fa / 3.0)
    total = float(vertex_area.sum())
    # noise: components of the region with few strong vertices
    idx = np.flatnonzero(region)
    n_comp, lab = connected_components(A[idx][:, idx], directed=False)
    n_strong = np.bincount(lab, weights=strong[idx], minlength=n_comp)
    region[idx[n_strong[lab] < _REGION_MIN_STRONG * strong.sum()]] = False
    # gaps: small plain parts the region encloses
    idx = np.flatnonzero(used & ~region)
    if len(idx):
        n_comp, lab = connected_components(A[idx][:, idx], directed=False)
        small = np.bincount(lab, weights=vertex_area[idx], minlength=n_comp) < _REGION_FILL * total
        region[idx[small[lab]]] = True
    if vertex_area[region].sum() >= _REGION_SHARE * total:
        return None
    if only_ridges and n_ridges < _FEW_RIDGES:
        return np.zeros(n, bool)
    return region


#: A connected set of strong-relief vertices wider than this many descriptor
#: radii (its 3D bounding box's diagonal) is a *ridge*: a rim, a fillet, a
#: crease, the relief a profile's curvature leaves along a curve, not an
#: element, which lies within one lattice cell. Measured (50K): tread
#: elements of tyre_family seed 0 up to 1.6 radii (neighbours merged); on
#: cup_family seed 0 the beads 0.1-0.2, the handle's roots 1.9-2.5, and the
#: rim and the foot 10.6-12, which hold 70 % of the strong vertices (their
#: relief 1.9-3.3 times the threshold, the beads' 1.0-1.3) and, with their
#: margin, made the region 60 % of the surface.
_RIDGE = 3.0
#: ... or wider than this many times the median extent of the strong sets:
#: a lattice's elements are many sets of one size, a ridge that the
#: threshold breaks into pieces (a rim) a few wider ones (tyre_family seed
#: 0: median 0.3 radii, widest 1.6; cup_family seeds 1-2: beads 0.1-0.2, the
#: rim's pieces 0.65-1.7).
_RIDGE_TYPICAL = 6.0


#: Fewer ridges than this and no other strong relief are a plain object's rims,
#: creases and fillets: nothing is charted (a plain tube's two rims, a plain capped
#: tube's two rings where the caps meet it: 15-17 radii each, ``tube_family`` and
#: ``capped_family`` seeds 0-1, 20K). More are a pattern of ridges (flutes, ribs),
#: charted as before; a lattice has at least four elements.
_FEW_RIDGES = 4


def _ridges(V, A, strong, radius):
    """``(on_ridge, n_ridges)``: the vertices of `strong` on its ridges (:data:`_RIDGE`), and how many ridges."""
    from scipy.sparse.csgraph import connected_components

    idx = np.flatnonzero(strong)
    n_comp, lab = connected_components(A[idx][:, idx], directed=False)
    lo = np.full((n_comp, 3), np.inf)
    hi = np.full((n_comp, 3), -np.inf)
    np.minimum.at(lo, lab, V[idx])
    np.maximum.at(hi, lab, V[idx])
    extent = np.linalg.norm(hi - lo, axis=1)
    ridge = extent > min(_RIDGE * radius, _RIDGE_TYPICAL * float(np.median(extent)))
    out = np.zeros(len(strong), bool)
    out[idx[ridge[lab]]] = True
    return out, int(ridge.sum())


@dataclass(frozen=True)
class Piece:
    """One connected piece of the surface that is charted on its own.

    V, F : its vertices and triangles; surface_vertices : (n,) int, the surface's vertex of each of its vertices.
    """

    V: np.ndarray
    F: np.ndarray
    surface_vertices: np.ndarray


def region_pieces(V, F, region):
    """The :class:`Piece` s charted: the whole surface, or each component of `region` (largest first)."""
    if region is None:
        return [Piece(V, F, np.arange(len(V)))]
    Vr, Fr, region_vertices = _mesh.submesh(V, F, region)
    n_comp, lab = _mesh.connected_components(Fr, len(Vr))
    sizes = np.bincount(lab[Fr[:, 0]], minlength=n_comp)
    out = []
    for k in np.argsort(-sizes, kind="stable"):
        if sizes[k] < 50:
            break
        Vp, Fp, piece_vertices = _mesh.submesh(Vr, Fr, lab == k)
        out.append(Piece(Vp, Fp, region_vertices[piece_vertices]))
    return out
