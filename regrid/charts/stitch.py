"""Stitching: the chart grids related by integer maps, put in one lattice's indices, with the wrap found.

A spanning tree of the integer maps between chart grids (:mod:`regrid.charts.maps`)
expresses every chart in one chart's lattice indices; a loop of maps that
comes back shifted by a lattice vector goes around the surface: the *wrap*.
Nodes equal modulo the wrap are one node. A chart joins the tree only where
its metric in the root's indices is within
:data:`~regrid.charts.metric.SAME_METRIC` of the root's, so a chain of close
metrics that drifts off (around the tube of a patterned torus, not
developable) starts grids of its own: regions of local regularity. The
lattice's generators are the median metric (Gram matrix) over the charts;
``metric_spread`` the largest relative Gram difference of a chart from it
(tyre windows 0.02-0.13, tubes 0, the largest grid on a patterned torus
0.19; tyre_family 30K seeds 0-2 and 50K seeds 0-7, torus_family seed 0, 20K).
"""

import heapq
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from ..lattice import integer_change_of_basis, metric_gap, reduce_basis
from .maps import NODE_MATCH, frame_map, integer_map, inverse_map, node_matches, seam_edges
from .metric import SAME_METRIC


@dataclass(frozen=True)
class ChartGrid:
    """One grid a chart found, with its validated nodes: what stitching relates to the other charts' grids.

    chart, grid : indices of the chart and of its grid; ij, xyz, vertex (the
    surface's), score, central (distance to the chart's centre), label, uv :
    per validated node; generators, origin : the grid's lattice in the
    chart's uv; frame : the chart's frame (windows of one band share one).
    """

    chart: int
    grid: int
    ij: np.ndarray
    xyz: np.ndarray
    vertex: np.ndarray
    score: np.ndarray
    central: np.ndarray
    label: np.ndarray
    generators: np.ndarray
    origin: np.ndarray
    uv: np.ndarray
    frame: object


@dataclass(frozen=True)
class StitchedGrid:
    """One lattice stitched from chart grids.

    generators : (2, 2) reduced; ij (k, 2) node indices (one per node,
    canonical modulo the wrap), xyz (k, 3), vertex (k,), score (k,);
    wrap : (2,) ints in `generators`' indices, or None; metric_spread (see
    the module notes); members : the (chart, grid) stitched; maps :
    {(chart, grid): (M, t)} into the unreduced indices; node_of :
    {unreduced index tuple: node}; basis_change : ``ij = unreduced ij @
    basis_change``; generators_unreduced, wrap_unreduced : the root's basis;
    member_grids : {(chart, grid): ChartGrid}.
    """

    generators: np.ndarray
    ij: np.ndarray
    xyz: np.ndarray
    vertex: np.ndarray
    score: np.ndarray
    metric_spread: float
    wrap: object
    wrap_unreduced: object
    members: list
    maps: dict
    node_of: dict
    basis_change: np.ndarray
    generators_unreduced: np.ndarray
    member_grids: dict


def grids_of_charts(charts):
    """Every :class:`ChartGrid` with validated nodes, in chart order."""
    out = []
    for c, ch in enumerate(charts):
        r = ch.result
        if not r.detected:
            continue
        for g, (grid, el) in enumerate(zip(r.grids, r.elements)):
            ok = np.asarray(el.validated, bool)
            if not ok.any():
                continue
            vert_local = np.asarray(r.node_vertex[g])[ok]
            out.append(ChartGrid(chart=c, grid=g, ij=np.asarray(grid.ij, np.int64)[ok],
                                 xyz=np.asarray(r.node_xyz[g], float)[ok], vertex=ch.vertices[vert_local],
                                 score=np.asarray(el.score, float)[ok], central=ch.distance[vert_local],
                                 label=np.asarray(el.node_label)[ok], generators=np.asarray(grid.generators, float),
                                 origin=np.asarray(grid.origin, float), uv=np.asarray(grid.uv, float)[ok],
                                 frame=ch.frame))
    return out


def _edges(chart_grids, seams):
    """``(edges, extra_shifts)``: {(a, b): (M, t, support)} between chart grids, and the second shifts of a pair."""
    edges, extra_shifts = {}, {}
    for a in range(len(chart_grids)):
        for b in range(a + 1, len(chart_grids)):
            p, q = chart_grids[a], chart_grids[b]
            if p.chart == q.chart:
                continue
            if p.frame is not None and p.frame == q.frame:
                m = frame_map(p, q)
                if m is not None:
                    edges[(a, b)] = m
                    continue
                # the frame's lattice does not predict the other window's
                # nodes (a cone's band, its rows turning and its pitch
                # drifting along the band): related by their shared nodes
            i, j = node_matches(p, q)
            m = integer_map(p.ij[i], q.ij[j], p.generators, q.generators)
            if m is not None:
                edges[(a, b)] = (m[0], m[1], m[2] * len(i))
                extra_shifts[(a, b)] = [m[1] - t2 for t2 in m[3]]
    edges.update(seam_edges(chart_grids, seams))
    return edges, extra_shifts


