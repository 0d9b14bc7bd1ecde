"""Tests of the steps of regrid.lmds.flattening, each run alone on small planar sheets whose flat
coordinates are the vertices themselves (the whole of `flatten` is tested in test_lmds.py)."""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from regrid.errors import InvalidParameterError, RegridWarning
from regrid.lmds import flattening as fl


def _sheet(n=1600, seed=0, hole=False):
    """Delaunay sheet of jittered grid points in [0, 60] x [0, 40] (z = 0); optional round hole."""
    rng = np.random.default_rng(seed)
    h = np.sqrt(60.0 * 40.0 / n)
    xs, ys = np.meshgrid(np.arange(0.0, 60.0 + 1e-9, h), np.arange(0.0, 40.0 + 1e-9, h))
    P = np.c_[xs.ravel(), ys.ravel()] + rng.uniform(-0.2, 0.2, (xs.size, 2)) * h
    F = Delaunay(P).simplices
    if hole:
        F = F[np.linalg.norm(P[F].mean(axis=1) - [30.0, 20.0], axis=1) > 6.0]
        used = np.zeros(len(P), bool)
        used[F.ravel()] = True
        P, F = P[used], (np.cumsum(used) - 1)[F]
    return np.c_[P, np.zeros(len(P))], F


@pytest.fixture(scope="module")
def holed():
    V, F = _sheet(hole=True)
    comp = fl.largest_component(V, F)
    surface = fl.prepare_surface(comp, 30, denoise=False)
    return V, F, comp, surface


def test_largest_component_drops_the_smaller_piece_and_merges_duplicates():
    V, F = _sheet(400)
    far = V[:3] + [500.0, 0.0, 0.0]
    V2 = np.r_[V, V[:1], far]  # one duplicate of vertex 0, and a lone triangle far away
    n = len(V)
    F2 = np.r_[F, [[n, F[0, 1], F[0, 2]], [n + 1, n + 2, n + 3]]]
    comp = fl.largest_component(V2, F2)
    assert comp.n_merged == 1
    assert np.array_equal(comp.flattened, np.r_[np.ones(n + 1, bool), np.zeros(3, bool)])
    assert comp.comp_of[n] == comp.comp_of[0]  # the duplicate maps to its original
    assert len(comp.V) == n and comp.A.shape == (n, n)


def test_prepare_surface_closes_the_inner_hole_only(holed):
    V, F, comp, surface = holed
    assert surface.coarse is None and surface.cell == 0.0
    assert surface.n_closed == 1
    n, n_virtual = len(surface.V), len(surface.V_geodesic) - len(surface.V)
    assert np.array_equal(surface.V_geodesic[:n], surface.V)  # the virtual vertices come after the real ones
    # rings about 2 rim edges apart fill the hole of radius 6 (rim edge ~1.2): a few dozen vertices
    assert 5 < n_virtual < 60
    assert len(surface.open_loops) == 1  # the outline stays open
    assert np.array_equal(surface.V, comp.V)  # denoise=False: the component itself


def test_landmark_rows_anchors_know_the_full_rows_values(holed):
    _, _, _, surface = holed
    full = fl.landmark_rows(surface, 30)
    part = fl.landmark_rows(surface, 30, n_anchors=8)
    assert not full.sparse and part.sparse and part.n_rows == 8
    assert np.array_equal(full.landmarks, part.landmarks)
    assert np.allclose(full.DL, full.DL.T) and np.all(np.diag(full.DL) == 0)
    known = part.known
    off = ~np.eye(30, dtype=bool)
    assert known[:8][off[:8]].all()  # anchors have full rows
    # the same march, bounded (one-way values where the other way is unknown, not the two-way mean)
    assert np.allclose(part.DL[known], full.DL[known], rtol=0.01)
    assert not known.all()  # far pairs of non-anchors are unknown


