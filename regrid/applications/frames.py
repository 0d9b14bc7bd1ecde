"""The lattice frame of a detection: the input type of the applications, and lattice coordinates.

A :class:`LatticeFrame` holds the pieces of a detection the applications need
(flattened coordinates, the grid and its nodes); :func:`lattice_frame`
builds one from a :class:`regrid.result.RegularityResult` for a grid of any
kind, and tests may build one from a known ground truth.

Cell coordinates
----------------
Every kind of grid maps lattice coordinates ``alpha`` (2,) to the flattened
domain; a vertex lies in the cell of node ``round(alpha)`` and its cell
coordinates ``s = alpha - round(alpha)`` lie in ``[-0.5, 0.5)^2``, ``s = 0``
at the node. An element is a height field over ``s``: :class:`Element`
``heights[r, c]`` is the height at ``s = ((c + 0.5) / R - 0.5, (r + 0.5) / R
- 0.5)`` (columns along ``s1``, rows along ``s2``), interpolated bilinearly
and periodically in between. The maps, by ``kind``:

- ``"lattice"``: ``uv(alpha) = origin + alpha @ generators + D(alpha)``,
  where ``D`` interpolates (piecewise linearly over the node indices) the
  offset of every refined node from its ideal position.
- ``"frieze"``: the same affine map with ``generators`` the row's generator
  ``t`` and a perpendicular cell vector across the row (its length the
  elements' extent across the row, see :func:`lattice_frame`); ``D`` is
  piecewise linear in ``alpha_0`` along the row (constant beyond its ends)
  and only row ``alpha_1 = 0`` has cells.
- ``"rotational"``: polar about ``centre``. ``alpha_0`` is the angle in
  steps of ``2 pi / order`` from ring ``j``'s node 0 (``j = round(alpha_1)``),
  periodic: ``alpha_0`` is taken in ``[-0.5, order - 0.5)``, so node ``k`` and
  ``k + order`` are one cell and an element across the angle's cut is not
  split. ``alpha_1`` is the radius as a ring index, piecewise linear
  through the ring radii at integers and the cell borders (``borders``, the
  mid-radii between rings and the rings' outer extents) at half-integers.
  The refined nodes' angular and radial deviations from their ring are
  interpolated periodically along each ring. ``generators`` is the cell
  of ring 0 in its own axes, ``[[arc, 0], [0, radial extent]]``, which
  sizes the elements.
"""

from dataclasses import dataclass, field, fields

import numpy as np
from scipy.spatial import cKDTree

from .. import _checks
from ..errors import NoGridError
from ..result import grid_uv

__all__ = ["LatticeFrame", "lattice_frame", "as_lattice_frame", "lattice_coordinates", "lattice_to_uv", "FRAME_KINDS"]

#: The kinds of grid a :class:`LatticeFrame` holds (those of :class:`regrid.result.Grid`).
FRAME_KINDS = ("lattice", "frieze", "rotational")


@dataclass(frozen=True)
class LatticeFrame:
    """The pieces of a detection the applications use.

    Attributes
    ----------
    uv : (n, 2) float64 ndarray
        Flattened coordinates of every vertex (NaN where not flattened).
    generators : (2, 2) float64 ndarray
        Cell vectors, rows ``t1, t2`` in uv units: a lattice's generators; a
        frieze's generator and the perpendicular across its row; for a
        rotational grid the cell of ring 0 in its own (tangential, radial)
        axes.
    origin : (2,) float64 ndarray
        uv of the ideal node ``ij = (0, 0)``.
    node_ij : (k, 2) int64 ndarray
        Lattice indices of the grid nodes (``[i, 0]`` for a frieze, ``[k,
        ring]`` with ``0 <= k < order`` for a rotational grid).
    node_uv : (k, 2) float64 ndarray
        Refined uv positions of the nodes.
    validated : (k,) bool ndarray
        Nodes whose element was validated; only their cells carry elements.
    kind : str, default="lattice"
        One of :data:`FRAME_KINDS`.
    centre : (2,) float64 ndarray, default=None
        uv of a rotational grid's centre (None for other kinds).
    order : int, default=0
        Elements per ring of a rotational grid (0 for other kinds).
    radii : (J,) float64 ndarray, default=None
        Radius of each ring, inner first (rotational only).
    borders : (J + 1,) float64 ndarray, default=None
        Radial cell borders, increasing: the inner border of ring 0, the
        mid-radii between rings, the outer border of the last ring
        (rotational only).
    """

    uv: np.ndarray
    generators: np.ndarray
    origin: np.ndarray
    node_ij: np.ndarray
    node_uv: np.ndarray
    validated: np.ndarray
    kind: str = "lattice"
    centre: np.ndarray | None = None
    order: int = 0
    radii: np.ndarray | None = None
    borders: np.ndarray | None = None
    _warp: object = field(default=None, repr=False, compare=False)

    @property
    def spacing(self):
        """float: the shortest cell vector length (uv units)."""
        return float(np.linalg.norm(self.generators, axis=1).min())


