"""Friezes (issue 23): rows of repeated elements reported as one-generator grids.

Families with exact truth (regrid.synthetic.FRIEZE_FAMILIES), five seeds each: one row of 4-12
elements with off-row distractors on a bent sheet, two or three parallel rows of different
pitch, and three to five rows of one element and pitch staggered unevenly (a keyboard's). Bars: every row found by a grid of kind "frieze", its element count exact, its pitch within
2 %, recall >= 0.85 and precision >= 0.9, no other grid. Negatives (random bumps in a band, a
single element) and a row of three give no grid; a lattice is never reported as friezes.
"""

import functools
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from regrid import InvalidParameterError, detect_regularity, synthetic
from regrid.evaluation import score_detection
from regrid.frieze import FRIEZE_MIN_ELEMENTS, check_kinds, one_row
from regrid.result import Grid, summary

N_VERTICES = 30_000
N_LANDMARKS = 300
SEEDS = (0, 1, 2, 3, 4)
#: Seed 0 runs by default; the others are marked slow.
SEEDS_0_FAST = (0, *(pytest.param(s, marks=pytest.mark.slow) for s in SEEDS[1:]))


def _detect(shape, seed=0, **options):
    return detect_regularity(shape.V, shape.F, n_landmarks=N_LANDMARKS, seed=seed,
                             **{"kinds": "lattice,frieze", **options})


@functools.lru_cache(maxsize=None)
def _row(n_elements, n_vertices=15_000):
    return synthetic.frieze_row(n_elements, n_vertices=n_vertices)


@pytest.mark.parametrize("seed", SEEDS_0_FAST)
@pytest.mark.parametrize("family", synthetic.FRIEZE_FAMILIES)
def test_frieze_families_at_the_bars(family, seed):
    shape = synthetic.make_family(family, seed=seed, n_vertices=N_VERTICES)
    result = _detect(shape, seed)
    assert result.detected, result.reason
    score = score_detection(shape, result)
    assert score["n_grids"] == len(shape.lattices) and score["spurious_grids"] == 0, score
    assert len({m["grid"] for m in score["lattices"]}) == len(shape.lattices)  # each row its own grid
    for m in score["lattices"]:
        assert m["kind"] == "frieze" and m["kind_ok"], m
        assert m["n_found"] == m["n_true"], m  # the count exact
        assert m["length_error"] <= 0.02, m
        assert m["recall"] >= 0.85 and m["precision"] >= 0.9, m
    report = summary(result)
    for g in report["grids"]:
        assert g["kind"] == "frieze" and len(g["generators"]) == 1 and g["angle_deg"] is None
        assert all(node["ij"][1] == 0 for node in g["nodes"])
        assert sorted(node["ij"][0] for node in g["nodes"]) == list(range(g["elements"]))
    # one label per element across the rows, each vertex in at most one grid
    assert int(result.labels.max()) == sum(g["elements"] for g in report["grids"])
    labelled = result.labels > 0
    assert np.all(result.grid_per_vertex[labelled] >= 0) and np.all(result.grid_per_vertex[~labelled] == -1)


@pytest.mark.parametrize("seed", SEEDS_0_FAST)
@pytest.mark.parametrize("family", synthetic.FRIEZE_NEGATIVE_FAMILIES)
def test_frieze_negatives_give_no_grid(family, seed):
    shape = synthetic.make_family(family, seed=seed, n_vertices=N_VERTICES)
    result = _detect(shape, seed)
    assert not result.detected and result.reason, (family, seed, [g.kind for g in result.grids])
    assert not result.labels.any()


def test_a_row_of_nine_bumps_on_a_bent_sheet_is_one_frieze():
    # issue 23's example: 9 round bumps 13 mm apart on a bent 140 x 70 mm sheet ("no grid" before)
    shape = _row(9)
    result = _detect(shape)
    assert result.detected, result.reason
    (grid,) = result.grids
    assert grid.kind == "frieze" and int(result.elements[0].validated.sum()) == 9
    assert abs(np.linalg.norm(grid.generators) / 13.0 - 1.0) <= 0.02


def test_a_row_of_three_is_no_grid_with_the_reason():
    result = _detect(_row(3))
    assert not result.detected
    assert f"a frieze needs {FRIEZE_MIN_ELEMENTS}" in result.reason, result.reason