def _grow_tree(root, chart_grids, edges, incident, maps, comp, grid_index):
    """Chart grids joined to `root`, most supported maps first: ``(members, loops)``; fills `maps` and `comp`.

    A maximum spanning tree, so a map a cell off closes a loop (and is no
    wrap, see :func:`same_places`) rather than carrying its error into the tree.
    ``loops``: ``(q, M, t)`` for each edge that reached an item already in the tree.
    """
    maps[root] = (np.eye(2, dtype=np.int64), np.zeros(2, np.int64))
    comp[root] = grid_index
    members, loops = [root], []
    heap = [(-edges[key][2], n, root, key) for n, key in enumerate(incident.get(root, []))]
    heapq.heapify(heap)
    count = len(heap)
    root_gram = chart_grids[root].generators @ chart_grids[root].generators.T
    while heap:
        _, _, p, (a, b) = heapq.heappop(heap)
        M, t, _ = edges[(a, b)]
        q = b if p == a else a
        # the map from p's indices to q's
        Mpq, tpq = (M, t) if p == a else inverse_map(M, t)
        Mp, tp = maps[p]
        Mi, ti = inverse_map(Mpq, tpq)  # q -> p
        Mq, tq = Mi @ Mp, ti @ Mp + tp
        if q not in maps:
            Bq = np.linalg.inv(Mq) @ chart_grids[q].generators  # the root's index basis in q's uv
            if float(metric_gap(root_gram, Bq @ Bq.T)) > SAME_METRIC:
                continue  # a chain of close metrics drifting off (a torus): not the root's lattice
            maps[q] = (Mq, tq)
            comp[q] = comp[root]
            members.append(q)
            for key in incident.get(q, []):
                if key != (a, b):
                    heapq.heappush(heap, (-edges[key][2], count, q, key))
                    count += 1
        else:
            loops.append((q, Mq, tq))
    return members, loops


def _candidate_wraps(root, members, loops, chart_grids, maps, comp, seam_shifts, extra_shifts):
    """Lattice vectors (root's indices) that may be the wrap: seam shifts, a pair's second shifts, loop shifts."""
    wraps = []
    for m in members:  # a band cut open: its seam shift in lattice indices
        it = chart_grids[m]
        if it.chart in seam_shifts:
            w = np.linalg.solve(it.generators.T, np.asarray(seam_shifts[it.chart], float))
            wi = np.rint(w).astype(np.int64)
            short = float(np.linalg.norm(it.generators, axis=1).min())
            if np.any(wi != 0) and np.linalg.norm((w - wi) @ it.generators) <= NODE_MATCH * short:
                wraps.append(wi @ maps[m][0])
    for (a, b), shifts in extra_shifts.items():  # one pair overlapping twice: its shifts differ by a wrap
        if a in maps and b in maps and comp.get(a) == comp[root]:
            wraps.extend(np.asarray(w) @ maps[b][0] for w in shifts)
    for q, Mq, tq in loops:
        Mo, to = maps[q]
        if not np.array_equal(Mo, Mq):
            continue
        d = tq - to  # one node's global indices via the two paths differ by this
        if np.any(d != 0):
            wraps.append(d)
    return wraps


def stitch(charts, min_nodes, seam_shifts=None, seams=None):
    """One :class:`StitchedGrid` per connected set of chart grids (see the module notes).

    `seam_shifts`: {chart: flat vector} for charts that are a band cut open
    (:func:`regrid.charts.bands.band_chart`): the lattice vector nearest that
    vector (within :data:`~regrid.charts.maps.NODE_MATCH` shortest
    generators) is a wrap. `seams`: {frame: seam map} of bands searched in
    windows (:func:`regrid.charts.bands.band_windows`): windows of one frame
    relate by their uv, and the first and last across the cut.
    """
    seam_shifts = seam_shifts or {}
    chart_grids = grids_of_charts(charts)
    edges, extra_shifts = _edges(chart_grids, seams or {})
    incident = {}
    for key in edges:
        for k in key:
            incident.setdefault(k, []).append(key)
    # components, largest chart grid first as the root of each
    order = sorted(range(len(chart_grids)), key=lambda k: -len(chart_grids[k].ij))
    maps, comp = {}, {}
    grids = []
    for root in order:
        if root in maps:
            continue
        members, loops = _grow_tree(root, chart_grids, edges, incident, maps, comp, len(grids))
        wraps = _candidate_wraps(root, members, loops, chart_grids, maps, comp, seam_shifts, extra_shifts)
        wrap = primitive_wrap(same_places(wraps, chart_grids, members, maps))
        grids.append(_global_grid(chart_grids, members, maps, wrap))
    return distinct_grids(grids, min_nodes)


