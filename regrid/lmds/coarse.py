"""Coarse to fine: the geodesics on a clustered copy of a much finer mesh, mapped back to first order.

See :func:`regrid.lmds.flatten`, Notes ("Coarse to fine").
"""

import numpy as np
import scipy.sparse as sp
from numba import njit, prange

from .. import mesh as _mesh
from .._threads import prefer_threading_layer


#: Mean edges per landmark spacing on the copy the geodesics run on. The
#: 50K-vertex synthetic sheets with 500 landmarks have ~10 and flatten to
#: 0.04 % of their diameter (RMS), as the same sheets at 1M vertices do.
EDGES_PER_SPACING = 10.0


def coarse_cell(V, F, n_landmarks, edge_length):
    """Cluster cell for the geodesic copy, or 0 when the mesh is not much finer than the landmarks need.

    ``spacing / EDGES_PER_SPACING`` with ``spacing = sqrt(2 area / (sqrt(3) m))``
    (the nearest-neighbour distance of ``m`` landmarks packed hexagonally);
    used when it is at least twice the mean edge length (the copy then has
    at most about a quarter of the vertices).
    """
    area = float(_mesh.face_areas(V, F).sum())
    spacing = np.sqrt(2.0 * area / (np.sqrt(3.0) * n_landmarks))
    cell = spacing / EDGES_PER_SPACING
    return float(cell) if edge_length > 0 and cell >= 2.0 * edge_length else 0.0


@njit(parallel=True, cache=True, nogil=True)
def _first_order_kernel(X, cluster, Xk, kptr, kind, inv_two_var, U, J, out):
    """``out_i = sum_j w_ij (U_j + J_j (x_i - X_j))`` over the cluster of ``i`` and its neighbours,
    Gaussian partition-of-unity weights ``w_ij``."""
    p = U.shape[1]
    for i in prange(X.shape[0]):
        c = cluster[i]
        total = 0.0
        acc = np.zeros(p)
        for t in range(-1, kptr[c + 1] - kptr[c]):
            j = c if t < 0 else kind[kptr[c] + t]
            d0 = X[i, 0] - Xk[j, 0]
            d1 = X[i, 1] - Xk[j, 1]
            d2 = X[i, 2] - Xk[j, 2]
            w = np.exp(-(d0 * d0 + d1 * d1 + d2 * d2) * inv_two_var)
            if t < 0:
                w = max(w, 1e-300)  # the own cluster always counts
            for a in range(p):
                acc[a] += w * (U[j, a] + J[j, a, 0] * d0 + J[j, a, 1] * d1 + J[j, a, 2] * d2)
            total += w
        for a in range(p):
            out[i, a] = acc[a] / total