def test_kinds_select_what_is_reported():
    row = _row(6)
    assert [g.kind for g in _detect(row).grids] == ["frieze"]
    result = _detect(row, kinds="lattice")
    assert not result.detected and not result.labels.any()
    square = synthetic.make("square", n_vertices=12_000)
    found = _detect(square)
    assert found.detected and {g.kind for g in found.grids} == {"lattice"}
    # a lattice is never reported as friezes, also when lattices are not asked for
    assert not _detect(square, kinds="frieze").detected


def test_kinds_is_checked_naming_the_parameter():
    shape = _row(4, n_vertices=2_000)
    for bad in ("lattice,spiral", "", 3, "frieze,"):
        with pytest.raises(InvalidParameterError, match="'kinds' parameter of detect_regularity"):
            detect_regularity(shape.V, shape.F, kinds=bad)
    assert check_kinds("frieze,lattice", "caller") == ("lattice", "frieze")


def _grid(ij):
    ij = np.asarray(ij, np.int64)
    return Grid(generators=np.eye(2), origin=np.zeros(2), ij=ij, uv=ij.astype(float), score=np.ones(len(ij)),
                edges=np.zeros((0, 2), np.int64), confidence=1.0)


def test_one_row_tells_a_row_plus_a_stray_node_from_a_lattice():
    row_and_stray = [[i, 0] for i in range(8)] + [[0, 1]]
    assert one_row(_grid(row_and_stray), np.ones(9, bool))
    block = [[0, 0], [1, 0], [0, 1], [1, 1]]  # the smallest lattice: two rows of two
    assert not one_row(_grid(block), np.ones(4, bool))
    column_pairs = [[0, j] for j in range(5)] + [[1, j] for j in range(5)]
    assert not one_row(_grid(column_pairs), np.ones(10, bool))
    # only validated nodes count: the second row is not validated
    assert one_row(_grid(block), np.array([True, True, False, False]))



def _drifting_lattice_grid(stretch):
    # a 7 x 5 lattice whose first generator grows by `stretch` per column (a near-regular rim)
    ij = np.array([(i, j) for i in range(7) for j in range(5)], np.int64)
    uv = np.stack([10.0 * ij[:, 0] * (1 + stretch * ij[:, 0]), 8.0 * ij[:, 1]], 1)
    G = np.array([[10.0 * (1 + 6 * stretch), 0.0], [0.0, 8.0]])  # the median generators
    return Grid(generators=G, origin=np.zeros(2), ij=ij, uv=uv, score=np.ones(len(ij)),
                edges=np.zeros((0, 2), np.int64), confidence=1.0)


def _row_along(t, first, n):
    t, first = np.asarray(t, float), np.asarray(first, float)
    return {"t": t, "origin": first, "uv": first + np.arange(n)[:, None] * t, "validated": np.ones(n, bool)}


@pytest.mark.parametrize("stretch", [0.0, 0.02])
def test_a_row_continuing_a_drifting_lattice_at_its_rim_is_not_a_frieze(stretch):
    from regrid.frieze import _not_lattice, _on_lattice
    grid = _drifting_lattice_grid(stretch)
    rim = 10.0 * 6 * (1 + 6 * stretch)           # the last column
    local = 10.0 * (1 + 13 * stretch)            # the pitch beyond it: 12.6 against a median of 11.2
    # the lattice's unvalidated nodes beyond its rim, read as a row of its local pitch
    beyond = _row_along([local, 0.0], [rim + local, 8.0], 4)
    assert _on_lattice(beyond["t"], grid.generators) == (stretch == 0.0)   # the median basis misses it
    # a row nearby whose pitch is no lattice vector stays a frieze
    other = _row_along([0.0, 13.0], [rim + 2 * local, 0.0], 5)
    kept, _, stacked = _not_lattice([beyond, other], [(grid, SimpleNamespace(validated=np.ones(len(grid.uv), bool)))])
    assert len(kept) == 1 and kept[0] is other and stacked == ()


