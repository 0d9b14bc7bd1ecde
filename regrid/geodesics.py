"""Geodesic distances on triangle meshes by fast marching (paper section 3.1).

The solver is a fast marching method on triangulated surfaces (Kimmel and
Sethian 1998): a Dijkstra-like front propagation in which a vertex's
tentative distance is computed from *two* accepted vertices ``v, o`` of an
incident triangle. The update uses the virtual-source construction: the
triangle is laid flat, the point ``S`` with ``|S v| = d_v`` and
``|S o| = d_o`` on the far side of edge ``(v, o)`` is the unfolded source, and
the update ``|S c|`` is accepted only when the ray ``S -> c`` crosses the edge
``(v, o)`` (the front reaches ``c`` through the triangle) and is causal
(``>= max(d_v, d_o)``); otherwise the edge updates ``d_v + |v c|`` apply.
Unlike the planar-wavefront update this is exact for a point source on a
developable surface, so it has no point-source error (about 1% mean error
otherwise) and reproduces Euclidean distances on flat meshes to ~1e-5.

Triangles obtuse at the updated vertex are split by unfolding neighbouring
triangles into their plane until a vertex is found inside the acute section
of the obtuse angle (Kimmel and Sethian, section 4); the two virtual
triangles and the virtual edge (a straight segment inside the unfolded
strip, hence a surface path) replace the obtuse corner. Unfolding and all
per-corner geometry are precomputed once by :class:`GeodesicSolver`.

Everything heavy runs in numba: one source's march is a compiled loop over an
indexed 4-ary heap with decrease-key; many sources run in parallel over the
available threads (``numba.set_num_threads`` limits them), each thread with
its own state arrays. A march is bound by memory latency (vertices are
accepted in front order, all over the mesh), so every vertex's update data
is one contiguous run of records, prefetched when the vertex is first queued.
"""

import numpy as np
import scipy.sparse as sp
from llvmlite import ir as _llvm_ir
from numba import get_num_threads, njit, prange
from numba.core import cgutils, types
from numba.extending import intrinsic
from scipy.sparse.csgraph import connected_components as _connected_components
from scipy.sparse.csgraph import reverse_cuthill_mckee

from . import mesh as _mesh
from ._checks import _fail, check_float, check_int, check_mesh
from ._progress import as_progress
from ._threads import prefer_threading_layer
from .result import FarthestPointSamples

__all__ = ["GeodesicSolver", "geodesic_distances", "farthest_point_sampling"]

_INF = np.inf
# A corner is treated as degenerate (edge updates only) when sin^2 of its
# angle is below this: zero-area faces, coincident vertices, slivers.
_SIN2_DEGENERATE = 1e-12
# Cosine below which a corner counts as obtuse and is split by unfolding.
_COS_OBTUSE = -1e-9
# At most this many triangles are unfolded to split one obtuse corner.
_MAX_UNFOLD = 24


# --------------------------------------------------------------------------
# Precomputation (once per solver)
# --------------------------------------------------------------------------