@pytest.mark.parametrize("n_anchors", (None, 20))
def test_landmark_rows_from_earlier_rows_are_the_fresh_rows(holed, n_anchors):
    _, _, _, surface = holed
    geodesics = fl.surface_geodesics(surface)
    earlier = fl.landmark_rows(surface, 12, geodesics=geodesics, n_anchors=n_anchors)
    rows = fl.landmark_rows(surface, 30, geodesics=geodesics, n_anchors=n_anchors, earlier=earlier)
    fresh = fl.landmark_rows(surface, 30, n_anchors=n_anchors)
    assert np.array_equal(rows.landmarks[:12], earlier.landmarks)
    for name in ("landmarks", "radius", "D", "DL"):
        assert np.array_equal(getattr(rows, name), getattr(fresh, name)), name
    assert rows.n_rows == fresh.n_rows == (30 if n_anchors is None else 20)
    if n_anchors is not None:  # 12 rows taken, 8 marched, 10 bounded fronts
        assert np.array_equal(rows.known, fresh.known)
        assert all(np.array_equal(a, b) for a, b in zip(rows.fronts, fresh.fronts))


def test_pair_weights_drop_pairs_along_the_outline_only_when_constrained(holed):
    _, _, _, surface = holed
    rows = fl.landmark_rows(surface, 30)
    free = fl.pair_weights(surface, rows, constrained=False)
    assert free.weights is None and free.n_pairs_dropped == 0 and free.n_pairs == 30 * 29 // 2
    kept = fl.pair_weights(surface, rows)
    if kept.n_pairs_dropped:
        assert kept.weights.sum() / 2 == kept.n_pairs - kept.n_pairs_dropped


def test_interpolation_places_the_landmarks_on_their_embedding(holed):
    V, _, comp, surface = holed
    rows = fl.landmark_rows(surface, 30)
    U = fl.smacof(rows.DL, fl.initial_embedding(rows))[0]
    spacing = fl.landmark_spacing(rows)
    uv, error = fl.interpolate_vertices(rows, U, spacing)
    assert uv.shape == (len(surface.V), 2)
    assert np.array_equal(uv[rows.landmarks], U)
    assert error < 0.05
    uv_in, landmarks = fl.to_input_vertices(comp, surface, rows, uv, U)
    assert np.array_equal(uv_in[landmarks], U)
    # a planar sheet flattens onto itself up to a rigid motion: distances are kept
    i, j = np.triu_indices(40, 1)
    d_uv = np.linalg.norm(uv_in[i] - uv_in[j], axis=1)
    d_3d = np.linalg.norm(V[i] - V[j], axis=1)
    assert np.allclose(d_uv, d_3d, rtol=0.05, atol=0.3)
    assert fl.landmark_distortion(U, rows.DL, None) < 0.02


