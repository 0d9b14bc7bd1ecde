"""Rows of repeated parts (issue 23: a file sorter's dividers): alike thin parts standing on a body.

Families with exact truth (regrid.synthetic.PARTS_FAMILIES): 4-9 posts or arches in a row on a
closed slab, flat or bent, with bigger posts off the row; two rows of posts at their own pitches;
5-12 posts in a ring (a rotational grid); 2-4 rows of posts on one lattice (one lattice grid).
Bars: one grid, of kind "frieze", found from the parts (``info["parts"]``), its element count exact, recall and precision 1, its pitch
within 2 %. Negatives (alike parts at uneven gaps, or parts of their own sizes at even gaps, or alike
parts in a ring at uneven angles) and a row of three give no grid with the reason; open sheets have no thin parts.
"""

import functools

import numpy as np
import pytest

from regrid import detect_regularity, synthetic
from regrid.errors import NoGridError
from regrid.applications import lattice_frame
from regrid.evaluation import score_detection
from regrid.mesh import connected_components, submesh
from regrid.parts import find_part_rows, thickness
from regrid.result import summary

N_VERTICES = 20_000
# the parts are their own components (standing on the slab, not welded to it): the lattice stage
# flattens the slab alone and says so
pytestmark = pytest.mark.filterwarnings("ignore:.*largest connected component")
N_LANDMARKS = 300


@functools.lru_cache(maxsize=None)
def _shape(name, seed, n_vertices=N_VERTICES):
    return synthetic.make_parts(name, seed=seed, n_vertices=n_vertices)


@functools.lru_cache(maxsize=None)
def _detected(name, seed):
    s = _shape(name, seed)
    return detect_regularity(s.V, s.F, n_landmarks=N_LANDMARKS)


def _one_grid(name, seed):
    """The shape, its detection and the score of its one true grid, asserting that one grid was found."""
    s = _shape(name, seed)
    r = _detected(name, seed)
    score = score_detection(s, r)
    (m,) = score["lattices"]
    assert r.detected and len(r.grids) == 1 and score["spurious_grids"] == 0, r.reason
    return s, r, m


@pytest.mark.parametrize("seed", (0, *(pytest.param(s, marks=pytest.mark.slow) for s in (1, 2, 3, 4, 5))))
def test_a_row_of_parts_is_one_frieze_at_the_bars(seed):
    s, r, m = _one_grid("parts_family", seed)
    assert r.grids[0].kind == "frieze" and r.grids[0].info["parts"] and m["kind_ok"]
    assert m["n_found"] == m["n_true"] == s.params["n_parts"]
    assert m["recall"] == 1.0 and m["precision"] == 1.0
    assert m["length_error"] <= 0.02
    # each part's vertices carry its element's label, nothing else does
    assert set(np.unique(r.labels[s.structured])) == set(range(1, m["n_true"] + 1))
    assert np.all(r.labels[~s.structured] == 0)
    rep = summary(r)["grids"][0]
    assert rep["kind"] == "frieze" and [n["ij"] for n in rep["nodes"]] == [[i, 0] for i in range(m["n_true"])]


