"""Structural correspondence between two shapes with equivalent grids of one kind (paper fig. 9).

Grids are matched only within one kind: lattice with lattice, frieze with
frieze, rotational with rotational (of the same order); any other pair
raises :class:`IncompatibleLatticesError` naming both kinds.

Given the detected grids of two shapes, the lattices are matched
combinatorially: a unimodular change of basis ``M`` (in GL(2, Z)) relates
their generators up to scale and a rotation or reflection of the flattening,
and the lattice's point symmetry group gives the equivalent choices. The
phase (which node of the target corresponds to node ``(0, 0)`` of the source)
and the symmetry are chosen to maximise the overlap of the two node sets; the
choices that explain the data equally well are reported in
:class:`LatticeMatch` (``alternatives``), not hidden: intrinsic grids are
only determined up to phase and symmetry (paper fig. 10).

A frieze is one row: its map is ``alpha_0 -> +-alpha_0 + t`` along the row
and ``alpha_1 -> +-alpha_1`` across it (reversing the row, mirroring across
it). A rotational grid maps ``alpha_0 -> +-alpha_0 + t (mod order)``, ring to
ring: the rotations by ``t`` steps and the reflections, the dihedral group
D_n of its order. In both, the node sets choose ``t`` and the signs by their
overlap; every map that ties is reported.

The dense map follows lattice coordinates: a vertex's cell index and position
in the cell are carried to the target lattice and back to its surface.

Imports only the shared decomposition module of the applications.
"""

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .. import _checks
from ..errors import IncompatibleLatticesError
from ..lattice import unimodular_matrices
from .base_surface import extend_uv
from .decomposition import uv_edge_length
from .frames import as_lattice_frame, lattice_coordinates, lattice_to_uv, replace_frame

__all__ = [
    "LatticeMatch",
    "Correspondence",
    "match_lattices",
    "structural_correspondence",
    "lattice_symmetries",
    "correspondence_figure",
]


@dataclass(frozen=True)
class LatticeMatch:
    """How the lattice coordinates of a source map to those of a target.

    ``alpha_target = alpha_source @ matrix + offset``.

    Attributes
    ----------
    matrix : (2, 2) int64 ndarray
        Unimodular change of basis (determinant +-1).
    offset : (2,) int64 ndarray
        Phase: target index of the source node ``(0, 0)``.
    scale : float
        Target spacing over source spacing.
    residual : float
        Relative mismatch of the normalised Gram matrices, lower is better.
    symmetries : tuple of (2, 2) int ndarrays
        Point symmetry group of the source lattice (integer matrices ``P``
        with ``P Gram P^T = Gram``); ``P @ matrix`` are equivalent choices.
    overlap : int
        Source nodes landing on a target node with the chosen map.
    alternatives : tuple of (matrix, offset) pairs
        Other maps with the same overlap: the remaining ambiguity.
    phase_ambiguous : bool
        True when the phase/symmetry is not determined by the node sets.
    kind : str, default="lattice"
        Kind of the two grids (``"lattice"``, ``"frieze"`` or ``"rotational"``).
    order : int, default=0
        Elements per ring of rotational grids: target ``alpha_0`` is taken
        modulo it, in ``[-0.5, order - 0.5)`` (0 for other kinds).
    """

    matrix: np.ndarray
    offset: np.ndarray
    scale: float
    residual: float
    symmetries: tuple
    overlap: int
    alternatives: tuple
    phase_ambiguous: bool
    kind: str = "lattice"
    order: int = 0

    def map(self, alpha):
        """Source lattice coordinates (k, 2) -> target lattice coordinates."""
        out = np.asarray(alpha, dtype=float) @ self.matrix + self.offset
        if self.order:
            out[..., 0] = np.mod(out[..., 0] + 0.5, self.order) - 0.5
        return out


@dataclass(frozen=True)
class Correspondence:
    """Output of :func:`structural_correspondence`.

    Attributes
    ----------
    corr : (n_source,) int64 ndarray
        Target vertex corresponding to each source vertex, -1 where invalid.
    valid : (n_source,) bool ndarray
        The source vertex and its image both lie within their grids' cells.
    target_uv : (n_source, 2) float64 ndarray
        Image of each source vertex in the target's flattened domain.
    node_map : (k_source,) int64 ndarray
        Target node row for each source node row, -1 if none there.
    match : LatticeMatch
        The lattice map used, with its ambiguity.
    """

    corr: np.ndarray
    valid: np.ndarray
    target_uv: np.ndarray
    node_map: np.ndarray
    match: LatticeMatch
    info: dict = field(default_factory=dict)