class CoarseCopy:
    """A clustered copy of a fine surface (:func:`regrid.mesh.cluster_vertices`), its largest
    component as a mesh (``V``, ``F``), and the map of values on it back to the fine vertices."""

    def __init__(self, V, F, cell):
        Xk, Fk, cluster, Ek = _mesh.cluster_vertices(V, F, cell)
        k = len(Xk)
        self.V, self.F, self.kept = _mesh.largest_submesh(Xk, Fk)
        self.Xk, self.Ek, self.cluster, self.X = Xk, Ek, cluster, np.asarray(V, np.float64)
        d2 = ((self.X - Xk[cluster]) ** 2).sum(axis=1)
        order = np.lexsort((d2, cluster))
        first = order[np.r_[True, cluster[order][1:] != cluster[order][:-1]]]  # per cluster, in order
        self.representative = first[self.kept]  # fine vertex nearest each copy vertex's centroid
        indptr, indices = _mesh.adjacency_csr(Ek[:, 0], Ek[:, 1], k)
        self.kptr, self.kind = indptr.astype(np.int64), indices.astype(np.int64)
        self.A = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(k, k))
        N = _mesh.vertex_normals(Xk, Fk)
        lost = ~np.any(N != 0, axis=1)
        if lost.any():  # clusters whose faces all collapsed: their neighbours' normal
            N[lost] = (self.A @ N)[lost]
            N[lost] /= np.maximum(np.linalg.norm(N[lost], axis=1, keepdims=True), 1e-300)
        self.N = N
        e2 = np.sum((Xk[Ek[:, 0]] - Xk[Ek[:, 1]]) ** 2, axis=1)
        self.sigma = float(np.sqrt(e2.mean())) if len(e2) else float(cell)

    def loops(self, fine_loops):
        """Boundary loops of the fine mesh as loops of copy vertices (repeats in a row dropped)."""
        index = np.full(len(self.Xk), -1, np.int64)
        index[self.kept] = np.arange(len(self.kept))
        out = []
        for lp in fine_loops:
            c = index[self.cluster[lp]]
            c = c[c >= 0]
            if len(c):
                c = c[np.r_[True, c[1:] != c[:-1]]]
                if len(c) > 1 and c[0] == c[-1]:
                    c = c[:-1]
                out.append(c)
        return out

    def to_fine(self, values):
        """(ns, p) values on the copy's vertices -> (n, p) on the fine vertices, to first order.

        Every cluster gets a least-squares tangential gradient ``J_j`` of the
        values over its neighbours (clusters outside the copy, or whose
        neighbours hardly span the plane, their neighbours' mean gradient
        and, outside the copy, extrapolated value), and a fine vertex the partition-of-unity
        blend of the linear extrapolations ``U_j + J_j (x - X_j)``: exact for
        values linear along a plane, ``O(h**2)`` on a smooth map otherwise
        (``h`` the copy's edge), where a blend of the plain values would be
        off by ``O(h)``.
        """
        values = np.asarray(values, np.float64).reshape(len(self.kept), -1)
        k, p = len(self.Xk), values.shape[1]
        U = np.zeros((k, p))
        U[self.kept] = values
        measured = np.zeros(k, bool)
        measured[self.kept] = True
        i = np.r_[self.Ek[:, 0], self.Ek[:, 1]]
        j = np.r_[self.Ek[:, 1], self.Ek[:, 0]]
        both = measured[i] & measured[j]  # gradients from the values the copy computed
        i, j = i[both], j[both]
        dX = self.Xk[j] - self.Xk[i]
        dX -= np.einsum("ij,ij->i", dX, self.N[i])[:, None] * self.N[i]  # tangential part
        dU = U[j] - U[i]
        S = np.stack([np.bincount(i, weights=dX[:, a] * dX[:, b], minlength=k)
                      for a in range(3) for b in range(3)], axis=1).reshape(k, 3, 3)
        T = np.stack([np.bincount(i, weights=dU[:, a] * dX[:, b], minlength=k)
                      for a in range(p) for b in range(3)], axis=1).reshape(k, p, 3)
        # pseudo-inverse of the tangential second moment: the normal direction (eigenvalue ~0)
        # gets no gradient, nor a direction the neighbours hardly span (collinear at a corner)
        w, Q = np.linalg.eigh(S)
        inv = np.where(w > 0.05 * w[:, -1:], 1.0 / np.maximum(w, 1e-300), 0.0)
        J = np.einsum("ipa,iab,ib,icb->ipc", T, Q, inv, Q)
        # such clusters, and those outside the copy, take their neighbours' mean gradient
        # (repeated: a corner's neighbours may be such clusters too)
        good = (w[:, 1] >= 0.05 * w[:, 2]) & measured
        for _ in range(8):
            Jg = (self.A @ np.where(good[:, None], J.reshape(k, -1), 0.0)).reshape(k, p, 3)
            n_good = self.A @ good.astype(np.float64)
            fix = ~good & (n_good > 0)
            if not fix.any():
                break
            J[fix] = Jg[fix] / n_good[fix, None, None]
            good |= fix
        # clusters outside the copy: the mean of their known neighbours' linear extrapolations
        known = measured.copy()
        i_all = np.r_[self.Ek[:, 0], self.Ek[:, 1]]
        j_all = np.r_[self.Ek[:, 1], self.Ek[:, 0]]
        while not known.all():
            e = known[j_all] & ~known[i_all]
            if not e.any():  # cannot happen: the clusters of a connected surface are connected
                U[~known] = values.mean(axis=0)
                break
            a, b = i_all[e], j_all[e]
            ext = U[b] + np.einsum("ipc,ic->ip", J[b], self.Xk[a] - self.Xk[b])
            cnt = np.bincount(a, minlength=k)
            new = cnt > 0
            for q in range(p):
                U[new, q] = np.bincount(a, weights=ext[:, q], minlength=k)[new] / cnt[new]
            known |= new
        out = np.empty((len(self.X), p))
        prefer_threading_layer()
        _first_order_kernel(self.X, self.cluster, self.Xk, self.kptr, self.kind, 0.5 / self.sigma**2,
                            U, np.ascontiguousarray(J), out)
        return out