def _face_neighbours(F):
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
def _build_corners(V, F, nbr, max_steps):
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
    time (see ``_REC_WORDS``). Returns the sorted entries and the counts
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
    """Second half of :func:`_records_from_corners`: write the record rows (``ri`` int32 and ``rf``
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


def _records_from_corners(ci, cf, ce, n):
    """Update records keyed by the accepted ("emitting") vertex, straight from the corner records.

    Returns ``(rstart, ints, buf, n_directed_edges, n_update_triangles)``:
    ``buf`` the (r, _REC_WORDS) float64 record buffer and ``ints`` its int32
    view (see :func:`_record_entries` for the layout).
    """
    order, total, e_emit, e_tgt, e_oth, e_led, e_L, e_cx, e_cy, nr, n_pairs, n_tri = _record_entries(ci, cf, ce, n)
    buf = np.zeros((nr, _REC_WORDS), np.float64)
    ints = buf.view(np.int32)
    rstart = _fill_records(order, total, e_emit, e_tgt, e_oth, e_led, e_L, e_cx, e_cy, n, ints[:, :3], buf[:, 2:])
    return rstart, ints, buf, n_pairs, n_tri


# --------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------

# A march is bound by memory latency, not arithmetic: vertices are accepted
# in front order, which jumps around the mesh. So each emitter's update data
# is one contiguous run of fixed-size records (rows of _REC_WORDS float64
# words), fetched into cache with a software prefetch when the vertex first
# enters the heap (a front's width of pops before it is needed).
#
# Record row: words 0-1 hold int32 (target c, second vertex o1, o2, unused);
# an empty slot holds c itself, which is never accepted when it is read.
# Words 2-8: length of edge (v, c) (inf for a virtual edge), then
# (L, cx, cy) per triangle: the frame of edge (v, o) with v at the origin,
# o at (L, 0) and c at (cx, cy), cy > 0.
_REC_WORDS = 9
# heap position codes of vertices not in the heap
_FAR = -1
_DONE = -2


def _prefetch_name():
    # LLVM names the intrinsic by its pointer type: opaque ``ptr`` (LLVM >= 15) or ``i8*``
    return "llvm.prefetch.p0" if str(_llvm_ir.IntType(8).as_pointer()) == "ptr" else "llvm.prefetch.p0i8"


@intrinsic
def _prefetch_row(typingctx, arr, idx):
    """Hint the CPU to load row ``arr[idx]`` of a 2-D array into cache (no other effect)."""
    sig = types.void(arr, idx)

    def codegen(context, builder, signature, args):
        aryty, idxty = signature.args
        ary = context.make_array(aryty)(context, builder, args[0])
        i = context.cast(builder, args[1], idxty, types.intp)
        zero = context.get_constant(types.intp, 0)
        ptr = cgutils.get_item_pointer2(
            context,
            builder,
            ary.data,
            cgutils.unpack_tuple(builder, ary.shape),
            cgutils.unpack_tuple(builder, ary.strides),
            aryty.layout,
            [i, zero],
            wraparound=False,
        )
        i8p = _llvm_ir.IntType(8).as_pointer()
        i32 = _llvm_ir.IntType(32)
        fnty = _llvm_ir.FunctionType(_llvm_ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, _prefetch_name())
        # read, high temporal locality, data cache
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(0), i32(3), i32(1)])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def _tri_update(dv, do, L, cx, cy, best):
    """Virtual-source update of the target through edge (v, o): ``min(best, |S c|)``."""
    # virtual point source S in the unfolded triangle with |S v| = dv,
    # |S o| = do, on the far side of edge (v, o)
    sx = ((dv - do) * (dv + do) + L * L) / (2.0 * L)
    sy2 = (dv - sx) * (dv + sx)
    if sy2 >= 0.0:
        sy = -np.sqrt(sy2)
        dx = cx - sx
        dy = cy - sy
        # ray S -> c must cross the edge (v, o) itself
        cross = sx * dy - dx * sy
        if cross >= 0.0 and cross <= L * dy:
            t2 = dx * dx + dy * dy
            # an improvement, and causal (t >= dv >= do); sqrt only when taken
            if t2 < best * best and t2 >= dv * dv and t2 >= do * do:
                best = np.sqrt(t2)
    return best


@njit(cache=True, nogil=True, inline="always")
def _sift_up(hk, hv, pos, i, key, val):
    """Put ``(key, val)`` at slot ``i`` or above (4-ary min-heap, ``pos`` = slot of each vertex)."""
    while i > 0:
        parent = (i - 1) >> 2
        pk = hk[parent]
        if pk <= key:
            break
        pv = hv[parent]
        hk[i] = pk
        hv[i] = pv
        pos[pv] = i
        i = parent
    hk[i] = key
    hv[i] = val
    pos[val] = i


@njit(cache=True, nogil=True, inline="always")
def _sift_down(hk, hv, pos, size, key, val):
    """Put ``(key, val)`` at the root or below, in a heap of ``size`` entries."""
    i = 0
    while True:
        first = 4 * i + 1
        if first >= size:
            break
        child = first
        ck = hk[first]
        for q in range(first + 1, min(first + 4, size)):
            qk = hk[q]
            if qk < ck:
                ck = qk
                child = q
        if ck >= key:
            break
        cv = hv[child]
        hk[i] = ck
        hv[i] = cv
        pos[cv] = i
        i = child
    hk[i] = key
    hv[i] = val
    pos[val] = i


@njit(cache=True, nogil=True, inline="always")
def _relax(v, dv, size, dist, pos, hk, hv, rstart, ri, rf):
    """Update the neighbours of the just-accepted vertex ``v`` (distance ``dv``).

    Each record of ``v`` is one target vertex with its edge length and up to
    two triangles through already-accepted vertices; a lowered target is
    decreased in the heap or, queued for the first time, pushed after its
    own records are prefetched. Returns the new heap size.
    """
    for r in range(rstart[v], rstart[v + 1]):
        c = ri[r, 0]
        pc = pos[c]
        if pc == _DONE:
            continue
        best = dv + rf[r, 2]
        o = ri[r, 1]
        if pos[o] == _DONE:
            best = _tri_update(dv, dist[o], rf[r, 3], rf[r, 4], rf[r, 5], best)
        o = ri[r, 2]
        if pos[o] == _DONE:
            best = _tri_update(dv, dist[o], rf[r, 6], rf[r, 7], rf[r, 8], best)
        if best < dist[c]:
            dist[c] = best
            if pc >= 0:
                _sift_up(hk, hv, pos, pc, best, c)  # decrease-key
            else:
                # first time queued: start loading its records now
                for q in range(rstart[c], rstart[c + 1]):
                    _prefetch_row(ri, q)
                _sift_up(hk, hv, pos, size, best, c)
                size += 1
    return size


@njit(cache=True, nogil=True)
def _march(source, dist, pos, hk, hv, rstart, ri, rf):
    """One fast-marching front from ``source``, lowering ``dist`` in place.

    ``dist`` holds the current distance field: all inf for a single-source
    run, or the running minimum over earlier sources in farthest-point
    sampling. A vertex is (re)queued only when its update lowers ``dist``, so
    a front stops where it no longer improves the field. ``pos`` must be all
    ``_FAR`` on entry; during the march it holds the heap slot of queued
    vertices and ``_DONE`` for accepted ones (which stay so on return).
    Triangle updates use only vertices accepted in this march (one source's
    values), edge updates only accepted emitters. The queue is an indexed
    4-ary heap ``hk`` (keys), ``hv`` (vertices) with decrease-key, so every
    vertex is pushed and popped at most once. Returns the number of
    accepted vertices.
    """
    dist[source] = 0.0
    hk[0] = 0.0
    hv[0] = source
    pos[source] = 0
    size = 1
    count = 0
    while size > 0:
        dv = hk[0]
        v = hv[0]
        size -= 1
        if size > 0:
            _sift_down(hk, hv, pos, size, hk[size], hv[size])
        pos[v] = _DONE
        count += 1
        size = _relax(v, dv, size, dist, pos, hk, hv, rstart, ri, rf)
    return count


@njit(cache=True, parallel=True, nogil=True)
def _distances_parallel(sources, n_chunks, out, new_of_old, rstart, ri, rf):
    """Rows ``out[i] = distances from sources[i]`` (internal order in, original order out)."""
    n = new_of_old.shape[0]
    m = sources.shape[0]
    for ch in prange(n_chunks):
        lo = ch * m // n_chunks
        hi = (ch + 1) * m // n_chunks
        if hi <= lo:
            continue
        # per-thread work arrays, allocated once per chunk of sources
        dist = np.empty(n, np.float64)
        pos = np.empty(n, np.int32)
        hk = np.empty(n + 1, np.float64)
        hv = np.empty(n + 1, np.int32)
        for i in range(lo, hi):
            dist[:] = np.inf
            pos[:] = _FAR
            _march(sources[i], dist, pos, hk, hv, rstart, ri, rf)
            row = out[i]
            for j in range(n):
                row[j] = dist[new_of_old[j]]


@njit(cache=True, nogil=True)
def _march_bounded(source, limit, dist, pos, hk, hv, rstart, ri, rf, out_v, out_d):
    """:func:`_march` from one source, stopped before accepting a vertex farther than `limit`.

    The accepted vertices (internal index, distance) are written to
    ``out_v, out_d`` in acceptance order, at most ``len(out_v)`` of them; the
    march is the exact prefix of the full one, so their distances equal the
    full march's. Returns ``(count, heap size)``: ``count == len(out_v)``
    means the buffer filled (the front may be cut short), and ``hv[:size]``
    are the vertices still queued (``dist``/``pos`` of accepted and queued
    vertices must be reset by the caller).
    """
    cap = out_v.shape[0]
    dist[source] = 0.0
    hk[0] = 0.0
    hv[0] = source
    pos[source] = 0
    size = 1
    count = 0
    while size > 0 and count < cap:
        dv = hk[0]
        if dv > limit:
            break
        v = hv[0]
        size -= 1
        if size > 0:
            _sift_down(hk, hv, pos, size, hk[size], hv[size])
        pos[v] = _DONE
        out_v[count] = v
        out_d[count] = dv
        count += 1
        size = _relax(v, dv, size, dist, pos, hk, hv, rstart, ri, rf)
    return count, size


@njit(cache=True, parallel=True, nogil=True)
def _bounded_parallel(sources, limit, n_chunks, out_v, out_d, counts, old_of_new, rstart, ri, rf):
    """Bounded fronts: ``out_v[i, :counts[i]]`` (caller's vertex order) and ``out_d`` per source."""
    n = old_of_new.shape[0]
    m = sources.shape[0]
    for ch in prange(n_chunks):
        lo = ch * m // n_chunks
        hi = (ch + 1) * m // n_chunks
        if hi <= lo:
            continue
        dist = np.full(n, np.inf)
        pos = np.full(n, _FAR, np.int32)
        hk = np.empty(n + 1, np.float64)
        hv = np.empty(n + 1, np.int32)
        ov = np.empty(out_v.shape[1], np.int32)
        od = np.empty(out_v.shape[1], np.float64)
        for i in range(lo, hi):
            count, size = _march_bounded(sources[i], limit, dist, pos, hk, hv, rstart, ri, rf, ov, od)
            counts[i] = count
            for t in range(count):
                v = ov[t]
                dist[v] = np.inf
                pos[v] = _FAR
                out_v[i, t] = old_of_new[v]
                out_d[i, t] = od[t]
            for t in range(size):
                v = hv[t]
                dist[v] = np.inf
                pos[v] = _FAR


@njit(cache=True, nogil=True)
def _fps_steps(k0, k1, indices, radius, dist, chosen, comp, hk, hv, pos, rstart, ri, rf):
    """Farthest-point sampling steps ``k0 .. k1-1`` (``indices[k0]`` already chosen).

    Each step marches from the newest sample against the running minimum
    ``dist`` (truncated front), then picks the component vertex maximising it.
    Returns the number of vertices accepted (work measure).
    """
    n_total = indices.shape[0]
    work = 0
    for k in range(k0, k1):
        s = indices[k]
        chosen[s] = True
        pos[:] = _FAR
        work += _march(s, dist, pos, hk, hv, rstart, ri, rf)
        if k + 1 < n_total:
            best = -1.0
            arg = -1
            for j in range(comp.shape[0]):
                v = comp[j]
                d = dist[v]
                if d > best and not chosen[v]:
                    best = d
                    arg = v
            indices[k + 1] = arg
            radius[k + 1] = best
    return work


# --------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------


def _check_sources(sources, n, caller):
    arr = np.asarray(sources)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.integer) or arr.size == 0):
        _fail("sources", caller, f"vertex indices (ints) in [0, {n - 1}]", sources)
    if arr.ndim > 1:
        _fail("sources", caller, "a 1-D sequence of vertex indices", sources)
    arr = arr.reshape(-1).astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        _fail("sources", caller, f"vertex indices (ints) in [0, {n - 1}]", sources)
    return arr


