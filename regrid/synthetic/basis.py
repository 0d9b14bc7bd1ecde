"""The synthetic shapes' lattice bases: checked reduction and comparison, nodes in a box, Voronoi cells.

The reduction and the comparison are computed by :mod:`regrid.lattice`.
"""

import numpy as np
from scipy.spatial import Voronoi

from ..lattice import basis_mismatch, reduce_basis
from ._checks import check_generators


def reduce_generators(generators):
    """Lagrange-Gauss reduce a 2D lattice basis (:func:`regrid.lattice.reduce_basis` with ``acute=True``).

    Parameters
    ----------
    generators : (2, 2) float array_like
        Two linearly independent lattice vectors (rows).

    Returns
    -------
    (2, 2) float64 ndarray
        Reduced basis ``t1, t2`` of the same lattice: ``|t1| <= |t2|``,
        ``|t1 . t2| <= |t1|^2 / 2``, with the sign convention ``t1`` pointing
        into the half plane ``x > 0`` (or along ``+y``), ``t1 . t2 >= 0`` and
        ``det [t1; t2] > 0`` when possible (``t2`` counter-clockwise from
        ``t1``; for a rectangular lattice ``t1 . t2 = 0`` and the determinant
        sign decides).

    Raises
    ------
    InvalidParameterError
        If `generators` is not a non-degenerate (2, 2) array.

    Examples
    --------
    >>> reduce_generators([[10.0, 0.0], [13.0, 10.0]]).tolist()
    [[10.0, 0.0], [3.0, 10.0]]
    """
    return reduce_basis(check_generators(generators, "reduce_generators"), acute=True, rtol=1e-12)


def lattice_error(generators, reference):
    """Relative mismatch between two 2D lattices, invariant to the choice of basis.

    Parameters
    ----------
    generators : (2, 2) float array_like
        Basis (rows) of the lattice to judge, e.g. recovered generators.
    reference : (2, 2) float array_like
        Basis (rows) of the true lattice.

    Returns
    -------
    float
        ``max_i |g_i - nearest reference-lattice vector| / |g_i|`` over both
        reduced bases, each measured against the other lattice; 0 for the same
        lattice, lower is better. A sub-lattice (e.g. doubled generators)
        scores 0 one way but not the other, so it does not pass.

    Raises
    ------
    InvalidParameterError
        If either argument is not a non-degenerate (2, 2) array.

    Examples
    --------
    >>> lattice_error([[0.0, 10.0], [10.0, 10.0]], [[10.0, 0.0], [0.0, 10.0]])
    0.0
    """
    return basis_mismatch(reduce_generators(generators), reduce_generators(reference))


def lattice_nodes_in_box(generators, origin, lo, hi):
    """All lattice points ``origin + i t1 + j t2`` inside the box [lo, hi]; also (i, j)."""
    Binv = np.linalg.inv(generators)
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [lo[0], hi[1]], [hi[0], hi[1]]])
    c = (corners - origin) @ Binv
    i0, j0 = np.floor(c.min(axis=0)).astype(int) - 1
    i1, j1 = np.ceil(c.max(axis=0)).astype(int) + 1
    ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    ij = np.stack([ii.ravel(), jj.ravel()], axis=1)
    P = origin + ij @ generators
    inside = np.all((P >= lo - 1e-9) & (P <= hi + 1e-9), axis=1)
    return P[inside], ij[inside]


def lattice_index_keys(ij):
    ij = np.asarray(ij, dtype=np.int64)
    return (ij[:, 0] + (1 << 20)) * (1 << 21) + (ij[:, 1] + (1 << 20))


def voronoi_cell(generators):
    """(p, 2) vertices (counter-clockwise) of the Voronoi cell of the lattice point 0.

    ``generators`` must be reduced (see :func:`reduce_generators`): then the
    cell's neighbours are among ``i t1 + j t2`` with ``|i|, |j| <= 1``.
    """
    ij = np.stack(np.meshgrid(np.arange(-2, 3), np.arange(-2, 3), indexing="ij"), -1).reshape(-1, 2)
    P = ij @ np.asarray(generators, dtype=float)
    vor = Voronoi(P)
    centre = int(np.flatnonzero((ij[:, 0] == 0) & (ij[:, 1] == 0))[0])
    C = vor.vertices[vor.regions[vor.point_region[centre]]]
    t = np.arctan2(C[:, 1], C[:, 0])
    return C[np.argsort(t)]