def _gram(G):
    g = G @ G.T
    return g / np.sqrt(abs(np.linalg.det(g)))


def lattice_symmetries(generators, *, tol=0.05):
    """Point symmetry group of a lattice as integer matrices in its basis.

    ``P`` is a symmetry when ``P G`` generates the same lattice with the same
    metric (``P Gram P^T = Gram`` within `tol`, relative): 2 elements for an
    oblique lattice, 4 rectangular or rhombic, 8 square, 12 hexagonal.
    """
    G = np.asarray(generators, dtype=float)
    g = _gram(G)
    sym = [P for P in unimodular_matrices(1) if np.abs(P @ g @ P.T - g).max() <= tol * np.abs(g).max()]
    return tuple(sym)


def match_lattices(source, target, *, tol=0.1):
    """Match two grids of one kind combinatorially (basis change, symmetry, phase).

    Parameters
    ----------
    source, target : LatticeFrame or RegularityResult
        The two detected grids, of the same kind.
    tol : float, default=0.1
        Largest accepted relative mismatch of the normalised Gram matrices
        (shape of the unit cell), in (0, 1].

    Returns
    -------
    LatticeMatch

    Raises
    ------
    NoGridError
        When either structure holds no grid.
    IncompatibleLatticesError
        When the grids are of different kinds, rotational grids of different
        orders, or no unimodular basis change makes two lattices' cells
        alike within `tol`.

    Notes
    -----
    Lattices: GL(2, Z) basis change, point symmetry and phase. Friezes: the
    row reversed or not, mirrored across or not, and a shift along the row
    (``tol`` does not apply: any two rows match up to scale; ``residual`` is
    the relative mismatch of their cells' aspect ratios). Rotational grids:
    a rotation by whole steps and a reflection (D_n), ring ``j`` to ring
    ``j``; ``residual`` is the relative mismatch of the ring radii ratios.
    """
    caller = "match_lattices"
    tol = _checks.check_float(tol, "tol", caller, min=0.0, max=1.0, min_exclusive=True)
    A = as_lattice_frame(source, caller, "source")
    B = as_lattice_frame(target, caller, "target")
    if A.kind != B.kind:
        raise IncompatibleLatticesError(
            f"{caller}: the source grid is a {A.kind} grid and the target a {B.kind} grid; correspondence "
            "pairs grids of one kind only (lattice with lattice, frieze with frieze, rotational with "
            "rotational of the same order).")
    if A.kind != "lattice":
        return _match_one_generator(A, B, caller)
    ga, gb = _gram(A.generators), _gram(B.generators)
    best, best_res = None, np.inf
    for M in unimodular_matrices(2):
        # alpha_b = alpha_a @ M  <=>  basis of A expressed in B: M @ G_b
        res = np.abs(M @ gb @ M.T - ga).max() / np.abs(ga).max()
        if res < best_res - 1e-12:
            best, best_res = M, res
    if best_res > tol:
        raise IncompatibleLatticesError(
            f"{caller}: the lattices are not equivalent: the closest unit cells differ by "
            f"{100 * best_res:.1f} % (tolerance {100 * tol:.1f} %); source generators "
            f"{np.round(A.generators, 3).tolist()}, target generators {np.round(B.generators, 3).tolist()}."
        )
    scale = float(np.sqrt(abs(np.linalg.det(B.generators)) / abs(np.linalg.det(A.generators))))
    symmetries = lattice_symmetries(A.generators, tol=max(tol / 2, 0.02))
    return _best_phase(A, B, [P @ best for P in symmetries], symmetries, scale, float(best_res))


