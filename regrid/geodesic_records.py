"""The fast-marching solver's precomputation: obtuse corners split by unfolding, and the update records.

Once per :class:`regrid.geodesics.GeodesicSolver`: the face neighbours
(:func:`face_neighbours`), every corner's geometry with the obtuse ones split
(:func:`build_corners`), and each emitting vertex's update data as one
contiguous run of fixed-size records (:func:`records_from_corners`, layout
:data:`REC_WORDS`), which the marches in :mod:`regrid.geodesic_march` read.
"""

import numpy as np
from numba import njit

__all__ = ["MAX_UNFOLD", "REC_WORDS", "face_neighbours", "build_corners", "records_from_corners"]

_INF = np.inf
# A corner is treated as degenerate (edge updates only) when sin^2 of its
# angle is below this: zero-area faces, coincident vertices, slivers.
_SIN2_DEGENERATE = 1e-12
# Cosine below which a corner counts as obtuse and is split by unfolding.
_COS_OBTUSE = -1e-9
# At most this many triangles are unfolded to split one obtuse corner.
MAX_UNFOLD = 24

# A march is bound by memory latency, not arithmetic: vertices are accepted
# in front order, which jumps around the mesh. So each emitter's update data
# is one contiguous run of fixed-size records (rows of REC_WORDS float64
# words), fetched into cache with a software prefetch when the vertex first
# enters the heap (a front's width of pops before it is needed).
#
# Record row: words 0-1 hold int32 (target c, second vertex o1, o2, unused);
# an empty slot holds c itself, which is never accepted when it is read.
# Words 2-8: length of edge (v, c) (inf for a virtual edge), then
# (L, cx, cy) per triangle: the frame of edge (v, o) with v at the origin,
# o at (L, 0) and c at (cx, cy), cy > 0.
REC_WORDS = 9


# --------------------------------------------------------------------------
# Precomputation (once per solver)
# --------------------------------------------------------------------------


def face_neighbours(F):
    """(m, 3) face across local edge e (opposite corner e), -1 on boundary or non-manifold edges."""
    m = len(F)
    a = np.concatenate([F[:, 1], F[:, 2], F[:, 0]])
    b = np.concatenate([F[:, 2], F[:, 0], F[:, 1]])
    lo = np.minimum(a, b).astype(np.int64)
    hi = np.maximum(a, b).astype(np.int64)
    key = lo * (int(F.max()) + 1) + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    start = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    count = np.diff(np.r_[start, len(ks)])
    pair = start[count == 2]
    nbr = np.full(3 * m, -1, np.int64)
    h0 = order[pair]
    h1 = order[pair + 1]
    nbr[h0] = h1 % m
    nbr[h1] = h0 % m
    # half-edge h = e * m + f  ->  nbr[f, e]
    return np.ascontiguousarray(nbr.reshape(3, m).T)


