"""The shared 2D lattice helpers: reduction, comparison, phase, cell ownership."""

import numpy as np
import pytest

from regrid.lattice import lattice_errors, nearest_node_mask, phase_offset, reduce_basis, same_lattice, sublattice


def _random_basis(rng):
    a = rng.uniform(8, 14)
    angle = np.radians(rng.uniform(60, 90))
    rot = rng.uniform(0, 2 * np.pi)
    G = np.array([[a, 0.0], [a * rng.uniform(1.0, 1.2) * np.cos(angle), a * rng.uniform(1.0, 1.2) * np.sin(angle)]])
    R = np.array([[np.cos(rot), np.sin(rot)], [-np.sin(rot), np.cos(rot)]])
    return G @ R


def _unimodular(rng):
    while True:
        M = rng.integers(-3, 4, size=(2, 2))
        if abs(round(np.linalg.det(M))) == 1:
            return M


@pytest.mark.parametrize("seed", range(5))
def test_reduction_and_errors_are_basis_invariant(seed):
    rng = np.random.default_rng(seed)
    G = _random_basis(rng)
    B = _unimodular(rng) @ G  # another basis of the same lattice
    R = reduce_basis(B)
    l1, l2 = np.linalg.norm(R, axis=1)
    assert l1 <= l2 + 1e-9 and abs(R[0] @ R[1]) <= 0.5 * l1 * l1 + 1e-9
    assert abs(abs(np.linalg.det(R)) - abs(np.linalg.det(G))) < 1e-6 * abs(np.linalg.det(G))
    assert same_lattice(G, B)
    length, angle = lattice_errors(B, G)
    assert length < 1e-9 and angle < 1e-6
    # a rotated and mirrored copy is the same lattice for the errors (uv frames are arbitrary)
    t = rng.uniform(0, 2 * np.pi)
    Q = np.array([[np.cos(t), np.sin(t)], [np.sin(t), -np.cos(t)]])
    length, angle = lattice_errors(B @ Q, G)
    assert length < 1e-9 and angle < 1e-6
    # a 2 % longer lattice reads 2 %
    length, _ = lattice_errors(1.02 * B, G)
    assert abs(length - 0.02) < 1e-9


def test_same_lattice_rejects_different_lattices():
    G = np.array([[10.0, 0.0], [0.0, 10.0]])
    assert same_lattice(G, G * 1.01)
    assert not same_lattice(G, G * 1.1)
    assert not same_lattice(G, [[10.0, 0.0], [5.0, 8.66]])
    assert not same_lattice(G, G @ np.array([[np.cos(0.2), np.sin(0.2)], [-np.sin(0.2), np.cos(0.2)]]))


def test_phase_offset():
    G = np.array([[10.0, 0.0], [3.0, 9.0]])
    o = np.array([1.0, 2.0])
    assert np.allclose(phase_offset(G, o, o + 3 * G[0] - 2 * G[1]), 0.0, atol=1e-12)
    assert np.allclose(np.abs(phase_offset(G, o, o + 0.5 * G[0])), [0.5, 0.0])
    assert np.allclose(phase_offset(G, o, o + 2.25 * G[1]), [0.0, 0.25])


def test_nearest_node_mask_owns_the_cells_of_kept_nodes():
    G = np.array([[10.0, 0.0], [0.0, 10.0]])
    ij = np.array([(i, j) for i in range(4) for j in range(4)])
    uv = ij @ G
    keep = ij[:, 0] < 2  # the left half of the nodes
    x = np.linspace(-4.9, 34.9, 80)
    P = np.stack(np.meshgrid(x, x, indexing="ij"), axis=-1).reshape(-1, 2)
    own = nearest_node_mask(P, uv, keep, G, (0.0, 0.0))
    np.testing.assert_array_equal(own, P[:, 0] < 15.0)
    # points beyond the known nodes belong to the ideal lattice points there, not to a kept node
    far = nearest_node_mask(np.array([[-9.0, 0.0]]), uv, np.ones(len(uv), bool), G, (0.0, 0.0),
                            bounds=(np.array([-20.0, -20.0]), np.array([40.0, 40.0])))
    assert not far[0]


