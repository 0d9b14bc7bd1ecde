"""Closed and periodic surfaces (issue 9): topology, local charts, stitching and the wrap.

Known answers: generated tubes whose helical lattice wraps by a known lattice
vector (``regrid.synthetic.make_closed``), and the integer algebra of the
stitching on hand-made index sets.
"""

import os

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Delaunay, cKDTree

from regrid import detect_regularity, synthetic
from regrid import mesh as _mesh
from regrid.charts import (canonical_indices, cut_annulus, descriptor_relief, integer_map, primitive_wrap,
                           structured_region, surface_topology)
from regrid.descriptor import compute_descriptor
from regrid.lmds import flatten
from regrid.evaluation import score_detection


@pytest.mark.parametrize("name, kind", [("tube_family", "annulus"), ("capped_family", "sphere"),
                                        ("tyre_family", "torus"), ("torus_family", "torus")])
def test_topology_of_the_closed_families(name, kind):
    s = synthetic.make_closed(name, seed=0, n_vertices=4000)
    t = surface_topology(s.V, s.F)
    assert t.kind == kind == s.params["topology"]
    assert t.closed == (kind != "annulus") and t.n_components == 1


def test_topology_of_a_sheet_and_of_a_sheet_with_holes():
    assert surface_topology(*_VF(synthetic.make("square", n_vertices=3000))).kind == "disc"
    t = surface_topology(*_VF(synthetic.make("wall", n_vertices=6000)))
    assert t.genus == 0 and t.n_boundaries > 1 and not t.closed


def _VF(s):
    return s.V, s.F


def test_integer_map_and_wrap_algebra():
    rng = np.random.default_rng(3)
    a = rng.integers(-6, 7, size=(30, 2))
    M = np.array([[0, 1], [-1, 0]])
    t = np.array([5, -2])
    b = a @ M + t
    b[:3] += 1  # a few wrong matches are outvoted
    got = integer_map(a, b)
    assert got is not None and np.array_equal(got[0], M) and np.array_equal(got[1], t)
    assert integer_map(a[:3], b[:3]) is None  # too few to fit
    # with both charts' generators: the metric fixes M even on collinear
    # matches, and two overlaps around a tube give two shifts a wrap apart
    G = np.array([[8.2, -1.1], [3.9, 7.9]])
    line = np.c_[np.arange(-3, 3), np.zeros(6, int)]
    got = integer_map(line, line + [7, 1], G, G)
    assert got is not None and np.array_equal(got[0], np.eye(2)) and got[1].tolist() == [7, 1] and not got[3]
    two = integer_map(np.r_[line, line + [0, 3]], np.r_[line + [7, 1], line + [0, 3] + [-6, -1]], G, G)
    assert two is not None and [sorted(np.abs(two[1] - w).tolist()) for w in two[3]] == [[2, 13]]
    assert integer_map(line, line + [7, 1], G, G * [1.2, 1.0]) is None  # the metrics differ
    assert primitive_wrap([np.array([26, 4]), np.array([-13, -2]), np.array([39, 6])]).tolist() == [13, 2]
    assert primitive_wrap([]) is None
    w = np.array([13, 2])
    ij = np.array([[0, 0], [13, 2], [-13, -2], [5, 7]])
    c = canonical_indices(ij, w)
    assert np.array_equal(c[0], c[1]) and np.array_equal(c[0], c[2]) and not np.array_equal(c[0], c[3])


def test_cut_annulus_opens_a_tube_along_one_seam():
    s = synthetic.make_closed("tube_family", seed=0, n_vertices=4000)
    Vd, Fd, old, seam = cut_annulus(s.V, s.F)
    assert surface_topology(Vd, Fd).kind == "disc"
    h = s.edge_length
    # each path vertex once more, its copy at the same place (1e-4 edges off),
    # the path from one end ring to the other
    assert len(Vd) == len(s.V) + len(seam) and np.array_equal(old[seam[:, 1]], seam[:, 0])
    assert np.abs(Vd[seam[:, 1]] - Vd[seam[:, 0]]).max() <= 2e-4 * h
    z = s.flat[seam[:, 0], 1]
    assert z.min() == 0.0 and z.max() == pytest.approx(s.params["length"])
    # flattened, the two copies of the cut lie one circumference apart (the wrap)
    fl = flatten(Vd, Fd, n_landmarks=100)
    shift = np.linalg.norm(np.median(fl.uv[seam[:, 1]] - fl.uv[seam[:, 0]], axis=0))
    assert shift == pytest.approx(s.params["circumference"], rel=0.01)
    assert cut_annulus(*_VF(synthetic.make("square", n_vertices=2000))) is None  # one boundary loop


