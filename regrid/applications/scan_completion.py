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
from .decomposition import (
    Decomposition,
    _check_mask,
    _extend_uv,
    _make_frame,
    apply_element,
    as_lattice_frame,
    decompose,
    element_compensated,
    subdivide_midpoint,
)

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


def refine_filled(V, F, filled_per_vertex, *, edge_length, attributes=(), max_rounds=12):
    """Split the edges of filled triangles longer than ``1.5 * edge_length``.

    A triangle is filled when its three corners are. Rounds of conforming
    midpoint splits (see :func:`~regrid.applications.decomposition.subdivide_midpoint`)
    run until no such edge is left. Returns ``(V, F, filled, attributes)``;
    a new vertex is filled when both ends of its edge are.
    """
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    filled = np.asarray(filled_per_vertex, dtype=bool)
    attrs = [np.asarray(a, dtype=float) for a in attributes]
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

        V, F, attrs, parent = subdivide_midpoint(V, F, attrs, split=split)
        filled = filled[parent[:, 0]] & filled[parent[:, 1]]
    return V, F, filled, attrs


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
        Base interpolation across the holes: ``"laplace"``, ``"bilaplace"``
        or ``"trilaplace"`` (reproduces cubic bending; holes span several
        cells, where a biharmonic fill sags on a bent sheet).
    band : float, default=None
        Half-width (uv units) of the fixed strip around the grid lines; None
        is one mean edge length.
    compensate : bool, default=True
        Constrain the base at every healthy vertex (its position less the
        consensus element), not only on the grid lines, so a hole's base is
        interpolated from its rim (see
        :func:`~regrid.applications.decomposition.element_compensated`).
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
    filled = _check_mask(filled_per_vertex, len(V), "filled_per_vertex", caller)
    frame = as_lattice_frame(structure, caller)
    if len(frame.uv) != len(V):
        _checks._fail("structure", caller, f"a detection of this mesh ({len(V)} vertices)", f"one of {len(frame.uv)} vertices")
    refine = _checks.check_bool(refine, "refine", caller)
    compensate = _checks.check_bool(compensate, "compensate", caller)
    progress = as_progress(progress)
    healthy_faces = ~filled[F].all(axis=1)
    E = unique_edges(F[healthy_faces]) if np.any(healthy_faces) else unique_edges(F)
    h = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())
    if feather is None:
        feather = 2.0 * h
    feather = _checks.check_float(feather, "feather", caller, min=0.0)
    progress(0.02, "flattened coordinates of the fill")
    uv = _extend_uv(V, F, frame.uv)
    V1, F1, filled1 = V, F, filled
    if refine:
        V1, F1, filled1, (uv,) = refine_filled(V, F, filled, edge_length=h, attributes=(uv,))
    frame1 = _make_frame(uv, frame.generators, frame.origin, frame.node_ij, frame.node_uv, frame.validated, caller)
    progress(0.1, "decomposition")
    dec = decompose(
        V1, F1, frame1, method=method, band=band, exclude_per_vertex=filled1,
        progress=subprogress(progress, 0.1, 0.9),
    )
    if compensate:
        dec = element_compensated(V1, F1, dec, ~filled1)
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