def same_places(wraps, chart_grids, members, maps):
    """The candidate wraps under which the stitched nodes are one place in 3D.

    A wrap maps every node onto itself: where the stitched lattice holds
    nodes ``ij`` and ``ij + w`` (one node reached by two paths), they lie
    within :data:`~regrid.charts.maps.NODE_MATCH` of the shortest generator of each other (median
    over such pairs). A loop of maps that disagree by a cell (a wrong shift
    between two charts) gives a short shift whose pairs are neighbouring
    nodes, a cell apart: it is no wrap. A candidate without such pairs stays.
    """
    if not wraps:
        return wraps
    xyz = {}
    for m in members:
        it = chart_grids[m]
        M, t = maps[m]
        for key, x in zip(map(tuple, (it.ij @ M + t).tolist()), it.xyz):
            xyz.setdefault(key, x)
    short = min(float(np.linalg.norm(chart_grids[m].generators, axis=1).min()) for m in members)
    kept = []
    for w in wraps:
        w = [int(v) for v in w]
        d = [np.linalg.norm(xyz[k] - xyz[(k[0] + w[0], k[1] + w[1])]) for k in xyz
             if (k[0] + w[0], k[1] + w[1]) in xyz]
        if not d or float(np.median(d)) <= NODE_MATCH * short:
            kept.append(np.asarray(w, np.int64))
    return kept


def _with_nodes(g, keep):
    """Stitched grid `g` with only its nodes in `keep` (a (k,) bool mask)."""
    drop = {k for k, n in g.node_of.items() if not keep[n]}
    new_index = np.cumsum(keep) - 1
    return replace(g, ij=g.ij[keep], xyz=g.xyz[keep], vertex=g.vertex[keep], score=g.score[keep],
                   node_of={k: int(new_index[n]) for k, n in g.node_of.items() if k not in drop})


def distinct_grids(grids, min_nodes):
    """The stitched grids, largest first, each without the nodes an earlier one has; small ones dropped.

    Charts whose lattice did not stitch to the others (too few shared nodes)
    repeat nodes of a larger grid: those nodes stay with the larger grid.
    """
    kept, taken = [], []
    for g in sorted(grids, key=lambda g: -len(g.ij)):
        keep = np.ones(len(g.ij), bool)
        short = float(np.linalg.norm(g.generators, axis=1).min())
        if taken:
            d, _ = cKDTree(np.concatenate(taken)).query(g.xyz)
            keep = d > 0.5 * short
        if keep.sum() < min_nodes:
            continue
        if not keep.all():
            g = _with_nodes(g, keep)
        kept.append(g)
        taken.append(g.xyz)
    return kept


#: A stitched node whose relief (the most within a quarter of the shortest
#: generator) is under this share of its grid's median is on plain surface
#: and dropped: tracking carries a lattice a row beyond the elements, onto a
#: plain band (cup_family 50K seed 16: 19 such nodes at 0.01-0.22, the 328
#: on beads 0.06-1.9, 1 % of them under 0.12).
_PLAIN_NODE = 0.25


def without_plain_nodes(g, V, high):
    """Stitched grid `g` without its nodes on plain surface (:data:`_PLAIN_NODE`); `high` is the relief."""
    short = float(np.linalg.norm(g.generators, axis=1).min())
    near = cKDTree(V).query_ball_point(g.xyz, 0.25 * short)
    relief = np.array([high[k].max() if len(k) else 0.0 for k in near])
    keep = relief >= _PLAIN_NODE * float(np.median(relief))
    if keep.all():
        return g
    return _with_nodes(g, keep)


def primitive_wrap(wraps):
    """The shortest lattice vector that all loop shifts are multiples of (None without a loop shift)."""
    if not wraps:
        return None
    W = np.array(wraps, dtype=np.int64)
    w0 = W[int(np.argmin(np.abs(W).sum(axis=1)))]
    g = np.gcd.reduce(np.abs(w0))
    u = w0 // max(g, 1)
    cross = W[:, 0] * u[1] - W[:, 1] * u[0]
    W = W[cross == 0]  # shifts along one direction (a tube's circumference)
    n = (W @ u) // int(u @ u)
    k = int(np.gcd.reduce(np.abs(n))) if len(n) else 1
    w = k * u
    if w[0] < 0 or (w[0] == 0 and w[1] < 0):
        w = -w
    return w