def make_frame(uv, generators, origin, node_ij, node_uv, validated, caller, *, kind="lattice", centre=None, order=0,
               radii=None, borders=None):
    uv = np.asarray(uv, dtype=np.float64)
    G = np.asarray(generators, dtype=np.float64)
    origin = np.asarray(origin, dtype=np.float64).reshape(-1)
    node_ij = np.asarray(node_ij)
    node_uv = np.asarray(node_uv, dtype=np.float64)
    validated = np.asarray(validated, dtype=bool)
    kind = _checks.check_choice(kind, "kind", caller, FRAME_KINDS)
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
    node_ij = node_ij.astype(np.int64)
    if kind == "frieze" and np.any(node_ij[:, 1] != 0):
        _checks.raise_parameter_error("node_ij", caller, "indices [i, 0] for a frieze (one row)",
                                      f"rows {np.unique(node_ij[:, 1]).tolist()}")
    if kind == "rotational":
        centre = np.asarray(centre, dtype=np.float64).reshape(-1) if centre is not None else None
        if centre is None or centre.shape != (2,) or not np.all(np.isfinite(centre)):
            _checks.raise_parameter_error("centre", caller, "a finite (2,) array for a rotational grid", centre)
        order = _checks.check_int(order, "order", caller, min=2)
        radii = np.asarray(radii, dtype=np.float64).reshape(-1)
        borders = np.asarray(borders, dtype=np.float64).reshape(-1)
        if len(radii) < 1 or np.any(np.diff(radii) <= 0) or not np.all(np.isfinite(radii)) or radii[0] <= 0:
            _checks.raise_parameter_error("radii", caller, "positive increasing ring radii", radii.tolist())
        if borders.shape != (len(radii) + 1,) or borders[0] < 0 or np.any(borders[:-1] >= radii) or \
                np.any(borders[1:] <= radii):
            _checks.raise_parameter_error("borders", caller, f"({len(radii) + 1},) radii interleaving the rings",
                                          borders.tolist())
        if np.any((node_ij[:, 1] < 0) | (node_ij[:, 1] >= len(radii))):
            _checks.raise_parameter_error("node_ij", caller, f"ring indices in [0, {len(radii) - 1}]",
                                          np.unique(node_ij[:, 1]).tolist())
        node_ij = np.c_[np.mod(node_ij[:, 0], order), node_ij[:, 1]]
    else:
        centre, order, radii, borders = None, 0, None, None
    return LatticeFrame(uv, G, origin, node_ij, node_uv, validated, kind, centre, order, radii, borders)


def replace_frame(frame, caller, **changes):
    """``frame`` with some fields changed (``uv``, ``node_uv``, ...), checked again."""
    values = {f.name: getattr(frame, f.name) for f in fields(LatticeFrame) if f.name != "_warp"}
    values.update(changes)
    keyword = ("kind", "centre", "order", "radii", "borders")
    return make_frame(*(values[k] for k in ("uv", "generators", "origin", "node_ij", "node_uv", "validated")),
                      caller, **{k: values[k] for k in keyword})


