"""Base/detail decomposition over a detected lattice, and the consensus element.

This module is the shared base of the applications (paper section 4,
"Geometry substitution"): detail substitution, scan completion,
super-resolution and structural correspondence all import it and its
sibling modules below (the shared modules), never each other.

A surface is split into a smooth *base* and a scalar *detail*, the
displacement of each vertex along the base normal. The base is obtained, as in
the paper, by solving a Laplace-type equation for the surface coordinates with
the grid lines (vertices near the borders between lattice cells) as boundary
conditions. The *consensus element* is the detail sampled in cell coordinates
(position relative to the cell's node, in the lattice frame) and robustly
averaged (median) over the validated nodes.

Everything works on a :class:`LatticeFrame`, a small input type holding the
pieces of a detection the applications need (flattened coordinates, the
lattice and its nodes); :func:`lattice_frame` builds one from a
:class:`regrid.result.RegularityResult`, and tests may build one from a known
ground truth.

The pieces live in sibling modules: :mod:`.frames` (the input type and
lattice coordinates), :mod:`.elements` (elements and stamps),
:mod:`.base_surface` (the Laplace-type solves), :mod:`.consensus` (the
consensus element), :mod:`.subdivision` and :mod:`.sampling`; this module
re-exports their public names.
"""

from dataclasses import dataclass, field

import numpy as np

from .. import _checks
from .._progress import as_progress
from ..errors import IncompatibleLatticesError, InvalidElementError, NoGridError
from ..mesh import boundary_edges, mean_edge_length, taubin_smooth, unique_edges, vertex_normals
from .base_surface import BASE_METHODS, cotan_laplacian, extend_uv, solve_base
from .consensus import consensus_element, node_shifts, off_support, pooled_consensus
from .elements import ELEMENT_STAMPS, Element, evaluate_element, image_element, stamp_element
from .frames import (LatticeFrame, as_lattice_frame, cell_geometry, grid_line_distance, lattice_coordinates,
                            lattice_frame, lattice_to_uv, replace_frame)
from .sampling import point_to_surface_distance, sample_surface
from .subdivision import subdivide_midpoint

__all__ = [
    "NoGridError",
    "IncompatibleLatticesError",
    "InvalidElementError",
    "LatticeFrame",
    "Element",
    "Decomposition",
    "lattice_frame",
    "as_lattice_frame",
    "lattice_coordinates",
    "lattice_to_uv",
    "decompose",
    "evaluate_element",
    "stamp_element",
    "image_element",
    "ELEMENT_STAMPS",
    "point_to_surface_distance",
    "element_compensated",
    "apply_element",
    "subdivide_midpoint",
    "sample_surface",
    "default_resolution",
]


@dataclass(frozen=True)
class Decomposition:
    """Output of :func:`decompose`: base, detail and consensus element.

    Attributes
    ----------
    base : (n, 3) float64 ndarray
        The smooth base surface (same connectivity as the input).
    normals : (n, 3) float64 ndarray
        Unit normals of the base, oriented like the input's.
    detail : (n,) float64 ndarray
        Normal displacement ``(V - base) . normals``.
    alpha : (n, 2) float64 ndarray
        Continuous lattice coordinates of every vertex.
    cell : (n, 2) int64 ndarray
        Lattice index of each vertex's cell (``round(alpha)``).
    offset : (n, 2) float64 ndarray
        Cell coordinates ``alpha - cell`` in ``[-0.5, 0.5]``.
    node_per_vertex : (n,) int64 ndarray
        Row of the validated node whose cell holds the vertex, -1 if none.
    in_lattice : (n,) bool ndarray
        Vertex cell lies within the index range of the validated nodes.
    fixed : (n,) bool ndarray
        Vertices used as boundary conditions of the base.
    element : Element
        Consensus element (median of the validated nodes' details).
    edge_length : float
        Mean edge length of the mesh.
    uv : (n, 2) float64 ndarray
        Flattened coordinates of every vertex (the frame's, extended to
        vertices it left out).
    frame : LatticeFrame
        The lattice frame of the decomposition, on ``uv``.
    method : str
        Base interpolation, ``"laplace"``, ``"bilaplace"`` or ``"trilaplace"``.
    info : dict
        Diagnostics only (``band``, ``resolution``, ``uv_edge_length``, ...).
    """

    base: np.ndarray
    normals: np.ndarray
    detail: np.ndarray
    alpha: np.ndarray
    cell: np.ndarray
    offset: np.ndarray
    node_per_vertex: np.ndarray
    in_lattice: np.ndarray
    fixed: np.ndarray
    element: Element
    edge_length: float
    uv: np.ndarray
    frame: LatticeFrame
    method: str
    info: dict = field(default_factory=dict)


