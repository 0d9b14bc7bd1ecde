"""The fast-marching kernels: one source's march over an indexed 4-ary heap, many sources in parallel.

Compiled loops (numba) over the records of :mod:`regrid.geodesic_records`
(rows of :data:`~regrid.geodesic_records.REC_WORDS` words):
full marches (:func:`distances_parallel`), marches bounded by a radius
(:func:`bounded_parallel`) and the farthest-point sampling steps
(:func:`fps_steps`). Called by :class:`regrid.geodesics.GeodesicSolver`.
"""

import numpy as np
from llvmlite import ir as _llvm_ir
from numba import njit, prange
from numba.core import cgutils, types
from numba.extending import intrinsic

__all__ = ["distances_parallel", "bounded_parallel", "fps_steps"]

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
def distances_parallel(sources, n_chunks, out, new_of_old, rstart, ri, rf):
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
def bounded_parallel(sources, limit, n_chunks, out_v, out_d, counts, old_of_new, rstart, ri, rf):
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
def fps_steps(k0, k1, indices, radius, dist, chosen, comp, hk, hv, pos, rstart, ri, rf):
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