@pytest.mark.parametrize("seed, n", [(8, 20_000), (10, 15_000), (0, 15_000)])
def test_a_tyres_tread_carries_a_lattice_not_one_row(seed, n):
    # draws (8 and 10 at these sizes) whose phase across the band left room for one row only
    # (a frieze under lattice truth) get a second row; the others keep theirs
    s = synthetic.make_closed("tyre_family", seed=seed, n_vertices=n)
    t = s.lattices[0]
    along = float(np.abs(t.generators[:, 0]).max())  # the wrap lies along x: the longest x step
    around = s.params["circumference"] / along
    assert len(t.nodes_xyz) >= 1.5 * around
    y = np.asarray(t.nodes_flat)[:, 1]
    assert y.max() - y.min() >= 0.5 * float(np.abs(t.generators[:, 1]).max())  # nodes across the band


def test_structured_region_is_the_tread_band():
    # the tyre's tread band holds every element; the plain rest of the torus is
    # left out (it is charted no more), but for a margin of the descriptor's radius
    s = synthetic.make_closed("tyre_family", seed=0, n_vertices=15_000)
    d = compute_descriptor(s.V, s.F)
    region = structured_region(s.V, s.F, descriptor_relief(s.F, d))
    assert region is not None and np.all(region[s.structured])
    band = np.radians(s.params["band_half_angle_deg"]) * s.params["tube_radius"]
    margin = _mesh.smoothing_radius(s.V, s.F)
    assert np.abs(s.flat[region, 1]).max() <= band + 2 * margin
    assert region.mean() < 0.5
    # a tube is patterned all over: no region to cut out
    t = synthetic.make_closed("tube_family", seed=0, n_vertices=8000)
    assert structured_region(t.V, t.F, descriptor_relief(t.F, compute_descriptor(t.V, t.F))) is None


def test_a_sheet_takes_the_global_flattening():
    s = synthetic.make("square", n_vertices=8000)
    r = detect_regularity(s.V, s.F, n_landmarks=150)
    assert r.detected and r.charts == () and r.topology.kind == "disc"
    assert r.wraps == (None,) * len(r.grids)


def _detected(name, seed):
    """A 30K closed shape of `name` and its detection (300 landmarks, landmark seed = shape seed)."""
    s = synthetic.make_closed(name, seed=seed, n_vertices=30_000)
    r = detect_regularity(s.V, s.F, n_landmarks=300, seed=seed)
    assert r.detected, r.reason
    return s, r


def _assert_issue_bars(s, r):
    """Issue 9's bars on a periodic shape: lattice within 2 %, node recall >= 0.9 and precision
    >= 0.95, every node once, the wrap exact, labels unique over the surface."""
    (m,) = score_detection(s, r)["lattices"]
    assert m["length_error"] <= 0.02 and m["angle_error_deg"] <= 1.5, m
    assert m["recall"] >= 0.9 and m["precision"] >= 0.95, m
    # every node once: no two reported nodes closer than half the shortest generator
    X = np.concatenate([np.asarray(x)[e.validated] for x, e in zip(r.node_xyz, r.elements)])
    short = float(np.linalg.norm(r.grids[0].generators, axis=1).min())
    assert cKDTree(X).query(X, k=2)[0][:, 1].min() >= 0.5 * short
    # the wrap: the lattice vector once around (a multi-start helix when its
    # indices share a factor), the truth's up to the basis' mirror
    w = np.asarray(r.wraps[0])
    assert np.linalg.norm(w @ r.grids[0].generators) == pytest.approx(s.params["circumference"], rel=0.02)
    assert sorted(np.abs(w).tolist()) == sorted(np.abs(s.params["wrap"]).tolist())
    # labels are unique over the whole surface: one label per node
    assert set(np.unique(r.labels)) - {0} <= set(range(1, len(X) + 1))


@pytest.mark.slow
@pytest.mark.parametrize("seed", (0, 1, 2))
def test_tube_lattice_and_wrap_found_on_charts(seed):
    # an annulus: cut open along one seam and flattened once, the seam shift is the wrap
    s, r = _detected("tube_family", seed)
    assert r.charts and "distorts" in r.charts_why and r.topology.kind == "annulus"
    _assert_issue_bars(s, r)


