"""Tests of regrid.evaluation: the scorer rewards the truth and penalises each kind of failure.

The results are built by hand from the synthetic truth (no detector runs here),
so each test knows its score exactly.
"""

import functools

import numpy as np
import pytest

from regrid import synthetic
from regrid.evaluation import MATCH_TOLERANCE, drift_error, score_detection
from regrid.result import Grid, RegularityResult, ValidatedElements


@functools.lru_cache(maxsize=None)
def nearregular():
    return synthetic.make_family("nearregular_family", seed=3, n_vertices=2_000)


@functools.lru_cache(maxsize=None)
def multi():
    return synthetic.make_family("multi_family", seed=0, n_vertices=3_000)


def fake_result(shape, grids):
    """A detection holding `grids`: (generators, node_xyz, info, vertex mask) each, every node validated."""
    made, elements, grid_per_vertex = [], [], np.full(len(shape.V), -1, np.int32)
    for g, (G, X, info, mask) in enumerate(grids):
        k = len(X)
        made.append(Grid(generators=np.asarray(G, float), origin=np.zeros(2), ij=np.zeros((k, 2), np.int64),
                         uv=np.zeros((k, 2)), score=np.ones(k), edges=np.zeros((0, 2), np.int64), confidence=1.0,
                         info=dict(info)))
        elements.append(ValidatedElements(label_image=np.zeros((1, 1), np.int32), validated=np.ones(k, bool),
                                          node_label=np.arange(1, k + 1, dtype=np.int32), score=np.ones(k),
                                          template=np.zeros((1, 1))))
        grid_per_vertex[mask] = g
    return RegularityResult(
        detected=bool(grids), reason="", flattening=None, descriptor=None, image=None, accumulation=None,
        generators=None, grids=tuple(made), labels=np.zeros(len(shape.V), np.int32), grid_per_vertex=grid_per_vertex,
        elements=tuple(elements), node_xyz=tuple(np.asarray(X, float) for _, X, _, _ in grids),
        node_vertex=tuple(np.zeros(len(X), np.int64) for _, X, _, _ in grids),
    )


def truth_grid(lat, **info):
    return lat.generators, lat.nodes_xyz, info, lat.structured


def rotation(deg):
    t = np.radians(deg)
    return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def test_the_truth_scores_perfectly_on_a_nearregular_lattice():
    s = nearregular()
    (lat,) = s.lattices
    # a detector reports its grid in its own frame: rotated and with another basis of the lattice
    G = np.array([[1, 0], [1, 1]]) @ lat.generators @ rotation(37.0).T
    r = fake_result(s, [(G, lat.nodes_xyz, {"drift": dict(lat.drift)}, lat.structured)])
    (m,) = score_detection(s, r)["lattices"]
    assert m["grid"] == 0 and m["recall"] == 1.0 and m["precision"] == 1.0 and m["iou"] == 1.0
    assert m["length_error"] < 1e-9 and m["angle_error_deg"] < 1e-6 and m["wrong_grid"] == 0
    assert m["drift_error"] == pytest.approx(dict.fromkeys(m["drift_error"], 0.0), abs=1e-12)
    assert score_detection(s, r)["spurious_grids"] == 0


def test_the_lattice_error_is_against_the_median_generators():
    s = nearregular()
    lat = s.lattices[0]
    # the local generators where they are longest differ from the median by about the drift
    corner = np.argmax(np.linalg.norm(lat.local_generators, axis=2).max(axis=1))
    (m,) = score_detection(s, fake_result(s, [truth_grid(lat)]))["lattices"]
    assert m["length_error"] < 1e-9
    local = lat.local_generators[corner]
    (m,) = score_detection(s, fake_result(s, [(local, lat.nodes_xyz, {}, lat.structured)]))["lattices"]
    expected = np.max(np.abs(np.linalg.norm(local, axis=1) / np.linalg.norm(lat.generators, axis=1) - 1))
    assert m["length_error"] == pytest.approx(expected, rel=0.05) and m["length_error"] > 0.04


def test_a_3_percent_lattice_error_is_measured():
    s = nearregular()
    lat = s.lattices[0]
    (m,) = score_detection(s, fake_result(s, [(1.03 * lat.generators, lat.nodes_xyz, {}, lat.structured)]))["lattices"]
    assert m["length_error"] == pytest.approx(0.03, rel=1e-9)
    assert m["angle_error_deg"] < 1e-9
    shear = lat.generators.copy()
    shear[1] = rotation(3.0) @ shear[1]  # the angle between the generators off by 3 degrees
    (m,) = score_detection(s, fake_result(s, [(shear, lat.nodes_xyz, {}, lat.structured)]))["lattices"]
    assert m["angle_error_deg"] == pytest.approx(3.0, rel=1e-6) and m["length_error"] < 1e-9


