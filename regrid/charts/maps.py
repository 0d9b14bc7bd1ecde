"""Integer maps between two chart grids' lattice indices: by shared nodes, by a common uv frame, across a band's cut.

Windows of one frame relate their lattice indices by an integer affine map
``ij' = ij M + t`` with ``M = G G'^-1`` and ``t`` from one window's lattice
predicting the other's nodes (:func:`frame_map`); other charts relate by
the nodes they validated at the same places (3D, within :data:`NODE_MATCH`
of the shortest generator): M is the unimodular matrix under which the two
charts' generators have the closest metric and that places most of the
matched nodes exactly (:data:`_AGREE` of them, 3 matches at least;
:func:`integer_map`). Two charts that overlap in two places around a tube
agree on one shift per place; the shifts differ by the wrap.
"""

from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from ..lattice import BASIS_CHANGES, basis_change_errors, lattice_coordinates
from .metric import SAME_METRIC

NODE_MATCH = 0.35  # nodes of two charts match within this many shortest generators
_AGREE = 0.8  # share of matched nodes an integer map must place exactly


def inverse_map(M, t):
    """The inverse ``(M^-1, -t M^-1)`` of the integer map ``ij -> ij M + t``."""
    Mi = np.rint(np.linalg.inv(M)).astype(np.int64)
    return Mi, -t @ Mi


def integer_map(a, b, Ga=None, Gb=None, *, metric_tol=0.05):
    """Integer affine map ``b = a M + t`` between matched lattice indices; (M, t, agreement, others) or None.

    ``others``: further shifts that at least 2 (and a fifth of the) matches
    agree on, where two charts overlap in two places around a periodic
    surface; each differs from ``t`` by a wrap (in ``b``'s indices).

    With both charts' generators, the candidates are the unimodular M (entries
    within +-2) under which the two lattices have the closest metric
    (``Ga Ga^T`` against ``(M Gb)(M Gb)^T``, relative to the largest entry:
    within `metric_tol` of the closest, which must itself be within
    :data:`~regrid.charts.metric.SAME_METRIC`), so a map is found even when the shared nodes lie
    on one line (a thin overlap), and between charts of a band two or three
    rows wide, whose generator across the band each chart measures to a few
    percent only; M is the candidate that places most matches exactly.
    Without generators, M is the rounded least-squares fit.
    """
    n = len(a)
    if n < (3 if Ga is not None else 4):
        return None
    if Ga is None:
        X = np.c_[a, np.ones(n)].astype(float)
        if np.linalg.matrix_rank(X) < 3:
            return None
        sol, *_ = np.linalg.lstsq(X, b.astype(float), rcond=None)
        cands = [np.rint(sol[:2]).astype(np.int64)]
    else:
        err = basis_change_errors(Ga, Gb)
        if err.min() > SAME_METRIC:
            return None
        cands = BASIS_CHANGES[err <= err.min() + metric_tol]
    best = None
    for M in cands:
        if abs(round(np.linalg.det(M))) != 1:
            continue
        d = b - a @ M
        vals, counts = np.unique(d, axis=0, return_counts=True)
        order = np.argsort(-counts, kind="stable")
        # two charts larger than half a tube's girth overlap on both sides:
        # each side agrees on its own shift, and the shifts differ by the wrap
        shifts = [vals[k] for k in order if counts[k] >= max(2, 0.2 * n)] or [vals[order[0]]]
        agree = float(sum(counts[k] for k in order if counts[k] >= max(2, 0.2 * n)) / n)
        key = (int(counts[order[0]]), agree)
        if best is None or key > best[0]:
            best = (key, np.asarray(M, np.int64), shifts[0], agree, shifts[1:])
    if best is None or best[3] < _AGREE:
        return None
    return best[1], best[2], best[3], best[4]