@pytest.mark.slow
@pytest.mark.parametrize("seed", (0, 1, 2))
def test_tyre_tread_lattice_and_wrap_found_on_charts(seed):
    # a torus whose tread band (2-3 elements wide, ~90 around) carries the
    # lattice: only the band is charted (windows along its one flattening)
    s, r = _detected("tyre_family", seed)
    assert r.topology.kind == "torus" and r.charts and len(r.grids) == 1
    _assert_issue_bars(s, r)
    band = np.radians(s.params["band_half_angle_deg"]) * s.params["tube_radius"]
    margin = _mesh.smoothing_radius(s.V, s.F)
    centres = [c["centre"] for c in r.charts]
    assert np.abs(s.flat[centres, 1]).max() <= band + 2 * margin
    assert np.all(r.labels[np.abs(s.flat[:, 1]) > band + 2 * margin] == 0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", (0, 1, 2))
def test_capped_cylinder_side_found_caps_unstructured(seed):
    # closed (genus 0): the rim creases split it into the side (an open
    # tube, charted) and two plain caps (discs, no grid)
    s, r = _detected("capped_family", seed)
    assert r.topology.kind == "sphere" and r.topology.closed and "3 pieces" in r.charts_why
    _assert_issue_bars(s, r)
    caps = np.isnan(s.flat[:, 0])
    assert np.all(r.labels[caps] == 0)


def test_torus_family_truth():
    # a lattice in the two angle directions over the whole torus: na x nb
    # nodes, each on an element, the truth's generators the inner equator's
    # (the shortest spacing), parameters drawn from the seed
    s = synthetic.make_closed("torus_family", seed=1, n_vertices=6000)
    p = s.params
    assert len(s.nodes_xyz) == p["na"] * p["nb"] and s.params["wrap"] is None and np.all(s.structured)
    short = float(np.linalg.norm(s.generators, axis=1).min())
    d = cKDTree(s.nodes_xyz).query(s.nodes_xyz, k=2)[0][:, 1]
    assert d.min() == pytest.approx(short, rel=0.02)  # nearest nodes: at the inner equator
    assert d.max() > 1.3 * short  # farther apart outside: no flattening carries one lattice
    relief = np.einsum("ij,ij->i", s.V - s.base, s.normals) * s.lattices[0].sign
    near = cKDTree(s.V).query(s.nodes_xyz)[1]
    assert np.median(relief[near]) > 0.5 * s.elevation
    q = synthetic.make_closed("torus_family", seed=2, n_vertices=6000).params
    assert (q["na"], q["nb"], q["centre_radius"]) != (p["na"], p["nb"], p["centre_radius"])


#: The fully patterned torus' node recall bar, all grids together (measured with this test's own
#: computation at 20K, 300 landmarks: 651 of 686 true nodes, 0.95, in 9 grids, every node a true one).
TORUS_RECALL = 0.9


@pytest.mark.slow
def test_fully_patterned_torus_takes_geodesic_charts():
    # no band to cut open: the whole torus is covered by geodesic discs. It is
    # not developable (the spacing around the axis doubles from the inner to
    # the outer equator), so the answer is local regularity: grids whose nodes
    # are true nodes, each once, over most of the torus. About 90 charts
    # (their radius is bounded by the flattening's distortion, so their number
    # by the total absolute curvature, 8 pi on any torus): ~2 min.
    s = synthetic.make_closed("torus_family", seed=0, n_vertices=20_000)
    r = detect_regularity(s.V, s.F, n_landmarks=300, seed=0)
    assert r.topology.kind == "torus" and "closed" in r.charts_why and len(r.charts) > 10
    assert np.isfinite(r.flattening.info["chart_radius"])  # geodesic charts, not a band
    assert r.detected, r.reason
    X = np.concatenate([np.asarray(x)[e.validated] for x, e in zip(r.node_xyz, r.elements)])
    short = float(np.linalg.norm(s.generators, axis=1).min())  # the shortest spacing anywhere
    # precision and recall of all grids' nodes together against the truth (no one lattice to score)
    d, _ = cKDTree(s.nodes_xyz).query(X)
    found, _ = cKDTree(X).query(s.nodes_xyz)
    assert np.mean(d <= 0.35 * short) >= 0.95
    assert np.mean(found <= 0.35 * short) >= TORUS_RECALL, np.mean(found <= 0.35 * short)
    assert cKDTree(X).query(X, k=2)[0][:, 1].min() >= 0.5 * short
    assert set(np.unique(r.labels)) - {0} <= set(range(1, len(X) + 1))


@pytest.mark.parametrize("name, elements", [("tube_family", "plain"), ("tube_family", "random"),
                                            ("tyre_family", "random"), ("cup_family", "plain"),
                                            ("tyre_family", "bond"), ("tube_family", "bond"),
                                            pytest.param("capped_family", "random", marks=pytest.mark.slow),
                                            pytest.param("torus_family", "random", marks=pytest.mark.slow)])
def test_closed_negatives_truth(name, elements):
    # the same surface and triangulation as the lattice draw of the seed, with no element, with
    # about as many at random places, pairwise 0.8 of the lattice's shortest spacing apart at least,
    # or in courses a spacing apart at random places along them
    s = synthetic.make_closed(name, seed=1, n_vertices=4000, elements=elements)
    pos = synthetic.make_closed(name, seed=1, n_vertices=4000)
    assert s.lattices == () and s.generators is None and not s.structured.any() and len(s.nodes_xyz) == 0
    assert s.params["elements"] == elements and s.params["topology"] == pos.params["topology"]
    assert np.array_equal(s.F, pos.F) and np.allclose(s.base, pos.base)
    relief = np.einsum("ij,ij->i", s.V - s.base, s.normals)
    if elements == "plain":
        assert np.abs(relief).max() < 1e-9 * s.edge_length and len(s.elements_flat) == 0
        return
    assert np.abs(relief).max() == pytest.approx(pos.elevation, rel=0.05)
    assert 0.4 <= len(s.elements_flat) / len(pos.nodes_flat) <= 1.5
    spacing = float(np.linalg.norm(pos.generators, axis=1).min())
    d = cKDTree(s.elements_flat).query(s.elements_flat, k=2)[0][:, 1]
    assert d.min() >= 0.8 * spacing * (1 - 1e-9) or name == "torus_family"  # torus: in its parameter plane
    if elements == "bond":  # courses one spacing apart, around the whole surface
        rows = np.unique(np.round(s.elements_flat[:, 1] / spacing, 6))
        assert len(rows) >= 2 and np.allclose(np.diff(rows), 1.0)
    for bad in (("cup_family", "random"), ("torus_family", "bond")):
        with pytest.raises(Exception, match="elements"):
            synthetic.make_closed(bad[0], seed=0, n_vertices=3000, elements=bad[1])


def _assert_closed_negative(s, r):
    assert not r.detected and r.reason, [int(e.validated.sum()) for e in r.elements]
    assert score_detection(s, r)["n_nodes"] == 0
    assert np.all(r.labels == 0) and np.all(r.grid_per_vertex == -1)


#: Closed negatives measured to give a false grid (docs/heldout.md), at 15K: random bumps on a tube, seed 0,
#: validate a chance cluster of 8 nodes that passes every rule (lattice share 1.00). (The irregular bond
#: around a tube, seed 0, gave one of 12 nodes until its plain band windows were no longer searched.)
_FALSE_GRIDS = {("tube_family", "random", 0)}


@pytest.mark.slow
@pytest.mark.parametrize("seed", (0, 1))
@pytest.mark.parametrize("name, elements", [("tube_family", "plain"), ("tyre_family", "plain"),
                                            ("cup_family", "plain"), ("tube_family", "random"),
                                            ("tyre_family", "random"), ("torus_family", "random"),
                                            ("tube_family", "bond"), ("tyre_family", "bond")])
def test_closed_negatives_give_no_grid(name, elements, seed, request):
    if (name, elements, seed) in _FALSE_GRIDS:
        request.applymarker(pytest.mark.xfail(strict=True, reason="a measured false grid (docs/heldout.md)"))
    # a plain tube, tyre and cup, random bumps on a tube, a tyre's band and a torus, and irregular
    # bonds around a tube and a tyre: no grid and not one node (each 20-90 s at 15K vertices)
    s = synthetic.make_closed(name, seed=seed, n_vertices=15_000, elements=elements)
    _assert_closed_negative(s, detect_regularity(s.V, s.F, n_landmarks=300, seed=seed))


# ---------------------------------------------------------------------------
# meshes as they come (issue 19): small or plain meshes end in "no grid" with
# a reason, never in an internal parameter error


def _sphere(n, radius=50.0):
    """A closed sphere of `n` Fibonacci points (their convex hull), outward faces."""
    k = np.arange(n) + 0.5
    polar, azimuth = np.arccos(1.0 - 2.0 * k / n), np.pi * (1.0 + 5.0**0.5) * k
    P = np.c_[np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]
    F = ConvexHull(P).simplices
    normal = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    inward = np.einsum("ij,ij->i", normal, P[F].mean(axis=1)) < 0
    F[inward] = F[inward][:, ::-1]
    return radius * P, F


def _plain_torus(n_around, n_across, R=50.0, r=20.0):
    """A plain closed torus (genus 1, like a mug with its handle) on a periodic quad grid, split."""
    u, v = np.meshgrid(np.arange(n_around) * 2 * np.pi / n_around, np.arange(n_across) * 2 * np.pi / n_across,
                       indexing="ij")
    V = np.c_[((R + r * np.cos(v)) * np.cos(u)).ravel(), ((R + r * np.cos(v)) * np.sin(u)).ravel(),
              (r * np.sin(v)).ravel()]
    i, j = np.meshgrid(np.arange(n_around), np.arange(n_across), indexing="ij")
    a, b = i * n_across + j, ((i + 1) % n_around) * n_across + j
    c, d = ((i + 1) % n_around) * n_across + (j + 1) % n_across, i * n_across + (j + 1) % n_across
    F = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    return V, F


def _plain_disc(n, seed=20100726):
    rng = np.random.default_rng(seed)
    r, t = np.sqrt(rng.random(n)), 2 * np.pi * rng.random(n)
    P = 50.0 * np.c_[r * np.cos(t), r * np.sin(t)]
    return np.c_[P, np.zeros(n)], Delaunay(P).simplices


def _assert_no_grid(r, n):
    assert not r.detected and not bool(r) and r.reason
    assert r.labels.shape == (n,) and not r.labels.any() and np.all(r.grid_per_vertex == -1)


def test_a_small_closed_sphere_is_no_grid_with_the_charts_left_out():
    # 1K vertices: a chart flattened within 1 % is a few dozen vertices, under
    # the 64 landmarks a chart takes (this raised an n_landmarks error); the
    # cover stops once its most structured charts find nothing
    V, F = _sphere(1000)
    assert surface_topology(V, F).kind == "sphere"
    r = detect_regularity(V, F)
    _assert_no_grid(r, len(V))
    assert "charts left out" in r.reason and r.topology.closed
    # its stage figure says why (it raised on the charted result's empty flattening)
    pytest.importorskip("matplotlib")
    from regrid.figures import stages_figure

    fig = stages_figure(r, V, F)
    shown = [t.get_text() for ax in fig.axes for t in ax.texts] + [ax.get_title() for ax in fig.axes]
    assert any(r.reason[:20] in t.replace("\n", " ") for t in shown)


def test_a_small_plain_torus_is_no_grid_without_charting_it_all():
    # genus 1 and plain (a mug's topology, no pattern): no lattice, and only
    # the first chart and the next few most structured are flattened
    V, F = _plain_torus(50, 30)
    r = detect_regularity(V, F)
    _assert_no_grid(r, len(V))
    assert r.topology.kind == "torus" and "not searched, as the 5 most structured found no lattice" in r.reason
    assert 1 <= len(r.charts) <= 5


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_rims_and_creases_alone_are_not_charted(seed):
    # a plain tube's only strong relief is its two rims, a plain capped tube's the rings where
    # the caps meet it (ridges, not elements): nothing is charted, and the answer says why;
    # the stamped twins keep their elements
    tube = synthetic.make_closed("tube_family", seed=seed, n_vertices=12_000)
    plain = structured_region(tube.base, tube.F, descriptor_relief(tube.F, compute_descriptor(tube.base, tube.F)))
    assert plain is not None and not plain.any()
    stamped = structured_region(tube.V, tube.F, descriptor_relief(tube.F, compute_descriptor(tube.V, tube.F)))
    assert stamped is None or stamped[tube.structured].mean() > 0.9
    capped = synthetic.make_closed("capped_family", seed=seed, n_vertices=12_000)
    r = detect_regularity(capped.base, capped.F)
    _assert_no_grid(r, len(capped.base))
    assert "the only strong relief is on ridges" in r.reason and not r.charts


@pytest.mark.parametrize("n", (3, 4, 300, 1000))
def test_a_small_open_disc_flattens_with_as_many_landmarks_as_it_has(n):
    # fewer vertices than the 500 default landmarks: flattened with all of
    # them (3 and 4: the descriptor's low-pass asked for 10^16 umbrella steps)
    V, F = _plain_disc(n)
    r = detect_regularity(V, F)
    _assert_no_grid(r, n)
    assert len(r.flattening.landmarks) == min(500, n)


@pytest.mark.slow
def test_a_plain_scanned_mug_is_no_grid():
    # a real scan (a handle, decimated by its publisher, split along its texture seams, so an open
    # disc as read; tests/data/scans/NOTICE): nothing regular on it. It raised an n_landmarks
    # error; now "no grid" with the charts it left out
    from regrid.filters import io

    path = os.path.join(os.path.dirname(__file__), "..", "data", "scans", "re_mug.obj")
    mesh = io.read_mesh(path)
    r = detect_regularity(mesh.V, mesh.F)
    _assert_no_grid(r, len(mesh.V))
    assert r.charts_why and "charts left out" in r.reason


def _rounded_box(size, radius, spacing):
    """A closed rounded box (genus 0) from marching cubes of its signed distance: flat faces, round edges."""
    from skimage.measure import marching_cubes

    half = np.asarray(size, float) / 2.0
    lo = -half - 2.37 * spacing  # grid nodes off the surface: no degenerate triangles
    axes = [np.arange(a, -a + spacing, spacing) for a in lo]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    q = np.abs(X) - (half - radius)
    sdf = np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0) - radius
    V, F, _, _ = marching_cubes(sdf, 0.0, spacing=(spacing,) * 3)
    V, F, _ = _mesh.merge_duplicate_vertices(V + lo, F.astype(np.int64))
    return V, F


