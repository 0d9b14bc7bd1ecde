"""2D lattices: reduced bases, lattice coordinates and nearest nodes, comparison of two lattices.

Shared by the generator, phase and multi-grid stages (one definition of the
Lagrange-Gauss reduction and of "the same lattice").
"""

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "reduce_basis", "integer_change_of_basis", "lattice_coordinates", "round_to_lattice", "nearest_lattice_index", "rotation_matrix",
    "lattice_errors", "basis_mismatch", "BASIS_CHANGES", "metric_gap", "basis_change_errors", "same_lattice",
    "sublattice", "phase_offset", "nearest_node_mask",
]


def reduce_basis(vectors, *, acute=False, rtol=0.0):
    """Lagrange-Gauss reduced, canonically oriented basis of a 2D lattice.

    The one definition of the reduction: the stages and :mod:`regrid.synthetic`
    (:func:`regrid.synthetic.reduce_generators`, ``acute=True, rtol=1e-12``) call it.

    Parameters
    ----------
    vectors : (2, 2) float array_like
        Rows ``b1, b2``, linearly independent.
    acute : bool, default=False
        Sign convention. False: ``t1 x t2 > 0``. True: ``t1 . t2 >= 0``, and
        ``t1 x t2 > 0`` where that choice is free (``t1 . t2 = 0``, or
        ``t2 - t1`` as short as ``t2``, which is then taken).
    rtol : float, default=0.0
        A vector replaces a shorter one during the reduction only when its
        squared length is below ``1 - rtol`` times that one's (a tie within
        `rtol` keeps the order given), and with ``rtol > 0`` the first step
        that finds no shorter vector ends the reduction.

    Returns
    -------
    (2, 2) float64 ndarray
        Rows ``t1, t2`` spanning the same lattice with ``|t1| <= |t2|`` and
        ``|t1 . t2| <= |t1|^2 / 2``; ``t1`` points into the half-plane
        ``x > 0`` (or along ``+y``); the sign of ``t2`` as `acute` says.

    Examples
    --------
    >>> reduce_basis([[1.0, 0.0], [5.0, 1.0]]).tolist()
    [[1.0, 0.0], [0.0, 1.0]]
    >>> reduce_basis([[10.0, 0.0], [-3.0, 10.0]]).tolist()
    [[10.0, 0.0], [-3.0, 10.0]]
    >>> reduce_basis([[10.0, 0.0], [-3.0, 10.0]], acute=True).tolist()
    [[10.0, 0.0], [3.0, -10.0]]
    """
    a, b = (np.array(v, dtype=float) for v in np.asarray(vectors, dtype=float))
    if a @ a > b @ b:
        a, b = b, a
    for _ in range(64):
        m = np.round((a @ b) / (a @ a))
        if m == 0:
            break
        b = b - m * a
        if b @ b < (a @ a) * (1.0 - rtol):
            a, b = b, a
        elif rtol > 0:
            break  # no shorter within rtol: done, without rounding again (which can tip an exact tie)
    if a[0] < 0 or (a[0] == 0 and a[1] < 0):
        a = -a
    if not acute:
        if a[0] * b[1] - a[1] * b[0] < 0:
            b = -b
        return np.array([a, b])
    if a @ b < 0:
        b = -b
    if a[0] * b[1] - a[1] * b[0] < 0:
        # flipping b changes the sign of a . b; only allowed when a . b == 0,
        # or when b - a (the reflected choice) is as short as b
        if abs(a @ b) <= 1e-12 * (a @ a):
            b = -b
        elif abs((b - a) @ (b - a) - b @ b) <= 1e-9 * (b @ b):
            b = a - b
    return np.array([a, b], dtype=np.float64)