@pytest.mark.parametrize("seed", (0, *(pytest.param(s, marks=pytest.mark.slow) for s in (1, 2, 3, 4, 5))))
def test_two_rows_of_parts_at_their_own_pitches_are_two_friezes(seed):
    # issue 23: parallel rows that form no lattice are separate friezes; the longest row first
    s = _shape("parts_rows_family", seed)
    r = _detected("parts_rows_family", seed)
    score = score_detection(s, r)
    assert r.detected and len(r.grids) == 2 and score["spurious_grids"] == 0, r.reason
    assert all(g.kind == "frieze" and g.info["parts"] for g in r.grids)
    assert len(r.grids[0].ij) >= len(r.grids[1].ij)
    matched = sorted(m["grid"] for m in score["lattices"])
    assert matched == [0, 1]  # each true row is one grid
    for m in score["lattices"]:
        assert m["kind_ok"] and m["n_found"] == m["n_true"]
        assert m["recall"] == 1.0 and m["precision"] == 1.0 and m["length_error"] <= 0.02
    # labels unique across the rows: the first row's parts 1..n1, the second's after them
    n1, n2 = (len(g.ij) for g in r.grids)
    assert set(np.unique(r.labels[r.grid_per_vertex == 0])) == set(range(1, n1 + 1))
    assert set(np.unique(r.labels[r.grid_per_vertex == 1])) == set(range(n1 + 1, n1 + n2 + 1))
    assert np.all(r.labels[~s.structured] == 0)
    assert [list(e.node_label) for e in r.elements] == [list(range(1, n1 + 1)), list(range(n1 + 1, n1 + n2 + 1))]
    # --max-grids counts them: one grid asked, the longest row alone
    one = detect_regularity(s.V, s.F, n_landmarks=N_LANDMARKS, max_grids=1)
    assert len(one.grids) == 1 and len(one.grids[0].ij) == n1


@pytest.mark.parametrize("seed", (0, 1, *(pytest.param(s, marks=pytest.mark.slow) for s in (2, 3, 4, 5))))
def test_a_ring_of_parts_is_one_rotational_grid_of_its_order(seed):
    # issue 23: alike parts at equal angles about a centre (a crown's points, a rotary rack's posts)
    from regrid.evaluation import score_rotational

    s = _shape("parts_ring_family", seed)
    r = _detected("parts_ring_family", seed)
    assert r.detected and len(r.grids) == 1, r.reason
    g = r.grids[0]
    assert g.kind == "rotational" and g.info["parts"] and g.order == s.params["order"]
    m = score_rotational(s, r)
    assert m["order_ok"] and m["recall"] == 1.0 and m["precision"] == 1.0
    assert m["step_error"] <= 0.02
    assert abs(float(g.radii[0]) / s.params["ring_radius"] - 1) <= 0.02
    # the centre on the top face, within a part's spacing of the true one
    assert m["centre_error"] <= 0.25
    assert set(np.unique(r.labels[s.structured])) == set(range(1, g.order + 1))
    assert np.all(r.labels[~s.structured] == 0)
    rep = summary(r)["grids"][0]
    assert rep["kind"] == "rotational" and rep["source"] == "parts" and rep["order"] == g.order
    assert [n["ij"] for n in rep["nodes"]] == [[k, 0] for k in range(g.order)]
    assert rep["centre"]["vertex"] >= 0 and abs(rep["angle_step_deg"] - 360.0 / g.order) < 1e-9
    # the kinds asked for: a ring is rotational (found with rotational alone, not with frieze alone)
    if seed == 0:
        assert find_part_rows(s.V, s.F, kinds=("rotational",)).grid.order == g.order
        assert not find_part_rows(s.V, s.F, kinds=("frieze",))


@pytest.mark.parametrize("seed", (0, 1, *(pytest.param(s, marks=pytest.mark.slow) for s in (2, 3, 4, 5))))
def test_a_rack_of_parts_is_one_lattice_not_its_rows(seed):
    # issue 23: a true 2D lattice is never reported as friezes: 2-4 rows of alike posts on one lattice
    s, r, m = _one_grid("parts_lattice_family", seed)
    g = r.grids[0]
    assert g.kind == "lattice" and g.info["parts"] and m["kind_ok"]
    assert m["recall"] >= 0.9 and m["precision"] == 1.0 and m["length_error"] <= 0.02, m
    assert len({tuple(x) for x in g.ij}) == len(g.ij)  # no node twice
    assert set(np.unique(r.labels[r.labels > 0])) == set(range(1, len(g.ij) + 1))
    assert np.all(r.labels[~s.structured] == 0)
    rep = summary(r)["grids"][0]
    assert rep["kind"] == "lattice" and rep["source"] == "parts" and len(rep["nodes"]) == len(g.ij)
    if seed == 0:  # the stage figure draws the rack as a lattice; without the lattice kind its posts are rows
        from regrid.figures import pyplot, stages_figure

        fig = stages_figure(r, s.V, s.F)
        assert any(ax.get_title().startswith(f"lattice of parts: {len(g.ij)} at ") for ax in fig.axes)
        pyplot().close(fig)
        rows = find_part_rows(s.V, s.F, kinds=("frieze",))
        assert rows and all(x.grid.kind == "frieze" for x in (rows, *rows.more))


