"""Tests of regrid.geodesics: fast marching against closed-form distances.

Meshes are Delaunay triangulations of jittered grids (irregular, with many
obtuse triangles), built here so the tests do not depend on other stages.
Grid spacing is 1, so the mean edge length ``h`` is about 1.1.
"""

from collections import Counter

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import Delaunay

from regrid.errors import InvalidMeshError, InvalidParameterError
from regrid.geodesics import GeodesicSolver, farthest_point_sampling, geodesic_distances
from regrid.result import FarthestPointSamples

SEED = 20100726


def _jittered_points(nx, ny, rng, jitter=0.35):
    x, y = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    P = np.c_[x.ravel(), y.ravel()]
    inner = (P[:, 0] > 0) & (P[:, 0] < nx - 1) & (P[:, 1] > 0) & (P[:, 1] < ny - 1)
    P[inner] += rng.uniform(-jitter, jitter, (int(inner.sum()), 2))
    return P


def _plate(nx=120, ny=100, seed=SEED):
    """Flat irregular plate: (V, F, P) with P the (n, 2) planar coordinates."""
    P = _jittered_points(nx, ny, np.random.default_rng(seed))
    F = Delaunay(P).simplices.astype(np.int64)
    return np.c_[P, np.zeros(len(P))], F, P


def _rolled_plate(nx=120, ny=100, span=1.5 * np.pi, seed=SEED):
    """The plate rolled onto a cylinder over ``span`` radians (an exact isometry)."""
    _, F, P = _plate(nx, ny, seed)
    R = (nx - 1) / span
    th = P[:, 0] / R
    return np.c_[R * np.sin(th), P[:, 1], R * (1 - np.cos(th))], F, P


def _plate_with_hole(nx=120, ny=100, r=20.0, seed=SEED):
    """Plate with a circular hole of radius r (boundary vertices exactly on the circle)."""
    P = _jittered_points(nx, ny, np.random.default_rng(seed))
    c = np.array([(nx - 1) / 2, (ny - 1) / 2])
    P = P[np.linalg.norm(P - c, axis=1) > r + 0.5]
    k = int(np.ceil(2 * np.pi * r))
    a = np.arange(k) * 2 * np.pi / k
    P = np.r_[P, c + r * np.c_[np.cos(a), np.sin(a)]]
    F = Delaunay(P).simplices
    F = F[np.linalg.norm(P[F].mean(axis=1) - c, axis=1) > r].astype(np.int64)
    return np.c_[P, np.zeros(len(P))], F, P, c, r


def _around_disc(p, Q, c, r):
    """Length of the shortest planar path from point p to each row of Q avoiding the open disc (c, r).

    Straight segment when it misses the disc, else tangent + arc + tangent.
    """
    d = Q - p
    L = np.linalg.norm(d, axis=1)
    t = np.clip(((c - p) @ d.T) / np.maximum(L**2, 1e-300), 0, 1)
    near = np.linalg.norm(p + t[:, None] * d - c, axis=1)
    a = max(np.linalg.norm(p - c), r)
    b = np.maximum(np.linalg.norm(Q - c, axis=1), r)
    ang = np.arccos(np.clip(((Q - c) @ (p - c)) / (a * b), -1, 1))
    arc = np.sqrt(a * a - r * r) + np.sqrt(b * b - r * r) + r * (ang - np.arccos(r / a) - np.arccos(r / b))
    return np.where(near < r, np.maximum(arc, L), L)


def _edge_dijkstra(V, F, sources):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    E = np.unique(E, axis=0)
    L = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    A = coo_matrix((L, (E[:, 0], E[:, 1])), shape=(len(V), len(V))).tocsr()
    return dijkstra(A, directed=False, indices=sources)


def _sources(n, k, seed=SEED):
    return np.random.default_rng(seed).choice(n, k, replace=False)


def _relative_errors(D, exact, h):
    far = exact > 5 * h  # the bars apply to pairs farther apart than 5 edge lengths
    return (D[far] - exact[far]) / exact[far]


@pytest.fixture(scope="module")
def plate():
    return _plate()


@pytest.fixture(scope="module")
def plate_solver(plate):
    V, F, _ = plate
    return GeodesicSolver(V, F)