def _match_one_generator(A, B, caller):
    """:func:`match_lattices` of two friezes or two rotational grids."""
    n = 0
    flip = [np.diag([a, 1]).astype(np.int64) for a in (1, -1)]
    if A.kind == "frieze":
        matrices = [np.diag([a, b]).astype(np.int64) for a in (1, -1) for b in (1, -1)]
        la, lb = np.linalg.norm(A.generators, axis=1), np.linalg.norm(B.generators, axis=1)
        scale = float(lb[0] / la[0])
        residual = abs((lb[1] / lb[0]) / (la[1] / la[0]) - 1.0)
    else:
        if A.order != B.order:
            raise IncompatibleLatticesError(
                f"{caller}: the rotational grids have different orders (source {A.order}, target {B.order} "
                "elements per ring); rotational grids correspond only at the same order.")
        n, matrices = A.order, flip
        scale = float(B.radii[0] / A.radii[0])
        J = min(len(A.radii), len(B.radii))
        residual = float(np.abs((B.radii[:J] / B.radii[0]) / (A.radii[:J] / A.radii[0]) - 1.0).max())
    return _best_phase(A, B, matrices, tuple(matrices), scale, residual, order=n, along_only=True)


def _best_phase(A, B, matrices, symmetries, scale, residual, *, order=0, along_only=False):
    """The map ``alpha @ M + t`` (M among `matrices`) putting most validated source nodes on target nodes.

    ``order`` > 0 takes ``alpha_0`` modulo it (rotational); `along_only` keeps
    ``t`` along the row or ring (``t_1 = 0``).
    """
    ija = A.node_ij[A.validated]
    ijb = B.node_ij[B.validated]
    keys_b = {tuple(x) for x in ijb.tolist()}
    scored = []
    for M in matrices:
        mapped = ija @ M
        # phase candidates: the offsets that put some source node on some target node
        diff = (ijb[None, :, :] - mapped[:, None, :]).reshape(-1, 2)
        if order:
            diff[:, 0] = np.mod(diff[:, 0], order)
        if along_only:
            diff = diff[diff[:, 1] == 0]
        if len(diff) == 0:
            continue
        offs, counts = np.unique(diff, axis=0, return_counts=True)
        for t in offs[counts >= counts.max() * 0.5]:
            moved = mapped + t
            if order:
                moved[:, 0] = np.mod(moved[:, 0], order)
            hit = sum((tuple(x) in keys_b) for x in moved.tolist())
            scored.append((hit, M, t))
    if not scored:
        scored = [(0, matrices[0], np.zeros(2, np.int64))]
    top = max(sc[0] for sc in scored)
    winners = [(M, t) for h, M, t in scored if h == top]
    # deterministic choice: the identity-most matrix, then the smallest offset
    winners.sort(key=lambda mt: (np.abs(mt[0] - np.eye(2, dtype=np.int64)).sum(), np.abs(mt[1]).sum(), tuple(mt[1])))
    M, t = winners[0]
    return LatticeMatch(
        matrix=M.astype(np.int64), offset=np.asarray(t, dtype=np.int64), scale=scale, residual=residual,
        symmetries=tuple(symmetries), overlap=int(top), alternatives=tuple((m, o) for m, o in winners[1:]),
        phase_ambiguous=len(winners) > 1, kind=A.kind, order=int(order),
    )