def canonical_indices(ij, wrap):
    """Representatives modulo `wrap`: each index shifted by whole wraps into one period."""
    if wrap is None:
        return ij
    w = np.asarray(wrap, dtype=np.int64)
    k = np.floor((ij @ w) / float(w @ w) + 1e-9).astype(np.int64)
    return ij - k[:, None] * w[None]


def _consensus_metric(chart_grids, members, maps):
    """``(gram, spread)``: the median metric of the members in the root's indices and the largest gap from it."""
    grams = []
    for m in members:
        # the global basis in this chart's uv: rows of M^-1 G
        B = np.linalg.inv(maps[m][0]) @ chart_grids[m].generators
        grams.append(B @ B.T)
    gram = np.median(np.array(grams), axis=0)
    # how far the charts' metrics lie from the consensus (relative Gram
    # difference): a few hundredths on a developable part, more where the
    # surface bends its lattice (a torus)
    return gram, max(float(metric_gap(gram, g)) for g in grams)


def _one_node_per_place(chart_grids, members, maps, wrap, short):
    """``{index: (centrality, member, row)}``: each node class once, from the member where it is most central.

    One node at one place: where two charts' maps disagree by a cell (a band
    two rows wide leaves that open at times) the same element gets two
    indices; the one seen most centrally stays.
    """
    best = {}
    for m in members:
        it = chart_grids[m]
        M, t = maps[m]
        for r, key in enumerate(map(tuple, canonical_indices(it.ij @ M + t, wrap).tolist())):
            cand = (it.central[r], m, r)
            if key not in best or cand < best[key]:
                best[key] = cand
    keys = sorted(best, key=lambda k: best[k])
    X = np.array([chart_grids[best[k][1]].xyz[best[k][2]] for k in keys]).reshape(-1, 3)
    taken = np.zeros(len(keys), bool)
    tree = cKDTree(X) if len(X) else None
    for n in range(len(keys)):
        if not taken[n]:
            near = tree.query_ball_point(X[n], 0.5 * short)
            taken[[k for k in near if k > n]] = True
    return {k: best[k] for n, k in enumerate(keys) if not taken[n]}


def _global_grid(chart_grids, members, maps, wrap):
    """The :class:`StitchedGrid` of `members` (every node once) with their consensus generators."""
    gram, spread = _consensus_metric(chart_grids, members, maps)
    g1 = np.sqrt(gram[0, 0])
    c = gram[0, 1] / g1
    G = np.array([[g1, 0.0], [c, np.sqrt(max(gram[1, 1] - c * c, 1e-300))]])
    short = float(np.sqrt(min(np.linalg.eigvalsh(gram).min(), gram[0, 0], gram[1, 1])))
    best = _one_node_per_place(chart_grids, members, maps, wrap, short)
    keys = sorted(best)
    ij = np.array(keys, dtype=np.int64).reshape(-1, 2)
    xyz = np.array([chart_grids[best[k][1]].xyz[best[k][2]] for k in keys]).reshape(-1, 3)
    vertex = np.array([chart_grids[best[k][1]].vertex[best[k][2]] for k in keys], dtype=np.int64)
    score = np.array([chart_grids[best[k][1]].score[best[k][2]] for k in keys])
    # reduced generators, indices and wrap in the reduced basis
    Gr = reduce_basis(G)
    U = integer_change_of_basis(Gr, G).astype(np.int64)  # Gr = U G
    Ui = np.rint(np.linalg.inv(U)).astype(np.int64)
    ij = ij @ Ui
    wrap_r = None if wrap is None else np.asarray(wrap) @ Ui
    keyed = [(chart_grids[m].chart, chart_grids[m].grid) for m in members]
    return StitchedGrid(generators=Gr, ij=ij, xyz=xyz, vertex=vertex, score=score, metric_spread=spread,
                        wrap=None if wrap_r is None else [int(x) for x in wrap_r], wrap_unreduced=wrap,
                        members=keyed, maps={k: maps[m] for k, m in zip(keyed, members)},
                        node_of={k: n for n, k in enumerate(keys)}, basis_change=Ui, generators_unreduced=G,
                        member_grids={k: chart_grids[m] for k, m in zip(keyed, members)})