def test_a_rounded_box_splits_into_its_flat_panels_and_no_crease():
    from regrid.charts import split_at_creases, split_into_panels

    V, F = _rounded_box((120.0, 60.0, 12.0), 4.0, 1.0)
    assert surface_topology(V, F).kind == "sphere"
    assert len(split_at_creases(V, F)) == 1  # round edges: no crease
    pieces = split_into_panels(V, F)
    area = _mesh.face_areas(V, F)
    total = area.sum()
    up = [float(_mesh.face_normals(V, F[p]).mean(axis=0)[2]) for p in pieces]
    # the top and the bottom (each 32 % of the area flat, a little more grown over the rim) and the sides
    assert len(pieces) == 3 and sorted(round(u) for u in up) == [-1, 0, 1]
    for p, u in zip(pieces, up):
        c = V[F[p]].mean(axis=1)
        if round(u) != 0:
            assert 0.3 * total <= area[p].sum() <= 0.4 * total
            assert np.ptp(c[:, 0]) >= 100.0 and np.ptp(c[:, 1]) >= 45.0 and np.ptp(c[:, 2]) <= 1.0
    assert sum(area[p].sum() for p in pieces) >= 0.99 * total


@pytest.mark.parametrize("name", ["tube_family", "tyre_family", "torus_family", "cup_family"])
def test_curved_closed_surfaces_have_no_flat_panel(name):
    from regrid.charts import split_into_panels

    s = synthetic.make_closed(name, seed=0, n_vertices=10_000)
    assert split_into_panels(s.V, s.F) == []


def test_a_grid_of_a_piece_by_piece_result_has_uv_on_its_own_piece_only():
    """Pieces keep their own flattenings' frames, whose uv overlap: a grid's cells hold its piece only
    (substitution must not stamp the caps of a capped cylinder whose uv fall in the side's cells)."""
    from regrid.applications.decomposition import lattice_frame
    from regrid.result import grid_uv

    s = synthetic.make_closed("capped_family", seed=0, n_vertices=12_000)
    result = detect_regularity(s.V, s.F, n_landmarks=200)
    assert result.detected and result.flattening.info["method"] == "pieces"
    piece = result.flattening.info["piece"]
    side = np.bincount(piece[result.node_vertex[0]]).argmax()
    assert np.isfinite(result.flattening.uv[piece != side]).all(axis=1).any()  # the caps' own frames
    uv = grid_uv(result, 0)
    assert np.isnan(uv[piece != side]).all() and np.isfinite(uv[piece == side]).all()
    np.testing.assert_array_equal(lattice_frame(result).uv, uv)
