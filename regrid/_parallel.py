"""Independent units of work (a mesh's pieces, a cover's charts) spread over the cores on threads.

Their time goes to numba kernels and numpy calls that release the GIL. The
results come back in the order given, so they do not depend on the threads'
timing.
"""

from concurrent.futures import ThreadPoolExecutor, as_completed

import numba
import numpy as np

from .mesh import face_areas

__all__ = ["MAX_PARALLEL_UNITS", "map_in_threads", "parallel_units", "threadsafe_kernels"]


#: Most units of work (a mesh's pieces, a cover's charts) run at once: each
#: holds its own flattening and images, so memory grows with their number.
MAX_PARALLEL_UNITS = 4


def threadsafe_kernels():
    """Whether numba's threading layer lets two threads run parallel kernels at once."""
    try:
        layer = numba.threading_layer()
    except ValueError:  # chosen at the first parallel launch: make one
        face_areas(np.zeros((3, 3)), np.array([[0, 1, 2]]))
        layer = numba.threading_layer()
    return layer != "workqueue"


def parallel_units(n_items):
    """How many of `n_items` independent units run at once.

    numba's thread count (the cores, or ``NUMBA_NUM_THREADS``), at most
    :data:`MAX_PARALLEL_UNITS`; 1 when the threading layer is not thread-safe.
    """
    n = min(int(n_items), numba.get_num_threads(), MAX_PARALLEL_UNITS)
    return n if n > 1 and threadsafe_kernels() else 1


def map_in_threads(fn, items, *, on_done=None):
    """``[fn(x) for x in items]``, the calls spread over :func:`parallel_units` threads.

    The results come back in the order of `items`, whichever finished first,
    so the outcome does not depend on the threads' timing. ``on_done(k, n)``
    is called in the caller's thread as the k-th of n calls ends. The first
    error is raised once the calls already running have ended; the calls
    not yet started are dropped.
    """
    items = list(items)
    workers = parallel_units(len(items))
    if workers <= 1:
        out = []
        for k, x in enumerate(items, 1):
            out.append(fn(x))
            if on_done is not None:
                on_done(k, len(items))
        return out
    out = [None] * len(items)
    with ThreadPoolExecutor(workers, thread_name_prefix="regrid-unit") as pool:
        futures = {pool.submit(fn, x): k for k, x in enumerate(items)}
        try:
            for k, future in enumerate(as_completed(futures), 1):
                out[futures[future]] = future.result()
                if on_done is not None:
                    on_done(k, len(items))
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return out