def test_flat_plate_matches_euclidean(plate, plate_solver):
    V, F, P = plate
    h = plate_solver.mean_edge_length
    src = _sources(len(V), 40)
    D = plate_solver.distances(src, out_dtype=np.float64)
    exact = np.linalg.norm(P[src][:, None] - P[None], axis=2)
    rel = _relative_errors(D, exact, h)
    # issue bars: 1% mean, 3% max relative error beyond 5 h
    assert np.abs(rel).mean() < 0.01
    assert np.abs(rel).max() < 0.03
    # a plane is geodesically convex: fast marching never undercuts the straight line
    assert rel.min() > -1e-6
    # and clearly beats the edge graph, which zig-zags (several % too long)
    Dd = _edge_dijkstra(V, F, src)
    assert np.abs(rel).mean() < 0.2 * np.abs(_relative_errors(Dd, exact, h)).mean()


def test_rolled_plate_matches_unrolled_distance():
    V, F, P = _rolled_plate()
    solver = GeodesicSolver(V, F)
    h = solver.mean_edge_length
    src = _sources(len(V), 40)
    D = solver.distances(src, out_dtype=np.float64)
    # rolling is an isometry and the unrolled plate is convex: geodesic = planar distance
    exact = np.linalg.norm(P[src][:, None] - P[None], axis=2)
    rel = _relative_errors(D, exact, h)
    assert np.abs(rel).mean() < 0.01
    assert np.abs(rel).max() < 0.03
    # the 3D chord is shorter than the geodesic; the solver must not return it
    chord = np.linalg.norm(V[src][:, None] - V[None], axis=2)
    wrapped = exact > 1.2 * chord
    assert wrapped.any()
    assert np.all(D[wrapped] > 1.1 * chord[wrapped])


def test_fronts_go_around_a_hole():
    V, F, P, c, r = _plate_with_hole()
    solver = GeodesicSolver(V, F)
    h = solver.mean_edge_length
    src = _sources(len(V), 30)
    D = solver.distances(src, out_dtype=np.float64)
    exact = np.stack([_around_disc(P[s], P, c, r) for s in src])
    rel = _relative_errors(D, exact, h)
    blocked = exact > np.linalg.norm(P[src][:, None] - P[None], axis=2) + h
    assert blocked.sum() > 1000  # many pairs really have to go around
    # within 2% of the analytic tangent-arc-tangent length (the hole is an
    # inscribed polygon, so the mesh path may be O(h^2 / r) shorter)
    assert np.abs(rel).max() < 0.02
    assert np.abs(rel).mean() < 0.01
    # bracketed by the straight line (lower bound) and edge Dijkstra (upper bound)
    euclid = np.linalg.norm(P[src][:, None] - P[None], axis=2)
    Dd = _edge_dijkstra(V, F, src)
    assert np.all(D >= euclid * (1 - 1e-9))
    assert np.all(D <= Dd * (1 + 1e-9))
    # fronts never jump the gap: blocked pairs are much longer than straight
    assert np.all(D[blocked] > euclid[blocked] + 0.5 * h)


def test_source_zero_symmetric_and_components():
    V, F, P = _plate(60, 50)
    V2 = V + [200.0, 0, 0]  # a second, disjoint copy
    VV = np.r_[V, V2]
    FF = np.r_[F, F + len(V)]
    solver = GeodesicSolver(VV, FF)
    src = _sources(len(V), 20)
    D = solver.distances(src)
    assert D.dtype == np.float32
    assert np.all(D[np.arange(len(src)), src] == 0)
    assert np.all(np.isinf(D[:, len(V) :]))
    assert np.all(np.isfinite(D[:, : len(V)]))
    # symmetry d(a, b) ~ d(b, a) within 1%
    Dab = D[:, src]
    h = solver.mean_edge_length
    off = Dab > 5 * h
    assert np.abs(Dab - Dab.T)[off].max() <= 0.01 * Dab[off].min() + 0.01 * Dab[off].max()
    assert np.all(np.abs(Dab - Dab.T)[off] / Dab[off] < 0.01)
    # float64 request gives the same values
    D64 = solver.distances(src[:3], out_dtype=np.float64)
    assert D64.dtype == np.float64
    np.testing.assert_allclose(D64, D[:3], rtol=1e-6)
    # row order follows the sources, repeats allowed
    Drep = solver.distances([src[1], src[0], src[1]])
    np.testing.assert_array_equal(Drep, D[[1, 0, 1]])