@njit(cache=True, nogil=True)
def _unfold_corner(V, F, nbr, f, ic, max_steps):
    """Split the obtuse corner ``ic`` of face ``f`` by unfolding.

    Returns ``(p, x, y, ok)``: mesh vertex ``p`` whose unfolded position
    ``(x, y)`` (frame: corner at the origin, first other vertex on +x, second
    other vertex in the upper half-plane) lies strictly inside the acute
    section of the obtuse angle; ``ok`` False when the strip hits a boundary,
    a non-manifold or degenerate edge, or ``max_steps`` first.
    """
    c = F[f, ic]
    a = F[f, (ic + 1) % 3]
    b = F[f, (ic + 2) % 3]
    ea = V[a] - V[c]
    eb = V[b] - V[c]
    la = np.sqrt(ea @ ea)
    lb = np.sqrt(eb @ eb)
    cth = (ea @ eb) / (la * lb)
    sth = np.sqrt(max(1.0 - cth * cth, 0.0))
    theta = np.arctan2(sth, cth)
    lo_ang = theta - 0.5 * np.pi  # acute section: lo_ang < phi < pi/2
    hi_ang = 0.5 * np.pi
    # current edge (u, w) with 2D positions, previous third vertex position q
    u = a
    w = b
    ux, uy = la, 0.0
    wx, wy = lb * cth, lb * sth
    qx, qy = 0.0, 0.0
    face = f
    for _ in range(max_steps):
        # local edge of `face` that joins u and w
        e = -1
        for k in range(3):
            s0 = F[face, (k + 1) % 3]
            s1 = F[face, (k + 2) % 3]
            if (s0 == u and s1 == w) or (s0 == w and s1 == u):
                e = k
        if e < 0:
            return -1, 0.0, 0.0, False
        g = nbr[face, e]
        if g < 0:
            return -1, 0.0, 0.0, False
        p = -1
        for k in range(3):
            t = F[g, k]
            if t != u and t != w:
                p = t
        if p < 0 or p == c:
            return -1, 0.0, 0.0, False
        dux = wx - ux
        duy = wy - uy
        luw = np.sqrt(dux * dux + duy * duy)
        if luw <= 0.0:
            return -1, 0.0, 0.0, False
        dux /= luw
        duy /= luw
        d_up = V[p] - V[u]
        d_wp = V[p] - V[w]
        lup2 = d_up @ d_up
        lwp2 = d_wp @ d_wp
        x = (luw * luw + lup2 - lwp2) / (2.0 * luw)
        y2 = lup2 - x * x
        if y2 <= 1e-12 * lup2:
            return -1, 0.0, 0.0, False
        y = np.sqrt(y2)
        # normal pointing away from the previous third vertex
        nx, ny = -duy, dux
        if (qx - ux) * nx + (qy - uy) * ny > 0.0:
            nx, ny = -nx, -ny
        px = ux + x * dux + y * nx
        py = uy + x * duy + y * ny
        phi = np.arctan2(py, px)
        if lo_ang < phi < hi_ang:
            return p, px, py, True
        if phi <= lo_ang:
            # section lies between p and w: cross edge (p, w)
            qx, qy = ux, uy
            u = p
            ux, uy = px, py
        else:
            qx, qy = wx, wy
            w = p
            wx, wy = px, py
        face = g
    return -1, 0.0, 0.0, False


@njit(cache=True, nogil=True)
def build_corners(V, F, nbr, max_steps):
    """Corner records ``(c, a, b, l_ca, l_cb, dot, edge_a, edge_b)`` for every update triangle.

    Acute corners give one record, obtuse corners two (split at the
    unfolded vertex; the edge to it is virtual, a straight path in the strip),
    degenerate corners one record with ``dot = nan`` (edge updates only).
    """
    m = F.shape[0]
    cap = 6 * m
    ci = np.empty((cap, 3), np.int64)
    cf = np.empty((cap, 3), np.float64)
    ce = np.empty((cap, 2), np.bool_)
    k = 0
    n_split = 0
    n_fail = 0
    for f in range(m):
        for ic in range(3):
            c = F[f, ic]
            a = F[f, (ic + 1) % 3]
            b = F[f, (ic + 2) % 3]
            ea = V[a] - V[c]
            eb = V[b] - V[c]
            la2 = ea @ ea
            lb2 = eb @ eb
            dot = ea @ eb
            la = np.sqrt(la2)
            lb = np.sqrt(lb2)
            det = la2 * lb2 - dot * dot
            ci[k, 0] = c
            ci[k, 1] = a
            ci[k, 2] = b
            cf[k, 0] = la
            cf[k, 1] = lb
            ce[k, 0] = True
            ce[k, 1] = True
            if not (det > _SIN2_DEGENERATE * la2 * lb2):
                cf[k, 2] = np.nan
                k += 1
                continue
            if dot < _COS_OBTUSE * la * lb:
                p, px, py, ok = _unfold_corner(V, F, nbr, f, ic, max_steps)
                if ok:
                    lp = np.sqrt(px * px + py * py)
                    cth = dot / (la * lb)
                    sth = np.sqrt(max(1.0 - cth * cth, 0.0))
                    # (c; a, p): a = (la, 0)
                    cf[k, 1] = lp
                    cf[k, 2] = la * px
                    ci[k, 2] = p
                    ce[k, 1] = True
                    k += 1
                    # (c; p, b): b = lb (cos, sin)
                    ci[k, 0] = c
                    ci[k, 1] = p
                    ci[k, 2] = b
                    cf[k, 0] = lp
                    cf[k, 1] = lb
                    cf[k, 2] = px * lb * cth + py * lb * sth
                    ce[k, 0] = True
                    ce[k, 1] = True
                    k += 1
                    n_split += 1
                    continue
                n_fail += 1
            cf[k, 2] = dot
            k += 1
    return ci[:k], cf[:k], ce[:k], n_split, n_fail