def test_a_row_staggered_from_the_rows_of_a_lattice_beside_it_makes_that_lattice_a_stack():
    from regrid.frieze import _not_lattice

    # two rows of a keyboard read as a lattice, its third row beside them
    keyboard = _stack((0.5, 0.25))
    grid, elements, _ = _lattice_over(keyboard[:2])
    kept, _, stacked = _not_lattice(keyboard[2:], [(grid, elements)])
    assert len(kept) == 1 and kept[0] is keyboard[2] and stacked == (0,)
    # the third row of a lattice continues it
    lattice = _stack((0.5, 0.5))
    grid, elements, _ = _lattice_over(lattice[:2])
    assert _not_lattice(lattice[2:], [(grid, elements)]) == ([], "", ())
    # the rest of a lattice's row, on its line, continues it whatever the shift
    keyboard[1]["uv"] = keyboard[1]["uv"][:3]
    on_line = {**keyboard[0], "uv": keyboard[0]["uv"] + np.array([60.0, 0.0])}
    grid, elements, _ = _lattice_over(keyboard[:3])
    assert _not_lattice([on_line], [(grid, elements)])[0] == []


@pytest.mark.parametrize("seed", [27, 35])
def test_a_row_is_not_extended_onto_the_plain_past_its_last_element(seed):
    # draws (20K) whose row the search carried one node past its end, onto plain surface that
    # correlates with the smooth consensus at ~0.55: exactly the true elements now
    s = synthetic.make_family("frieze_family", seed=seed, n_vertices=20_000)
    r = detect_regularity(s.V, s.F, n_landmarks=300, seed=seed, kinds="lattice,frieze")
    m = score_detection(s, r)["lattices"][0]
    assert m["kind"] == "frieze" and m["recall"] == 1.0 and m["precision"] == 1.0
    assert m["n_found"] == m["n_true"]


def _row_image_beside_a_hole(n=7, pitch=18.0):
    """A descriptor image (uv = pixels) with a row of `n` bumps `pitch` apart and, beside it, a hole of the
    domain 75 x 130 pixels (no surface: the flattened panel of a scanned box leaves such holes)."""
    import sys
    from dataclasses import replace
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from lattice_images import make_image

    nodes = np.c_[20.0 + pitch * np.arange(n), np.full(n, 40.0)]
    image, _ = make_image(np.eye(2) * pitch, (0, 0), size=(160, 170), nodes=nodes, radius=0.15)
    rr, cc = np.mgrid[0:160, 0:170]
    gap = (rr > 75) & (rr < 150) & (cc > 20) & (cc < 150)
    return replace(image, covered=image.covered & ~gap, hole=np.where(gap, 1.0, image.hole),
                   values=np.where(gap, 0.0, image.values)), nodes


def test_a_row_beside_a_hole_is_one_frieze_and_the_hole_holds_no_candidate():
    """The hole's clipped signal is one plateau of ~9000 equal maxima: no candidate element (before
    2026-12-24 each of its pixels was one, 5571 here and 59K on the tile-set scan's panels, and the
    links between them took 18 s). The row is one frieze of its 7 bumps, not also a second row of the
    troughs between them half a pitch on."""
    from regrid.frieze import find_friezes
    from regrid.frieze_rows import _candidates, pooled_signal

    image, nodes = _row_image_beside_a_hole()
    _, _, v = pooled_signal(image, 18.0)
    rc = _candidates(v, np.asarray(image.domain, bool), 7)
    assert len(rc) <= 2 * len(nodes)
    search = find_friezes(image, np.array([[18.0, 0.0]]))
    assert len(search.grids) == 1
    grid, elements = search.grids[0]
    assert grid.kind == "frieze" and int(elements.validated.sum()) == len(nodes)
    assert np.allclose(np.sort(grid.uv[elements.validated][:, 0]), nodes[:, 0], atol=0.5)


def test_plateau_centres_keep_one_pixel_per_small_plateau_and_none_of_a_large_one():
    from regrid.frieze_rows import _plateau_centres

    peak = np.zeros((40, 40), bool)
    peak[3, 5] = peak[30, 8] = True  # single maxima
    peak[10, 10:13] = True  # a tie of three: its middle
    peak[20:35, 20:38] = True  # a plateau of 270 pixels, more than the window's 49
    rc = _plateau_centres(peak, 49)
    assert rc.tolist() == [[3.0, 5.0], [10.0, 11.0], [30.0, 8.0]]
    single = np.zeros((5, 5), bool)
    single[[1, 3], [1, 3]] = True
    assert _plateau_centres(single, 49).tolist() == [[1.0, 1.0], [3.0, 3.0]]