def test_farthest_point_sampling(plate, plate_solver):
    V, F, P = plate
    fps = plate_solver.farthest_point_sampling(60, seed=3)
    assert isinstance(fps, FarthestPointSamples)
    assert fps.indices.shape == (60,) and fps.radius.shape == (60,)
    assert len(np.unique(fps.indices)) == 60
    assert fps.radius[0] == np.inf
    assert np.all(np.diff(fps.radius[1:]) <= 1e-9)
    # samples pairwise at least radius[-1] apart (up to the discretisation, 1%)
    D = plate_solver.distances(fps.indices, out_dtype=np.float64)
    Ds = D[:, fps.indices] + np.diag(np.full(60, np.inf))
    assert Ds.min() >= 0.99 * fps.radius[-1]
    # radius[i] is the distance of sample i to the earlier samples
    for i in (1, 10, 59):
        np.testing.assert_allclose(D[:i, fps.indices[i]].min(), fps.radius[i], rtol=0.01)
    # covering: every vertex lies within radius[-1] of some sample (plus 1%)
    assert D.min(axis=0).max() <= 1.01 * fps.radius[-1]
    # the first sample comes from the seed; the rest from eq. (1)
    again = farthest_point_sampling(V, F, 60, seed=3)
    np.testing.assert_array_equal(again.indices, fps.indices)
    assert plate_solver.farthest_point_sampling(5, seed=4).indices[0] != fps.indices[0]
    # the second sample is the vertex farthest from the first
    np.testing.assert_allclose(fps.radius[1], D[0].max(), rtol=1e-9)
    # on a plate, 2 samples end on opposite corners, far apart
    assert fps.radius[2] > 0.4 * np.ptp(P[:, 0])


def test_farthest_point_sampler_continues_the_one_sequence(plate, plate_solver):
    once = plate_solver.farthest_point_sampling(60, seed=3)
    sampler = plate_solver.farthest_point_sampler(seed=3)
    first = sampler.samples(10)
    more = sampler.samples(60)  # marches from samples 10..59 only
    np.testing.assert_array_equal(more.indices, once.indices)
    np.testing.assert_array_equal(more.radius, once.radius)
    np.testing.assert_array_equal(first.indices, once.indices[:10])  # nested: the first 10 of 60
    np.testing.assert_array_equal(first.radius, once.radius[:10])
    np.testing.assert_array_equal(sampler.samples(25).indices, once.indices[:25])  # already drawn
    with pytest.raises(InvalidParameterError, match="'n_samples'"):
        sampler.samples(sampler.n_candidates + 1)


def test_fps_stays_on_largest_component():
    V, F, _ = _plate(40, 40)
    Vs, Fs, _ = _plate(10, 10, seed=1)
    VV = np.r_[Vs + [100.0, 0, 0], V]
    FF = np.r_[Fs, F + len(Vs)]
    solver = GeodesicSolver(VV, FF)
    big = np.arange(len(Vs), len(VV))
    np.testing.assert_array_equal(solver.largest_component, big)
    for seed in range(5):
        fps = solver.farthest_point_sampling(30, seed=seed)
        assert np.all(fps.indices >= len(Vs))
        assert np.all(np.isfinite(fps.radius[1:]))
    assert len(solver.farthest_point_sampling(len(big)).indices) == len(big)
    with pytest.raises(InvalidParameterError, match="'n_samples'"):
        solver.farthest_point_sampling(len(big) + 1)


def test_fps_samples_only_the_candidates_but_measures_over_every_vertex():
    # a plate whose right half is "virtual" (appended after the candidates): never sampled, but
    # distances still run across it
    V, F, P = _plate(40, 20)
    order = np.argsort(P[:, 0], kind="stable")  # left half first
    rank = np.empty(len(V), np.int64)
    rank[order] = np.arange(len(V))
    V, F, P = V[order], rank[F], P[order]
    k = int(np.count_nonzero(P[:, 0] < np.median(P[:, 0])))
    solver = GeodesicSolver(V, F)
    fps = solver.farthest_point_sampling(25, seed=2, n_candidates=k)
    assert np.all(fps.indices < k) and len(np.unique(fps.indices)) == 25
    D = solver.distances(fps.indices, out_dtype=np.float64)
    np.testing.assert_allclose(fps.radius[1], D[0, :k].max(), rtol=1e-9)  # the farthest candidate
    assert np.array_equal(solver.farthest_point_sampling(25, seed=2, n_candidates=len(V)).indices,
                          solver.farthest_point_sampling(25, seed=2).indices)
    with pytest.raises(InvalidParameterError, match="'n_candidates'"):
        solver.farthest_point_sampling(5, n_candidates=0)