def _orient(normals, reference):
    flip = np.einsum("ij,ij->i", normals, reference) < 0
    if np.count_nonzero(flip) > len(flip) / 2:
        return -normals
    return normals


def default_resolution(frame, edge_length):
    """Samples per cell side: about two per edge length, in [8, 256]."""
    cell = float(np.linalg.norm(frame.generators, axis=1).max())
    return int(np.clip(np.ceil(2.0 * cell / edge_length), 8, 256))


def decompose(
    V,
    F,
    structure,
    *,
    method="bilaplace",
    band=None,
    n_smooth=2,
    exclude_per_vertex=None,
    resolution=None,
    align_nodes=True,
    fix_off_element=True,
    pool_cells=False,
    progress=None,
):
    """Split a surface into a smooth base and normal detail over its lattice.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    structure : LatticeFrame or RegularityResult
        The detected lattice of this mesh (see :func:`lattice_frame`).
    method : str, default="bilaplace"
        ``"laplace"``: harmonic interpolation of the coordinates from the grid
        lines (the paper); ``"bilaplace"``: biharmonic, which also reproduces
        the bending of the base inside a cell (no sag on curved sheets);
        ``"trilaplace"``: minimises the Dirichlet energy of the Laplacian,
        reproducing cubic patches (for regions larger than a cell).
    band : float, default=None
        Half-width (uv units) of the strip around each grid line whose
        vertices are fixed; None is one mean edge length.
    n_smooth : int, default=2
        Taubin smoothing steps applied to the vertices outside the validated
        cells, which are fixed as they are (light global smoothing).
    exclude_per_vertex : (n,) bool array_like, default=None
        Vertices whose geometry is not trusted (e.g. filled holes): never
        fixed, never used for the consensus element.
    resolution : int, default=None
        Samples per cell side of the consensus element, in [8, 1024]; None
        takes about two per edge length.
    pool_cells : bool, default=False
        Build the final consensus element from the samples of all kept
        cells pooled in cell coordinates (Gaussian-weighted local mean over
        the nearest pooled samples, width their mean spacing) instead of the
        median of per-cell interpolations; cells whose detail departs from
        the median element by over three times the typical cell's residual
        are left out. The pooled samples are ``sqrt(cells)`` times denser
        than one cell's, so the element is sharper than the mesh (its
        resolution follows, when `resolution` is None).
        Register every element against the consensus and move its node by
        the sub-cell shift found (two Gauss-Newton rounds), so elements are
        placed and averaged at sub-pixel accuracy.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    Decomposition

    Raises
    ------
    NoGridError
        When the structure holds no grid.
    InvalidMeshError
        For unusable mesh arrays.
    InvalidParameterError
        For an out-of-range option or a `structure` of the wrong size.

    Notes
    -----
    Paper section 4, "Geometry substitution": the low-frequency surface is
    obtained by solving the Laplace equation for the surface coordinates with
    the grid lines as boundary conditions. The Laplacian uses cotangent
    weights of the flattened mesh, so a flat sheet is reproduced exactly.
    """
    caller = "decompose"
    V, F = _checks.check_mesh(V, F, caller)
    frame = as_lattice_frame(structure, caller)
    if len(frame.uv) != len(V):
        _checks.raise_parameter_error("structure", caller, f"a detection of this mesh ({len(V)} vertices)",
                                      f"one of {len(frame.uv)} vertices")
    method = _checks.check_choice(method, "method", caller, BASE_METHODS)
    n_smooth = _checks.check_int(n_smooth, "n_smooth", caller, min=0)
    align_nodes = _checks.check_bool(align_nodes, "align_nodes", caller)
    fix_off_element = _checks.check_bool(fix_off_element, "fix_off_element", caller)
    h = mean_edge_length(V, F)
    exclude = check_vertex_mask(exclude_per_vertex, len(V), "exclude_per_vertex", caller)
    progress = as_progress(progress)
    uv = extend_uv(V, F, frame.uv)
    frame = replace_frame(frame, caller, uv=uv)
    h_uv = uv_edge_length(uv, F)
    band = h_uv if band is None else _checks.check_float(band, "band", caller, min=0.0, min_exclusive=True)
    pool_cells = _checks.check_bool(pool_cells, "pool_cells", caller)
    user_resolution = resolution
    if resolution is None:
        resolution = default_resolution(frame, h_uv)
    resolution = _checks.check_int(resolution, "resolution", caller, min=8, max=1024)
    progress(0.05, "lattice coordinates")
    alpha = lattice_coordinates(frame)
    cell, offset, node, in_lattice = cell_geometry(frame, alpha)
    progress(0.2, "base")
    grid_line = grid_line_distance(frame, alpha) <= band
    in_cell = (node >= 0) | (in_lattice & exclude)
    border = np.zeros(len(V), dtype=bool)
    border[boundary_edges(F).ravel()] = True
    fixed = ~exclude & (~in_cell | grid_line | border)
    smooth = taubin_smooth(V, F, n_smooth) if n_smooth > 0 else V
    values = np.where((fixed & ~in_cell)[:, None], smooth, V)
    L, area = cotan_laplacian(uv, F)
    base = solve_base(L, area, fixed, values, method, smooth, border)
    progress(0.7, "detail")
    normals = _orient(vertex_normals(base, F), vertex_normals(V, F))
    detail = np.einsum("ij,ij->i", V - base, normals)
    values = np.where(~exclude, detail, np.nan)
    from scipy.interpolate import LinearNDInterpolator  # here, not at every `regrid` start (~0.2 s)

    interpolator = LinearNDInterpolator(uv, values)
    element = consensus_element(detail, node, ~exclude, frame, resolution, caller, interpolator)
    if align_nodes:
        # Register each element against the consensus, move its node by the
        # shift found (the detection's nodes are only pixel-accurate), and
        # rebuild the cell coordinates and the consensus; the base is kept.
        for it in range(2):
            progress(0.8 + 0.1 * it, "aligning nodes")
            shift = node_shifts(detail, offset, node, ~exclude, element, len(frame.node_ij))
            shift -= shift[frame.validated].mean(axis=0)  # the lattice as a whole stays put
            node_uv = lattice_to_uv(frame, frame.node_ij - shift)
            frame = replace_frame(frame, caller, node_uv=node_uv)
            alpha = lattice_coordinates(frame)
            cell, offset, node, in_lattice = cell_geometry(frame, alpha)
            element = consensus_element(detail, node, ~exclude, frame, resolution, caller, interpolator)
    if fix_off_element:
        # Second base: grid lines plus every trusted in-cell vertex off the
        # element's support, with the cells of the final (aligned) nodes.
        progress(0.95, "base off the elements")
        in_cell = (node >= 0) | (in_lattice & exclude)
        off = (node >= 0) & ~exclude & off_support(element, offset, h_uv)
        grid_line = grid_line_distance(frame, alpha) <= band
        fixed = ~exclude & (~in_cell | grid_line | border | off)
        values = np.where((fixed & ~in_cell)[:, None], smooth, V)
        base = solve_base(L, area, fixed, values, method, smooth, border)
        normals = _orient(vertex_normals(base, F), vertex_normals(V, F))
        detail = np.einsum("ij,ij->i", V - base, normals)
        interpolator = LinearNDInterpolator(uv, np.where(~exclude, detail, np.nan))
        element = consensus_element(detail, node, ~exclude, frame, resolution, caller, interpolator)
    if pool_cells:
        element = pooled_consensus(detail, offset, node, ~exclude, element, frame,
                                    None if user_resolution is None else resolution)
    progress(1.0, "done")
    return Decomposition(
        base=base, normals=normals, detail=detail, alpha=alpha, cell=cell, offset=offset,
        node_per_vertex=node, in_lattice=in_lattice, fixed=fixed, element=element, edge_length=h,
        uv=uv, frame=frame, method=method, info={"band": band, "resolution": resolution, "uv_edge_length": h_uv},
    )


