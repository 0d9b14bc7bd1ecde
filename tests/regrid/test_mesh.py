"""Tests of regrid.mesh's base surface (umbrella low-pass, clustered copy) and vertex clustering."""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from regrid import mesh

SEED = 20100726


def _sheet(size, n, seed=SEED):
    """Irregular triangulation of a size x size square: jittered grid + Delaunay; (P, F, h)."""
    rng = np.random.default_rng(seed)
    k = int(round(np.sqrt(n)))
    x, y = np.meshgrid(np.linspace(0, size, k), np.linspace(0, size, k))
    P = np.c_[x.ravel(), y.ravel()]
    h = size / (k - 1)
    inner = np.all((P > 0) & (P < size), axis=1)
    P[inner] += rng.uniform(-0.3, 0.3, (inner.sum(), 2)) * h
    return P, Delaunay(P).simplices


def _rotation(seed=SEED):
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] *= -1
    return Q


@pytest.fixture(scope="module")
def fine_sheet():
    # 100 x 100 with h ~ 0.5: a radius of 10 spans ~20 edges (clustered copy), 6 spans ~12 (the mesh itself)
    return _sheet(100.0, 40_000)


@pytest.mark.parametrize("radius", [6.0, 10.0])
def test_plane_stays_a_plane(fine_sheet, radius):
    P, F = fine_sheet
    Q = _rotation()
    V = np.c_[P, np.zeros(len(P))] @ Q.T + [3.0, -20.0, 7.0]  # a tilted, shifted plane
    c, N = mesh.base_offset(V, F, radius=radius)
    np.testing.assert_allclose(c, 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(N @ Q[:, 2]), 1.0, atol=1e-9)  # the plane's normal everywhere


@pytest.mark.parametrize("radius,clustered", [(6.0, False), (10.0, True)])
def test_sinusoid_is_damped_as_the_heat_kernel_predicts(fine_sheet, radius, clustered):
    """A Gaussian of std r keeps exp(-2 pi^2 r^2 / p^2) of a sinusoid of period p; the offset is the rest."""
    P, F = fine_sheet
    h = mesh.mean_edge_length(np.c_[P, np.zeros(len(P))], F)
    assert (radius > 2 * mesh.EDGES_PER_RADIUS * h) == clustered  # the path this case is for
    period, amp = 4.0 * radius, 0.05 * radius  # small slope: the normal stays ~ +z
    z = amp * np.sin(2 * np.pi * P[:, 0] / period)
    c, _ = mesh.base_offset(np.c_[P, z], F, radius=radius)
    inner = np.all((P > 3 * radius) & (P < 100 - 3 * radius), axis=1)  # away from the boundary
    s = np.sin(2 * np.pi * P[inner, 0] / period)
    gain = float(s @ c[inner] / (s @ s)) / amp
    predicted = 1 - np.exp(-2 * np.pi**2 * (radius / period) ** 2)  # 0.709
    # the radius of the Gaussian that damps this much; measured 0.978 r on both paths
    effective = period * np.sqrt(-np.log(1 - gain) / (2 * np.pi**2))
    assert abs(effective / radius - 1) < 0.04, (gain, predicted)
    residual = c[inner] - gain * amp * s
    assert np.sqrt(np.mean(residual**2)) < 0.02 * amp  # and the offset is that sinusoid (measured 0.005)


def test_clustered_offset_matches_the_full_mesh_diffusion(fine_sheet):
    """Same radius, on the mesh itself (forced through n_steps) and on the clustered copy."""
    P, F = fine_sheet
    nodes = np.stack(np.meshgrid(np.arange(5.0, 100, 10), np.arange(5.0, 100, 10)), -1).reshape(-1, 2)
    d = np.min(np.linalg.norm(P[:, None] - nodes[None], axis=2), axis=1)
    V = np.c_[P, np.exp(-0.5 * (d / 1.5) ** 2)]  # 10 mm lattice of 1 mm bumps
    V = V @ _rotation().T
    h = mesh.mean_edge_length(V, F)
    radius = 10.0
    steps = int(round(2 * (radius / h) ** 2))
    Xp = mesh.umbrella_power(V, F, steps)
    full = np.einsum("ij,ij->i", V - Xp, mesh.vertex_normals(Xp, F))
    c, _ = mesh.base_offset(V, F, radius=radius)
    assert np.corrcoef(full, c)[0, 1] > 0.99
    assert abs(np.std(c) / np.std(full) - 1) < 0.05


def test_umbrella_power_equals_umbrella_steps():
    P, F = _sheet(20.0, 900)
    V = np.c_[P, np.sin(P[:, 0]) + 40.0]
    np.testing.assert_allclose(mesh.umbrella_power(V, F, 37), mesh.umbrella_smooth(V, F, 37), atol=1e-8)