def test_degenerate_inputs_do_not_crash():
    V, F, P = _plate(40, 40)
    n = len(V)
    # duplicate vertex: a copy of vertex 5 that replaces it in one face
    V1 = np.r_[V, V[[5]]]
    F1 = F.copy()
    f5 = np.flatnonzero((F == 5).any(axis=1))[0]
    F1[f5][F1[f5] == 5] = n
    # zero-area face (three collinear boundary vertices), a face with a
    # repeated index, and a non-manifold edge (a third face on an interior edge)
    e = F[100, :2]
    apex = n + 1
    V1 = np.r_[V1, [[*P[e].mean(axis=0), 3.0]]]
    F1 = np.r_[F1, [[0, 1, 2]], [[7, 7, 8]], [[e[0], e[1], apex]]]
    solver = GeodesicSolver(V1, F1)
    src = [0, 300, apex]
    D = solver.distances(src, out_dtype=np.float64)
    assert np.all(np.isfinite(D))
    assert solver.info["n_degenerate"] >= 1
    # the apex hangs above the edge midpoint at height 3
    assert D[2, e[0]] == pytest.approx(np.hypot(3.0, 0.5 * np.linalg.norm(P[e[0]] - P[e[1]])), rel=1e-9)
    # the plate's own distances are unchanged by the extra faces (up to the
    # duplicated vertex, which only cuts one face away), within 1%
    D0 = GeodesicSolver(V, F).distances([300], out_dtype=np.float64)[0]
    exact = np.linalg.norm(P - P[300], axis=1)
    ok = exact > 5
    assert np.abs(D[1, :n][ok] - D0[ok]).max() < 0.01 * exact[ok].max()
    fps = solver.farthest_point_sampling(20)
    assert np.all(np.isfinite(fps.radius[1:]))


def test_unreferenced_vertex_and_single_triangle():
    V = np.array([[0, 0, 0], [3, 0, 0], [0, 4, 0], [9, 9, 9]], float)
    F = np.array([[0, 1, 2]])
    D = geodesic_distances(V, F, [0, 1, 3], out_dtype=np.float64)
    np.testing.assert_allclose(D[0, :3], [0, 3, 4])
    np.testing.assert_allclose(D[1, :3], [3, 0, 5])
    assert D[0, 3] == np.inf and D[2, 3] == 0 and np.all(np.isinf(D[2, :3]))


def test_progress_and_empty_sources(plate_solver):
    calls = []
    D = plate_solver.distances(np.arange(25), progress=lambda f, m: calls.append(f))
    assert calls and calls[-1] == 1.0 and np.all(np.diff(calls) > 0)
    np.testing.assert_array_equal(D, plate_solver.distances(np.arange(25)))
    assert plate_solver.distances([]).shape == (0, plate_solver.n_vertices)
    calls.clear()
    plate_solver.farthest_point_sampling(40, progress=lambda f, m: calls.append(f))
    assert calls[-1] == 1.0


def test_inputs_not_modified(plate):
    V, F, _ = plate
    V0, F0 = V.copy(), F.copy()
    src = np.array([3, 1, 2])
    GeodesicSolver(V, F).distances(src)
    np.testing.assert_array_equal(V, V0)
    np.testing.assert_array_equal(F, F0)
    np.testing.assert_array_equal(src, [3, 1, 2])


@pytest.mark.parametrize(
    "sources", [[-1], [10**9], [1.5], [True], "a", [[0, 1], [2, 3]], np.array([0.0])]
)
def test_bad_sources(plate_solver, sources):
    with pytest.raises(InvalidParameterError, match="'sources'"):
        plate_solver.distances(sources)


