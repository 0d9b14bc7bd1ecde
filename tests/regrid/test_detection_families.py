"""Detection on shape families whose parameters are drawn from the seed (issue 8).

Each family runs over five seeds: a lattice on part of the sheet behind a
random wavy border with off-lattice distractors, random star/blob holes
removing 30-45 % of the area (several merging with the outline), and two or
three different lattices on one sheet. Bars: generators within 2 % (lengths)
and 1.5 degrees, node recall >= 0.85 and precision >= 0.9, lattice-cell IoU
>= 0.7, every true lattice found by its own grid and no element in the wrong
grid; negatives (random bumps, plain and noisy sheets, irregular bonds:
courses with elements at random positions along them) give no grid and 0
nodes.
"""

import numpy as np
import pytest

from regrid import detect_regularity, flatten, synthetic
from regrid.evaluation import score_detection

N_VERTICES = 30_000
N_LANDMARKS = 300
SEEDS = (0, 1, 2, 3, 4)
#: Seed 0 runs by default; the others are marked slow (``.ci/run`` runs them too).
SEEDS_0_FAST = (0, *(pytest.param(s, marks=pytest.mark.slow) for s in SEEDS[1:]))


def _detect(shape, seed):
    return detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=seed)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("family", synthetic.FAMILIES)
def test_family_lattices_found_at_the_bars(family, seed):
    shape = synthetic.make_family(family, seed=seed, n_vertices=N_VERTICES)
    _assert_family_bars(shape, _detect(shape, seed))


@pytest.mark.slow
@pytest.mark.parametrize("family, seed", [("multi_family", 58), ("multi_family", 60), ("holes_family", 55),
                                          ("holes_family", 57)])
def test_family_lattices_found_at_the_cli_defaults(family, seed):
    # draws beyond the seeds above, at the CLI's 50K vertices and 500 landmarks. Before the
    # confined retry of a failed regional lattice, multi_family seed 60 (two small lattices of
    # square stamps side by side) gave no grid; before the ring fill of holes, holes_family
    # seed 55 gave a second, turned grid on a lobe of the sheet
    shape = synthetic.make_family(family, seed=seed, n_vertices=50_000)
    _assert_family_bars(shape, detect_regularity(shape.V, shape.F, n_landmarks=500, seed=0))


#: holes_family draws that remove 35-45 % of the sheet with 3-6 holes biting into the outline
#: (regrid.synthetic.make_family's docstring, measured by tests/regrid/test_synthetic.py)
MISSING_SEEDS = (0, 1, 2, 4, 7, 8, 9, 10)


@pytest.mark.slow
@pytest.mark.parametrize("seed", MISSING_SEEDS)
def test_35_to_45_percent_missing_at_the_cli_defaults(seed):
    # issue 19's bar: recall >= 0.85 and the lattice within 2 % / 1.5 degrees on every such draw
    # (measured at 50K, 2026-12-23: one grid each, recall 0.966-1.000, precision >= 0.977, length
    # errors <= 0.17 %, angles <= 0.14 degrees)
    shape = synthetic.make_family("holes_family", seed=seed, n_vertices=50_000)
    assert 0.35 <= shape.params["removed_fraction"] <= 0.45 and shape.params["n_touching"] >= 3
    _assert_family_bars(shape, detect_regularity(shape.V, shape.F))


