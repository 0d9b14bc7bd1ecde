"""Independent units of work on threads (regrid._parallel): results in the order given, equal to the serial run's."""

import threading
import time

import numba
import numpy as np
import pytest

from regrid import _parallel, detect_regularity, synthetic
from regrid._progress import shared_progress



@pytest.fixture
def two_units(monkeypatch):
    """Two units at once, whatever numba's thread count (one per pytest-xdist worker)."""
    if not _parallel.threadsafe_kernels():
        pytest.skip("numba's threading layer is not thread-safe")
    monkeypatch.setattr(_parallel, "parallel_units", lambda n: min(int(n), 2))


def test_map_in_threads_keeps_the_order_of_the_items_whichever_ends_first(two_units):
    names, ends = set(), []

    def slow_first(k):
        names.add(threading.current_thread().name)
        time.sleep(0.05 * (4 - k))  # item 0 ends last
        return k * k

    out = _parallel.map_in_threads(slow_first, range(4), on_done=lambda k, n: ends.append((k, n)))
    assert out == [0, 1, 4, 9]
    assert ends == [(1, 4), (2, 4), (3, 4), (4, 4)]
    assert len(names) >= 2 and all(n.startswith("regrid-unit") for n in names)


def test_map_in_threads_raises_the_first_error_and_leaves_no_thread(two_units):
    def fails_on_two(k):
        if k == 2:
            raise ValueError("item 2 is bad")
        return k

    with pytest.raises(ValueError, match="item 2 is bad"):
        _parallel.map_in_threads(fails_on_two, range(6))
    assert not any(t.name.startswith("regrid-unit") for t in threading.enumerate())
    assert _parallel.map_in_threads(fails_on_two, []) == []


def test_serial_when_the_threading_layer_is_not_thread_safe_or_numba_has_one_thread(monkeypatch):
    monkeypatch.setattr(numba, "get_num_threads", lambda: 8)
    assert _parallel.parallel_units(8) == (_parallel.MAX_PARALLEL_UNITS if _parallel.threadsafe_kernels() else 1)
    assert _parallel.parallel_units(1) == 1
    monkeypatch.setattr(numba, "get_num_threads", lambda: 1)
    assert _parallel.parallel_units(8) == 1
    monkeypatch.setattr(numba, "get_num_threads", lambda: 8)
    monkeypatch.setattr(_parallel, "threadsafe_kernels", lambda: False)
    assert _parallel.parallel_units(8) == 1
    names = _parallel.map_in_threads(lambda k: threading.current_thread().name, range(3))
    assert names == [threading.current_thread().name] * 3


def test_shared_progress_only_grows_and_weighs_the_units():
    seen = []
    a, b = shared_progress(lambda f, m: seen.append(round(f, 6)), 0.1, 0.9, [3, 1])
    a(0.5)
    b(1.0)
    a(0.2)  # a unit going back is not shown
    a(1.0)
    assert seen == [0.4, 0.6, 0.9]


def _same_result(a, b):
    assert a.reason == b.reason
    assert np.array_equal(a.labels, b.labels)
    assert len(a.grids) == len(b.grids)
    for g, h in zip(a.grids, b.grids):
        np.testing.assert_array_equal(g.generators, h.generators)


@pytest.mark.parametrize("name, elements", [("capped_family", "lattice"), ("torus_family", "plain")])
def test_pieces_and_charts_on_threads_give_the_serial_result(two_units, monkeypatch, name, elements):
    """A capped cylinder's pieces (between its creases) and a plain torus's charts are searched at once;
    the result is the one searched one by one."""
    s = synthetic.make_closed(name, seed=0, n_vertices=12_000, elements=elements)
    seen = []
    threaded = detect_regularity(s.V, s.F, n_landmarks=200, progress=lambda f, m: seen.append(f))
    assert seen == sorted(seen)
    method = threaded.flattening.info["method"] if threaded.flattening is not None else None
    assert (method == "pieces") if name == "capped_family" else len(threaded.charts) >= 2
    monkeypatch.setattr(_parallel, "parallel_units", lambda n: 1)
    _same_result(threaded, detect_regularity(s.V, s.F, n_landmarks=200))