def _star_hole_sheet(seed):
    """A plane sheet (z = 0) with one star-shaped hole of random lobes; parameters drawn from `seed`."""
    rng = np.random.default_rng(seed)
    V, F = _sheet(6000, seed=seed)
    lobes, amp, phase = int(rng.integers(3, 7)), rng.uniform(0.15, 0.35), rng.uniform(0, 2 * np.pi)
    c = V[F].mean(axis=1)[:, :2] - [30.0, 20.0]
    r = 9.0 * (1 + amp * np.cos(lobes * np.arctan2(c[:, 1], c[:, 0]) + phase))
    F = F[np.hypot(c[:, 0], c[:, 1]) > r]
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    return V[used], (np.cumsum(used) - 1)[F]


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_hole_fill_is_an_oriented_disc_crossed_at_the_plane_distance(seed):
    from regrid import mesh
    from regrid.geodesics import GeodesicSolver
    from regrid.lmds.surface import close_holes_virtually

    V, F = _star_hole_sheet(seed)
    loops = mesh.boundary_loops(F)
    Vc, Fc, open_loops, n_closed = close_holes_virtually(V, F, loops)
    assert n_closed == 1 and len(open_loops) == 1 and np.array_equal(Vc[: len(V)], V)
    # a disc glued edge to edge: one boundary loop left, each directed half-edge once
    assert len(mesh.boundary_loops(Fc)) == 1
    H = mesh.edges(Fc)
    assert len(np.unique(H, axis=0)) == len(H)
    assert np.all(mesh.face_areas(Vc, Fc) > 0)
    # across the filled hole, fast marching gives the plane's straight-line distance
    rim = loops[1] if len(loops[1]) < len(loops[0]) else loops[0]
    src = rim[:: max(1, len(rim) // 12)]
    D = np.asarray(GeodesicSolver(Vc, Fc).distances(src))[:, rim]
    E = np.linalg.norm(V[src][:, None] - V[rim][None], axis=2)
    far = E > 6.0
    ratio = D[far] / E[far]
    # measured: rings 99th percentile 1.0009-1.0024, max <= 1.0044; a fan of the rim to the
    # centroid (the previous fill) 1.0057-1.0081 and up to 1.0127 on these seeds
    assert ratio.min() > 0.999 and np.percentile(ratio, 99) < 1.005 and ratio.max() < 1.01, \
        np.percentile(ratio, [50, 99, 100])


def test_flattenable_vertices_is_the_most_landmarks_flatten_accepts():
    # the sheet, one duplicate of vertex 0 and a lone triangle far away: the
    # largest component with the duplicate merged, as flatten counts it
    V, F = _sheet(400)
    n = len(V)
    V2 = np.r_[V, V[:1], V[:3] + [500.0, 0.0, 0.0]]
    F2 = np.r_[F, [[n, F[0, 1], F[0, 2]], [n + 1, n + 2, n + 3]]]
    assert fl.flattenable_vertices(V2, F2) == n
    with pytest.warns(RegridWarning, match="outside the mesh.s largest connected component"):
        assert len(fl.flatten(V2, F2, n_landmarks=n).landmarks) == n
    with pytest.raises(InvalidParameterError, match=rf"'n_landmarks'.*\[3, {n}\]"):
        fl.flatten(V2, F2, n_landmarks=n + 1)


@pytest.fixture(scope="module")
def perforated():
    from regrid import synthetic
    s = synthetic.make("perforated", n_vertices=6000)
    return s.V, s.F


@pytest.mark.parametrize("options", ({}, {"n_anchors": 150}))
def test_a_prefix_continues_to_the_fresh_flattening(perforated, options):
    V, F = perforated
    prefix = fl.flatten_prefix(V, F, n_first=100, n_landmarks=500, **options)
    first = fl.flatten(V, F, n_landmarks=100, **options)
    # nothing clustered at 6K vertices: the prefix is the 100-landmark flattening's embedding
    assert first.info["n_coarse_vertices"] == 0
    assert prefix.distortion == first.distortion
    resumed = prefix.flatten()
    fresh = fl.flatten(V, F, n_landmarks=500, **options)
    assert np.array_equal(resumed.landmarks, fresh.landmarks)
    assert np.array_equal(resumed.landmarks[:100], first.landmarks)  # nested
    for name in ("uv", "landmark_uv", "stress", "flattened"):
        assert np.array_equal(getattr(resumed, name), getattr(fresh, name), equal_nan=True), name
    assert resumed.distortion == fresh.distortion
    assert resumed.info == fresh.info
    assert "prepare" not in resumed.timings and "solver" not in resumed.timings  # the prefix's
    assert np.array_equal(prefix.flatten().uv, resumed.uv, equal_nan=True)  # again: the same


def test_flatten_prefix_checks_its_arguments(perforated):
    V, F = perforated
    with pytest.raises(InvalidParameterError, match="'n_first'"):
        fl.flatten_prefix(V, F, n_first=60, n_landmarks=50)
    with pytest.raises(TypeError, match="progres"):
        fl.flatten_prefix(V, F, n_first=20, n_landmarks=50, progres=None)
    with pytest.raises(InvalidParameterError, match="'tol'"):
        fl.flatten_prefix(V, F, n_first=20, n_landmarks=50, tol=0.0)