def _assert_family_bars(shape, result):
    assert result.detected, result.reason
    score = score_detection(shape, result)
    grids = [m["grid"] for m in score["lattices"]]
    assert None not in grids and len(set(grids)) == len(grids), grids  # each lattice its own grid
    for m in score["lattices"]:
        assert m["length_error"] <= 0.02 and m["angle_error_deg"] <= 1.5, m
        assert m["recall"] >= 0.85 and m["precision"] >= 0.9, m
        assert m["iou"] >= 0.7, m
        assert m["wrong_grid"] == 0, m
    assert score["spurious_grids"] == 0
    # labels unique across grids, grid index per vertex consistent with the labels
    labelled = result.labels > 0
    assert np.all(result.grid_per_vertex[labelled] >= 0) and np.all(result.grid_per_vertex[~labelled] == -1)
    for g, el in enumerate(result.elements):
        own = np.unique(result.labels[result.grid_per_vertex == g])
        assert set(own[own > 0]) <= set(el.node_label[el.validated].tolist())


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS + (55, 56, 57))
def test_flattening_with_large_holes_touching_the_outline(seed):
    # 30-45 % of the area removed by star/blob holes, several merging with the outline: the map
    # must stay isometric (no stretch along an axis, no fold, no lobe turned about a neck)
    # against the true flat coordinates. Measured: RMS 0.08-0.18 % of the extent on these
    # seeds; with the inner holes fanned to their centre (before the ring fill) seed 55 was at
    # 1.28 % (at 50K vertices a lobe turned 10 degrees there)
    shape = synthetic.make_family("holes_family", seed=seed, n_vertices=15_000)
    assert 0.3 <= shape.params["removed_fraction"] <= 0.45 and shape.params["n_touching"] >= 3
    fl = flatten(shape.V, shape.F, n_landmarks=200, seed=seed)
    ok = fl.flattened
    a = fl.uv[ok] - fl.uv[ok].mean(axis=0)
    b = shape.flat[ok] - shape.flat[ok].mean(axis=0)
    A = np.linalg.lstsq(a, b, rcond=None)[0]  # best linear map uv -> flat
    scales = np.linalg.svd(A, compute_uv=False)
    assert np.all(np.abs(scales - 1.0) <= 0.02), scales
    U, _, Vt = np.linalg.svd(a.T @ b)
    R = U @ Vt  # best rotation or reflection
    rms = np.sqrt(np.mean(np.sum((a @ R - b) ** 2, axis=1)))
    assert rms <= 0.004 * np.ptp(b, axis=0).max(), rms


@pytest.mark.parametrize("seed", SEEDS_0_FAST)
@pytest.mark.parametrize("name, noise", [("random_bumps", 0.0), ("plain", 0.0), ("plain", 0.7)])
def test_negatives_give_no_grid_and_no_node(name, noise, seed):
    # random bumps, a plain sheet and pure normal noise (0.7 x the stamp elevation) on it
    shape = synthetic.make(name, n_vertices=20_000, seed=seed, noise=noise)
    result = _detect(shape, seed)
    assert not result.detected, [int(e.validated.sum()) for e in result.elements]
    assert score_detection(shape, result)["n_nodes"] == 0
    assert np.all(result.labels == 0) and np.all(result.grid_per_vertex == -1)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("family", synthetic.NEGATIVE_FAMILIES)
def test_negative_families_give_no_grid_and_no_node(family, seed):
    # an irregular bond is periodic across its courses only: no 2D lattice
    shape = synthetic.make_family(family, seed=seed, n_vertices=N_VERTICES)
    assert shape.lattices == () or len(shape.lattices) == 0
    result = _detect(shape, seed)
    assert not result.detected, [int(e.validated.sum()) for e in result.elements]
    assert score_detection(shape, result)["n_nodes"] == 0
    assert np.all(result.labels == 0) and np.all(result.grid_per_vertex == -1)


@pytest.mark.slow
def test_bonds_whose_elements_line_up_by_chance_give_no_grid():
    # at 50K vertices and the CLI's defaults these draws validate a small
    # cluster (9-16 nodes, 1.9-2.2 lattice neighbours per node) of elements
    # that line up by chance; the pattern's other elements around it lie off
    # its lattice, and the lattice-share rule rejects it. Whether a draw's
    # cluster gets that far or already fails validation (scattered nodes)
    # depends on floating-point details of the libraries (seed 11 did with
    # scipy 1.17 / numba 0.68), so the rule must have rejected most of them.
    from regrid.validation import MIN_LATTICE_SHARE

    by_share = 0
    for seed in (9, 11, 12):
        shape = synthetic.make_family("bond_family", seed=seed, n_vertices=50_000)
        result = detect_regularity(shape.V, shape.F, n_landmarks=500, seed=0)
        assert not result.detected and np.all(result.labels == 0), seed
        assert all(e.info["lattice_share"] < MIN_LATTICE_SHARE for e in result.rejected), seed
        by_share += bool(result.rejected) and "by chance" in result.reason
    assert by_share >= 2