@pytest.mark.parametrize("n_samples", [0, -3, 2.0, True, 10**9])
def test_bad_n_samples(plate_solver, n_samples):
    with pytest.raises(InvalidParameterError, match="'n_samples'"):
        plate_solver.farthest_point_sampling(n_samples)
    V, F, _ = _plate(8, 8)
    with pytest.raises(InvalidParameterError, match="'n_samples'"):
        farthest_point_sampling(V, F, n_samples if n_samples != 10**9 else 65)


def test_bad_out_dtype(plate_solver):
    for dt in (np.int32, "float16", None, "nonsense"):
        with pytest.raises(InvalidParameterError, match="'out_dtype'"):
            plate_solver.distances([0], out_dtype=dt)


def test_bad_mesh():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]])
    with pytest.raises(InvalidMeshError):
        GeodesicSolver(V, [[0, 1, 2]])
    with pytest.raises(InvalidMeshError):
        GeodesicSolver(np.zeros((3, 3)), np.zeros((0, 3), int))
    with pytest.raises(InvalidMeshError):
        geodesic_distances(np.zeros((3, 3)), [[0, 1, 5]], [0])


# --------------------------------------------------------------------------
# bounded fronts and the shared mesh helpers the solver is built from


def test_bounded_fronts_are_exact_prefixes_of_full_rows():
    V, F, P, c, r = _plate_with_hole()
    solver = GeodesicSolver(V, F)
    src = _sources(len(V), 12)
    D = solver.distances(src)
    h = solver.mean_edge_length
    for radius in (0.0, 6 * h, 25 * h):
        indptr, verts, dists = solver.bounded_distances(src, radius)
        assert indptr.shape == (len(src) + 1,) and indptr[-1] == len(verts) == len(dists)
        for i in range(len(src)):
            v, d = verts[indptr[i] : indptr[i + 1]], dists[indptr[i] : indptr[i + 1]]
            # a bounded front is the full march stopped early: same vertex set and bit-identical values
            np.testing.assert_array_equal(np.sort(v), np.flatnonzero(D[i] <= radius))
            np.testing.assert_array_equal(d, D[i, v])
            assert np.all(np.diff(d) >= 0)  # acceptance order
    # a radius larger than any distance gives the full rows (buffers grow past their estimate)
    indptr, verts, dists = solver.bounded_distances(src[:2], 10 * len(V) * h)
    assert indptr[1] == np.isfinite(D[0]).sum() and indptr[2] - indptr[1] == np.isfinite(D[1]).sum()
    indptr, verts, dists = solver.bounded_distances([], 5.0)
    assert indptr.tolist() == [0] and len(verts) == 0


@pytest.mark.parametrize("radius", [-1.0, np.inf, np.nan, "3", None])
def test_bounded_fronts_bad_radius(plate_solver, radius):
    with pytest.raises(InvalidParameterError, match="'radius'"):
        plate_solver.bounded_distances([0], radius)
    with pytest.raises(InvalidParameterError, match="'sources'"):
        plate_solver.bounded_distances([-1], 1.0)


def test_mesh_edge_helpers_match_naive_definitions():
    from regrid import mesh

    rng = np.random.default_rng(SEED)
    V, F, _ = _plate(30, 25)
    F = F[rng.random(len(F)) > 0.1]  # holes: boundary edges inside too
    F = np.r_[F, [[0, 0, 1]]]  # a face with a repeated index (its edge counts once)
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    E = E[E[:, 0] != E[:, 1]]
    uniq = np.unique(E, axis=0)
    np.testing.assert_array_equal(mesh.unique_edges(F), uniq)
    H = mesh.edges(F)  # boundary: undirected keys used once, a repeated index's (0, 0) included
    key = [tuple(k) for k in np.sort(H, axis=1)]
    uses = Counter(key)
    expected = H[[uses[k] == 1 for k in key]]
    np.testing.assert_array_equal(mesh.boundary_edges(F), expected)
    A = mesh.vertex_adjacency(F, len(V) + 2)  # two unreferenced vertices at the end
    dense = np.zeros((len(V) + 2,) * 2)
    dense[uniq[:, 0], uniq[:, 1]] = dense[uniq[:, 1], uniq[:, 0]] = 1
    np.testing.assert_array_equal(A.toarray(), dense)
    assert A.has_sorted_indices