def test_rows_at_one_pitch_with_uneven_shifts_are_no_lattice():
    from regrid.part_lattice import feet_lattice

    # a keyboard's rows: one pitch, shifted by half, a quarter and half a key from row to row
    pitch, rows = 19.0, []
    for r, shift in enumerate((0.0, 0.5, 0.75, 1.25)):
        rows.append(np.c_[pitch * (np.arange(6) + shift), np.full(6, 1.05 * pitch * r)])
    X = np.concatenate(rows)
    D = np.linalg.norm(X[:, None] - X[None], axis=2)
    assert feet_lattice(D, min_elements=4, tolerance=0.12) is None
    # the same rows at one shift step are one lattice of every foot, the generators exact
    X = np.concatenate([np.c_[pitch * (np.arange(6) + 0.3 * r), np.full(6, 1.05 * pitch * r)] for r in range(4)])
    D = np.linalg.norm(X[:, None] - X[None], axis=2)
    lat = feet_lattice(D, min_elements=4, tolerance=0.12)
    assert lat is not None and len(lat.members) == 24 and lat.residual < 1e-6
    assert np.allclose(sorted(np.linalg.norm(lat.generators, axis=1)), [pitch, np.hypot(0.3, 1.05) * pitch])


def test_half_a_ring_of_parts_is_no_ring_of_six():
    # six of a ring's 12 posts (an arc: five gaps of 30 degrees and one of 210) are no rotational grid
    # of order 6; the whole ring is one of order 12
    s = _shape("parts_ring_family", 5)
    assert s.params["order"] == 12
    _, comp = connected_components(s.F, len(s.V))
    posts = [comp[np.argmin(np.linalg.norm(s.V - x, axis=1) + 1e9 * ~s.structured)] for x in s.nodes_xyz]
    V, F, _ = submesh(s.V, s.F, ~np.isin(comp, posts[6:]))
    r = find_part_rows(V, F)
    assert not r or all(x.grid.kind != "rotational" for x in (r, *r.more))
    whole = find_part_rows(s.V, s.F)
    assert whole.grid.kind == "rotational" and whole.grid.order == 12 and not whole.more


@pytest.mark.parametrize("seed", (0, 1, *(pytest.param(s, marks=pytest.mark.slow) for s in (2, 3, 4, 5))))
def test_parts_at_uneven_gaps_or_of_other_sizes_are_no_grid(seed):
    r = _detected("parts_negative_family", seed)
    assert not r.detected and not r.grids
    assert "thin parts" in r.reason


@pytest.mark.parametrize("seed", (0, 1, *(pytest.param(s, marks=pytest.mark.slow) for s in (2, 3, 4, 5))))
def test_alike_parts_in_a_ring_at_uneven_angles_are_no_grid(seed):
    # the ring family's posts, each gap 0.5-1.6 of the even step: every post is found and alike, but they
    # stand in no ring at equal angles and no 4 in an even row
    s = _shape("parts_ring_negative_family", seed)
    angles = np.sort([np.arctan2(q["y"], q["x"]) for q in s.params["parts"]])
    steps = np.diff(np.r_[angles, angles[0] + 2 * np.pi]) * len(angles) / (2 * np.pi)
    assert np.abs(steps - 1).max() >= 0.3 and not s.lattices
    r = _detected("parts_ring_negative_family", seed)
    assert not r.detected and not r.grids
    parts = find_part_rows(s.V, s.F)
    assert not parts and parts.info["alike"] == parts.info["parts"] == s.params["n"]
    assert "in a ring at equal angles" in parts.reason