@njit(cache=True, nogil=True)
def _record_entries(ci, cf, ce, n):
    """Update records keyed by the accepted ("emitting") vertex, straight from the corner records.

    Every corner record ``(c; a, b)`` gives two entries, emitter ``a`` (second
    vertex ``b``) and emitter ``b`` (second vertex ``a``), both with target
    ``c``: the length of edge (emitter, c) (inf for a virtual edge) and, when
    the corner is a proper triangle, the frame ``(L, cx, cy)`` of edge
    (emitter, other) with the emitter at the origin, the other vertex at
    ``(L, 0)`` and ``c`` at ``(cx, cy)``, ``cy > 0``. Entries are grouped by
    emitter (counting sort), then by target (stable insertion sort, triangle
    entries first); the entries of one directed edge ``(emitter, c)`` share
    one edge length (their minimum) and fill record rows two triangles at a
    time (see ``REC_WORDS``). Returns the sorted entries and the counts
    (rows, directed edges, triangle entries) for :func:`_fill_records`.
    """
    e_emit, e_tgt, e_oth, e_led, e_L, e_cx, e_cy, keep = _corner_entries(ci, cf, ce)
    order, start = _sort_entries(e_emit, e_tgt, e_oth, keep, n)
    total = start[n]
    nr, n_pairs, n_tri = _count_record_rows(order, total, e_emit, e_tgt, e_oth)
    return order, total, e_emit, e_tgt, e_oth, e_led, e_L, e_cx, e_cy, nr, n_pairs, n_tri


@njit(cache=True, nogil=True)
def _corner_entries(ci, cf, ce):
    """The two entries of every corner record (emitter ``a`` and emitter ``b``), and which to keep.

    An entry is kept when it has a finite edge length or a proper triangle frame.
    """
    K = ci.shape[0]
    N = 2 * K
    e_emit = np.empty(N, np.int64)
    e_tgt = np.empty(N, np.int64)
    e_oth = np.empty(N, np.int64)
    e_led = np.empty(N, np.float64)
    e_L = np.empty(N, np.float64)
    e_cx = np.empty(N, np.float64)
    e_cy = np.empty(N, np.float64)
    keep = np.zeros(N, np.bool_)
    for k in range(K):
        la = cf[k, 0]
        lb = cf[k, 1]
        dot = cf[k, 2]
        det = la * la * lb * lb - dot * dot
        tri = np.isfinite(dot) and det > 0
        if not tri:
            dot = 0.0
        L2 = la * la + lb * lb - 2.0 * dot
        L = np.sqrt(L2) if L2 > 0.0 else 0.0
        tri = tri and L > 0
        if not tri:
            L = 1.0
        for s in range(2):
            h = k if s == 0 else K + k
            lv = la if s == 0 else lb
            lo = lb if s == 0 else la
            cx = (lv * lv + L * L - lo * lo) / (2.0 * L)
            cy2 = lv * lv - cx * cx
            cy = np.sqrt(cy2) if cy2 > 0.0 else 0.0
            e_emit[h] = ci[k, 1 + s]
            e_tgt[h] = ci[k, 0]
            e_oth[h] = ci[k, 2 - s] if (tri and cy > 0) else -1
            e_led[h] = lv if ce[k, s] else np.inf
            e_L[h] = L
            e_cx[h] = cx
            e_cy[h] = cy
            keep[h] = np.isfinite(e_led[h]) or e_oth[h] >= 0
    return e_emit, e_tgt, e_oth, e_led, e_L, e_cx, e_cy, keep


