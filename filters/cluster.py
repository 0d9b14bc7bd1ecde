"""``regrid batch --scheduler``: a dask.distributed client, and the thread limits of each worker.

dask.distributed is an optional dependency (``pip install 'regrid[dask]'``),
imported only here and only when ``--scheduler`` is given. ``--scheduler
tcp://HOST:PORT`` connects to a running scheduler; ``--scheduler local:N``
starts a ``LocalCluster`` of N single-threaded worker processes on this
machine and closes it afterwards.

A worker process runs as many files at once as it has threads, and each
file must not fan out over more cores than that. Before its first file a
worker (:func:`prepare_worker`):

- sets ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``
  and ``NUMBA_NUM_THREADS`` to 1 (MeshLab's OpenMP filters read the first
  when pymeshlab loads, which happens inside the first file);
- claims that many CPUs of its host and pins every thread of its process to
  them with ``os.sched_setaffinity``: the TBB runtime pymeshlab loads (for
  Embree) ignores ``OMP_NUM_THREADS`` but sizes its pool from the affinity
  mask, and threads started later inherit the mask. The CPUs are claimed
  through lock files in the temporary directory (``flock``, released when
  the process dies), so the worker processes of one host take different
  CPUs whoever started them;

and every file sets numba's thread count and the OpenMP team size
(``omp_set_num_threads``, which numba's OpenMP pool overrides when it starts)
to 1 in the thread that runs it; both settings are per thread.
"""

import contextlib
import ctypes
import fcntl
import os
import re
import tempfile

from regrid.errors import InvalidParameterError

from .errors import MissingDependencyError

__all__ = ["EXTRA", "parse_scheduler", "connect", "as_completed", "prepare_worker", "worker_address"]

#: The optional dependency set of pyproject.toml that provides dask.distributed.
EXTRA = "dask"
#: How often the scheduler of a LocalCluster reruns a file whose worker died before it is reported failed.
LOCAL_ALLOWED_FAILURES = 2
_ENV_LIMITS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")
_WORKER = {"prepared": False, "locks": []}


def _distributed():
    try:
        import distributed
    except ImportError as exc:
        raise MissingDependencyError(f"--scheduler needs dask.distributed, which is not installed; install the optional "
                          f"extra: pip install 'regrid[{EXTRA}]' ({exc}).") from exc
    return distributed


def parse_scheduler(spec):
    """``("local", n_workers)`` for ``local:N``, ``("address", spec)`` for ``tcp://HOST:PORT``.

    Raises
    ------
    InvalidParameterError
        Anything else, naming ``--scheduler`` and the value.
    """
    m = re.fullmatch(r"local:(\d+)", spec)
    if m and int(m.group(1)) >= 1:
        return "local", int(m.group(1))
    if re.fullmatch(r"(tcp|tls|inproc|ucx)://[^\s/]+:\d+", spec):
        return "address", spec
    raise InvalidParameterError(f"The '--scheduler' option of regrid batch must be 'local:N' with N >= 1 or a "
                                f"scheduler address like 'tcp://HOST:PORT'. Got {spec!r} instead.")


@contextlib.contextmanager
def connect(spec, *, timeout=10):
    """A ``distributed.Client`` for ``spec`` with at least one worker; a local cluster is closed on exit.

    Raises
    ------
    InvalidParameterError
        Bad ``spec``, no scheduler at the address, or no worker within ``timeout`` seconds.
    MissingDependencyError
        dask.distributed is not installed (the message names the extra).
    """
    kind, value = parse_scheduler(spec)
    distributed = _distributed()
    import dask

    cluster = None
    with contextlib.ExitStack() as stack:
        if kind == "local":
            # the scheduler of a LocalCluster runs in this process and reads this setting
            stack.enter_context(dask.config.set({"distributed.scheduler.allowed-failures": LOCAL_ALLOWED_FAILURES}))
            cluster = stack.enter_context(distributed.LocalCluster(
                n_workers=value, threads_per_worker=1, processes=True, dashboard_address=":0"))
            address = cluster.scheduler_address
        else:
            address = value
        try:
            client = stack.enter_context(distributed.Client(address, timeout=f"{timeout}s"))
        except OSError as exc:
            raise InvalidParameterError(f"--scheduler {spec}: no dask scheduler answers ({exc}).") from exc
        try:
            client.wait_for_workers(1, timeout=timeout)
        except TimeoutError as exc:
            raise InvalidParameterError(f"--scheduler {spec}: the scheduler has no worker (waited {timeout} s)."
                                        ) from exc
        yield client


def as_completed(futures):
    """``distributed.as_completed``: the futures in the order they finish."""
    return _distributed().as_completed(futures)


def worker_address():
    """The address of the dask worker running the current task, or None outside a worker."""
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return None


def prepare_worker():
    """Limit this worker process to its share of the host (see the module docstring); idempotent.

    Returns the CPUs the process is pinned to (a set), or None where affinity cannot be set.
    """
    if not _WORKER["prepared"]:
        for name in _ENV_LIMITS:
            os.environ[name] = "1"
        nthreads = 1
        with contextlib.suppress(ImportError, ValueError):
            from distributed import get_worker

            nthreads = max(1, int(get_worker().state.nthreads))
        _WORKER["cpus"] = _pin_process(nthreads)
        _WORKER["prepared"] = True
    import numba

    numba.set_num_threads(1)                    # per thread: this call is for the thread that runs the file
    # Launching numba's OpenMP pool sets this thread's OpenMP team size to numba's
    # (the host's CPU count, read when numba was imported), overriding
    # OMP_NUM_THREADS for MeshLab's OpenMP filters run later in this thread.
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libgomp.so.1").omp_set_num_threads(1)
    return _WORKER["cpus"]


def _pin_process(n_cpus):
    """Claim ``n_cpus`` CPUs of this host (a free lock slot) and pin every thread of the process to them."""
    if not hasattr(os, "sched_setaffinity"):
        return None                             # not Linux: TBB keeps its default pool
    cpus = sorted(os.sched_getaffinity(0))
    n_cpus = min(n_cpus, len(cpus))
    slots = max(1, len(cpus) // n_cpus)
    chosen = None
    for slot in range(4 * slots):               # more workers than slots share CPUs, round robin
        fh = open(os.path.join(tempfile.gettempdir(), f"regrid-cpu-slot-{os.getuid()}-{slot}.lock"), "a")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _WORKER["locks"].append(fh)             # held while the process lives
        first = (slot % slots) * n_cpus
        chosen = set(cpus[first:first + n_cpus])
        break
    if chosen is None:
        return None
    for task in os.listdir("/proc/self/task"):  # every existing thread; new ones inherit the mask
        with contextlib.suppress(OSError):
            os.sched_setaffinity(int(task), chosen)
    return chosen
