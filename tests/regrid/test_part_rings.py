"""Concentric rings of parts (issue 23: "concentric rings of the same order are one rotational grid").

Feet at known angles and radii (numpy alone) for regrid.part_rings.feet_rings, then the family
``parts_rings_family`` (two concentric rings of 5-8 alike posts on a closed slab, flat or bent, in line or
staggered by half a step) through the whole detection: one rotational grid of two rings, its order exact,
recall and precision 1, the angular step within 2 %, each ring's radius within 2 %.
"""

import functools

import numpy as np
import pytest

from regrid import detect_regularity, synthetic
from regrid.evaluation import score_rotational
from regrid.part_rings import feet_rings
from regrid.result import summary

pytestmark = pytest.mark.filterwarnings("ignore:.*largest connected component")
TOL = 0.12


def _ring(n, R, phase=0.0, centre=(0.0, 0.0, 0.0)):
    t = phase + 2 * np.pi * np.arange(n) / n
    return np.asarray(centre) + np.c_[R * np.cos(t), R * np.sin(t), np.zeros(n)]


def _euclid(X):
    return np.linalg.norm(X[:, None] - X[None], axis=2)


@pytest.mark.parametrize("seed", range(5))
def test_rings_of_one_order_are_one_grid_in_line_or_staggered(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 13))
    step = 2 * np.pi / n
    radii = np.cumsum(rng.uniform(1.4, 2.0, 3)) * 10.0
    stagger = [0.0, 0.5 * step, 0.0]
    phase = float(rng.uniform(0, step))
    X = np.concatenate([_ring(n, R, phase + s, centre=(3.0, -2.0, 1.0)) for R, s in zip(radii, stagger)])
    X += rng.normal(0, 0.01 * radii[0] * np.sin(np.pi / n), X.shape)  # feet noise: 1 % of the inner chord
    order = rng.permutation(len(X))
    (g,) = feet_rings(X[order], _euclid(X[order]), min_elements=4, tolerance=TOL)
    assert g.order == n and len(g.members) == 3 * n and sorted(g.members) == list(range(3 * n))
    assert np.allclose(g.radii, radii, rtol=0.01) and np.allclose(g.centre_xyz, (3.0, -2.0, 1.0), atol=0.05)
    assert [list(g.ij[g.ij[:, 1] == j, 0]) for j in range(3)] == [list(range(n))] * 3
    # node k of every ring at the inner ring's angle of k, plus the ring's stagger (0 or half a step on)
    theta = np.arctan2(g.uv[:, 1], g.uv[:, 0]).reshape(3, n)
    for j in (1, 2):
        off = np.angle(np.exp(1j * (theta[j] - theta[0])))
        assert np.allclose(off, stagger[j], atol=0.05 * step)  # a staggered ring's node k half a step on
        assert np.ptp(off) < 0.1 * step  # one offset for every k


def test_a_noisy_single_ring_is_one_ring_not_two():
    # feet alternately 8 % inside and outside one circle: within the rings' tolerance of its radius, though the
    # step between the two radii (15 %) is above it
    X = _ring(6, 1.0) * np.r_[[0.92, 1.06] * 3][:, None]
    (g,) = feet_rings(X, _euclid(X), min_elements=4, tolerance=TOL)
    assert g.order == 6 and len(g.radii) == 1 and np.allclose(g.radii, [0.99])


def test_rings_of_different_orders_are_grids_of_their_own():
    X = np.r_[_ring(6, 10.0), _ring(9, 18.0, 0.2)]
    grids = feet_rings(X, _euclid(X), min_elements=4, tolerance=TOL)
    assert [(g.order, len(g.radii)) for g in grids] == [(9, 1), (6, 1)]
    assert np.allclose(grids[0].radii, [18.0]) and np.allclose(grids[1].radii, [10.0])


def test_feet_off_their_rings_are_no_rings():
    X = np.r_[_ring(6, 10.0), _ring(6, 18.0)]
    D = _euclid(X)
    assert len(feet_rings(X, D, min_elements=4, tolerance=TOL)) == 1
    moved = X.copy()
    moved[8] = _ring(12, 18.0)[5]  # one outer foot half a step along its ring: uneven angles
    assert feet_rings(moved, _euclid(moved), min_elements=4, tolerance=TOL) == []
    extra = np.r_[X, [[30.0, 0.0, 0.0]]]  # a foot in no ring
    assert feet_rings(extra, _euclid(extra), min_elements=4, tolerance=TOL) == []
    # rings of four (below the least order, 5), and a lattice of 3 x 4 feet, are no rotational grid
    four = np.r_[_ring(4, 10.0), _ring(4, 18.0)]
    assert feet_rings(four, _euclid(four), min_elements=4, tolerance=TOL) == []
    rack = np.array([(i, j, 0.0) for i in range(4) for j in range(3)]) * 15.0
    assert feet_rings(rack, _euclid(rack), min_elements=4, tolerance=TOL) == []
    # the geodesic gaps must be even too: a ring whose surface distances are not is none
    D2 = D.copy()
    D2[0, 1] = D2[1, 0] = 1.5 * D[0, 1]
    assert feet_rings(X, D2, min_elements=4, tolerance=TOL) == []


@functools.lru_cache(maxsize=None)
def _case(seed):
    s = synthetic.make_parts("parts_rings_family", seed=seed, n_vertices=20_000)
    return s, detect_regularity(s.V, s.F, n_landmarks=300)


@pytest.mark.parametrize("seed", (0, 1, *(pytest.param(s, marks=pytest.mark.slow) for s in (2, 3, 4, 5))))
def test_concentric_rings_of_parts_are_one_rotational_grid(seed):
    s, r = _case(seed)
    n = s.params["order"]
    assert r.detected and len(r.grids) == 1, r.reason
    g = r.grids[0]
    assert g.kind == "rotational" and g.info["parts"] and g.order == n and len(g.ij) == 2 * n
    assert np.allclose(g.radii, s.params["ring_radii"], rtol=0.02)
    assert len({tuple(x) for x in g.ij}) == 2 * n  # no node twice
    m = score_rotational(s, r)
    assert m["order_ok"] and m["recall"] == 1.0 and m["precision"] == 1.0
    assert m["step_error"] <= 0.02 and m["centre_error"] <= 0.25
    # the outer ring's node k beside the inner ring's k, in line or half a step on, as drawn
    uv, ij = np.asarray(g.uv), np.asarray(g.ij)
    theta = [np.arctan2(*uv[ij[:, 1] == j][np.argsort(ij[ij[:, 1] == j, 0])].T[::-1]) for j in (0, 1)]
    off = np.angle(np.exp(1j * (theta[1] - theta[0]))) * n / (2 * np.pi)
    assert np.allclose(off, s.params["stagger"], atol=0.05)
    assert set(np.unique(r.labels[s.structured])) == set(range(1, 2 * n + 1))
    assert np.all(r.labels[~s.structured] == 0)
    rep = summary(r)["grids"][0]
    assert rep["kind"] == "rotational" and rep["source"] == "parts" and rep["order"] == n
    assert sorted(n_["ij"][1] for n_ in rep["nodes"]) == [0] * n + [1] * n
    if seed == 0:  # the stage figure draws both rings
        from regrid.figures import pyplot, stages_figure

        fig = stages_figure(r, s.V, s.F)
        assert any(ax.get_title().startswith(f"rings of parts: order {n}, 2 rings") for ax in fig.axes)
        pyplot().close(fig)
