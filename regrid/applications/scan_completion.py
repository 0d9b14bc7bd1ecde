"""Scan completion: heal filled holes by transferring the consensus element (paper fig. 8).

The paper first closes the holes of a scan by smooth interpolation, then heals
the interpolated regions by detail transfer from healthy regions along the
detected grid. :func:`complete_scan` does the second part: it takes the mesh
*after* a hole fill (e.g. MeshLab's ``meshing_close_holes``, called by the
filter layer, which is the only place pymeshlab is used) and a mask of the
vertices the fill created or touched, refines the filled triangles to the
mesh's edge length, replaces the filled geometry by the smooth base plus the
consensus element of the validated cells, and blends the result into the
surrounding scan over a feathered seam.

Imports only the shared decomposition module of the applications.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .. import _checks
from .._progress import as_progress, subprogress
from ..mesh import unique_edges
from .base_surface import extend_uv
from .decomposition import apply_element, check_vertex_mask, decompose, Decomposition, element_compensated
from .frames import as_lattice_frame, replace_frame
from .subdivision import subdivide_midpoint

__all__ = ["ScanCompletion", "complete_scan", "refine_filled"]


@dataclass(frozen=True)
class ScanCompletion:
    """Output of :func:`complete_scan`.

    Attributes
    ----------
    V : (n', 3) float64 ndarray
        Healed vertex positions (the input vertices first, then those added
        by the refinement).
    F : (m', 3) int64 ndarray
        Triangles after refining the filled regions.
    filled_per_vertex : (n',) bool ndarray
        The filled vertices, including the new ones.
    weight_per_vertex : (n',) float64 ndarray
        Blend weight of the transferred geometry: 1 on filled vertices,
        decreasing to 0 over `feather` outside them.
    uv : (n', 2) float64 ndarray
        Flattened coordinates of the refined mesh.
    decomposition : Decomposition
        Decomposition of the refined mesh (filled vertices excluded).
    """

    V: np.ndarray
    F: np.ndarray
    filled_per_vertex: np.ndarray
    weight_per_vertex: np.ndarray
    uv: np.ndarray
    decomposition: Decomposition
    info: dict = field(default_factory=dict)


def refine_filled(V, F, filled_per_vertex, uv, *, edge_length, max_rounds=12):
    """Refine the filled triangles to about ``edge_length``, with Delaunay quality in uv.

    A triangle is filled when its three corners are. Rounds of conforming
    midpoint splits of the filled edges longer than ``1.5 * edge_length``
    (see :func:`~regrid.applications.decomposition.subdivide_midpoint`)
    alternate with Delaunay edge flips and Laplacian relaxation, in the
    flattened domain, of the filled triangles and the new vertices.

    Returns ``(V, F, filled, uv)``; a new vertex is filled when both ends of
    its edge are. Vertices of the input keep their positions.
    """
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    filled = np.asarray(filled_per_vertex, dtype=bool)
    uv = np.asarray(uv, dtype=float)
    n0 = len(V)
    limit = 1.5 * float(edge_length)
    for _ in range(int(max_rounds)):
        fface = filled[F].all(axis=1)
        if not np.any(fface):
            break
        E = unique_edges(F[fface])
        long = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1) > limit
        if not np.any(long):
            break
        todo = E[long]
        code = todo[:, 0] * len(V) + todo[:, 1]

        def split(edges, lengths, code=code, n=len(V)):
            return np.isin(edges[:, 0] * n + edges[:, 1], code)

        V, F, (uv,), parent = subdivide_midpoint(V, F, (uv,), split=split)
        filled = filled[parent[:, 0]] & filled[parent[:, 1]]
        movable = np.zeros(len(V), dtype=bool)
        movable[n0:] = filled[n0:]
        for _ in range(3):
            F = _delaunay_flips(uv, F, filled[F].all(axis=1))
            uv, V = _relax(uv, V, F, movable)
    F = _delaunay_flips(uv, F, filled[F].all(axis=1))
    return V, F, filled, uv


def _opposite_angle_cos(P, a, b, c):
    """cos of the angle at c in triangles (a, b, c), vectorised over rows."""
    x, y = P[a] - P[c], P[b] - P[c]
    return np.einsum("ij,ij->i", x, y) / np.maximum(np.linalg.norm(x, axis=1) * np.linalg.norm(y, axis=1), 1e-300)


def _delaunay_flips(uv, F, face_mask, *, max_passes=30):
    """Flip interior edges of the masked triangles that violate the Delaunay condition in uv."""
    F = np.array(F, dtype=np.int64)
    mask = np.asarray(face_mask, dtype=bool).copy()
    for _ in range(int(max_passes)):
        faces = np.flatnonzero(mask)
        if len(faces) < 2:
            break
        H = np.concatenate([F[faces][:, [0, 1, 2]], F[faces][:, [1, 2, 0]], F[faces][:, [2, 0, 1]]])
        owner = np.tile(faces, 3)
        # half-edge (a -> b) with opposite corner c; its twin is (b -> a)
        key = H[:, 0] * len(uv) + H[:, 1]
        twin_key = H[:, 1] * len(uv) + H[:, 0]
        order = np.argsort(key)
        pos = np.searchsorted(key[order], twin_key)
        pos = np.minimum(pos, len(key) - 1)
        has = key[order][pos] == twin_key
        j = np.where(has, order[pos], -1)
        i = np.flatnonzero((j >= 0) & (H[:, 0] < H[:, 1]))
        if len(i) == 0:
            break
        j = j[i]
        a, b, c, d = H[i, 0], H[i, 1], H[i, 2], H[j, 2]
        # Delaunay: angle(c) + angle(d) <= pi  <=>  sin(c + d) >= 0
        cc, cd = _opposite_angle_cos(uv, a, b, c), _opposite_angle_cos(uv, b, a, d)
        sc, sd = np.sqrt(np.clip(1 - cc**2, 0, 1)), np.sqrt(np.clip(1 - cd**2, 0, 1))
        violation = -(sc * cd + cc * sd)
        bad = violation > 1e-9
        # the flipped triangles (a, d, c), (d, b, c) must stay positively oriented
        def orient(p, q, r):
            u, v = uv[q] - uv[p], uv[r] - uv[p]
            return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]

        bad &= (orient(a, d, c) > 0) & (orient(d, b, c) > 0) & (c != d)
        if not np.any(bad):
            break
        cand = np.flatnonzero(bad)
        cand = cand[np.argsort(-violation[cand])]
        taken = np.zeros(len(F), dtype=bool)
        f1, f2 = owner[i], owner[j]
        # A Python loop over the candidate edges: a greedy independent set
        # (no triangle flipped twice in one pass) is inherently sequential.
        chosen = []
        for k in cand:
            if taken[f1[k]] or taken[f2[k]]:
                continue
            taken[f1[k]] = taken[f2[k]] = True
            chosen.append(k)
        chosen = np.asarray(chosen, dtype=np.int64)
        F[f1[chosen]] = np.stack([a[chosen], d[chosen], c[chosen]], axis=1)
        F[f2[chosen]] = np.stack([d[chosen], b[chosen], c[chosen]], axis=1)
    return F


def _relax(uv, V, F, movable, *, weight=0.5):
    """One umbrella step in uv (and 3D) of the ``movable`` vertices."""
    if not np.any(movable):
        return uv, V
    E = unique_edges(F)
    n = len(uv)
    deg = np.bincount(E.ravel(), minlength=n).astype(float)
    su = np.zeros_like(uv)
    sv = np.zeros_like(V)
    for s, t in ((0, 1), (1, 0)):
        np.add.at(su, E[:, s], uv[E[:, t]])
        np.add.at(sv, E[:, s], V[E[:, t]])
    m = movable & (deg > 0)
    uv = uv.copy()
    V = V.copy()
    uv[m] += weight * (su[m] / deg[m, None] - uv[m])
    V[m] += weight * (sv[m] / deg[m, None] - V[m])
    return uv, V


def complete_scan(
    V,
    F,
    filled_per_vertex,
    structure,
    *,
    refine=True,
    feather=None,
    method="trilaplace",
    band=None,
    compensate=True,
    fill_method="bilaplace",
    progress=None,
):
    """Heal the filled regions of a scan with the consensus element of its lattice.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions of the scan after its holes were filled.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    filled_per_vertex : (n,) bool array_like
        Vertices the hole fill created or re-triangulated (a triangle is
        filled when its three corners are).
    structure : LatticeFrame or RegularityResult
        The detected lattice of this (filled) mesh; uv missing on filled
        vertices is interpolated harmonically.
    refine : bool, default=True
        Split the filled triangles down to the mesh's edge length first, so
        the transferred detail can be represented.
    feather : float, default=None
        Width (mesh units) of the seam over which the transferred geometry
        blends into the scan; None is two mean edge lengths of the unfilled
        part.
    method : str, default="trilaplace"
        Base interpolation of the decomposition that yields the consensus
        element (and, when `compensate` is False, the base across the
        holes): ``"laplace"``, ``"bilaplace"`` or ``"trilaplace"``.
    band : float, default=None
        Half-width (uv units) of the fixed strip around the grid lines; None
        is one mean edge length.
    compensate : bool, default=True
        Constrain the base at every healthy vertex (its position less the
        consensus element), not only on the grid lines, so a hole's base is
        interpolated from its rim (see
        :func:`~regrid.applications.decomposition.element_compensated`).
    fill_method : str, default="bilaplace"
        Interpolation of the compensated base across the holes (used when
        `compensate`): ``"laplace"``, ``"bilaplace"`` or ``"trilaplace"``.
        The rim data (healthy positions less the consensus element) carry
        the element's residual (amplitude and placement errors); a
        triharmonic fill matches their second derivatives and turns that
        residual into a bulge over a hole several cells wide, a biharmonic
        one matches values and slopes only (measured on 20 % holes in a
        bent sheet: base error 0.6 x elevation at a hole centre with
        ``"trilaplace"``).
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    ScanCompletion

    Raises
    ------
    NoGridError
        When the structure holds no grid.
    InvalidElementError
        When no healthy validated cell is left to build the element from.
    InvalidParameterError
        For a wrong option or a mask of the wrong size.

    Notes
    -----
    Paper section 4 and fig. 8: "we first closed the holes using smooth
    interpolation; the interpolated regions were healed by detail transfer
    from healthy regions". The base across a hole is the (bi)harmonic
    interpolation from the grid lines around it; filled vertices within the
    lattice's index range get the consensus element, the others the base.
    """
    caller = "complete_scan"
    V, F = _checks.check_mesh(V, F, caller)
    filled = check_vertex_mask(filled_per_vertex, len(V), "filled_per_vertex", caller)
    frame = as_lattice_frame(structure, caller)
    if len(frame.uv) != len(V):
        _checks.raise_parameter_error("structure", caller, f"a detection of this mesh ({len(V)} vertices)",
                                      f"one of {len(frame.uv)} vertices")
    refine = _checks.check_bool(refine, "refine", caller)
    compensate = _checks.check_bool(compensate, "compensate", caller)
    fill_method = _checks.check_choice(fill_method, "fill_method", caller, ("laplace", "bilaplace", "trilaplace"))
    progress = as_progress(progress)
    healthy_faces = ~filled[F].all(axis=1)
    E = unique_edges(F[healthy_faces]) if np.any(healthy_faces) else unique_edges(F)
    h = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    if feather is None:
        feather = 2.0 * h
    feather = _checks.check_float(feather, "feather", caller, min=0.0)
    progress(0.02, "flattened coordinates of the fill")
    uv = extend_uv(V, F, frame.uv)
    V1, F1, filled1 = V, F, filled
    if refine:
        V1, F1, filled1, uv = refine_filled(V, F, filled, uv, edge_length=h)
    frame1 = replace_frame(frame, caller, uv=uv)
    progress(0.1, "decomposition")
    dec = decompose(
        V1, F1, frame1, method=method, band=band, exclude_per_vertex=filled1,
        progress=subprogress(progress, 0.1, 0.9),
    )
    if compensate:
        dec = element_compensated(V1, F1, dec, ~filled1, method=fill_method)
    target = apply_element(dec, dec.element, dec.in_lattice)
    weight = np.zeros(len(V1))
    weight[filled1] = 1.0
    if np.any(filled1) and feather > 0:
        dist, _ = cKDTree(V1[filled1]).query(V1[~filled1], distance_upper_bound=feather)
        weight[~filled1] = np.clip(1.0 - dist / feather, 0.0, 1.0)
    V_out = (1.0 - weight[:, None]) * V1 + weight[:, None] * target
    progress(1.0, "done")
    return ScanCompletion(
        V=V_out, F=F1, filled_per_vertex=filled1, weight_per_vertex=weight, uv=uv, decomposition=dec,
        info={"edge_length": h, "feather": feather, "n_added_vertices": len(V1) - len(V)},
    )