def lattice_coordinates(points, generators, origin=None):
    """Fractional lattice coordinates ``f`` of points: ``points = origin + f @ generators``.

    Parameters
    ----------
    points : (2,) or (n, 2) float array_like
        One point or a set of points (uv).
    generators : (2, 2) float array_like
        The lattice basis (rows).
    origin : (2,) float array_like, default=None
        The lattice point of index (0, 0); None for the zero vector (the
        points are then differences of positions).

    Returns
    -------
    (2,) or (n, 2) float64 ndarray
    """
    G = np.asarray(generators, dtype=float)
    P = np.asarray(points, dtype=float)
    if origin is not None:
        P = P - np.asarray(origin, dtype=float)
    if P.ndim == 1:
        return np.linalg.solve(G.T, P)
    return np.linalg.solve(G.T, P.T).T


def round_to_lattice(points, generators, origin=None):
    """Integer lattice index of each point: its lattice coordinates rounded (int64).

    The index of the lattice point nearest in lattice coordinates, which is
    the nearest lattice point for points close to the lattice; use
    :func:`nearest_lattice_index` for the nearest in distance anywhere.
    """
    return np.rint(lattice_coordinates(points, generators, origin)).astype(np.int64)


def nearest_lattice_index(points, generators, origin):
    """(n, 2) int indices (i, j) of the lattice point nearest each point (in distance; reduced basis)."""
    Binv = np.linalg.inv(generators)
    c = (points - origin) @ Binv
    base = np.floor(c).astype(np.int64)
    best = np.full(len(points), np.inf)
    best_ij = base.copy()
    for di in (-1, 0, 1, 2):  # 16 candidate cells: enough for a reduced basis
        for dj in (-1, 0, 1, 2):
            ij = base + np.array([di, dj])
            d = points - (origin + ij @ generators)
            d2 = np.einsum("ij,ij->i", d, d)
            better = d2 < best
            best[better] = d2[better]
            best_ij[better] = ij[better]
    return best_ij


def integer_change_of_basis(a, b):
    """The rows of basis `a` as integer combinations of basis `b`'s: ``M`` (float, rounded) with ``a ~ M @ b``.

    ``|det M| = 1`` when the two bases span one lattice; see :func:`sublattice`.
    """
    return np.rint(np.asarray(a, dtype=float) @ np.linalg.inv(np.asarray(b, dtype=float)))


def rotation_matrix(angle):
    """(2, 2) matrix of the counter-clockwise rotation by `angle` (radians) of column vectors.

    Row vectors rotate as ``v @ rotation_matrix(angle).T``.
    """
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def basis_mismatch(a, b):
    """Relative mismatch of two reduced bases: ``max |g - nearest lattice vector of the other| / |g|``, both ways.

    0 for the same lattice; a sub-lattice scores 0 one way but not the other.
    The measure behind :func:`regrid.synthetic.lattice_error` (which reduces
    and checks its arguments first).
    """
    err = 0.0
    for X, Y in ((a, b), (b, a)):
        ij = nearest_lattice_index(X, Y, np.zeros(2))
        d = np.linalg.norm(X - ij @ Y, axis=1) / np.linalg.norm(X, axis=1)
        err = max(err, float(d.max()))
    return err


def unimodular_matrices(span=2):
    """(k, 2, 2) int64: every integer matrix with entries in ``[-span, span]`` and determinant +-1.

    The basis changes between two bases of one lattice that are both nearly
    reduced; in row-major order of the entries.

    Examples
    --------
    >>> len(unimodular_matrices(1)), len(unimodular_matrices(2))
    (40, 104)
    """
    r = np.arange(-span, span + 1)
    M = np.stack(np.meshgrid(r, r, r, r, indexing="ij"), axis=-1).reshape(-1, 2, 2)
    det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] * M[:, 1, 0]
    return M[np.abs(det) == 1].astype(np.int64)


#: The integer basis changes between two nearly reduced bases of one lattice (unimodular, entries within +-2).
BASIS_CHANGES = unimodular_matrices()


