"""The lattice frame of a detection: the input type of the applications, and lattice coordinates.

A :class:`LatticeFrame` holds the pieces of a detection the applications need
(flattened coordinates, the lattice and its nodes); :func:`lattice_frame`
builds one from a :class:`regrid.result.RegularityResult`, and tests may build
one from a known ground truth.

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
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import cKDTree

from .. import _checks
from ..errors import NoGridError

__all__ = ["LatticeFrame", "lattice_frame", "as_lattice_frame", "lattice_coordinates", "lattice_to_uv"]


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


def make_frame(uv, generators, origin, node_ij, node_uv, validated, caller):
    uv = np.asarray(uv, dtype=np.float64)
    G = np.asarray(generators, dtype=np.float64)
    origin = np.asarray(origin, dtype=np.float64).reshape(-1)
    node_ij = np.asarray(node_ij)
    node_uv = np.asarray(node_uv, dtype=np.float64)
    validated = np.asarray(validated, dtype=bool)
    if uv.ndim != 2 or uv.shape[1] != 2:
        _checks.raise_parameter_error("uv", caller, "an (n, 2) float array", f"array of shape {uv.shape}")
    if G.shape != (2, 2) or not np.all(np.isfinite(G)) or abs(np.linalg.det(G)) <= 1e-12 * max(
        np.abs(G).max(), 1e-300
    ) ** 2:
        _checks.raise_parameter_error("generators", caller, "a finite (2, 2) array of independent rows", G.tolist())
    if origin.shape != (2,) or not np.all(np.isfinite(origin)):
        _checks.raise_parameter_error("origin", caller, "a finite (2,) array", origin.tolist())
    if node_ij.ndim != 2 or node_ij.shape[1] != 2 or not np.issubdtype(node_ij.dtype, np.integer):
        _checks.raise_parameter_error("node_ij", caller, "a (k, 2) int array", f"array of shape {node_ij.shape}")
    if node_uv.shape != node_ij.shape:
        _checks.raise_parameter_error("node_uv", caller, f"a {node_ij.shape} float array",
                                      f"array of shape {node_uv.shape}")
    if validated.shape != (len(node_ij),):
        _checks.raise_parameter_error("validated", caller, f"a ({len(node_ij)},) bool array",
                                      f"array of shape {validated.shape}")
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
        When ``result`` detected no grid, or the grid is not a lattice
        (a frieze or rotational grid has no lattice cells).
    InvalidParameterError
        When `grid` is out of range.
    """
    caller = "lattice_frame"
    if not getattr(result, "detected", False) or not result.grids:
        reason = getattr(result, "reason", "") or "no reason given"
        raise NoGridError(f"{caller}: the detection found no grid to work on ({reason}).")
    grid = _checks.check_int(grid, "grid", caller, min=0, max=len(result.grids) - 1)
    g = result.grids[grid]
    kind = getattr(g, "kind", "lattice")
    if kind != "lattice":
        raise NoGridError(f"{caller}: grid {grid} is a {kind} grid; the applications (and correspondence, "
                          "which pairs grids of one kind) work on lattice grids (two generators) only.")
    if grid < len(result.elements):
        validated = np.asarray(result.elements[grid].validated, dtype=bool)
    else:
        validated = np.ones(len(g.ij), dtype=bool)
    return make_frame(result.flattening.uv, g.generators, g.origin, g.ij, g.uv, validated, caller)


def as_lattice_frame(structure, caller, name="structure"):
    """``structure`` (LatticeFrame or RegularityResult) -> LatticeFrame, with checks."""
    if isinstance(structure, LatticeFrame):
        frame = make_frame(
            structure.uv, structure.generators, structure.origin, structure.node_ij,
            structure.node_uv, structure.validated, caller,
        )
    elif hasattr(structure, "grids") and hasattr(structure, "flattening"):
        frame = lattice_frame(structure)
    else:
        _checks.raise_parameter_error(name, caller, "a LatticeFrame or a RegularityResult", type(structure).__name__)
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


def cell_lookup(frame, cells, node_mask):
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


def cell_geometry(frame, alpha):
    cell = np.where(np.isfinite(alpha), np.round(alpha), 0).astype(np.int64)
    offset = np.where(np.isfinite(alpha), alpha - cell, np.nan)
    node = cell_lookup(frame, cell, frame.validated)
    node[~np.all(np.isfinite(alpha), axis=1)] = -1
    ij = frame.node_ij[frame.validated]
    in_lattice = np.all((cell >= ij.min(axis=0)) & (cell <= ij.max(axis=0)), axis=1)
    in_lattice &= np.all(np.isfinite(alpha), axis=1)
    return cell, offset, node, in_lattice


def grid_line_distance(frame, offset):
    """uv distance of each vertex to the nearest border of its cell."""
    G = frame.generators
    area = abs(np.linalg.det(G))
    h1 = area / np.linalg.norm(G[1])  # distance between lines parallel to t2
    h2 = area / np.linalg.norm(G[0])
    return np.minimum((0.5 - np.abs(offset[:, 0])) * h1, (0.5 - np.abs(offset[:, 1])) * h2)