@njit(cache=True, nogil=True)
def _sort_entries(e_emit, e_tgt, e_oth, keep, n):
    """Kept entries ordered by emitter (counting sort), then by target, triangle entries first (stable).

    Returns the order and each emitter's start in it, ``(n + 1,)``.
    """
    N = e_emit.shape[0]
    # counting sort by emitter (stable: entry order within an emitter kept)
    start = np.zeros(n + 1, np.int64)
    for h in range(N):
        if keep[h]:
            start[e_emit[h] + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    fill = start[:-1].copy()
    order = np.empty(start[n], np.int64)
    for h in range(N):
        if keep[h]:
            v = e_emit[h]
            order[fill[v]] = h
            fill[v] += 1
    # per emitter: stable insertion sort by (target, edge-only last)
    for v in range(n):
        for i in range(start[v] + 1, start[v + 1]):
            h = order[i]
            kt = e_tgt[h]
            ke = 1 if e_oth[h] < 0 else 0
            j = i - 1
            while j >= start[v]:
                g = order[j]
                if e_tgt[g] < kt or (e_tgt[g] == kt and (1 if e_oth[g] < 0 else 0) <= ke):
                    break
                order[j + 1] = g
                j -= 1
            order[j + 1] = h
    return order, start


@njit(cache=True, nogil=True)
def _count_record_rows(order, total, e_emit, e_tgt, e_oth):
    """Record rows (one per directed edge, two triangles a row), directed edges and triangle entries."""
    # count record rows: one per directed edge with at most two triangles
    n_pairs = 0
    n_tri = 0
    nr = 0
    i = 0
    while i < total:
        h = order[i]
        v = e_emit[h]
        c = e_tgt[h]
        j = i
        t = 0
        while j < total and e_emit[order[j]] == v and e_tgt[order[j]] == c:
            if e_oth[order[j]] >= 0:
                t += 1
            j += 1
        n_pairs += 1
        n_tri += t
        nr += max(1, (t + 1) // 2)
        i = j
    return nr, n_pairs, n_tri


@njit(cache=True, nogil=True)
def _fill_records(order, total, e_emit, e_tgt, e_oth, e_led, e_L, e_cx, e_cy, n, ri, rf):
    """Second half of :func:`records_from_corners`: write the record rows (``ri`` int32 and ``rf``
    float64 column views of one buffer) and return ``rstart``."""
    rstart = np.zeros(n + 1, np.int32)
    r = 0
    i = 0
    v_next = 0
    while i < total:
        h = order[i]
        v = e_emit[h]
        c = e_tgt[h]
        while v_next <= v:
            rstart[v_next] = r
            v_next += 1
        j = i
        elen = np.inf
        while j < total and e_emit[order[j]] == v and e_tgt[order[j]] == c:
            elen = min(elen, e_led[order[j]])
            j += 1
        # triangle entries come first within the group
        q = i
        while True:
            ri[r, 0] = c
            ri[r, 1] = c
            ri[r, 2] = c
            rf[r, 0] = elen
            for s in range(2):
                if q < j and e_oth[order[q]] >= 0:
                    g = order[q]
                    ri[r, 1 + s] = e_oth[g]
                    rf[r, 1 + 3 * s] = e_L[g]
                    rf[r, 2 + 3 * s] = e_cx[g]
                    rf[r, 3 + 3 * s] = e_cy[g]
                    q += 1
            r += 1
            if q >= j or e_oth[order[q]] < 0:
                break
        i = j
    while v_next <= n:
        rstart[v_next] = r
        v_next += 1
    return rstart


def records_from_corners(ci, cf, ce, n):
    """Update records keyed by the accepted ("emitting") vertex, straight from the corner records.

    Returns ``(rstart, ints, buf, n_directed_edges, n_update_triangles)``:
    ``buf`` the (r, REC_WORDS) float64 record buffer and ``ints`` its int32
    view (see :func:`_record_entries` for the layout).
    """
    order, total, e_emit, e_tgt, e_oth, e_led, e_L, e_cx, e_cy, nr, n_pairs, n_tri = _record_entries(ci, cf, ce, n)
    buf = np.zeros((nr, REC_WORDS), np.float64)
    ints = buf.view(np.int32)
    rstart = _fill_records(order, total, e_emit, e_tgt, e_oth, e_led, e_L, e_cx, e_cy, n, ints[:, :3], buf[:, 2:])
    return rstart, ints, buf, n_pairs, n_tri
