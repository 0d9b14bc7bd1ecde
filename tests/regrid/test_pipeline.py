"""End-to-end detection on synthetic shapes whose lattice is known by construction.

The documented bars, scored by :func:`regrid.evaluation.score_detection`:
generators within 2 % in length and 1.5 degrees in angle; >= 90 % of true
nodes matched within 0.35 x the shortest generator and >= 90 % of reported
nodes matching a true one, no spurious grid; structured-mask IoU >= 0.7;
under corruption >= 80 % of the nodes still found, at the same precision;
no grid on random bumps.
"""

import numpy as np
import pytest

from regrid import detect_regularity, synthetic
from regrid.evaluation import score_detection
from regrid.result import summary

N_VERTICES = 50_000
N_LANDMARKS = 300
SEEDS = (0, 1)
#: Seed 0 runs by default; the others are marked slow (``.ci/run`` runs them too).
SEEDS_0_FAST = (0, *(pytest.param(s, marks=pytest.mark.slow) for s in SEEDS[1:]))


def _basis_invariants(G):
    G = np.asarray(G, float)
    lengths = np.sort(np.linalg.norm(G, axis=1))
    cos = abs(np.dot(G[0], G[1])) / np.prod(np.linalg.norm(G, axis=1))
    return lengths, np.degrees(np.arccos(np.clip(cos, 0, 1)))


def _node_match(shape, result):
    """(recall, precision) of the detected nodes against the true ones, in 3D (the first grid's)."""
    score = score_detection(shape, result)
    (m,) = score["lattices"]
    assert m["grid"] == 0 and score["spurious_grids"] == 0, score
    return m["recall"], m["precision"]


def _iou(a, b):
    return np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1)


_cache = {}


def _run(name, seed, **overrides):
    key = (name, seed, tuple(sorted(overrides.items())))
    if key not in _cache:
        shape = synthetic.make(name, n_vertices=N_VERTICES, seed=seed, **overrides)
        _cache[key] = shape, detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=seed)
    return _cache[key]


def _assert_generators(shape, result, length_tol=0.02, angle_tol=1.5):
    # measured on these shapes (50K, 300 landmarks): at most 0.62 % and 0.06 degrees (docs/heldout.md)
    assert result.detected, result.reason
    lengths, angle = _basis_invariants(result.grids[0].generators)
    true_lengths, true_angle = _basis_invariants(shape.generators)
    np.testing.assert_allclose(lengths, true_lengths, rtol=length_tol)
    assert abs(angle - true_angle) <= angle_tol


@pytest.mark.parametrize("seed", SEEDS_0_FAST)
@pytest.mark.parametrize("name", ["square", "oblique", "wall", "sphere_cap"])
def test_lattice_shapes(name, seed):
    shape, result = _run(name, seed)
    _assert_generators(shape, result)
    recall, precision = _node_match(shape, result)
    assert recall >= 0.9 and precision >= 0.9, (recall, precision)
    assert _iou(result.labels > 0, shape.structured) >= 0.7
    assert summary(result)["grids"][0]["elements"] == int(np.count_nonzero(result.elements[0].validated))


def test_partial_sheet_leaves_plain_part_unstructured():
    shape, result = _run("partial", 0)
    _assert_generators(shape, result)
    recall, precision = _node_match(shape, result)
    assert recall >= 0.9 and precision >= 0.9, (recall, precision)
    assert _iou(result.labels > 0, shape.structured) >= 0.7
    plain = shape.params["plain_mask"] if "plain_mask" in shape.params else ~shape.structured
    # Vertices well inside the unpatterned part must not be labelled.
    assert np.mean(result.labels[plain] > 0) < 0.1


@pytest.mark.parametrize("name", ["missing", pytest.param("gaussian_noise", marks=pytest.mark.slow),
                                  pytest.param("shot_noise", marks=pytest.mark.slow)])
def test_corrupted_scans_keep_most_nodes(name):
    shape, result = _run(name, 0)
    _assert_generators(shape, result)
    recall, precision = _node_match(shape, result)
    assert recall >= 0.8 and precision >= 0.9, (recall, precision)


@pytest.mark.parametrize("name", ["random_bumps", "plain"])
def test_no_lattice_no_grid(name):
    shape, result = _run(name, 0)
    assert not result.detected, [int(e.validated.sum()) for e in result.elements]
    assert score_detection(shape, result)["n_nodes"] == 0  # no grid, and not one node either
    assert result.grids == () and result.node_xyz == () and result.reason
    assert np.all(result.labels == 0) and np.all(result.grid_per_vertex == -1)
    assert summary(result)["grids"] == []


@pytest.mark.parametrize("seed", SEEDS_0_FAST)
def test_lattice_split_by_a_gap_stays_one_grid(seed):
    # one 10 mm lattice on two bands with a plain gap of ~2 cells between them: same generators
    # and phase on both sides, so it is one grid holding the nodes of both bands
    W = 120.0
    gap = (0.4 * W, 0.6 * W)
    region = lambda p: (p[:, 0] < gap[0]) | (p[:, 0] > gap[1])  # noqa: E731
    shape = synthetic.stamped_sheet(size=(W, 90.0), n_vertices=30_000, pattern_region=region, seed=seed)
    result = detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=seed)
    assert result.detected, result.reason
    assert len(result.grids) == 1
    recall, precision = _node_match(shape, result)
    assert recall >= 0.9 and precision >= 0.9, (recall, precision)
    left = shape.nodes_flat[:, 0] < W / 2
    assert left.any() and (~left).any()
    labels = result.labels
    assert len(np.unique(labels[labels > 0])) == int(np.count_nonzero(result.elements[0].validated))