def test_shifted_nodes_are_missed():
    s = nearregular()
    lat = s.lattices[0]
    p = s.params
    shortest = np.linalg.norm(lat.generators, axis=1).min()
    t1 = lat.generators[0] / np.linalg.norm(lat.generators[0])
    for frac in (0.2, 0.5):  # along the surface, by a fraction of the shortest generator
        X, _ = synthetic.bend_sheet(lat.nodes_flat + frac * shortest * t1, size=p["size"], bend=p["bend"],
                                    bend_params=p["bend_params"])
        out = score_detection(s, fake_result(s, [(lat.generators, X, {}, lat.structured)]))
        (m,) = out["lattices"]
        if frac < MATCH_TOLERANCE:  # within the match tolerance: all found
            assert m["recall"] == 1.0 and m["precision"] == 1.0
        else:  # half a spacing off: nothing matches, the grid is spurious
            assert m["grid"] is None and m["recall"] == 0.0 and out["spurious_grids"] == 1


def test_half_the_nodes_halves_the_recall_and_random_nodes_the_precision():
    s = nearregular()
    lat = s.lattices[0]
    k = len(lat.nodes_xyz)
    half = lat.nodes_xyz[: k // 2]
    (m,) = score_detection(s, fake_result(s, [(lat.generators, half, {}, lat.structured)]))["lattices"]
    assert m["recall"] == pytest.approx((k // 2) / k) and m["precision"] == 1.0
    far = lat.nodes_xyz[: k // 2] + np.array([0.0, 0.0, 50.0])  # 50 mm off the surface
    X = np.concatenate([lat.nodes_xyz, far])
    (m,) = score_detection(s, fake_result(s, [(lat.generators, X, {}, lat.structured)]))["lattices"]
    assert m["recall"] == 1.0 and m["precision"] == pytest.approx(k / len(X))


def test_a_spurious_grid_is_counted():
    s = nearregular()
    lat = s.lattices[0]
    junk = lat.nodes_xyz[:10] + np.array([0.0, 0.0, 50.0])
    r = fake_result(s, [truth_grid(lat), (lat.generators, junk, {}, np.zeros(len(s.V), bool))])
    out = score_detection(s, r)
    assert out["n_grids"] == 2 and out["spurious_grids"] == 1 and out["lattices"][0]["grid"] == 0
    assert score_detection(s, fake_result(s, [truth_grid(lat)]))["spurious_grids"] == 0


def test_elements_in_the_wrong_grid_are_counted():
    s = multi()
    a, b = s.lattices[:2]
    X = np.concatenate([a.nodes_xyz, b.nodes_xyz[:3]])  # three of b's elements put in a's grid
    r = fake_result(s, [(a.generators, X, {}, a.structured), truth_grid(b)])
    m = score_detection(s, r)["lattices"]
    assert m[0]["grid"] == 0 and m[0]["wrong_grid"] == 3
    assert m[0]["precision"] == pytest.approx(len(a.nodes_xyz) / len(X))
    assert m[1]["grid"] == 1 and m[1]["wrong_grid"] == 0
    # the truth itself has no wrong-grid elements
    clean = score_detection(s, fake_result(s, [truth_grid(lat) for lat in s.lattices]))["lattices"]
    assert all(e["wrong_grid"] == 0 and e["recall"] == 1.0 for e in clean)


def test_the_drift_error_is_the_difference_of_the_drifts():
    s = nearregular()
    lat = s.lattices[0]
    found = {"length": [x + 0.02 for x in lat.drift["length"]][::-1], "angle_deg": lat.drift["angle_deg"] - 1.5,
             "max_length_dev": lat.drift["max_length_dev"], "max_angle_dev_deg": lat.drift["max_angle_dev_deg"] + 2.0}
    (m,) = score_detection(s, fake_result(s, [truth_grid(lat, drift=found)]))["lattices"]
    assert m["drift_error"] == pytest.approx({"length": 0.02, "angle_deg": 1.5, "max_length_dev": 0.0,
                                              "max_angle_dev_deg": 2.0})
    # no drift reported, or a regular truth: no drift error
    (m,) = score_detection(s, fake_result(s, [truth_grid(lat)]))["lattices"]
    assert m["drift_error"] is None
    regular = multi()
    m = score_detection(regular, fake_result(regular, [truth_grid(regular.lattices[0], drift=found)]))["lattices"]
    assert m[0]["drift_error"] is None
    partial = drift_error({"angle_deg": 1.0}, lat.drift)
    assert np.isnan(partial["length"]) and partial["angle_deg"] == pytest.approx(abs(1.0 - lat.drift["angle_deg"]))


def test_no_detection_scores_zero():
    s = nearregular()
    out = score_detection(s, fake_result(s, []))
    (m,) = out["lattices"]
    assert out["n_grids"] == 0 and m["grid"] is None and m["recall"] == 0.0 and m["length_error"] == np.inf


def _shifted(s, lat, shift_flat):
    """The lattice's true nodes moved along the sheet by `shift_flat` (flat mm), on the surface."""
    p = s.params
    X, _ = synthetic.bend_sheet(lat.nodes_flat + shift_flat, size=p["size"], bend=p["bend"],
                                bend_params=p["bend_params"])
    return X


def test_nodes_a_third_of_a_cell_off_are_penalised():
    s = nearregular()
    lat = s.lattices[0]
    G = lat.generators
    short = np.linalg.norm(G, axis=1).min()
    (m,) = score_detection(s, fake_result(s, [truth_grid(lat)]))["lattices"]
    assert m["offset"] < 1e-9
    # a third of the shortest generator: within the match tolerance (0.35), so recall and precision
    # stay, but the offset says it
    along = G[np.argmin(np.linalg.norm(G, axis=1))] / 3.0
    (m,) = score_detection(s, fake_result(s, [(G, _shifted(s, lat, along), {}, lat.structured)]))["lattices"]
    assert m["recall"] == 1.0 and m["offset"] == pytest.approx(1.0 / 3.0, rel=0.03)
    # a third of the cell's long diagonal (at least sqrt(2)/3 of the shortest generator): nothing matches
    diagonal = max(G[0] + G[1], G[0] - G[1], key=np.linalg.norm) / 3.0
    assert np.linalg.norm(diagonal) >= np.sqrt(2.0) / 3.0 * short > MATCH_TOLERANCE * short
    out = score_detection(s, fake_result(s, [(G, _shifted(s, lat, diagonal), {}, lat.structured)]))
    (m,) = out["lattices"]
    assert m["grid"] is None and m["recall"] == 0.0 and m["precision"] == 0.0 and out["spurious_grids"] == 1


def test_two_lattices_merged_into_one_grid_are_penalised():
    s = multi()
    a, b = s.lattices[:2]
    X = np.concatenate([a.nodes_xyz, b.nodes_xyz])  # one grid holds both lattices' nodes
    out = score_detection(s, fake_result(s, [(a.generators, X, {}, a.structured | b.structured)]))
    ma, mb = out["lattices"][:2]
    # both lattices point at the one grid (the families' bar: each lattice its own grid)
    assert ma["grid"] == mb["grid"] == 0 and out["spurious_grids"] == 0
    assert ma["wrong_grid"] == len(b.nodes_xyz) and mb["wrong_grid"] == len(a.nodes_xyz)
    assert ma["precision"] == pytest.approx(len(a.nodes_xyz) / len(X))
    assert mb["precision"] == pytest.approx(len(b.nodes_xyz) / len(X))
    assert ma["iou"] < 1.0 and mb["iou"] < 1.0
    assert mb["length_error"] > 0.02 or mb["angle_error_deg"] > 1.5  # b measured with a's generators


def test_a_spurious_grid_on_a_negative_is_counted():
    # a shape without a lattice: any grid is spurious and its nodes count
    s = synthetic.make("random_bumps", n_vertices=2_000, seed=0)
    assert s.lattices == () or len(s.lattices) == 0
    G = np.array([[10.0, 0.0], [0.0, 10.0]])
    out = score_detection(s, fake_result(s, [(G, s.V[:12], {}, np.zeros(len(s.V), bool))]))
    assert out["n_grids"] == 1 and out["n_nodes"] == 12 and out["spurious_grids"] == 1
    assert score_detection(s, fake_result(s, []))["n_nodes"] == 0


def test_a_lattice_grid_on_a_frieze_is_the_wrong_kind():
    s = synthetic.frieze_row(6, n_vertices=3_000)
    row = s.lattices[0]
    assert np.shape(row.generators) == (1, 2) and row.kind == "frieze"
    G = np.array([row.generators[0], [-row.generators[0][1], row.generators[0][0]]])
    local = np.repeat(G[None], len(row.nodes_xyz), axis=0)
    grid = (G, row.nodes_xyz, {"local_generators": local, "median_generators": G}, row.structured)
    [m] = score_detection(s, fake_result(s, [grid]))["lattices"]
    assert m["kind"] == "lattice" and not m["kind_ok"] and m["recall"] == 1.0


def test_a_rotational_truth_is_scored_by_its_nodes():
    from dataclasses import replace

    shape = synthetic.make_rotational("rosette_family", seed=0, n_vertices=2_000)
    lat = shape.lattices[0]
    result = fake_result(shape, [truth_grid(lat)])
    as_ring = replace(result, grids=(replace(result.grids[0], kind="rotational", order=len(lat.nodes_xyz)),))
    m = score_detection(shape, as_ring)["lattices"][0]
    assert m["kind_ok"] and m["recall"] == 1.0 and m["precision"] == 1.0
    assert np.isnan(m["length_error"]) and np.isnan(m["angle_error_deg"])   # score_rotational scores the ring
    # the same nodes as a lattice grid: the wrong kind
    m = score_detection(shape, result)["lattices"][0]
    assert not m["kind_ok"] and m["length_error"] == np.inf