def _rippled_ridge(image, nodes, ripple, pitch=18.0):
    """`image` with its row of bumps replaced by a ridge along the row whose height ripples with the pitch."""
    from dataclasses import replace

    H, W = image.values.shape
    rr, cc = np.mgrid[0:H, 0:W].astype(float)
    along = (cc >= nodes[0, 0] - pitch / 2) & (cc <= nodes[-1, 0] + pitch / 2)
    ridge = np.exp(-((rr - nodes[0, 1]) ** 2) / (2 * 2.7**2)) * (1 + ripple * np.cos(2 * np.pi * (cc - nodes[0, 0]) / pitch))
    return replace(image, values=np.where(image.covered, np.where(along, ridge, 0.0), image.values))


@pytest.mark.parametrize("ripple", (0.1, 0.2))
def test_a_rippled_ridge_is_no_frieze_but_its_separate_bumps_are(ripple):
    """A ridge along a row whose height ripples with the pitch (a panel's rim whose sampling shows) is
    no frieze: midway between its "elements" the signal stays as high as at them. The bumps of the same
    row, standing apart, are one frieze."""
    from regrid.frieze import find_friezes
    from regrid.frieze_rows import _not_along_a_ridge, pooled_signal

    image, nodes = _row_image_beside_a_hole()
    rim = _rippled_ridge(image, nodes, ripple)
    assert find_friezes(rim, np.array([[18.0, 0.0]])).grids == ()
    search = find_friezes(image, np.array([[18.0, 0.0]]))
    assert len(search.grids) == 1 and int(search.grids[0][1].validated.sum()) == len(nodes)
    # the midpoint rule on its own (the validation's null already rejects this smooth ripple; on
    # ``slab_family`` seed 13 it did not): the ridge's row is dropped, the bumps' row kept
    row = {"validated": np.ones(len(nodes), bool), "uv": nodes, "t": np.array([18.0, 0.0])}
    assert not _not_along_a_ridge(rim, row, pooled_signal(rim, 18.0)[0])["validated"].any()
    assert _not_along_a_ridge(image, row, pooled_signal(image, 18.0)[0])["validated"].all()


def _stack(shifts, spacing=1.0, pitch=10.0, n=6):
    """Rows of `n` nodes along x at `pitch`, `spacing` pitches apart across, each shifted along from the one
    before by its entry of `shifts` (of the pitch): the row dicts the frieze search tests together."""
    origin = np.zeros(2)
    rows = []
    for k in range(len(shifts) + 1):
        if k:
            origin = origin + pitch * np.array([shifts[k - 1], spacing])
        uv = origin + pitch * np.c_[np.arange(n), np.zeros(n)]
        rows.append({"t": np.array([pitch, 0.0]), "origin": origin, "uv": uv, "validated": np.ones(n, bool)})
    return rows


@pytest.mark.parametrize("shifts, uneven", [
    ((0.5,), False),              # two rows always form a lattice
    ((0.5, 0.5), False),          # a centred-rectangular lattice
    ((0.3, 1.28, 0.33), False),   # shifts equal modulo the pitch, within the tolerance
    ((0.5, 0.25, 0.5), True),     # a keyboard's rows
    ((0.0, 0.4), True),
    ((0.3, 0.32, 0.34, 0.36, 0.38), False),  # a drifting (near-regular) lattice
])
def test_rows_of_one_generator_are_a_lattice_unless_staggered_unevenly(shifts, uneven):
    from regrid.frieze import _not_lattice
    from regrid.frieze_stacks import staggered

    rows = _stack(shifts)
    assert staggered(rows) is uneven
    assert len(_not_lattice(rows, ())[0]) == (len(rows) if uneven else 0)


def test_one_row_bent_off_a_stack_of_ten_leaves_it_a_lattice():
    from regrid.frieze_stacks import STAGGER_TOL, staggered

    bent = _stack((0.5,) * 9)
    bent[4] = {**bent[4], "uv": bent[4]["uv"] + np.array([10.0 * (STAGGER_TOL + 0.05), 0.0])}
    assert not staggered(bent)  # a distorted flattening bends a row: three changes of shift of eight
    assert staggered(_stack((0.5, 0.25, 0.5, 0.25, 0.5)))