def element_compensated(V, F, decomposition, trusted_per_vertex, *, method=None):
    """Re-solve the base with every trusted vertex as a boundary condition.

    A trusted vertex in a validated cell is fixed at ``V - normals * E(offset)``
    (its position less the consensus element ``E``), one outside at its
    position; the rest (e.g. filled holes) are interpolated like in
    :func:`decompose`. This constrains a hole's base right up to the hole's
    rim instead of the grid lines around it. The detail of the returned
    decomposition is, by construction, the consensus element on trusted
    in-cell vertices, so use it only to fill untrusted regions.

    ``method`` (``"laplace"``, ``"bilaplace"`` or ``"trilaplace"``) is the
    interpolation of the untrusted regions; None keeps the decomposition's.
    """
    dec = decomposition
    method = dec.method if method is None else _checks.check_choice(
        method, "method", "element_compensated", BASE_METHODS)
    V = np.asarray(V, dtype=float)
    trusted = np.asarray(trusted_per_vertex, dtype=bool)
    in_cell = trusted & (dec.node_per_vertex >= 0)
    E = np.zeros(len(V))
    E[in_cell] = evaluate_element(dec.element, dec.offset[in_cell])
    values = V - dec.normals * E[:, None]
    values = np.where((trusted & ~in_cell & ~dec.fixed)[:, None], dec.base, values)
    values = np.where((dec.fixed & ~in_cell)[:, None], dec.base, values)
    fixed = trusted | dec.fixed
    uv = dec.uv
    L, area = cotan_laplacian(uv, F)
    border = np.zeros(len(V), dtype=bool)
    border[boundary_edges(F).ravel()] = True
    base = solve_base(L, area, fixed, values, method, dec.base, border)
    normals = _orient(vertex_normals(base, F), dec.normals)
    detail = np.einsum("ij,ij->i", V - base, normals)
    return Decomposition(
        base=base, normals=normals, detail=detail, alpha=dec.alpha, cell=dec.cell, offset=dec.offset,
        node_per_vertex=dec.node_per_vertex, in_lattice=dec.in_lattice, fixed=fixed, element=dec.element,
        edge_length=dec.edge_length, uv=dec.uv, frame=dec.frame, method=dec.method,
        info=dict(dec.info, compensated=True, fill_method=method),
    )


def uv_edge_length(uv, F):
    E = unique_edges(F)
    d = np.linalg.norm(uv[E[:, 0]] - uv[E[:, 1]], axis=1)
    d = d[np.isfinite(d)]
    return float(d.mean()) if len(d) else 1.0


def check_vertex_mask(mask, n, name, caller):
    if mask is None:
        return np.zeros(n, dtype=bool)
    m = np.asarray(mask)
    if m.shape != (n,) or m.dtype != bool:
        _checks.raise_parameter_error(name, caller, f"an ({n},) bool array",
                                      f"array of shape {m.shape} and dtype {m.dtype}")
    return m.copy()


def apply_element(decomposition, element, where, *, weight=None):
    """Vertices ``base + normals * element(offset)`` where ``where``, unchanged... elsewhere.

    Returns the displaced positions of all vertices from the base (the caller
    blends them with the original where ``where`` is False).
    """
    h = np.zeros(len(decomposition.base))
    ok = where & np.all(np.isfinite(decomposition.offset), axis=1)
    h[ok] = evaluate_element(element, decomposition.offset[ok])
    if weight is not None:
        h = h * weight
    return decomposition.base + decomposition.normals * h[:, None]