@pytest.mark.parametrize("max_grids", (1, None))
def test_max_grids_limits_the_search(max_grids):
    shape, _ = _run("square", 0)
    result = detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=0, max_grids=max_grids)
    assert result.detected and len(result.grids) == 1
    assert result.parameters["max_grids"] == (max_grids or 8)
    with pytest.raises(Exception, match="max_grids"):
        detect_regularity(shape.V, shape.F, max_grids=0)


def _grid_and_elements(G, origin, ij, uv):
    from regrid.result import Grid, ValidatedElements

    n = len(ij)
    grid = Grid(generators=np.asarray(G, float), origin=np.asarray(origin, float), ij=np.asarray(ij),
                uv=np.asarray(uv, float), score=np.ones(n), edges=np.zeros((0, 2), np.int64), confidence=0.9)
    elements = ValidatedElements(label_image=np.zeros((4, 4), np.int32), validated=np.ones(n, bool),
                        node_label=np.arange(1, n + 1, dtype=np.int32), score=np.ones(n), template=np.zeros((3, 3)))
    return grid, elements


@pytest.mark.parametrize("seed", (0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)))
def test_a_node_of_the_neighbouring_lattice_leaves_the_grid_that_took_it(seed):
    # two lattices 8 % apart side by side; grid A took one of B's elements next to its own
    # border (within its validation tolerance): A's lattice places it worse than B's does
    from regrid.arbitration import arbitrate_by_lattice

    rng = np.random.default_rng(seed)
    a = rng.uniform(9.0, 12.0)
    GA = np.array([[a, 0.0], [0.0, a]])
    GB = 1.08 * GA @ np.array([[np.cos(0.05), np.sin(0.05)], [-np.sin(0.05), np.cos(0.05)]])
    oA, oB = np.zeros(2), np.array([8.0 * a, 0.3 * a])
    ijA = np.array([(i, j) for i in range(6) for j in range(6)])
    ijB = np.array([(i, j) for i in range(6) for j in range(6)])
    uvA = oA + ijA @ GA + rng.normal(scale=0.01 * a, size=(len(ijA), 2))
    uvB = oB + ijB @ GB + rng.normal(scale=0.01 * a, size=(len(ijB), 2))
    # B's node (0, 2), on B's lattice exactly, validated by A as its nearest lattice point
    stolen = oB + np.array([0, 2]) @ GB
    ij_a = np.r_[ijA, [[int(round(((stolen - oA) @ np.linalg.inv(GA))[0])), 2]]]
    uv_a = np.r_[uvA, [stolen]]
    found = [(*_grid_and_elements(GA, oA, ij_a, uv_a), None), (*_grid_and_elements(GB, oB, ijB, uvB), None)]
    out = arbitrate_by_lattice(found)
    kept_a = out[0][1].validated
    assert not kept_a[-1] and kept_a[:-1].all()
    assert out[1][1].validated.all()  # B keeps all of its own


def test_descriptor_beside_the_flattening_gives_the_same_labels(monkeypatch):
    """The descriptor runs on a second thread; inline (a thread-unsafe numba layer) and precomputed
    give the same result, and an error in the flattening leaves no thread running."""
    import threading

    from regrid import compute_descriptor, pipeline

    shape = synthetic.make("square", n_vertices=8_000, seed=3)
    beside = detect_regularity(shape.V, shape.F, n_landmarks=100)
    assert beside.timings["descriptor"] > 0 and "descriptor.wait" in beside.timings
    given = detect_regularity(shape.V, shape.F, n_landmarks=100, descriptor=compute_descriptor(shape.V, shape.F))
    monkeypatch.setattr(pipeline, "threadsafe_kernels", lambda: False)
    inline = detect_regularity(shape.V, shape.F, n_landmarks=100)
    assert beside.detected and np.array_equal(beside.labels, given.labels)
    assert np.array_equal(beside.labels, inline.labels)
    monkeypatch.undo()

    def broken(*args, **kwargs):
        raise RuntimeError("flattening failed")

    monkeypatch.setattr(pipeline, "flatten", broken)
    with pytest.raises(RuntimeError, match="flattening failed"):
        detect_regularity(shape.V, shape.F, n_landmarks=100)
    assert not any(t.name == "regrid-descriptor" for t in threading.enumerate())


def test_a_surface_with_holes_is_flattened_on_from_its_first_look(monkeypatch):
    """A plate with holes is first flattened with 100 landmarks (is it a tube?); the global
    flattening goes on from that look (no second preparation) and is the fresh one."""
    from regrid import flatten, pipeline

    shape = synthetic.make("perforated", n_vertices=6000)

    def fresh_not_called(*args, **kwargs):
        raise AssertionError("a fresh flatten after the first look")

    monkeypatch.setattr(pipeline, "flatten", fresh_not_called)
    result = detect_regularity(shape.V, shape.F, n_landmarks=300)
    assert result.topology.kind != "disc" and not result.charts
    assert "flatten.quick" in result.timings and "flatten.prepare" not in result.timings
    fresh = flatten(shape.V, shape.F, n_landmarks=300)
    assert np.array_equal(result.flattening.uv, fresh.uv, equal_nan=True)