def metric_gap(A, B):
    """Largest entry of ``|B - A|`` relative to the largest of ``|A|``: how far the metric (Gram matrix)
    `B` is from the metric `A`; one value per metric of a stack `B` (..., 2, 2)."""
    return np.abs(B - A).max(axis=(-2, -1)) / np.abs(A).max()


def basis_change_errors(G, H):
    """Metric error of `H` under every basis change against `G`, relative to ``G G^T``'s largest entry.

    Parameters
    ----------
    G, H : (2, 2) float ndarrays
        Generators (rows) of two lattices.

    Returns
    -------
    (k,) float ndarray
        ``max |(M H)(M H)^T - G G^T| / max |G G^T|`` for each M of :data:`BASIS_CHANGES`
        (:func:`metric_gap` of the changed metrics).
    """
    MH = BASIS_CHANGES @ H  # (k, 2, 2)
    return metric_gap(G @ G.T, MH @ np.transpose(MH, (0, 2, 1)))


def lattice_errors(detected, truth):
    """(max relative generator length error, angle error in degrees) of a lattice against the truth.

    Rotation, reflection and basis invariant: the detected basis is first
    changed by the small unimodular matrix that brings its Gram matrix
    closest to the truth's, so two bases of one lattice compare equal even
    where the Lagrange-Gauss reduction is ambiguous (``|t1 . t2|`` close to
    ``|t1|^2 / 2``) and rounding picks the other reduced pair.

    Examples
    --------
    >>> lattice_errors([[0.0, 10.0], [-10.0, 10.0]], [[10.0, 0.0], [0.0, 10.0]])
    (0.0, 0.0)
    """
    D = reduce_basis(detected)
    T = reduce_basis(truth)
    g = D @ D.T
    t = T @ T.T
    cand = BASIS_CHANGES @ g @ np.transpose(BASIS_CHANGES, (0, 2, 1))
    best = cand[np.argmin(np.abs(cand - t).sum(axis=(1, 2)))]
    if best[0, 1] * t[0, 1] < 0:  # the sign of one generator is free
        best = best * np.array([[1, -1], [-1, 1]])
    lengths = np.sqrt(np.diag(best))
    true_lengths = np.sqrt(np.diag(t))
    angle = np.degrees(np.arccos(np.clip(best[0, 1] / (lengths[0] * lengths[1]), -1, 1)))
    true_angle = np.degrees(np.arccos(np.clip(t[0, 1] / (true_lengths[0] * true_lengths[1]), -1, 1)))
    return float(np.max(np.abs(lengths / true_lengths - 1.0))), float(abs(angle - true_angle))


def same_lattice(a, b, *, length_tol=0.03, angle_tol=2.0):
    """Whether two bases span the same lattice up to a rotation-free tolerance.

    Compares the reduced bases directly (not only their invariants): the
    generators must agree within `length_tol` of the shortest length, up to
    sign, and the angle between the lattices' first generators within
    `angle_tol` degrees.

    Examples
    --------
    >>> same_lattice([[10, 0], [0, 10]], [[0, 10.1], [-10, 0]])
    True
    >>> same_lattice([[10, 0], [0, 10]], [[10, 0], [5, 9]])
    False
    """
    A, B = reduce_basis(a), reduce_basis(b)
    scale = float(np.linalg.norm(A, axis=1).min())
    tol = length_tol * scale + np.radians(angle_tol) * scale
    for rows in (B, B[::-1]):
        ok = True
        for u, v in zip(A, rows):
            if min(np.linalg.norm(u - v), np.linalg.norm(u + v)) > tol:
                ok = False
                break
        if ok:
            return True
    # a square-like lattice may reduce to either of two equal-length pairs:
    # test every short vector of B against A's generators
    ij = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1) if (i, j) != (0, 0)])
    P = ij @ B
    return all(np.min(np.linalg.norm(P - u, axis=1)) <= tol for u in A)