def _check_out_dtype(out_dtype, caller):
    try:
        dt = None if out_dtype is None else np.dtype(out_dtype)
    except TypeError:
        dt = None
    if dt is None or dt.type not in (np.float32, np.float64):
        _fail("out_dtype", caller, "np.float32 or np.float64", out_dtype)
    return dt


class GeodesicSolver:
    """Fast-marching geodesic distances on a triangle mesh, precomputed once.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.

    Attributes
    ----------
    n_vertices : int
        Number of vertices ``n``.
    component_per_vertex : (n,) int ndarray
        Edge-connected component label of every vertex (an unreferenced
        vertex is a component of its own).
    largest_component : (k,) int64 ndarray
        Sorted vertex indices of the largest component (the one that
        farthest-point sampling, and the flattening, work on).
    mean_edge_length : float
        Mean length of the undirected edges, the mesh resolution ``h``.
    info : dict
        Precomputation statistics: ``n_obtuse_split`` corners split by
        unfolding, ``n_obtuse_unsplit`` obtuse corners whose unfolding hit a
        boundary (updated with the causality check only), ``n_degenerate``
        corners with (near) zero area (edge updates only).

    Raises
    ------
    InvalidMeshError
        For empty meshes, non-finite coordinates or bad face indices.

    Notes
    -----
    Fast marching (Kimmel & Sethian 1998), the distance solver of section
    3.1 of Mitra, Bronstein & Bronstein (2010). The solver tolerates
    boundaries and holes (fronts propagate only through triangles and
    edges), several components (unreachable vertices get ``inf``),
    duplicate vertices, zero-area faces (edge updates only), faces with
    repeated indices (their distinct pair acts as an edge) and
    non-manifold edges (updates use vertex-to-face adjacency; unfolding
    stops at such edges).

    Internally vertices are renumbered by reverse Cuthill-McKee for memory
    locality; results are returned in the caller's vertex order.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> round(float(GeodesicSolver(V, F).distances([0])[0, 3]), 4)
    1.4142
    """

    def __init__(self, V, F):
        V, F = check_mesh(V, F, "GeodesicSolver")
        n = V.shape[0]
        self.n_vertices = n
        # one edge list and adjacency for the statistics, components and ordering
        E = _mesh.unique_edges(F)
        self.mean_edge_length = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean()) if len(E) else 0.0
        indptr, indices = _mesh.adjacency_csr(E[:, 0], E[:, 1], n)
        adj = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))
        _, labels = _connected_components(adj, directed=False)
        self.component_per_vertex = labels
        area = float(_mesh.face_areas(V, F).sum())
        self._area_per_vertex = max(area / max(int(np.count_nonzero(np.bincount(F.ravel(), minlength=n))), 1),
                                    np.finfo(float).tiny)
        referenced = np.zeros(n, bool)
        referenced[F.ravel()] = True
        counts = np.bincount(labels[referenced], minlength=labels.max() + 1)
        lc = (labels == int(np.argmax(counts))) & referenced
        self.largest_component = np.flatnonzero(lc).astype(np.int64)

        # renumber for locality: new index = new_of_old[old]
        old_of_new = np.asarray(reverse_cuthill_mckee(adj, symmetric_mode=True), np.int64)
        new_of_old = np.empty(n, np.int64)
        new_of_old[old_of_new] = np.arange(n)
        Vn = np.ascontiguousarray(V[old_of_new])
        Fn = new_of_old[F]
        # faces with a repeated index: keep their distinct pair as an edge
        rep = (Fn[:, 0] == Fn[:, 1]) | (Fn[:, 1] == Fn[:, 2]) | (Fn[:, 2] == Fn[:, 0])
        Fgood = Fn[~rep]
        # faces in vertex-memory order (smallest new index): the per-emitter scatter stays cache-local
        Fgood = np.ascontiguousarray(Fgood[np.argsort(Fgood.min(axis=1), kind="stable")])
        nbr = _face_neighbours(Fgood) if len(Fgood) else np.empty((0, 3), np.int64)
        ci, cf, ce, n_split, n_fail = _build_corners(Vn, Fgood, nbr, _MAX_UNFOLD)
        if rep.any():
            E = np.sort(np.concatenate([Fn[rep][:, [0, 1]], Fn[rep][:, [1, 2]]]), axis=1)
            E = np.unique(E[E[:, 0] != E[:, 1]], axis=0)
            L = np.linalg.norm(Vn[E[:, 0]] - Vn[E[:, 1]], axis=1)
            # edge-only records (c, a, a) with nan dot, both directions
            eci = np.concatenate([np.c_[E[:, 0], E[:, 1], E[:, 1]], np.c_[E[:, 1], E[:, 0], E[:, 0]]])
            ecf = np.tile(np.c_[L, L, np.full(len(L), np.nan)], (2, 1))
            ece = np.tile(np.c_[np.ones(len(L), bool), np.zeros(len(L), bool)], (2, 1))
            ci = np.concatenate([ci, eci])
            cf = np.concatenate([cf, ecf])
            ce = np.concatenate([ce, ece])
        rstart, ints, buf, n_pairs, n_tri = _records_from_corners(ci, cf, ce, n)
        self._rstart = rstart
        self._ri, self._rf = ints, buf
        self._old_of_new = old_of_new
        self._new_of_old = new_of_old
        self.info = {
            "n_obtuse_split": int(n_split),
            "n_obtuse_unsplit": int(n_fail),
            "n_degenerate": int(np.count_nonzero(~np.isfinite(cf[:, 2]))),
            "n_directed_edges": int(n_pairs),
            "n_update_triangles": int(n_tri),
        }

    def _kernel_args(self):
        return self._rstart, self._ri, self._rf

    def distances(self, sources, *, out_dtype=np.float32, progress=None):
        """Geodesic distance from each source vertex to every vertex.

        Parameters
        ----------
        sources : (k,) int array_like
            Source vertex indices in ``[0, n)`` (a scalar counts as one
            source); repeats are allowed.
        out_dtype : numpy dtype, default=np.float32
            ``np.float32`` (default: halves the memory of the (k, n) matrix,
            relative rounding 6e-8, far below the discretisation error) or
            ``np.float64``. The march itself always runs in float64.
        progress : callable, default=None
            ``progress(fraction, message)``, called between batches of sources.

        Returns
        -------
        (k, n) ndarray of `out_dtype`
            Row ``i`` holds the fast-marching distances from ``sources[i]``;
            0 at the source, ``inf`` on vertices of other components.

        Raises
        ------
        InvalidParameterError
            If `sources` holds non-integers or indices out of range, or
            `out_dtype` is not float32/float64.

        Notes
        -----
        Sources are marched in parallel over ``numba.get_num_threads()``
        threads (one heap and state per thread); the first call in a fresh
        interpreter loads (or, once per install, compiles) the numba kernels.
        """
        caller = "GeodesicSolver.distances"
        src = _check_sources(sources, self.n_vertices, caller)
        dt = _check_out_dtype(out_dtype, caller)
        report = as_progress(progress)
        out = np.empty((len(src), self.n_vertices), dt)
        if len(src) == 0:
            report(1.0, "geodesic distances")
            return out
        src_new = self._new_of_old[src]
        threads = get_num_threads()
        if progress is None:
            batches = [(0, len(src))]
        else:
            size = max(threads, -(-len(src) // 20))
            batches = [(lo, min(lo + size, len(src))) for lo in range(0, len(src), size)]
        for lo, hi in batches:
            n_chunks = min(threads, hi - lo)
            prefer_threading_layer()
            _distances_parallel(src_new[lo:hi], n_chunks, out[lo:hi], self._new_of_old, *self._kernel_args())
            report(hi / len(src), f"geodesic distances: {hi}/{len(src)} sources")
        return out

    def bounded_distances(self, sources, radius, *, progress=None):
        """Geodesic distances from each source to the vertices within `radius` of it.

        Parameters
        ----------
        sources : (k,) int array_like
            Source vertex indices in ``[0, n)``.
        radius : float
            Fronts stop at this geodesic distance, ``>= 0``.
        progress : callable, default=None
            ``progress(fraction, message)``, called between batches of sources.

        Returns
        -------
        indptr : (k + 1,) int64 ndarray
            Entries of source ``i`` are ``indptr[i]:indptr[i + 1]``.
        vertices : int32 ndarray
            Vertex indices (caller's order), in order of increasing distance
            within each source.
        distances : float32 ndarray
            Their distances, all ``<= radius``; identical to the entries of
            :meth:`distances` (a bounded front is the exact prefix of the
            full one).

        Raises
        ------
        InvalidParameterError
            For bad `sources` or a negative / non-finite `radius`.

        Notes
        -----
        The cost is proportional to the vertices inside the fronts, so for
        a radius of a few landmark spacings it is a small fraction of full
        rows. Output buffers are sized from the mean vertex area and grown
        (by re-marching the sources that filled them) when a front holds more.
        """
        caller = "GeodesicSolver.bounded_distances"
        src = _check_sources(sources, self.n_vertices, caller)
        radius = check_float(radius, "radius", caller, min=0.0)
        report = as_progress(progress)
        n = self.n_vertices
        k = len(src)
        if k == 0:
            report(1.0, "bounded geodesic distances")
            return np.zeros(1, np.int64), np.empty(0, np.int32), np.empty(0, np.float32)
        # expected front size: disc area / mean vertex area, with a margin (fuller fronts re-march)
        cap = int(min(n, 1.25 * np.pi * radius**2 / self._area_per_vertex + 64))
        src_new = self._new_of_old[src]
        threads = get_num_threads()
        out_v = np.empty((k, cap), np.int32)
        out_d = np.empty((k, cap), np.float32)
        counts = np.zeros(k, np.int64)
        size = k if progress is None else max(threads, -(-k // 20))
        for lo in range(0, k, size):
            hi = min(lo + size, k)
            prefer_threading_layer()
            _bounded_parallel(src_new[lo:hi], float(radius), min(threads, hi - lo), out_v[lo:hi], out_d[lo:hi],
                              counts[lo:hi], self._old_of_new.astype(np.int32), *self._kernel_args())
            report(hi / k, f"bounded geodesic distances: {hi}/{k} sources")
        extra = {}
        full = np.flatnonzero(counts >= cap)
        big = cap
        while len(full) and big < n:  # fronts that filled their buffer: re-march with a larger one
            big = min(n, 4 * big)
            ev = np.empty((len(full), big), np.int32)
            ed = np.empty((len(full), big), np.float32)
            ec = np.zeros(len(full), np.int64)
            prefer_threading_layer()
            _bounded_parallel(src_new[full], float(radius), min(threads, len(full)), ev, ed, ec,
                              self._old_of_new.astype(np.int32), *self._kernel_args())
            for j, i in enumerate(full):
                extra[int(i)] = (ev[j, : ec[j]], ed[j, : ec[j]])
                counts[i] = ec[j]
            full = full[ec >= big]
        indptr = np.zeros(k + 1, np.int64)
        np.cumsum(counts, out=indptr[1:])
        vertices = np.empty(indptr[-1], np.int32)
        distances = np.empty(indptr[-1], np.float32)
        for i in range(k):
            a, b = indptr[i], indptr[i + 1]
            if i in extra:
                vertices[a:b], distances[a:b] = extra[i]
            else:
                vertices[a:b] = out_v[i, : b - a]
                distances[a:b] = out_d[i, : b - a]
        return indptr, vertices, distances

    def farthest_point_sampling(self, n_samples, *, seed=0, n_candidates=None, progress=None):
        """Pick well-spread vertices by farthest-point sampling on geodesic distance.

        Parameters
        ----------
        n_samples : int
            Number of samples, ``1 <= n_samples <=`` the candidates.
        seed : int, default=0
            Seed of ``np.random.default_rng`` that draws the first sample.
        n_candidates : int, default=None
            Only vertices ``0 .. n_candidates - 1`` of the largest component
            are sampled (the distances still run over every vertex), e.g. the
            real vertices of a mesh whose holes were filled by virtual ones
            appended after them. None: every vertex.
        progress : callable, default=None
            ``progress(fraction, message)``, called every few samples.

        Returns
        -------
        FarthestPointSamples
            ``indices`` (n_samples,) int64 in selection order; ``radius``
            (n_samples,) float64, ``radius[0] = inf`` and ``radius[i]`` the
            distance of sample i to samples ``0..i-1`` when chosen
            (non-increasing).

        Raises
        ------
        InvalidParameterError
            If `n_samples` is not an int in ``[1, len(largest_component)]``
            or `seed` is not an int.

        Notes
        -----
        Paper eq. (1), section 3.1. Sampling runs on the largest connected
        component (the one that gets flattened): the first sample is a
        uniformly random vertex of it, each next one maximises the running
        minimum distance to the samples so far. The running minimum is kept
        as one distance field; each new sample's front is truncated where it
        no longer lowers it (a multi-source fast march, extended one source
        at a time), so the total cost is about ``n log(n_samples)`` vertex
        updates instead of ``n_samples`` full marches.
        """
        caller = "GeodesicSolver.farthest_point_sampling"
        comp_old = self.largest_component
        if n_candidates is not None:
            n_candidates = check_int(n_candidates, "n_candidates", caller, min=1)
            comp_old = comp_old[comp_old < n_candidates]
            if len(comp_old) == 0:
                _fail("n_candidates", caller, "above a vertex index of the largest component", n_candidates)
        n_samples = check_int(n_samples, "n_samples", caller, min=1, max=len(comp_old))
        seed = check_int(seed, "seed", caller, min=0)
        report = as_progress(progress)
        rng = np.random.default_rng(seed)
        first_old = int(comp_old[rng.integers(len(comp_old))])
        n = self.n_vertices
        comp = np.sort(self._new_of_old[comp_old])
        indices = np.empty(n_samples, np.int64)
        radius = np.empty(n_samples, np.float64)
        indices[0] = self._new_of_old[first_old]
        radius[0] = np.inf
        dist = np.full(n, np.inf)
        chosen = np.zeros(n, np.bool_)
        pos = np.empty(n, np.int32)
        hk = np.empty(n + 1, np.float64)
        hv = np.empty(n + 1, np.int32)
        step = n_samples if progress is None else max(1, -(-n_samples // 20))
        for k0 in range(0, n_samples, step):
            k1 = min(k0 + step, n_samples)
            _fps_steps(k0, k1, indices, radius, dist, chosen, comp, hk, hv, pos, *self._kernel_args())
            report(k1 / n_samples, f"farthest point sampling: {k1}/{n_samples}")
        return FarthestPointSamples(indices=self._old_of_new[indices], radius=radius)


def geodesic_distances(V, F, sources, *, out_dtype=np.float32):
    """Geodesic distances from source vertices to every vertex (fast marching).

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    sources : (k,) int array_like
        Source vertex indices in ``[0, n)``.
    out_dtype : numpy dtype, default=np.float32
        ``np.float32`` or ``np.float64`` (see :meth:`GeodesicSolver.distances`).

    Returns
    -------
    (k, n) ndarray of `out_dtype`
        Distances; ``inf`` on other components.

    Raises
    ------
    InvalidMeshError
        For unusable `V, F`.
    InvalidParameterError
        For bad `sources` or `out_dtype`.

    Notes
    -----
    Builds a :class:`GeodesicSolver` and calls its ``distances``; reuse a
    solver when calling repeatedly on the same mesh.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> geodesic_distances(V, F, [0]).shape
    (1, 4)
    """
    return GeodesicSolver(V, F).distances(sources, out_dtype=out_dtype)


def farthest_point_sampling(V, F, n_samples, *, seed=0):
    """Pick well-spread vertices by farthest-point sampling on geodesic distance.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    n_samples : int
        Number of samples, ``1 <= n_samples <= `` size of the largest component.
    seed : int, default=0
        Seed of the random first sample.

    Returns
    -------
    FarthestPointSamples
        ``indices`` (n_samples,) int64; ``radius`` (n_samples,) float64, non-increasing.

    Raises
    ------
    InvalidMeshError
        For unusable `V, F`.
    InvalidParameterError
        If `n_samples` is out of range.

    Notes
    -----
    Section 3.1, eq. (1) of Mitra, Bronstein & Bronstein (2010); runs on the
    largest connected component. See :meth:`GeodesicSolver.farthest_point_sampling`.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> farthest_point_sampling(V, F, 2).indices.shape
    (2,)
    """
    return GeodesicSolver(V, F).farthest_point_sampling(n_samples, seed=seed)
