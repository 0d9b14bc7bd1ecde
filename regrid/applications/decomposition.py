"""Base/detail decomposition over a detected lattice, and the consensus element.

This module is the shared base of the applications (paper section 4,
"Geometry substitution"): detail substitution, scan completion,
super-resolution and structural correspondence all import it, and it is the
only application module another application module may import.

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

Cell coordinates
----------------
The lattice frame maps lattice coordinates ``alpha`` (2,) to the flattened
domain by ``uv(alpha) = origin + alpha @ generators + D(alpha)``, where ``D``
interpolates (piecewise linearly over the node indices) the offset of every
refined node from its ideal position. A vertex lies in the cell of node
``round(alpha)``; its cell coordinates ``s = alpha - round(alpha)`` lie in
``[-0.5, 0.5)^2``, ``s = 0`` at the node. An element is a height field over
``s``: :class:`Element` ``heights[r, c]`` is the height at
``s = ((c + 0.5) / R - 0.5, (r + 0.5) / R - 0.5)`` (columns along ``t1``, rows
along ``t2``), interpolated bilinearly and periodically in between.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.interpolate import LinearNDInterpolator
from scipy.ndimage import binary_dilation, map_coordinates
from scipy.spatial import cKDTree

from .. import _checks
from .._progress import as_progress
from ..errors import IncompatibleLatticesError, InvalidElementError, InvalidParameterError, NoGridError  # noqa: F401 (re-exported)
from ..mesh import boundary_edges, mean_edge_length, taubin_smooth, unique_edges, vertex_normals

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
    "STAMPS",
    "point_to_surface_distance",
    "element_compensated",
    "apply_element",
    "subdivide_midpoint",
    "sample_surface",
    "default_resolution",
]

#: Built-in stamps of :func:`stamp_element`.
STAMPS = ("bump", "dimple", "cross", "ring")

_METHODS = ("laplace", "bilaplace", "trilaplace")


# ---------------------------------------------------------------------------
# Input type
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class LatticeFrame:
    """The pieces of a detection the applications use.

    Attributes
    ----------
    uv : (n, 2) float64 ndarray
        Flattened coordinates of every vertex (NaN where not flattened).
    generators : (2, 2) float64 ndarray
        Lattice generators, rows ``t1, t2`` in uv units.
    origin : (2,) float64 ndarray
        uv of the ideal lattice node ``ij = (0, 0)``.
    node_ij : (k, 2) int64 ndarray
        Lattice indices of the grid nodes.
    node_uv : (k, 2) float64 ndarray
        Refined uv positions of the nodes.
    validated : (k,) bool ndarray
        Nodes whose element was validated; only their cells carry elements.
    """

    uv: np.ndarray
    generators: np.ndarray
    origin: np.ndarray
    node_ij: np.ndarray
    node_uv: np.ndarray
    validated: np.ndarray
    _warp: object = field(default=None, repr=False, compare=False)

    @property
    def spacing(self):
        """float: the shortest generator length (uv units)."""
        return float(np.linalg.norm(self.generators, axis=1).min())


def _make_frame(uv, generators, origin, node_ij, node_uv, validated, caller):
    uv = np.asarray(uv, dtype=np.float64)
    G = np.asarray(generators, dtype=np.float64)
    origin = np.asarray(origin, dtype=np.float64).reshape(-1)
    node_ij = np.asarray(node_ij)
    node_uv = np.asarray(node_uv, dtype=np.float64)
    validated = np.asarray(validated, dtype=bool)
    if uv.ndim != 2 or uv.shape[1] != 2:
        _checks._fail("uv", caller, "an (n, 2) float array", f"array of shape {uv.shape}")
    if G.shape != (2, 2) or not np.all(np.isfinite(G)) or abs(np.linalg.det(G)) <= 1e-12 * max(
        np.abs(G).max(), 1e-300
    ) ** 2:
        _checks._fail("generators", caller, "a finite (2, 2) array of independent rows", G.tolist())
    if origin.shape != (2,) or not np.all(np.isfinite(origin)):
        _checks._fail("origin", caller, "a finite (2,) array", origin.tolist())
    if node_ij.ndim != 2 or node_ij.shape[1] != 2 or not np.issubdtype(node_ij.dtype, np.integer):
        _checks._fail("node_ij", caller, "a (k, 2) int array", f"array of shape {node_ij.shape}")
    if node_uv.shape != node_ij.shape:
        _checks._fail("node_uv", caller, f"a {node_ij.shape} float array", f"array of shape {node_uv.shape}")
    if validated.shape != (len(node_ij),):
        _checks._fail("validated", caller, f"a ({len(node_ij)},) bool array", f"array of shape {validated.shape}")
    return LatticeFrame(uv, G, origin, node_ij.astype(np.int64), node_uv, validated)


def lattice_frame(result, *, grid=0):
    """Take the pieces the applications need from a detection result.

    Parameters
    ----------
    result : RegularityResult
        Output of :func:`regrid.detect_regularity` on the mesh to process.
    grid : int, default=0
        Which of ``result.grids`` to use.

    Returns
    -------
    LatticeFrame

    Raises
    ------
    NoGridError
        When ``result`` detected no grid.
    InvalidParameterError
        When `grid` is out of range.
    """
    caller = "lattice_frame"
    if not getattr(result, "detected", False) or not result.grids:
        reason = getattr(result, "reason", "") or "no reason given"
        raise NoGridError(f"{caller}: the detection found no grid to work on ({reason}).")
    grid = _checks.check_int(grid, "grid", caller, min=0, max=len(result.grids) - 1)
    g = result.grids[grid]
    if grid < len(result.elements):
        validated = np.asarray(result.elements[grid].validated, dtype=bool)
    else:
        validated = np.ones(len(g.ij), dtype=bool)
    return _make_frame(result.flattening.uv, g.generators, g.origin, g.ij, g.uv, validated, caller)


def as_lattice_frame(structure, caller, name="structure"):
    """``structure`` (LatticeFrame or RegularityResult) -> LatticeFrame, with checks."""
    if isinstance(structure, LatticeFrame):
        frame = _make_frame(
            structure.uv, structure.generators, structure.origin, structure.node_ij,
            structure.node_uv, structure.validated, caller,
        )
    elif hasattr(structure, "grids") and hasattr(structure, "flattening"):
        frame = lattice_frame(structure)
    else:
        _checks._fail(name, caller, "a LatticeFrame or a RegularityResult", type(structure).__name__)
    if np.count_nonzero(frame.validated) == 0:
        raise NoGridError(f"{caller}: the grid has no validated node, so no element to work with.")
    return frame


# ---------------------------------------------------------------------------
# Lattice coordinates
# ---------------------------------------------------------------------------


class _Warp:
    """Piecewise-linear offset ``D(alpha)`` of refined nodes from the ideal lattice."""

    def __init__(self, frame):
        ideal = frame.origin + frame.node_ij @ frame.generators
        offset = frame.node_uv - ideal
        self.mean = offset.mean(axis=0) if len(offset) else np.zeros(2)
        self.linear = None
        ij = frame.node_ij.astype(float)
        if len(ij) >= 3 and np.linalg.matrix_rank(ij - ij.mean(axis=0)) == 2:
            self.linear = LinearNDInterpolator(ij, offset)
            self.tree = cKDTree(ij)
            self.offset = offset

    def __call__(self, alpha):
        alpha = np.atleast_2d(alpha)
        if self.linear is None:
            return np.broadcast_to(self.mean, alpha.shape).copy()
        D = self.linear(alpha)
        bad = ~np.isfinite(D[:, 0])
        if np.any(bad):
            _, nearest = self.tree.query(alpha[bad])
            D[bad] = self.offset[nearest]
        return D


def _warp(frame):
    if frame._warp is None:
        object.__setattr__(frame, "_warp", _Warp(frame))
    return frame._warp


def lattice_to_uv(frame, alpha):
    """(k, 2) lattice coordinates -> (k, 2) uv, following the refined nodes."""
    alpha = np.asarray(alpha, dtype=float).reshape(-1, 2)
    return frame.origin + alpha @ frame.generators + _warp(frame)(alpha)


def lattice_coordinates(frame, uv=None, *, n_iterations=8):
    """(k, 2) uv (default: the frame's vertices) -> (k, 2) continuous lattice coordinates.

    Inverts :func:`lattice_to_uv` by fixed-point iteration; NaN uv stay NaN.
    """
    uv = frame.uv if uv is None else np.asarray(uv, dtype=float).reshape(-1, 2)
    Ginv = np.linalg.inv(frame.generators)
    alpha = np.full(uv.shape, np.nan)
    ok = np.all(np.isfinite(uv), axis=1)
    target = uv[ok] - frame.origin
    a = target @ Ginv
    warp = _warp(frame)
    for _ in range(int(n_iterations)):
        a = (target - warp(a)) @ Ginv
    alpha[ok] = a
    return alpha


def _cell_lookup(frame, cells, node_mask):
    """Row of the node (among ``node_mask``) whose index equals each cell, -1 if none."""
    ij = frame.node_ij[node_mask]
    rows = np.flatnonzero(node_mask)
    out = np.full(len(cells), -1, dtype=np.int64)
    if len(ij) == 0:
        return out
    lo = ij.min(axis=0) - 1
    span = ij.max(axis=0) - lo + 2
    table = np.full(int(span[0] * span[1]), -1, dtype=np.int64)
    table[(ij[:, 0] - lo[0]) * span[1] + (ij[:, 1] - lo[1])] = rows
    rel = cells - lo
    inside = np.all((rel >= 0) & (rel < span), axis=1)
    out[inside] = table[rel[inside, 0] * span[1] + rel[inside, 1]]
    return out


# ---------------------------------------------------------------------------
# Elements
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Element:
    """A structural element: a height field (mesh units) over one lattice cell.

    Attributes
    ----------
    heights : (R, R) float64 ndarray
        ``heights[r, c]`` at cell coordinates ``((c + 0.5)/R - 0.5, (r + 0.5)/R - 0.5)``.
    generators : (2, 2) float64 ndarray
        Lattice the element was sampled in (uv units); applying it to another
        lattice stretches it to that lattice's cell, heights unchanged.
    n_nodes : int
        Number of elements averaged into it (0 for a stamp or image).
    spread : (R, R) float64 ndarray
        Median absolute deviation across the averaged elements, lower is
        better (zeros for a stamp or image).
    """

    heights: np.ndarray
    generators: np.ndarray
    n_nodes: int = 0
    spread: np.ndarray | None = None

    @property
    def resolution(self):
        """int: samples per cell side."""
        return int(self.heights.shape[0])

    @property
    def amplitude(self):
        """float: the height of largest magnitude, signed."""
        k = int(np.argmax(np.abs(self.heights)))
        return float(self.heights.flat[k])


def _check_element(element, caller, name="element"):
    if not isinstance(element, Element):
        _checks._fail(name, caller, "an Element (see stamp_element, image_element, decompose)", type(element).__name__)
    H = np.asarray(element.heights)
    if H.ndim != 2 or H.shape[0] != H.shape[1] or H.shape[0] < 2:
        raise InvalidElementError(f"{caller}: element heights must be an (R, R) array with R >= 2; got shape {H.shape}.")
    if not np.all(np.isfinite(H)):
        raise InvalidElementError(f"{caller}: element heights contain NaN or infinite values.")
    return element


def evaluate_element(element, offset):
    """Heights of ``element`` at (k, 2) cell coordinates (periodic, bilinear)."""
    H = np.asarray(element.heights, dtype=float)
    R = H.shape[0]
    offset = np.asarray(offset, dtype=float).reshape(-1, 2)
    col = (offset[:, 0] + 0.5) * R - 0.5
    row = (offset[:, 1] + 0.5) * R - 0.5
    return map_coordinates(H, [row, col], order=1, mode="grid-wrap")


def _cell_sample_offsets(R):
    c = (np.arange(R) + 0.5) / R - 0.5
    s1, s2 = np.meshgrid(c, c)  # s1 varies along columns, s2 along rows
    return np.stack([s1.ravel(), s2.ravel()], axis=1)


def _cos2_profile(t):
    t = np.clip(t, 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * t))


def stamp_element(kind, generators, *, height, radius=0.3, resolution=64):
    """A built-in element: a bump, dimple, cross or ring centred on the node.

    Parameters
    ----------
    kind : str
        One of :data:`STAMPS`: ``"bump"`` (raised cos^2 cap), ``"dimple"``
        (the sunken cap), ``"cross"`` (two ridges along ``t1`` and ``t2``),
        ``"ring"`` (an annular ridge).
    generators : (2, 2) float array_like
        The lattice the element is for (uv units).
    height : float
        Peak height in mesh units (> 0; a dimple goes down by it).
    radius : float, default=0.3
        Support radius as a fraction of the shortest generator, in (0, 0.5].
    resolution : int, default=64
        Samples per cell side, in [8, 1024].

    Returns
    -------
    Element

    Raises
    ------
    InvalidParameterError
        For an unknown `kind` or an out-of-range value.
    """
    caller = "stamp_element"
    kind = _checks.check_choice(kind, "kind", caller, STAMPS)
    height = _checks.check_float(height, "height", caller, min=0.0, min_exclusive=True)
    radius = _checks.check_float(radius, "radius", caller, min=0.0, max=0.5, min_exclusive=True)
    R = _checks.check_int(resolution, "resolution", caller, min=8, max=1024)
    G = _check_generators(generators, caller)
    r = radius * float(np.linalg.norm(G, axis=1).min())
    s = _cell_sample_offsets(R)
    p = s @ G
    d = np.linalg.norm(p, axis=1)
    if kind in ("bump", "dimple"):
        h = _cos2_profile(d / r)
        if kind == "dimple":
            h = -h
    elif kind == "ring":
        r0, w = 0.65 * r, 0.35 * r
        h = _cos2_profile(np.abs(d - r0) / w)
    else:  # cross: ridges along the generator directions, width 0.3 r, length r
        h = np.zeros(len(p))
        for k in range(2):
            e = G[k] / np.linalg.norm(G[k])
            along = p @ e
            across = np.linalg.norm(p - along[:, None] * e, axis=1)
            h = np.maximum(h, _cos2_profile(across / (0.3 * r)) * _cos2_profile(np.maximum(np.abs(along) - 0.7 * r, 0) / (0.3 * r)))
    return Element(height * h.reshape(R, R), G, 0, np.zeros((R, R)))


def image_element(heights, size, generators, *, resolution=None):
    """An element from a height image of known physical size (e.g. a CAD model).

    Parameters
    ----------
    heights : (h, w) float array_like
        Heights in mesh units; ``heights[row, col]``, centred on the node, columns
        along ``t1``, rows along the in-plane perpendicular towards ``t2``.
    size : (2,) float tuple
        Physical ``(width, height)`` of the image in mesh units (> 0); zero
        height is used outside it.
    generators : (2, 2) float array_like
        The lattice the element is for (uv units).
    resolution : int, default=None
        Samples per cell side, in [8, 1024]; None takes about two samples per
        image pixel.

    Returns
    -------
    Element

    Raises
    ------
    InvalidParameterError
        For a wrongly shaped image or size.
    InvalidElementError
        For non-finite heights.
    """
    caller = "image_element"
    img = np.asarray(heights, dtype=float)
    if img.ndim != 2 or min(img.shape) < 2:
        _checks._fail("heights", caller, "an (h, w) float array with h, w >= 2", f"array of shape {img.shape}")
    if not np.all(np.isfinite(img)):
        raise InvalidElementError(f"{caller}: the height image contains NaN or infinite values.")
    try:
        width, tall = (float(x) for x in size)
    except (TypeError, ValueError):
        _checks._fail("size", caller, "a pair of positive floats", size)
    if not (width > 0 and tall > 0 and np.isfinite(width) and np.isfinite(tall)):
        _checks._fail("size", caller, "a pair of positive floats", size)
    G = _check_generators(generators, caller)
    if resolution is None:
        cell = float(np.linalg.norm(G, axis=1).max())
        pixel = min(width / img.shape[1], tall / img.shape[0])
        resolution = int(np.clip(np.ceil(2 * cell / pixel), 8, 1024))
    R = _checks.check_int(resolution, "resolution", caller, min=8, max=1024)
    p = _cell_sample_offsets(R) @ G
    e1 = G[0] / np.linalg.norm(G[0])
    e2 = np.array([-e1[1], e1[0]])
    if np.dot(e2, G[1]) < 0:
        e2 = -e2
    x, y = p @ e1, p @ e2
    col = (x / width + 0.5) * img.shape[1] - 0.5
    row = (y / tall + 0.5) * img.shape[0] - 0.5
    h = map_coordinates(img, [row, col], order=1, mode="constant", cval=0.0)
    return Element(h.reshape(R, R), G, 0, np.zeros((R, R)))


def _check_generators(generators, caller):
    try:
        G = np.asarray(generators, dtype=float)
    except (TypeError, ValueError):
        _checks._fail("generators", caller, "a finite (2, 2) array of independent rows", generators)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)) or abs(np.linalg.det(G)) <= 1e-12 * max(np.abs(G).max(), 1e-300) ** 2:
        _checks._fail("generators", caller, "a finite (2, 2) array of independent rows", np.asarray(generators).tolist())
    return G


# ---------------------------------------------------------------------------
# Laplace-type base
# ---------------------------------------------------------------------------


def _cotan_laplacian(X, F):
    """Cotangent stiffness (n, n), positive semi-definite, and lumped areas (n,)."""
    X = np.asarray(X, dtype=float)
    if X.shape[1] == 2:
        X = np.concatenate([X, np.zeros((len(X), 1))], axis=1)
    n = len(X)
    W = np.zeros(0)
    rows, cols, vals = [], [], []
    area = np.zeros(n)
    for k in range(3):
        i, j, o = F[:, (k + 1) % 3], F[:, (k + 2) % 3], F[:, k]
        a, b = X[i] - X[o], X[j] - X[o]
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        # Degenerate (zero-area) triangles carry no stiffness.
        ok = cross > 1e-12 * np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
        cot = np.where(ok, np.einsum("ij,ij->i", a, b) / np.where(ok, cross, 1.0), 0.0)
        rows.append(i)
        cols.append(j)
        vals.append(0.5 * cot)
    tri = 0.5 * np.linalg.norm(np.cross(X[F[:, 1]] - X[F[:, 0]], X[F[:, 2]] - X[F[:, 0]]), axis=1)
    for k in range(3):
        np.add.at(area, F[:, k], tri / 3.0)
    rows = np.concatenate(rows)
    cols = np.concatenate(cols)
    vals = np.concatenate(vals)
    W = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    W = W + W.T
    # Negative weights (obtuse triangles) are kept: the cotangent matrix is
    # the P1 finite-element stiffness, positive semi-definite regardless, and
    # clamping would break its exactness on linear functions.
    L = sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W
    return L.tocsr(), np.maximum(area, 1e-12 * max(area.max(), 1e-300))


def _solve_base(L, area, fixed, values, method, guide, border=None):
    """Harmonic / biharmonic interpolation of ``values`` from the ``fixed`` vertices.

    A tiny pull towards ``guide`` keeps components without fixed vertices
    solvable. The biharmonic energy sums the squared Laplacian over the
    non-``border`` vertices only: at the mesh border the cotangent Laplacian
    of a linear function is not zero (boundary flux), so including those rows
    would bend planes.
    """
    free = ~fixed
    X = np.array(values, dtype=float)
    if not np.any(free):
        return X
    if method == "laplace":
        Q = L
    else:
        inv_area = 1.0 / area if border is None else np.where(border, 0.0, 1.0 / area)
        A = sp.diags(inv_area) @ L  # pointwise Laplacian, zero on border rows
        if method == "bilaplace":
            Q = (L.T @ A).tocsr()
        else:  # Dirichlet energy of the Laplacian: reproduces cubic patches
            Q = (A.T @ L @ A).tocsr()
    M = sp.diags(area).tocsr()
    scale = abs(Q.diagonal()).mean() / max(area.mean(), 1e-300)
    eps = 1e-8 * scale
    Qff = (Q[free][:, free] + eps * M[free][:, free]).tocsc()
    rhs = -(Q[free][:, fixed] @ X[fixed]) + eps * (M[free][:, free] @ guide[free])
    solve = spla.factorized(Qff)
    for d in range(X.shape[1]):
        X[free, d] = solve(np.ascontiguousarray(rhs[:, d]))
    return X


def _extend_uv(V, F, uv):
    """Fill NaN uv by harmonic interpolation over the 3D mesh from the finite ones."""
    bad = ~np.all(np.isfinite(uv), axis=1)
    if not np.any(bad):
        return uv
    if np.all(bad):
        raise NoGridError("the flattening covers no vertex of the mesh.")
    L, area = _cotan_laplacian(V, F)
    guide = np.where(bad[:, None], 0.0, uv)
    guide[bad] = np.nanmean(uv, axis=0)
    return _solve_base(L, area, ~bad, guide, "laplace", guide)


# ---------------------------------------------------------------------------
# Decomposition
# ---------------------------------------------------------------------------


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
    info: dict = field(default_factory=dict)


def _cell_geometry(frame, alpha):
    cell = np.where(np.isfinite(alpha), np.round(alpha), 0).astype(np.int64)
    offset = np.where(np.isfinite(alpha), alpha - cell, np.nan)
    node = _cell_lookup(frame, cell, frame.validated)
    node[~np.all(np.isfinite(alpha), axis=1)] = -1
    ij = frame.node_ij[frame.validated]
    in_lattice = np.all((cell >= ij.min(axis=0)) & (cell <= ij.max(axis=0)), axis=1)
    in_lattice &= np.all(np.isfinite(alpha), axis=1)
    return cell, offset, node, in_lattice


def _grid_line_distance(frame, offset):
    """uv distance of each vertex to the nearest border of its cell."""
    G = frame.generators
    area = abs(np.linalg.det(G))
    h1 = area / np.linalg.norm(G[1])  # distance between lines parallel to t2
    h2 = area / np.linalg.norm(G[0])
    return np.minimum((0.5 - np.abs(offset[:, 0])) * h1, (0.5 - np.abs(offset[:, 1])) * h2)


def _consensus(detail, offset, node, use, frame, resolution, caller, interpolator=None):
    """Median over validated nodes of their detail resampled on the cell grid.

    Each node's detail is sampled at the R x R cell points by piecewise
    linear interpolation over the flattened vertices (untrusted vertices
    count as missing); nodes covering under 60 % of the best-covered node's
    samples (cut away, filled) are left out so they cannot bias the median.
    """
    R = resolution
    sel = use & np.isfinite(detail) & np.all(np.isfinite(frame.uv), axis=1)
    rows = np.flatnonzero(frame.validated)
    if not np.any(sel & (node >= 0)) or len(rows) == 0:
        raise InvalidElementError(f"{caller}: no vertex lies in a validated cell, so no consensus element exists.")
    if interpolator is None:
        values = np.where(sel, detail, np.nan)
        ok = np.all(np.isfinite(frame.uv), axis=1)
        interpolator = LinearNDInterpolator(frame.uv[ok], values[ok])
    s = _cell_sample_offsets(R)
    alpha = (frame.node_ij[rows][:, None, :] + s[None, :, :]).reshape(-1, 2)
    per_node = interpolator(lattice_to_uv(frame, alpha)).reshape(len(rows), R, R)
    coverage = np.isfinite(per_node).reshape(len(rows), -1).sum(axis=1)
    keep = coverage >= 0.6 * max(coverage.max(), 1)
    per_node = per_node[keep]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        heights = np.nanmedian(per_node, axis=0)
        spread = np.nanmedian(np.abs(per_node - heights), axis=0)
    heights = _fill_nan_periodic(heights)
    spread = _fill_nan_periodic(spread)
    return Element(heights, np.array(frame.generators, dtype=float), int(keep.sum()), spread)


def _pooled_consensus(detail, offset, node, use, reference, frame, h_uv, resolution, *, k=16):
    """Consensus element from the trusted in-cell samples of all cells pooled in cell coordinates.

    Cells are kept when their RMS residual against ``reference`` (the
    median element) is at most three times the median cell's; the height
    at each of the R x R cell points is the Gaussian-weighted mean of its
    ``k`` nearest pooled samples (periodic), with the mean pooled spacing as
    the width. R defaults to two samples per pooled spacing, in [8, 256].
    """
    sel = use & (node >= 0) & np.isfinite(detail) & np.all(np.isfinite(offset), axis=1)
    s, y, c = offset[sel], detail[sel], node[sel]
    r2 = (y - evaluate_element(reference, s)) ** 2
    n_nodes = len(frame.node_ij)
    count = np.bincount(c, minlength=n_nodes)
    rms = np.sqrt(np.bincount(c, weights=r2, minlength=n_nodes) / np.maximum(count, 1))
    counted = count >= max(10, 0.6 * count.max())
    if not np.any(counted):
        return reference
    good = counted & (rms <= 3.0 * np.median(rms[counted]) + 1e-12 * max(abs(reference.amplitude), 1e-300))
    keep = good[c]
    s, y = s[keep], y[keep]
    G = np.asarray(frame.generators, dtype=float)
    area = abs(np.linalg.det(G))
    spacing = np.sqrt(area / max(len(y), 1)) # pooled spacing, uv units
    cell = float(np.linalg.norm(G, axis=1).max())
    if resolution is None:
        resolution = int(np.clip(np.ceil(2.0 * cell / spacing), 8, 256))
    # periodic copies, then neighbours in uv-shaped cell coordinates (s @ G)
    shifts = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)], dtype=float)
    S = (s[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
    Y = np.tile(y, len(shifts))
    near = np.all(np.abs(S) <= 0.5 + 4.0 * spacing / max(cell, 1e-300) + 0.1, axis=1)
    S, Y = S[near], Y[near]
    q = _cell_sample_offsets(resolution)
    d, j = cKDTree(S @ G).query(q @ G, k=int(min(k, len(Y))))
    w = np.exp(-0.5 * (d / spacing) ** 2) + 1e-300
    heights = (np.sum(w * Y[j], axis=1) / np.sum(w, axis=1)).reshape(resolution, resolution)
    spread = evaluate_element(Element(reference.spread, G), q).reshape(resolution, resolution)
    return Element(heights, np.array(G), int(np.count_nonzero(good)), spread)


def _element_gradient(element):
    """(2, R, R) periodic derivatives of the heights along s1 (columns) and s2 (rows)."""
    H = np.asarray(element.heights, dtype=float)
    R = H.shape[0]
    d1 = (np.roll(H, -1, axis=1) - np.roll(H, 1, axis=1)) * (R / 2.0)
    d2 = (np.roll(H, -1, axis=0) - np.roll(H, 1, axis=0)) * (R / 2.0)
    return d1, d2


def _node_shifts(detail, offset, node, use, element, n_nodes, max_shift=0.25):
    """Per node, the cell-coordinate shift ``delta`` with ``detail ~ a E(s + delta)``.

    Gauss-Newton step of a least-squares registration of each validated
    node's detail against the consensus element (unknowns: amplitude ``a``
    and ``delta``); nodes with too few samples or an ill-posed fit get 0.
    """
    sel = use & (node >= 0) & np.isfinite(detail)
    s = offset[sel]
    E = evaluate_element(element, s)
    d1, d2 = _element_gradient(element)
    g1 = evaluate_element(Element(d1, element.generators), s)
    g2 = evaluate_element(Element(d2, element.generators), s)
    X = np.stack([E, g1, g2], axis=1)
    y = detail[sel]
    k = node[sel]
    A = np.zeros((n_nodes, 3, 3))
    b = np.zeros((n_nodes, 3))
    for p in range(3):
        b[:, p] = np.bincount(k, weights=X[:, p] * y, minlength=n_nodes)
        for q in range(3):
            A[:, p, q] = np.bincount(k, weights=X[:, p] * X[:, q], minlength=n_nodes)
    shift = np.zeros((n_nodes, 2))
    count = np.bincount(k, minlength=n_nodes)
    ok = (count >= 10) & (np.linalg.det(A) > 1e-12 * np.maximum(np.einsum("kii->k", A), 1e-300) ** 3)
    if np.any(ok):
        coef = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
        amp = coef[:, 0]
        good = amp > 0.2
        delta = np.where(good[:, None], coef[:, 1:] / np.where(good, amp, 1.0)[:, None], 0.0)
        rows = np.flatnonzero(ok)
        norm = np.linalg.norm(delta, axis=1, keepdims=True)
        shift[rows] = delta * np.minimum(1.0, max_shift / np.maximum(norm, 1e-300))
    return shift


def _off_support(element, offset, edge_length_uv, *, rel=0.01):
    """(n,) bool: cell coordinates where the element is zero, one edge length from its support.

    The support is where ``|heights| > rel * max|heights|``, dilated
    (periodically) by one edge length of the mesh in cell samples.
    """
    H = np.abs(np.asarray(element.heights, dtype=float))
    R = H.shape[0]
    peak = H.max()
    if peak <= 0:
        return np.ones(len(offset), dtype=bool)
    support = H > rel * peak
    cell = float(np.linalg.norm(element.generators, axis=1).max())
    k = int(np.ceil(edge_length_uv / (cell / R)))
    if k > 0:
        support = binary_dilation(np.pad(support, k, mode="wrap"), iterations=k)[k:-k, k:-k]
    ok = np.all(np.isfinite(offset), axis=1)
    out = np.zeros(len(offset), dtype=bool)
    col = (offset[ok, 0] + 0.5) * R - 0.5
    row = (offset[ok, 1] + 0.5) * R - 0.5
    out[ok] = map_coordinates(support.astype(float), [row, col], order=0, mode="grid-wrap") < 0.5
    return out


def _fill_nan_periodic(H):
    H = np.array(H, dtype=float)
    bad = ~np.isfinite(H)
    if not np.any(bad):
        return H
    if np.all(bad):
        return np.zeros_like(H)
    # Repeated averaging of the known 4-neighbours (periodic) until all known.
    for _ in range(H.shape[0]):
        bad = ~np.isfinite(H)
        if not np.any(bad):
            break
        vals = np.where(bad, 0.0, H)
        known = (~bad).astype(float)
        s = sum(np.roll(vals, sh, axis=ax) for ax in (0, 1) for sh in (-1, 1))
        c = sum(np.roll(known, sh, axis=ax) for ax in (0, 1) for sh in (-1, 1))
        grow = bad & (c > 0)
        H[grow] = s[grow] / c[grow]
    return H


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
        _checks._fail("structure", caller, f"a detection of this mesh ({len(V)} vertices)", f"one of {len(frame.uv)} vertices")
    method = _checks.check_choice(method, "method", caller, _METHODS)
    n_smooth = _checks.check_int(n_smooth, "n_smooth", caller, min=0)
    align_nodes = _checks.check_bool(align_nodes, "align_nodes", caller)
    fix_off_element = _checks.check_bool(fix_off_element, "fix_off_element", caller)
    h = mean_edge_length(V, F)
    exclude = _check_mask(exclude_per_vertex, len(V), "exclude_per_vertex", caller)
    progress = as_progress(progress)
    uv = _extend_uv(V, F, frame.uv)
    frame = _make_frame(uv, frame.generators, frame.origin, frame.node_ij, frame.node_uv, frame.validated, caller)
    h_uv = _uv_edge_length(uv, F)
    band = h_uv if band is None else _checks.check_float(band, "band", caller, min=0.0, min_exclusive=True)
    pool_cells = _checks.check_bool(pool_cells, "pool_cells", caller)
    user_resolution = resolution
    if resolution is None:
        resolution = default_resolution(frame, h_uv)
    resolution = _checks.check_int(resolution, "resolution", caller, min=8, max=1024)
    progress(0.05, "lattice coordinates")
    alpha = lattice_coordinates(frame)
    cell, offset, node, in_lattice = _cell_geometry(frame, alpha)
    progress(0.2, "base")
    grid_line = _grid_line_distance(frame, offset) <= band
    in_cell = (node >= 0) | (in_lattice & exclude)
    border = np.zeros(len(V), dtype=bool)
    border[boundary_edges(F).ravel()] = True
    fixed = ~exclude & (~in_cell | grid_line | border)
    smooth = taubin_smooth(V, F, n_smooth) if n_smooth > 0 else V
    values = np.where((fixed & ~in_cell)[:, None], smooth, V)
    L, area = _cotan_laplacian(uv, F)
    base = _solve_base(L, area, fixed, values, method, smooth, border)
    progress(0.7, "detail")
    normals = _orient(vertex_normals(base, F), vertex_normals(V, F))
    detail = np.einsum("ij,ij->i", V - base, normals)
    values = np.where(~exclude, detail, np.nan)
    interpolator = LinearNDInterpolator(uv, values)
    element = _consensus(detail, offset, node, ~exclude, frame, resolution, caller, interpolator)
    if align_nodes:
        # Register each element against the consensus, move its node by the
        # shift found (the detection's nodes are only pixel-accurate), and
        # rebuild the cell coordinates and the consensus; the base is kept.
        for it in range(2):
            progress(0.8 + 0.1 * it, "aligning nodes")
            shift = _node_shifts(detail, offset, node, ~exclude, element, len(frame.node_ij))
            shift -= shift[frame.validated].mean(axis=0)  # the lattice as a whole stays put
            node_uv = lattice_to_uv(frame, frame.node_ij - shift)
            frame = _make_frame(uv, frame.generators, frame.origin, frame.node_ij, node_uv, frame.validated, caller)
            alpha = lattice_coordinates(frame)
            cell, offset, node, in_lattice = _cell_geometry(frame, alpha)
            element = _consensus(detail, offset, node, ~exclude, frame, resolution, caller, interpolator)
    if fix_off_element:
        # Second base: grid lines plus every trusted in-cell vertex off the
        # element's support, with the cells of the final (aligned) nodes.
        progress(0.95, "base off the elements")
        in_cell = (node >= 0) | (in_lattice & exclude)
        off = (node >= 0) & ~exclude & _off_support(element, offset, h_uv)
        grid_line = _grid_line_distance(frame, offset) <= band
        fixed = ~exclude & (~in_cell | grid_line | border | off)
        values = np.where((fixed & ~in_cell)[:, None], smooth, V)
        base = _solve_base(L, area, fixed, values, method, smooth, border)
        normals = _orient(vertex_normals(base, F), vertex_normals(V, F))
        detail = np.einsum("ij,ij->i", V - base, normals)
        interpolator = LinearNDInterpolator(uv, np.where(~exclude, detail, np.nan))
        element = _consensus(detail, offset, node, ~exclude, frame, resolution, caller, interpolator)
    if pool_cells:
        element = _pooled_consensus(detail, offset, node, ~exclude, element, frame, h_uv,
                                    None if user_resolution is None else resolution)
    progress(1.0, "done")
    return Decomposition(
        base=base, normals=normals, detail=detail, alpha=alpha, cell=cell, offset=offset,
        node_per_vertex=node, in_lattice=in_lattice, fixed=fixed, element=element, edge_length=h,
        info={"method": method, "band": band, "resolution": resolution, "uv": uv, "uv_edge_length": h_uv,
              "frame": frame},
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
    method = dec.info["method"] if method is None else _checks.check_choice(
        method, "method", "element_compensated", _METHODS)
    V = np.asarray(V, dtype=float)
    trusted = np.asarray(trusted_per_vertex, dtype=bool)
    in_cell = trusted & (dec.node_per_vertex >= 0)
    E = np.zeros(len(V))
    E[in_cell] = evaluate_element(dec.element, dec.offset[in_cell])
    values = V - dec.normals * E[:, None]
    values = np.where((trusted & ~in_cell & ~dec.fixed)[:, None], dec.base, values)
    values = np.where((dec.fixed & ~in_cell)[:, None], dec.base, values)
    fixed = trusted | dec.fixed
    uv = dec.info["uv"]
    L, area = _cotan_laplacian(uv, F)
    border = np.zeros(len(V), dtype=bool)
    border[boundary_edges(F).ravel()] = True
    base = _solve_base(L, area, fixed, values, method, dec.base, border)
    normals = _orient(vertex_normals(base, F), dec.normals)
    detail = np.einsum("ij,ij->i", V - base, normals)
    return Decomposition(
        base=base, normals=normals, detail=detail, alpha=dec.alpha, cell=dec.cell, offset=dec.offset,
        node_per_vertex=dec.node_per_vertex, in_lattice=dec.in_lattice, fixed=fixed, element=dec.element,
        edge_length=dec.edge_length, info=dict(dec.info, compensated=True, fill_method=method),
    )


def _uv_edge_length(uv, F):
    E = unique_edges(F)
    d = np.linalg.norm(uv[E[:, 0]] - uv[E[:, 1]], axis=1)
    d = d[np.isfinite(d)]
    return float(d.mean()) if len(d) else 1.0


def _check_mask(mask, n, name, caller):
    if mask is None:
        return np.zeros(n, dtype=bool)
    m = np.asarray(mask)
    if m.shape != (n,) or m.dtype != bool:
        _checks._fail(name, caller, f"an ({n},) bool array", f"array of shape {m.shape} and dtype {m.dtype}")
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


# ---------------------------------------------------------------------------
# Mesh refinement shared by scan completion and super-resolution
# ---------------------------------------------------------------------------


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


# ---------------------------------------------------------------------------
# Evaluation
# ---------------------------------------------------------------------------


def _closest_on_triangles(P, A, B, C):
    """Closest points on triangles (A, B, C) to points P, all (k, 3) (Ericson 5.1.5)."""
    ab, ac, ap = B - A, C - A, P - A
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = P - B
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = P - C
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(invalid="ignore", divide="ignore"):
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
    Q = A + ab * v[:, None] + ac * w[:, None]
    # Edge regions and vertex regions, in order of priority reversed.
    with np.errstate(invalid="ignore", divide="ignore"):
        cond = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        Q = np.where(cond[:, None], B + (C - B) * t[:, None], Q)
        cond = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        t = d2 / (d2 - d6)
        Q = np.where(cond[:, None], A + ac * t[:, None], Q)
        cond = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        t = d1 / (d1 - d3)
        Q = np.where(cond[:, None], A + ab * t[:, None], Q)
    Q = np.where(((d6 >= 0) & (d5 <= d6))[:, None], C, Q)
    Q = np.where(((d3 >= 0) & (d4 <= d3))[:, None], B, Q)
    Q = np.where(((d1 <= 0) & (d2 <= 0))[:, None], A, Q)
    Q = np.where(np.isfinite(Q), Q, A)
    return Q


def point_to_surface_distance(points, V, F, *, n_candidates=16):
    """Distance of each point to the triangle mesh ``V, F`` (exact on the candidates).

    The candidates of a point are the `n_candidates` triangles with the
    nearest centroids; exact point-triangle distances are taken over them.
    """
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    k = int(min(n_candidates, len(F)))
    tree = cKDTree(V[F].mean(axis=1))
    _, cand = tree.query(P, k=k)
    cand = np.asarray(cand).reshape(len(P), k)
    best = np.full(len(P), np.inf)
    for j in range(k):
        f = F[cand[:, j]]
        Q = _closest_on_triangles(P, V[f[:, 0]], V[f[:, 1]], V[f[:, 2]])
        best = np.minimum(best, np.linalg.norm(P - Q, axis=1))
    return best


def sample_surface(V, F, n_points, *, face_mask=None, seed=0):
    """Area-uniform random points on the (masked) triangles; (n_points, 3)."""
    V = np.asarray(V, dtype=float)
    F = np.asarray(F, dtype=np.int64)
    if face_mask is not None:
        F = F[face_mask]
    rng = np.random.default_rng(seed)
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    f = rng.choice(len(F), size=int(n_points), p=area / area.sum())
    r1, r2 = rng.random(int(n_points)), rng.random(int(n_points))
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)
    return np.einsum("ij,ijk->ik", w, V[F[f]])