def phase_offset(generators, origin_a, origin_b):
    """Lattice coordinates of ``origin_b - origin_a`` reduced to [-0.5, 0.5] (each).

    Two grids with the same generators are one lattice when this is ~(0, 0).
    """
    f = lattice_coordinates(np.asarray(origin_b, float) - np.asarray(origin_a, float), generators)
    return f - np.round(f)


def nearest_node_mask(points, node_uv, keep, generators, origin, *, bounds=None):
    """Points whose nearest lattice node is one of the kept nodes.

    Parameters
    ----------
    points : (p, 2) float ndarray
        Query positions (uv).
    node_uv : (k, 2) float ndarray
        Known node positions (refined, possibly off the ideal lattice).
    keep : (k,) bool ndarray
        Which known nodes own their cell.
    generators, origin : lattice of the grid; ideal nodes ``origin + ij G``
        within `bounds` (``(lo, hi)`` uv corners, default the points' box)
        farther than 0.75 of the shortest generator from every known node
        compete too, so a point far beyond the known nodes (or in the cell
        of a missing one) is owned by none.

    Returns
    -------
    (p,) bool ndarray
    """
    points = np.asarray(points, dtype=float)
    G = np.asarray(generators, dtype=float)
    lo, hi = (points.min(axis=0), points.max(axis=0)) if bounds is None else bounds
    corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
    f = lattice_coordinates(corners, G, origin)
    i0, j0 = np.floor(f.min(axis=0)).astype(int) - 1
    i1, j1 = np.ceil(f.max(axis=0)).astype(int) + 1
    ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    ideal = np.asarray(origin, float) + np.c_[ii.ravel(), jj.ravel()] @ G
    node_uv = np.asarray(node_uv, dtype=float)
    short = float(np.linalg.norm(G, axis=1).min())
    if len(node_uv):
        # farther than any point of a cell from its own node (the covering
        # radius, 0.58 of a hexagonal lattice's spacing): ideal nodes of a
        # lattice that drifts away from `generators` fall between the known
        # nodes and do not compete there
        d, _ = cKDTree(node_uv).query(ideal)
        ideal = ideal[d > 0.75 * short]
    sites = np.r_[node_uv, ideal]
    owner = np.r_[np.asarray(keep, bool), np.zeros(len(ideal), bool)]
    _, idx = cKDTree(sites).query(points)
    return owner[idx]


def lattice_points(basis, radius, *, exclude_zero=True):
    """Lattice points ``ij @ basis`` within `radius` of the origin: ``(ij, points)`` (origin excluded by default)."""
    t1, t2 = basis
    det = abs(t1[0] * t2[1] - t1[1] * t2[0])
    k = int(np.ceil(radius * max(np.hypot(*t1), np.hypot(*t2)) / det)) + 1
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    ij = np.c_[i.ravel(), j.ravel()]
    P = ij @ basis
    keep = np.hypot(P[:, 0], P[:, 1]) <= radius
    if exclude_zero:
        keep &= np.any(ij != 0, axis=1)
    return ij[keep], P[keep]


def sublattice(a, b, *, tol=0.03):
    """Whether the lattice of basis `a` lies in the lattice of basis `b` (or is it).

    ``a = M b`` with an integer matrix `M` (``|det M| >= 1``), the rows of
    `a` matching ``M b`` within `tol` of their length: every node of `a`'s
    lattice is a node of `b`'s, as for a sparser reading (``2 t1``,
    ``5 t2``, ...) of the same pattern.

    Examples
    --------
    >>> sublattice([[20, 0], [0, 10]], [[10, 0], [0, 10]])
    True
    >>> sublattice([[10, 0], [0, 10]], [[20, 0], [0, 10]])
    False
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    M = integer_change_of_basis(a, b)
    return bool(abs(round(float(np.linalg.det(M)))) >= 1
                and np.all(np.linalg.norm(a - M @ b, axis=1) <= tol * np.linalg.norm(a, axis=1)))