def node_matches(p, q):
    """Indices of the nodes of chart grids p and q at the same place (mutual nearest, within tolerance)."""
    short = min(np.linalg.norm(p.generators, axis=1).min(), np.linalg.norm(q.generators, axis=1).min())
    tol = NODE_MATCH * short
    d, j = cKDTree(q.xyz).query(p.xyz)
    back = cKDTree(p.xyz).query(q.xyz)[1]
    i = np.flatnonzero((d <= tol) & (back[j] == np.arange(len(p.xyz))))
    return i, j[i]


def _frame_matches(p, q, reach=6.0):
    """Node pairs of chart grids p, q of one frame: q's nodes near p's, given p's lattice indices by rounding.

    Returns ``(a, b)``: (k, 2) indices in p's and q's lattices of the same
    nodes. In a common uv frame p's lattice predicts q's nodes (within
    :data:`NODE_MATCH` of its shortest generator) up to `reach` cells (longest
    generators) beyond its own, so two windows relate even where few nodes
    were validated by both, or a window between them found none.
    """
    Gp = p.generators
    short = float(np.linalg.norm(Gp, axis=1).min())
    d, _ = cKDTree(p.uv).query(q.uv)
    near = d <= reach * float(np.linalg.norm(Gp, axis=1).max()) * 1.01
    real = lattice_coordinates(q.uv[near], Gp, p.origin)
    a = np.rint(real).astype(np.int64)
    ok = np.linalg.norm((real - a) @ Gp, axis=1) <= NODE_MATCH * short
    return a[ok], q.ij[near][ok]


def frame_map(p, q):
    """Integer map ``ij_q = ij_p M + t`` between two chart grids of one frame, and its support; or None.

    In a common uv frame ``M = G_p G_q^-1`` (rounded; within 0.2 of an
    integer matrix, unimodular), so a band two rows wide, whose matches
    alone leave a shear along its rows open, still gets the right one; ``t``
    is the shift most of the predicted pairs (:func:`_frame_matches`, 3 at
    least) agree on, :data:`_AGREE` of them; the support is their number.
    """
    X = p.generators @ np.linalg.inv(q.generators)
    M = np.rint(X).astype(np.int64)
    if np.abs(X - M).max() > 0.2 or abs(round(np.linalg.det(M))) != 1:
        return None
    for reach in (6.0, 2.0):  # nearer nodes only where the far ones disagree (a lattice drifting along a cone)
        a, b = _frame_matches(p, q, reach)
        if len(a) < 3:
            return None
        vals, counts = np.unique(b - a @ M, axis=0, return_counts=True)
        k = int(np.argmax(counts))
        if counts[k] >= _AGREE * len(a):
            return M, vals[k], int(counts[k])
    return None


def seam_edges(chart_grids, seams):
    """Integer maps across the cut of each band: {(a, b): (M, t, support)} from the seam map.

    A chart grid near the cut's left side (of the two with the smallest x of
    their nodes) has its nodes mapped by the seam map beyond the right end,
    where one near the right side (of the two with the largest) predicts
    their indices; the nearest pair that agrees on an integer map gives the edge.
    """
    edges = {}
    for frame, (R, t) in seams.items():
        mine = [k for k, it in enumerate(chart_grids) if it.frame == frame]
        lefts = sorted(mine, key=lambda k: chart_grids[k].uv[:, 0].min())[:2]
        rights = sorted(mine, key=lambda k: -chart_grids[k].uv[:, 0].max())[:2]
        for a, b in ((a, b) for a in lefts for b in rights if a != b):
            # a's lattice and nodes carried across the cut, into b's part of the frame
            pa = chart_grids[a]
            moved = replace(pa, uv=pa.uv @ R.T + t, generators=pa.generators @ R.T, origin=pa.origin @ R.T + t)
            m = frame_map(moved, chart_grids[b])
            if m is not None:  # keyed (b, a), never a key of the frame's own edges (a < b there)
                edges[(b, a) if a < b else (a, b)] = (*(inverse_map(m[0], m[1]) if a < b else (m[0], m[1])), m[2])
                break
    return edges