def test_rows_missing_from_a_stack_do_not_make_it_staggered():
    from regrid.frieze_stacks import staggered

    lattice = _stack((0.3,) * 5)
    assert not staggered(lattice[:2] + lattice[3:])  # a row missing: two steps of 0.3 shift 0.6
    keyboard = _stack((0.5, 0.25, 0.5, 0.25, 0.5))
    assert staggered(keyboard[:1] + keyboard[2:])  # a row missing, the others still step unevenly


@pytest.mark.parametrize("seed", range(6))
def test_the_staggered_family_is_rows_of_one_pitch_that_form_no_lattice(seed):
    from regrid.frieze_stacks import staggered

    shape = synthetic.make_family("staggered_family", seed=seed, n_vertices=3000)
    rows = shape.lattices
    assert 3 <= len(rows) <= 5 and all(r.kind == "frieze" and len(r.nodes_flat) >= 4 for r in rows)
    t = np.asarray(rows[0].generators[0])
    assert all(np.allclose(r.generators[0], t) for r in rows)  # one pitch, one direction
    shifts = np.asarray(shape.params["shifts"])
    step = np.abs(np.diff(shifts))
    assert np.all(np.minimum(step, 1 - step) >= 0.3 - 1e-9)  # consecutive shifts apart: no three in a lattice
    as_rows = [{"t": t, "uv": r.nodes_flat, "validated": np.ones(len(r.nodes_flat), bool)} for r in rows]
    assert staggered(as_rows)


@pytest.mark.parametrize("seed", range(6))
def test_the_keys_family_is_a_keyboards_rows_of_packed_square_keys(seed):
    from regrid.frieze_stacks import staggered

    shape = synthetic.make_family("keys_family", seed=seed, n_vertices=3000)
    rows = shape.lattices
    assert 4 <= len(rows) <= 5 and all(r.kind == "frieze" and 4 <= len(r.nodes_flat) <= 14 for r in rows)
    t = np.asarray(rows[0].generators[0])
    pitch = float(np.linalg.norm(t))
    assert all(np.allclose(r.generators[0], t) for r in rows) and 8.0 <= pitch <= 14.0
    assert all(r.stamp == "square" and 0.38 <= r.stamp_radius / pitch <= 0.44 for r in rows)  # packed keys
    shifts = np.asarray(shape.params["shifts"])
    assert np.all((shifts >= 0.2) & (shifts <= 0.8))  # no two neighbouring rows' keys in line
    step = np.abs(np.diff(shifts))
    assert np.all(np.minimum(step, 1 - step) >= 0.25 - 1e-9)
    assert 1.0 <= shape.params["row_gap"] / pitch <= 1.1
    as_rows = [{"t": t, "uv": r.nodes_flat, "validated": np.ones(len(r.nodes_flat), bool)} for r in rows]
    assert staggered(as_rows)
    # each row's keys are its own: the nearest key of the next row is off its line along by the shift
    along = t / pitch
    for a, b in zip(rows[:-1], rows[1:]):
        d = (b.nodes_flat[0] - a.nodes_flat) @ along / pitch
        assert np.min(np.abs(d - np.rint(d))) >= 0.2 - 1e-9


def _lattice_over(rows, kind="lattice"):
    """A stand-in for a (Grid, ValidatedElements, support) triple over the rows of :func:`_stack`: what
    :func:`regrid.frieze_stacks.stacks_of` reads (kind, generators, ij, uv, validated)."""

    uv = np.concatenate([r["uv"] for r in rows])
    ij = np.concatenate([np.c_[np.arange(len(r["uv"])), np.full(len(r["uv"]), j)] for j, r in enumerate(rows)])
    second = rows[1]["origin"] - rows[0]["origin"] if len(rows) > 1 else np.array([0.0, 10.0])
    grid = SimpleNamespace(kind=kind, generators=np.array([rows[0]["t"], second]), ij=ij, uv=uv)
    return grid, SimpleNamespace(validated=np.ones(len(uv), bool)), None