def lattice_frame(result, *, grid=0):
    """Take the pieces the applications need from a detection result, for a grid of any kind.

    Parameters
    ----------
    result : RegularityResult
        Output of :func:`regrid.detect_regularity` on the mesh to process.
    grid : int, default=0
        Which of ``result.grids`` to use.

    Returns
    -------
    LatticeFrame
        Of the grid's ``kind``. A frieze's cell vector across the row, and a
        rotational grid's radial cell borders beyond its outer rings, are
        the median extent of the validated elements' regions in the label
        image (``result.elements[grid].label_image``: the region validation
        grew each element in) across the row, or radially from the ring,
        plus one pixel; without a label image they are those regions'
        defaults: the generator's length (a square cell, as the frieze
        search labels), and half the ring's arc spacing either side (at most
        half the gap to the next ring). Between rings the border is the
        mid-radius.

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
    if g.info.get("parts"):
        raise NoGridError(f"{caller}: grid {grid} is a row, ring or lattice of parts standing on the surface "
                          "(found from the solid's thickness, see regrid.parts), not relief elements on a "
                          "flattening: the applications work on relief elements.")
    kind = getattr(g, "kind", "lattice")
    elements = result.elements[grid] if grid < len(result.elements) else None
    if elements is not None:
        validated = np.asarray(elements.validated, dtype=bool)
    else:
        validated = np.ones(len(g.ij), dtype=bool)
    uv = grid_uv(result, grid)  # a piece-by-piece result: the grid's own piece
    if kind == "lattice":
        return make_frame(uv, g.generators, g.origin, g.ij, g.uv, validated, caller)
    regions = _element_regions(result.image, elements, g.uv)  # (node row, pixel uv less node uv) pairs
    if kind == "frieze":
        t = np.asarray(g.generators, dtype=float).reshape(-1)
        length = float(np.linalg.norm(t))
        across = np.array([-t[1], t[0]]) / length
        width = _median_extent([d @ across for _, d in regions], result.image)
        width = length if width is None else width
        return make_frame(uv, np.stack([t, width * across]), g.origin, g.ij, g.uv, validated, caller, kind=kind)
    centre = np.asarray(g.centre, dtype=float)
    radii = np.asarray(g.radii, dtype=float)
    ring = np.asarray(g.ij)[:, 1]
    node_uv = np.asarray(g.uv, dtype=float)
    # radial offsets of each element's pixels from its ring, grouped by ring
    radial = [[np.linalg.norm(d + node_uv[row] - centre, axis=1) - radii[ring[row]] for row, d in regions
               if ring[row] == j] for j in range(len(radii))]
    borders = _ring_borders(radii, int(g.order), radial, result.image)
    G = np.array([[2.0 * np.pi * radii[0] / int(g.order), 0.0], [0.0, borders[1] - borders[0]]])
    return make_frame(uv, G, g.origin, g.ij, g.uv, validated, caller, kind=kind, centre=centre, order=int(g.order),
                      radii=radii, borders=borders)


def _element_regions(image, elements, node_uv):
    """Per validated node with a label, ``(row, uv of its label-image pixels less the node's uv)``."""
    if image is None or elements is None or np.shape(elements.label_image) != np.shape(image.values):
        return []
    lab = np.asarray(elements.label_image)
    r, c = np.nonzero(lab)
    uv = image.pixel_to_uv(np.c_[r, c])
    which = lab[r, c]
    rows = np.flatnonzero(np.asarray(elements.validated, bool) & (np.asarray(elements.node_label) > 0))
    out = [(row, uv[which == elements.node_label[row]] - node_uv[row]) for row in rows]
    return [(row, d) for row, d in out if len(d)]


def _median_extent(projections, image, side=0):
    """Median over the elements of their extent along one axis (pixel centres plus one pixel).

    ``side`` 0: the whole extent; -1 or +1: from 0 to the lowest or highest value.
    """
    ext = []
    for p in projections:
        if len(p):
            ext.append(np.ptp(p) if side == 0 else max(side * (p.max() if side > 0 else p.min()), 0.0))
    if not ext:
        return None
    value = float(np.median(ext)) + (image.pixel_size if side == 0 else 0.5 * image.pixel_size)
    return value if np.isfinite(value) and value > 0 else None


def _ring_borders(radii, order, radial, image):
    """(J + 1,) radial cell borders: mid-radii between rings, the measured extent beyond the end rings."""
    J = len(radii)
    borders = np.empty(J + 1)
    borders[1:J] = 0.5 * (radii[1:] + radii[:-1])
    for end, j, side in ((0, 0, -1), (J, J - 1, 1)):
        h = _median_extent(radial[j], image, side)
        default = np.pi * radii[j] / order
        if J > 1:
            default = min(default, 0.5 * (radii[1] - radii[0] if j == 0 else radii[-1] - radii[-2]))
        h = default if h is None else h
        borders[end] = radii[j] + side * h
    borders[0] = float(np.clip(borders[0], 0.0, 0.9 * radii[0]))
    return borders


def as_lattice_frame(structure, caller, name="structure"):
    """``structure`` (LatticeFrame or RegularityResult) -> LatticeFrame, with checks."""
    if isinstance(structure, LatticeFrame):
        frame = replace_frame(structure, caller)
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
    """Piecewise-linear offset ``D(alpha)`` of refined nodes from the ideal lattice (or frieze row)."""

    def __init__(self, frame):
        ideal = frame.origin + frame.node_ij @ frame.generators
        offset = frame.node_uv - ideal
        self.mean = offset.mean(axis=0) if len(offset) else np.zeros(2)
        self.linear = self.row = None
        ij = frame.node_ij.astype(float)
        if frame.kind == "frieze" and len(ij) >= 2:
            # one row: interpolate along it (np.interp holds the end values beyond the row)
            order = np.argsort(ij[:, 0])
            self.row = (ij[order, 0], offset[order])
        elif len(ij) >= 3 and np.linalg.matrix_rank(ij - ij.mean(axis=0)) == 2:
            from scipy.interpolate import LinearNDInterpolator  # here, not at every `regrid` start (~0.2 s)

            self.linear = LinearNDInterpolator(ij, offset)
            self.tree = cKDTree(ij)
            self.offset = offset

    def __call__(self, alpha):
        alpha = np.atleast_2d(alpha)
        if self.row is not None:
            i, off = self.row
            return np.stack([np.interp(alpha[:, 0], i, off[:, 0]), np.interp(alpha[:, 0], i, off[:, 1])], axis=1)
        if self.linear is None:
            return np.broadcast_to(self.mean, alpha.shape).copy()
        D = self.linear(alpha)
        bad = ~np.isfinite(D[:, 0])
        if np.any(bad):
            _, nearest = self.tree.query(alpha[bad])
            D[bad] = self.offset[nearest]
        return D


class _Polar:
    """A rotational frame's ring phases and the nodes' deviations along each ring.

    ``phase[j]``: angle of ring ``j``'s ideal node 0 (circular mean over its
    nodes of their angle less ``k`` steps); per ring, the nodes' angular
    deviation (in steps) and radial deviation, interpolated periodically
    over ``k``.
    """

    def __init__(self, frame):
        n, J = frame.order, len(frame.radii)
        self.order = n
        self.step = 2.0 * np.pi / n
        d = frame.node_uv - frame.centre
        theta = np.arctan2(d[:, 1], d[:, 0])
        r = np.hypot(d[:, 0], d[:, 1])
        k, ring = frame.node_ij[:, 0], frame.node_ij[:, 1]
        self.phase = np.zeros(J)
        self.rings = []
        for j in range(J):
            mine = ring == j
            use = mine & frame.validated if np.any(mine & frame.validated) else mine
            if not np.any(use):
                self.rings.append(None)
                continue
            self.phase[j] = float(np.angle(np.mean(np.exp(1j * (theta[use] - self.step * k[use])))))
            dev = np.angle(np.exp(1j * (theta[mine] - self.phase[j] - self.step * k[mine]))) / self.step
            self.rings.append((k[mine].astype(float), dev, r[mine] - frame.radii[j]))

    def deviation(self, j, a):
        """Angular (steps) and radial deviation of ring ``j`` at ``alpha_0 = a`` (arrays)."""
        da, dr = np.zeros(len(a)), np.zeros(len(a))
        for ring in np.unique(j):
            data = self.rings[ring]
            if data is None:
                continue
            m = j == ring
            k, dev, rad = data
            da[m] = np.interp(a[m], k, dev, period=self.order)
            dr[m] = np.interp(a[m], k, rad, period=self.order)
        return da, dr


def _warp(frame):
    if frame._warp is None:
        object.__setattr__(frame, "_warp", _Polar(frame) if frame.kind == "rotational" else _Warp(frame))
    return frame._warp


def _ring_of(frame, alpha_1):
    return np.clip(np.round(alpha_1), 0, len(frame.radii) - 1).astype(np.int64)


def _radius(frame, alpha_1, j, ring_radius):
    """Radius at ring coordinate ``alpha_1`` in ring ``j``'s cell: piecewise linear, borders at j +- 0.5."""
    b = frame.borders
    inner = alpha_1 <= j
    return np.where(inner, b[j] + (alpha_1 - j + 0.5) * 2.0 * (ring_radius - b[j]),
                    ring_radius + (alpha_1 - j) * 2.0 * (b[j + 1] - ring_radius))


def lattice_to_uv(frame, alpha):
    """(k, 2) lattice coordinates -> (k, 2) uv, following the refined nodes (any kind of frame)."""
    alpha = np.asarray(alpha, dtype=float).reshape(-1, 2)
    if frame.kind != "rotational":
        return frame.origin + alpha @ frame.generators + _warp(frame)(alpha)
    polar = _warp(frame)
    j = _ring_of(frame, alpha[:, 1])
    da, dr = polar.deviation(j, alpha[:, 0])
    theta = polar.phase[j] + polar.step * (alpha[:, 0] + da)
    r = _radius(frame, alpha[:, 1], j, frame.radii[j] + dr)
    return frame.centre + r[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)


def lattice_coordinates(frame, uv=None, *, n_iterations=8):
    """(k, 2) uv (default: the frame's vertices) -> (k, 2) continuous lattice coordinates.

    Inverts :func:`lattice_to_uv` by fixed-point iteration; NaN uv stay NaN.
    For a rotational frame ``alpha_0`` lies in ``[-0.5, order - 0.5)``.
    """
    uv = frame.uv if uv is None else np.asarray(uv, dtype=float).reshape(-1, 2)
    alpha = np.full(uv.shape, np.nan)
    ok = np.all(np.isfinite(uv), axis=1)
    if frame.kind == "rotational":
        alpha[ok] = _polar_coordinates(frame, uv[ok], n_iterations)
        return alpha
    Ginv = np.linalg.inv(frame.generators)
    target = uv[ok] - frame.origin
    a = target @ Ginv
    warp = _warp(frame)
    for _ in range(int(n_iterations)):
        a = (target - warp(a)) @ Ginv
    alpha[ok] = a
    return alpha


def _polar_coordinates(frame, uv, n_iterations):
    polar = _warp(frame)
    n = frame.order
    d = uv - frame.centre
    theta = np.arctan2(d[:, 1], d[:, 0])
    r = np.hypot(d[:, 0], d[:, 1])
    # the ring's cell is fixed by the borders alone
    j = np.clip(np.searchsorted(frame.borders, r, side="right") - 1, 0, len(frame.radii) - 1)
    raw = np.mod((theta - polar.phase[j]) / polar.step, n)
    a = raw.copy()
    for _ in range(int(n_iterations)):
        da, _ = polar.deviation(j, a)
        a = raw - da
    a = np.mod(a + 0.5, n) - 0.5  # node k and k + n are one cell: the cut lies between cells
    _, dr = polar.deviation(j, a)
    R = frame.radii[j] + dr
    b_in, b_out = frame.borders[j], frame.borders[j + 1]
    a1 = np.where(r <= R, j - 0.5 + 0.5 * (r - b_in) / (R - b_in), j + 0.5 * (r - R) / (b_out - R))
    return np.stack([a, a1], axis=1)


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


def grid_line_distance(frame, alpha):
    """uv distance of each vertex (lattice coordinates ``alpha``) to the nearest border of its cell.

    A true distance for every kind: across a rotational cell the arc
    ``r * dtheta`` to its radial borders, along it the radial distance to
    its inner or outer border.
    """
    offset = alpha - np.round(alpha)
    if frame.kind == "rotational":
        polar = _warp(frame)
        j = _ring_of(frame, alpha[:, 1])
        da, dr = polar.deviation(j, np.nan_to_num(alpha[:, 0]))
        R = frame.radii[j] + dr
        r = _radius(frame, alpha[:, 1], j, R)
        across = (0.5 - np.abs(offset[:, 0])) * polar.step * np.maximum(r, 0.0)
        s1 = alpha[:, 1] - j
        radial = np.where(s1 <= 0, (s1 + 0.5) * 2.0 * (R - frame.borders[j]),
                          (0.5 - s1) * 2.0 * (frame.borders[j + 1] - R))
        return np.maximum(np.minimum(across, radial), 0.0)  # 0 beyond the outer borders (no cell)
    G = frame.generators
    area = abs(np.linalg.det(G))
    h1 = area / np.linalg.norm(G[1])  # distance between lines parallel to t2
    h2 = area / np.linalg.norm(G[0])
    return np.minimum((0.5 - np.abs(offset[:, 0])) * h1, (0.5 - np.abs(offset[:, 1])) * h2)