@pytest.mark.parametrize("seed", range(4))
def test_sublattice_holds_for_sparser_readings_only(seed):
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, np.pi)
    R = np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])
    B = rng.uniform(8, 14) * np.array([[1.0, 0.0], [rng.uniform(-0.4, 0.4), rng.uniform(0.9, 1.2)]]) @ R
    for M in ([[2, 0], [0, 1]], [[1, 0], [1, 5]], [[1, 1], [0, 3]], [[0, 1], [1, 0]]):
        A = np.asarray(M, float) @ B
        assert sublattice(A, B)  # every node of A's lattice is one of B's
        assert sublattice(B, A) == (abs(round(np.linalg.det(M))) == 1)
    # a neighbouring lattice 6-12 % apart, or turned by 5 degrees, is not in it
    assert not sublattice(B * (1 + rng.uniform(0.06, 0.12)), B)
    c, s = np.cos(np.radians(5)), np.sin(np.radians(5))
    assert not sublattice(B @ np.array([[c, s], [-s, c]]), B)
    assert not sublattice(2 * B @ np.array([[c, s], [-s, c]]), B)


def test_lattice_coordinates_and_rounding_invert_origin_plus_ij_g():
    from regrid.lattice import lattice_coordinates, round_to_lattice

    G = np.array([[10.0, 1.0], [3.0, 9.0]])
    origin = np.array([2.0, -1.0])
    ij = np.array([[0, 0], [2, -1], [-3, 4]])
    P = origin + ij @ G
    assert np.allclose(lattice_coordinates(P, G, origin), ij)
    assert np.array_equal(round_to_lattice(P + 0.2, G, origin), ij)
    assert np.allclose(lattice_coordinates(P[1] - origin, G), ij[1])  # one vector, no origin
    assert round_to_lattice(P[2] - origin, G).tolist() == [-3, 4]


def test_nearest_lattice_index_is_the_nearest_in_distance():
    from regrid.lattice import nearest_lattice_index

    G = np.array([[10.0, 0.0], [4.9, 9.0]])  # reduced, oblique: rounding the coordinates can miss
    rng = np.random.default_rng(0)
    P = rng.uniform(-30, 30, size=(200, 2))
    ij = nearest_lattice_index(P, G, np.zeros(2))
    d = np.linalg.norm(P - ij @ G, axis=1)
    cand = np.array([(i, j) for i in range(-6, 7) for j in range(-6, 7)]) @ G
    best = np.min(np.linalg.norm(P[:, None] - cand[None], axis=2), axis=1)
    assert np.allclose(d, best)


def test_rotation_matrix_turns_counter_clockwise():
    from regrid.lattice import rotation_matrix

    assert np.allclose(rotation_matrix(np.pi / 2) @ [1.0, 0.0], [0.0, 1.0])
    assert np.allclose(np.array([1.0, 0.0]) @ rotation_matrix(np.pi / 2).T, [0.0, 1.0])


def test_basis_mismatch_is_zero_for_one_lattice_and_not_for_a_sublattice():
    from regrid.lattice import basis_mismatch

    A = np.array([[10.0, 0.0], [0.0, 10.0]])
    assert basis_mismatch(A, A) == 0.0
    assert basis_mismatch(np.array([[20.0, 0.0], [0.0, 10.0]]), A) > 0.2


def test_basis_change_errors_find_the_change_between_two_bases_of_one_lattice():
    from regrid.lattice import BASIS_CHANGES, basis_change_errors, metric_gap

    G = np.array([[10.0, 0.0], [3.0, 9.0]])
    M = np.array([[1, 1], [-1, 0]])
    err = basis_change_errors(G, M @ G)
    assert err.shape == (len(BASIS_CHANGES),) and err.min() == 0.0
    assert any(np.array_equal(C @ M, np.eye(2)) for C in BASIS_CHANGES[err == 0.0])  # M's inverse among them
    assert basis_change_errors(G, 1.1 * G).min() > 0.1  # another metric under every change
    A = G @ G.T
    assert metric_gap(A, A) == 0.0 and metric_gap(A, np.stack([A, 2 * A])).tolist() == [0.0, 1.0]


def test_integer_change_of_basis_writes_one_basis_in_the_other():
    from regrid.lattice import integer_change_of_basis

    b = np.array([[10.0, 0.0], [3.0, 9.0]])
    M = np.array([[1.0, 1.0], [-1.0, 0.0]])
    assert np.array_equal(integer_change_of_basis(M @ b + 0.1, b), M)