def _labelled_lattice(rows, drop=()):
    """A lattice (Grid, ValidatedElements) over the rows of :func:`_stack`, as the lattice search fits
    them: the first row's generator and the mean step across, nodes where the rows are, each node's
    element a labelled disc on a 1-unit image; the nodes `drop` (indices) not validated."""
    from regrid.result import Grid, ValidatedElements

    uv = np.concatenate([r["uv"] for r in rows])
    ij = np.concatenate([np.c_[np.arange(len(r["uv"])), np.full(len(r["uv"]), j)] for j, r in enumerate(rows)])
    second = (rows[-1]["origin"] - rows[0]["origin"]) / (len(rows) - 1)
    ok = np.ones(len(uv), bool)
    ok[list(drop)] = False
    node_label = np.zeros(len(uv), np.int32)
    node_label[ok] = np.arange(1, ok.sum() + 1)
    H, W = int(uv[:, 1].max()) + 10, int(uv[:, 0].max()) + 10
    rr, cc = np.mgrid[0:H, 0:W]
    label = np.zeros((H, W), np.int32)
    for (u, v), k in zip(uv, node_label):
        label[(cc - u) ** 2 + (rr - v) ** 2 <= 9] = k
    grid = Grid(generators=np.array([rows[0]["t"], second]), origin=np.zeros(2), ij=ij, uv=uv,
                score=np.full(len(uv), 0.8), edges=np.zeros((0, 2), np.int64), confidence=0.8)
    elements = ValidatedElements(label_image=label, validated=ok, node_label=node_label,
                                 score=np.full(len(uv), 0.7), template=np.zeros((1, 1)), score_threshold=0.5)
    return grid, elements


def test_a_lattice_over_rows_staggered_unevenly_is_split_into_its_rows():
    from regrid.frieze_stacks import rows_of_stack

    keyboard = _stack((0.5, 0.25, 0.5, 0.25), n=8)
    grid, elements = _labelled_lattice(keyboard, drop=(8 + 2, 16 + 3, 16 + 4))
    friezes = rows_of_stack(grid, elements)
    # one frieze per row; the third row (two missing together) is cut in two, of which 3 + 3 nodes are
    # too few
    assert [int(e.validated.sum()) for _, e in friezes] == [8, 7, 8, 8]
    for (g, e), row in zip(friezes, [keyboard[k] for k in (0, 1, 3, 4)]):
        assert g.kind == "frieze" and g.generators.shape == (1, 2)
        np.testing.assert_allclose(g.generators[0], row["t"], atol=1e-9)  # the row's own fit
        np.testing.assert_allclose(g.origin, row["origin"], atol=1e-9)
        assert np.all(g.ij[:, 1] == 0) and g.ij[0, 0] == 0 and np.all(np.diff(g.ij[:, 0]) == 1)
        # each element keeps its lattice pixels, renumbered 1, 2, ... within the frieze
        assert sorted(np.unique(e.label_image[e.label_image > 0])) == list(range(1, int(e.validated.sum()) + 1))
        for k in np.flatnonzero(e.validated):
            u, v = np.rint(g.uv[k]).astype(int)
            assert e.label_image[v, u] == e.node_label[k]
    # one element missing inside a row continues it (a frieze of 7 of its 8 nodes)
    assert friezes[1][0].ij.shape[0] == 8 and not friezes[1][1].validated[2]
    # rows stepped evenly are a lattice, not split; rows of three are too short to show a stagger
    assert rows_of_stack(*_labelled_lattice(_stack((0.5, 0.5, 0.5, 0.5)))) is None
    assert rows_of_stack(*_labelled_lattice(_stack((0.5, 0.25, 0.5), n=3))) is None
    assert len(rows_of_stack(grid, elements, min_elements=8)) == 3