def structural_correspondence(V_source, F_source, source, V_target, F_target, target, *, tol=0.1):
    """Dense vertex correspondence between two shapes through their grids (of one kind).

    Parameters
    ----------
    V_source : (n, 3) float ndarray
        Source vertex positions.
    F_source : (m, 3) int ndarray
        Source triangles.
    source : LatticeFrame or RegularityResult
        Detected grid of the source.
    V_target : (n', 3) float ndarray
        Target vertex positions.
    F_target : (m', 3) int ndarray
        Target triangles.
    target : LatticeFrame or RegularityResult
        Detected grid of the target, of the source's kind.
    tol : float, default=0.1
        Accepted relative mismatch of the unit cells (see :func:`match_lattices`).

    Returns
    -------
    Correspondence

    Raises
    ------
    NoGridError
        When either structure holds no grid.
    IncompatibleLatticesError
        When the grids are not equivalent, or not of one kind (see
        :func:`match_lattices`).

    Notes
    -----
    Paper section 4, "Structural correspondence" and fig. 9. The map is
    determined up to the phase and symmetry ambiguity reported in
    ``match.alternatives``.
    """
    caller = "structural_correspondence"
    Vs, Fs = _checks.check_mesh(V_source, F_source, caller)
    Vt, Ft = _checks.check_mesh(V_target, F_target, caller)
    A = as_lattice_frame(source, caller, "source")
    B = as_lattice_frame(target, caller, "target")
    for frame, V, name in ((A, Vs, "source"), (B, Vt, "target")):
        if len(frame.uv) != len(V):
            _checks.raise_parameter_error(name, caller, f"a detection of its mesh ({len(V)} vertices)",
                                          f"one of {len(frame.uv)} vertices")
    A = replace_frame(A, caller, uv=extend_uv(Vs, Fs, A.uv))
    B = replace_frame(B, caller, uv=extend_uv(Vt, Ft, B.uv))
    match = match_lattices(A, B, tol=tol)
    alpha_a = lattice_coordinates(A)
    alpha_b = match.map(alpha_a)
    target_uv = lattice_to_uv(B, alpha_b)
    tree = cKDTree(B.uv)
    dist, corr = tree.query(target_uv)
    h_b = uv_edge_length(B.uv, Ft)
    lo_a, hi_a = A.node_ij[A.validated].min(axis=0) - 0.5, A.node_ij[A.validated].max(axis=0) + 0.5
    lo_b, hi_b = B.node_ij[B.validated].min(axis=0) - 0.5, B.node_ij[B.validated].max(axis=0) + 0.5
    valid = np.all((alpha_a >= lo_a) & (alpha_a <= hi_a), axis=1)
    valid &= np.all((alpha_b >= lo_b) & (alpha_b <= hi_b), axis=1)
    valid &= dist <= 2.0 * h_b
    corr = np.where(valid, corr, -1).astype(np.int64)
    # node map
    rows_b = {tuple(x): r for r, x in enumerate(B.node_ij.tolist())}
    mapped = np.rint(match.map(A.node_ij)).astype(np.int64)
    node_map = np.array([rows_b.get(tuple(x), -1) for x in mapped.tolist()], dtype=np.int64)
    return Correspondence(corr=corr, valid=valid, target_uv=target_uv, node_map=node_map, match=match,
                          info={"alpha_source": alpha_a, "alpha_target": alpha_b,
                                "alpha_target_vertices": lattice_coordinates(B)})


def _checker(alpha, n_checks):
    k = np.floor(alpha * n_checks).astype(np.int64)
    return ((k[:, 0] + k[:, 1]) % 2).astype(float)


def correspondence_figure(V_source, F_source, V_target, F_target, correspondence, *, n_checks=2, title=None):
    """Checkerboard texture on the source, transferred to the target (like fig. 9).

    Parameters
    ----------
    V_source, F_source : arrays
        Source mesh.
    V_target, F_target : arrays
        Target mesh.
    correspondence : Correspondence
        Output of :func:`structural_correspondence` from the source to the target.
    n_checks : int, default=2
        Checker squares per cell side, in [1, 32].
    title : str, default=None
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Source (left) textured by a checkerboard in its lattice coordinates,
        target (right) textured through the correspondence; grey outside
        the matched grids.
    """
    caller = "correspondence_figure"
    n_checks = _checks.check_int(n_checks, "n_checks", caller, min=1, max=32)
    if not isinstance(correspondence, Correspondence):
        _checks.raise_parameter_error("correspondence", caller, "a Correspondence", type(correspondence).__name__)
    from ..figures import pyplot

    plt = pyplot()
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    Vs, Fs = _checks.check_mesh(V_source, F_source, caller)
    Vt, Ft = _checks.check_mesh(V_target, F_target, caller)
    match = correspondence.match
    alpha_s = correspondence.info["alpha_source"]
    tex_s = np.where(correspondence.valid, _checker(np.nan_to_num(alpha_s), n_checks), 0.5)
    alpha_t = correspondence.info["alpha_target_vertices"]
    alpha_back = (alpha_t - match.offset) @ np.linalg.inv(match.matrix)
    tex_t = _checker(np.nan_to_num(alpha_back), n_checks)
    fig = plt.figure(figsize=(10, 4.5))
    cmap = plt.get_cmap("gray")
    for k, (V, F, tex, name) in enumerate(((Vs, Fs, tex_s, "source"), (Vt, Ft, tex_t, "target"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        face_tex = tex[F].mean(axis=1)
        poly = Poly3DCollection(V[F], facecolors=cmap(0.15 + 0.7 * face_tex), edgecolors="none")
        ax.add_collection3d(poly)
        lo, hi = V.min(axis=0), V.max(axis=0)
        c, r = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.set_axis_off()
        ax.set_title(name, fontsize=9)
    if title:
        fig.suptitle(title)
    return fig
