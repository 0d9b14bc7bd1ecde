"""numba's threading layer: the one choice of it, made before the first parallel kernel runs.

Every module that launches a parallel kernel (``njit(parallel=True)``) calls
:func:`prefer_threading_layer` first; nothing is configured at import.
"""

import numba

__all__ = ["prefer_threading_layer"]

# numba tries TBB first and warns when the installed TBB is too old; OpenMP or
# numba's own workqueue run these kernels just as well.
PREFERRED_THREADING_LAYERS = ("omp", "workqueue", "tbb")
_state = {"configured": False}


def prefer_threading_layer():
    """Ask numba to try OpenMP, then its workqueue, then TBB (idempotent).

    numba reads the priority when the process launches its first parallel
    kernel; calls after the first change nothing and return at once.
    """
    if not _state["configured"]:
        numba.config.THREADING_LAYER_PRIORITY = list(PREFERRED_THREADING_LAYERS)
        _state["configured"] = True