def test_a_lattice_over_staggered_rows_is_left_to_the_frieze_search_by_the_chance_test(monkeypatch):
    """A keyboard's lattice has its rows' elements off its lattice (each row at its own phase): the
    lattice-share test of chance alignments would reject it; with ``splits_into_rows`` it stays, for
    the frieze search to split into its rows. An evenly stepped lattice with the same share is
    rejected, and without friezes in the kinds so is the keyboard's."""
    from regrid import arbitration
    from regrid.frieze_stacks import splits_into_rows

    keyboard = _labelled_lattice(_stack((0.5, 0.25, 0.5, 0.25), n=8))
    even = _labelled_lattice(_stack((0.5, 0.5, 0.5, 0.5), n=8))
    stays = splits_into_rows("lattice,frieze,rotational", 4)
    assert stays(*keyboard) and not stays(*even)
    assert not splits_into_rows("lattice,frieze", 9)(*keyboard)  # rows of 8: too short for 9
    assert splits_into_rows("lattice,rotational", 4) is None
    monkeypatch.setattr(arbitration, "_lattice_shares", lambda found, image, inside: {g: 0.8 for g in range(len(found))})
    image = None  # the shares are given
    kept, rejected = arbitration.reject_chance_alignments([(*keyboard, None), (*even, None)], image, stays=stays)
    assert len(kept) == 1 and kept[0][0] is keyboard[0] and kept[0][1].info["lattice_share"] == 0.8
    assert len(rejected) == 1 and "line up by chance" in rejected[0].reason
    kept, rejected = arbitration.reject_chance_alignments([(*keyboard, None)], image)
    assert not kept and len(rejected) == 1
    # one the frieze search left a lattice is rejected after all; the others stay
    kept, rejected = arbitration.reject_unsplit([(*keyboard, None), (*even, None)], held=[keyboard[0]])
    assert [k[0] for k in kept] == [even[0]] and "their rows are no friezes" in rejected[0].reason
    assert not rejected[0].detected and arbitration.reject_unsplit([(*even, None)], held=[]) == ([(*even, None)], [])


def test_rows_whose_pitch_drifts_are_not_split_as_a_keyboards():
    from regrid.frieze_stacks import SPLIT_COHERENCE, rows_of_stack, staggered

    keyboard = _stack((0.5, 0.25, 0.5, 0.25), n=12)
    assert staggered(keyboard, SPLIT_COHERENCE)  # each pair of rows at one shift
    # a flared wall's rows: one count per row, the pitch 6 % longer each row out, so the second row's
    # nodes sweep through every shift against the first's
    drifting = []
    for k, r in enumerate(keyboard):
        pitch = 10.0 * 1.06 ** k
        uv = r["origin"] + np.c_[pitch * np.arange(12), np.zeros(12)]
        drifting.append({**r, "uv": uv})
    assert staggered(drifting)  # uneven changes of the smeared shifts
    assert not staggered(drifting, SPLIT_COHERENCE)
    assert rows_of_stack(*_labelled_lattice(drifting)) is None


def test_a_row_of_a_split_stack_on_a_friezes_line_is_that_frieze():
    from regrid.frieze_stacks import rows_of_stack, same_line

    friezes = rows_of_stack(*_labelled_lattice(_stack((0.5, 0.25, 0.5, 0.25), n=8)))
    # the same row read at another phase (the gaps between keys packed edge to edge): one line
    g, e = friezes[0]
    gaps = (replace(g, uv=g.uv + 0.45 * g.generators[0]), e)
    assert same_line(friezes[0], gaps) and same_line(gaps, friezes[0])
    assert not any(same_line(gaps, other) for other in friezes[1:])  # the rows beside: other lines
    # another generator along the same line is another frieze
    other = (replace(g, generators=1.5 * g.generators), e)
    assert not same_line(friezes[0], other)


def test_lattices_over_staggered_rows_are_stacks_and_friezes_holding_them_replace_them():
    from regrid.frieze_stacks import as_friezes, stacks_of

    keyboard = _stack((0.5, 0.25, 0.5))
    one = _lattice_over(keyboard)
    assert stacks_of([one]) == [one]
    assert stacks_of([_lattice_over(_stack((0.5, 0.5, 0.5)))]) == []  # one shift: a lattice
    # two lattices of two rows each, side by side along the rows' generator: the four rows are staggered
    low, high = _lattice_over(keyboard[:2]), _lattice_over(keyboard[2:])
    assert stacks_of([low, high]) == [low, high]
    assert stacks_of([low]) == []  # two rows alone always form a lattice
    # the friezes replace the stack when they hold half its elements, else it stays and they go
    rows = [_lattice_over([r]) for r in keyboard]
    assert as_friezes([one], rows) == ([], rows)
    kept, friezes = as_friezes([one], rows[:1])
    assert kept == [one] and friezes == []