def test_cluster_vertices_partitions_into_compact_connected_pieces():
    P, F = _sheet(30.0, 3600)
    # two parallel sheets 0.2 apart (closer than a cell): never merged
    V = np.r_[np.c_[P, np.zeros(len(P))], np.c_[P, np.full(len(P), 0.2)]]
    F2 = np.r_[F, F + len(P)]
    cell = 1.5
    Vk, Fk, cluster, Ek = mesh.cluster_vertices(V, F2, cell)
    assert cluster.shape == (len(V),) and cluster.min() == 0 and cluster.max() == len(Vk) - 1
    top = cluster[len(P):]
    assert not np.intersect1d(cluster[: len(P)], top).size
    # each cluster lies in one cell: members within a cell diagonal of their centroid
    assert np.linalg.norm(V - Vk[cluster], axis=1).max() <= np.sqrt(3) * cell
    # a cell of side 1.5 on a 0.5-edge sheet holds ~9 vertices
    assert 5 < len(V) / len(Vk) < 12
    assert np.all(Fk[:, 0] != Fk[:, 1]) and np.all(Ek[:, 0] < Ek[:, 1])
    assert len(np.unique(np.sort(Fk, axis=1), axis=0)) == len(Fk)


# ---------------------------------------------------------------- primitives
def _holed_sheet(seed):
    """A jittered sheet, bent, with a random set of faces removed (holes touching the outline too)
    and a few degenerate faces (repeated or collinear corners)."""
    rng = np.random.default_rng(seed)
    P, F = _sheet(10.0, int(rng.integers(300, 900)), seed=seed)
    V = np.c_[P, 0.05 * (P[:, 0] - 5.0) ** 2] @ _rotation(seed).T
    F = F[rng.random(len(F)) > 0.15]
    bad = rng.integers(0, len(V), (4, 3))
    bad[:2, 1] = bad[:2, 0]
    return V, np.vstack([F, bad])


@pytest.mark.parametrize("seed", range(4))
def test_compiled_normals_areas_and_lengths_are_numpy_to_the_bit(seed):
    V, F = _holed_sheet(seed)
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    length = np.linalg.norm(N, axis=1, keepdims=True)
    assert np.array_equal(mesh.face_normals(V, F, normalize=False), N)
    assert np.array_equal(mesh.face_normals(V, F), N / np.where(length > 0, length, 1.0))
    assert np.array_equal(mesh.face_areas(V, F), 0.5 * length[:, 0])
    S = np.zeros_like(V)
    for k in range(3):
        np.add.at(S, F[:, k], N)
    norm = np.linalg.norm(S, axis=1, keepdims=True)
    assert np.array_equal(mesh.vertex_normals(V, F), S / np.where(norm > 0, norm, 1.0))
    E = mesh.unique_edges(F)
    assert mesh.mean_edge_length(V, F) == float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())


@pytest.mark.parametrize("seed", range(4))
def test_boundary_edges_are_the_half_edges_of_edges_used_once(seed):
    _, F = _holed_sheet(seed)
    H = mesh.edges(F)
    key = [tuple(sorted(e)) for e in H.tolist()]
    uses = {}
    for k in key:
        uses[k] = uses.get(k, 0) + 1
    expected = H[[uses[k] == 1 for k in key]]  # in face order
    B = mesh.boundary_edges(F)
    assert len(expected) > 10 and np.array_equal(B, expected)
    # the path for index ranges past 32 bits finds the same half-edges
    n = int(F.max()) + 1
    F64 = np.ascontiguousarray(F, dtype=np.int64)
    assert np.array_equal(mesh.topology._single_half_edge_ids_by_sorting(F64, n), mesh.topology._single_half_edge_ids(F64, n))
    assert mesh.boundary_edges(np.zeros((0, 3), np.int64)).shape == (0, 2)


def test_merge_duplicate_vertices_finds_exact_duplicates_or_returns_the_mesh():
    V, F = _holed_sheet(7)
    V = V.copy()
    V[np.abs(V) < 1e-12] = 0.0
    same = mesh.merge_duplicate_vertices(V, F)
    assert same[0] is V and np.array_equal(same[2], np.arange(len(V)))
    assert np.array_equal(same[1], mesh.remove_degenerate_faces(F))
    W = np.vstack([V, V[[3, 40]], [[-0.0, 0.0, -0.0], [0.0, -0.0, 0.0]]])  # two copies, and 0 == -0
    Vm, Fm, index = mesh.merge_duplicate_vertices(W, F)
    assert len(Vm) == len(V) + 1 and index[len(V)] == index[3] and index[len(V) + 1] == index[40]
    assert index[len(V) + 2] == index[len(V) + 3] == len(V)


def test_largest_submesh_keeps_the_biggest_component_with_its_old_indices():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [5, 5, 0], [6, 5, 0], [5, 6, 0]], float)
    F = np.array([[0, 1, 2], [1, 3, 2], [4, 5, 6]])
    Vs, Fs, old = mesh.largest_submesh(V, F)
    assert old.tolist() == [0, 1, 2, 3]
    assert np.array_equal(Vs, V[:4])
    assert np.array_equal(Fs, F[:2])


def test_largest_submesh_of_no_faces_is_empty():
    # a band window narrower than its triangles selects vertices but no whole face (a point cloud's
    # reconstructed pitcher: its rim's band); before 2026-12-25 numpy raised "zero-size array"
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    for F in (np.zeros((0, 3), np.int64), np.array([[0, 1, 2]])[:0]):
        assert not mesh.largest_component(F, 3).any() and not mesh.largest_component(F, 0).any()
        Vs, Fs, old = mesh.largest_submesh(V, F)
        assert Vs.shape == (0, 3) and Fs.shape == (0, 3) and old.shape == (0,)
    from regrid.charts.chart import largest_submesh_within

    Vs, Fs, old = largest_submesh_within(V, np.array([[0, 1, 2]]), np.array([True, True, False]))
    assert len(Vs) == len(Fs) == len(old) == 0