def test_a_row_of_three_parts_is_no_grid_with_the_reason():
    s = _shape("parts_family", 4)  # 4 arches: drop the last
    _, comp = connected_components(s.F, len(s.V))
    last = comp[np.argmin(np.linalg.norm(s.V - s.nodes_xyz[-1], axis=1) + 1e9 * ~s.structured)]
    V, F, _ = submesh(s.V, s.F, comp != last)
    r = find_part_rows(V, F)
    assert not r and r.info["parts"] == 3 and "3 thin parts" in r.reason and "need 4" in r.reason


def test_an_open_sheet_has_no_thin_parts():
    """No solid, no thickness: no row, and a sheet's "no grid" does not speak of parts."""
    s = synthetic.make("plain", n_vertices=6000)
    r = find_part_rows(s.V, s.F)
    assert not r and "open surface" in r.reason and r.open_surface
    d = detect_regularity(s.V, s.F, n_landmarks=100)
    assert not d and d.reason and "thin parts" not in d.reason


def test_thickness_is_the_distance_through_the_solid():
    """A closed slab: its top face's thickness is the slab's; an arch's tube: its diameter."""
    s = _shape("parts_family", 0)
    T = thickness(s.V, s.F)
    top = np.isfinite(s.flat).all(axis=1)
    t = s.params["thickness"]
    assert abs(np.median(T[top]) / t - 1) < 0.1
    tube = s.structured
    assert abs(np.median(T[tube]) / (2 * s.params["radius"]) - 1) < 0.15


def test_the_applications_refuse_a_row_of_parts():
    r = _detected("parts_family", 0)
    with pytest.raises(NoGridError, match="row, ring or lattice of parts"):
        lattice_frame(r)


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_a_large_meshs_thickness_marched_at_a_sample_gives_the_same_row(seed, monkeypatch):
    # MAX_MARCHED rays at most on a large mesh, the others taking their nearest marched vertex's: at a
    # quarter of the vertices marched (a 400K mesh's share), the same row of the same parts
    import regrid.parts as parts

    s = _shape("parts_family", seed)
    full = find_part_rows(s.V, s.F)
    monkeypatch.setattr(parts, "MAX_MARCHED", len(s.V) // 4)
    sampled = find_part_rows(s.V, s.F)
    assert full and sampled
    assert len(sampled.grid.ij) == len(full.grid.ij) == s.params["n_parts"]
    assert np.array_equal(sampled.node_vertex, full.node_vertex)
    assert abs(sampled.grid.generators[0][0] / full.grid.generators[0][0] - 1) < 0.01
    # each part's vertices: all but a rim of a vertex or two where it meets the slab
    a, b = sampled.labels > 0, full.labels > 0
    assert np.count_nonzero(a & b) >= 0.95 * max(np.count_nonzero(a), np.count_nonzero(b))


def test_the_stage_figure_draws_every_row_of_parts():
    from regrid.figures import pyplot, stages_figure

    s = _shape("parts_rows_family", 0)
    r = _detected("parts_rows_family", 0)
    fig = stages_figure(r, s.V, s.F)
    titles = [ax.get_title() for ax in fig.axes]
    n1, n2 = (len(g.ij) for g in r.grids)
    p1, p2 = (float(g.generators[0, 0]) for g in r.grids)
    assert f"2 friezes of parts: {n1} at {p1:.4g}, {n2} at {p2:.4g}" in titles
    texts = [" ".join(t.get_text().split()) for ax in fig.axes for t in ax.texts]
    assert any(t.startswith("2 rows, rings or lattices of parts standing on the body") for t in texts)
    # every row's feet drawn: one marker line per row, as many markers as parts
    markers = [len(line.get_xdata()) for ax in fig.axes for line in ax.get_lines() if line.get_marker() == "s"]
    assert sorted(markers) == sorted([n1, n2])
    pyplot().close(fig)
