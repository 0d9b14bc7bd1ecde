"""Test-session setup shared by tests/ and the docstring examples of regrid/.

Under pytest-xdist every core already runs a worker: each worker's numba
kernels run on one thread, or the workers' thread pools oversubscribe the
cores (small parallel kernels then cost several times their serial time).
"""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
