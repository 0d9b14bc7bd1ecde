"""The smooth base of a decomposition: cotangent Laplacian and Laplace-type solves.

The base is obtained, as in the paper (section 4, "Geometry substitution"),
by solving a Laplace-type equation for the surface coordinates with the grid
lines as boundary conditions.
"""

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import NoGridError

#: Orders of the base solve (``method`` of :func:`regrid.applications.decomposition.decompose`).
BASE_METHODS = ("laplace", "bilaplace", "trilaplace")


def cotan_laplacian(X, F):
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


def solve_base(L, area, fixed, values, method, guide, border=None):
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


def extend_uv(V, F, uv):
    """Fill NaN uv by harmonic interpolation over the 3D mesh from the finite ones."""
    bad = ~np.all(np.isfinite(uv), axis=1)
    if not np.any(bad):
        return uv
    if np.all(bad):
        raise NoGridError("the flattening covers no vertex of the mesh.")
    L, area = cotan_laplacian(V, F)
    guide = np.where(bad[:, None], 0.0, uv)
    guide[bad] = np.nanmean(uv, axis=0)
    return solve_base(L, area, ~bad, guide, "laplace", guide)
