"""Structural correspondence between two shapes with the same lattice (paper fig. 9).

Bar (issue): bumps on a sine roll vs dimples on a cone, both detected: >= 95 %
of the nodes map to the correct node up to the lattice's symmetries and phase,
and the dense map errs by <= 0.1 x the spacing.
"""

import numpy as np
import pytest

from regrid import detect_regularity, synthetic
from regrid.applications.correspondence import (
    correspondence_figure,
    lattice_symmetries,
    match_lattices,
    structural_correspondence,
)
from regrid.errors import IncompatibleLatticesError
from regrid.applications.frames import LatticeFrame
from regrid.errors import InvalidParameterError

N_VERTICES = 8_000


def _true_ij(shape, flat_points):
    o = shape.nodes_flat[0]
    return np.round((flat_points - o) @ np.linalg.inv(shape.generators)).astype(np.int64)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_bumps_on_roll_correspond_to_dimples_on_cone(seed):
    a = synthetic.stamped_sheet(n_vertices=N_VERTICES, seed=seed, stamp="bump", bend="sine_roll")
    b = synthetic.stamped_sheet(n_vertices=N_VERTICES, seed=seed + 10, stamp="dimple", bend="cone")
    ra = detect_regularity(a.V, a.F, n_landmarks=150, seed=seed)
    rb = detect_regularity(b.V, b.F, n_landmarks=150, seed=seed)
    assert ra.detected and rb.detected
    c = structural_correspondence(a.V, a.F, ra, b.V, b.F, rb)
    m = c.match
    assert abs(round(np.linalg.det(m.matrix))) == 1
    assert m.scale == pytest.approx(1.0, abs=0.03)  # same lattice spacing
    assert len(m.symmetries) == 8  # square lattice: D4
    # Node level. Truth: the sheets share the flat domain, so node (i, j) of
    # one corresponds to node (i, j) of the other up to a symmetry + phase.
    va = ra.elements[0].validated
    src = _true_ij(a, a.flat[ra.node_vertex[0]])
    dst = _true_ij(b, b.flat[rb.node_vertex[0]])
    has = va & (c.node_map >= 0)
    best = 0
    for P in lattice_symmetries(a.generators):
        d = dst[c.node_map[has]] - src[has] @ P
        best = max(best, np.unique(d, axis=0, return_counts=True)[1].max())
    assert best / va.sum() >= 0.95
    # Dense map: the corresponding target vertex's true flat position is an
    # isometry (symmetry + translation) of the source's; fit it and measure.
    v = c.valid
    assert v.mean() > 0.8
    xa, xb = a.flat[v], b.flat[c.corr[v]]
    X = np.c_[xa, np.ones(len(xa))]
    coef, *_ = np.linalg.lstsq(X, xb, rcond=None)
    R = coef[:2]
    np.testing.assert_allclose(np.abs(R), np.round(np.abs(R)), atol=0.02)  # a lattice symmetry
    err = np.linalg.norm(X @ coef - xb, axis=1)
    spacing = np.linalg.norm(a.generators, axis=1).min()
    assert np.sqrt(np.mean(err**2)) <= 0.1 * spacing
    # figure
    fig = correspondence_figure(a.V, a.F, b.V, b.F, c)
    assert len(fig.axes) == 2
    import matplotlib.pyplot as plt  # noqa: PLC0415

    plt.close(fig)


def _frame(G, n=4):
    G = np.asarray(G, float)
    ij = np.array([[i, j] for i in range(n) for j in range(n)])
    uv = ij @ G
    return LatticeFrame(uv.astype(float), G, np.zeros(2), ij, uv.astype(float), np.ones(len(ij), bool))


def test_match_lattices_up_to_basis_change_rotation_and_reflection():
    G = np.array([[10.0, 0.0], [3.0, 8.0]])  # oblique
    theta = 0.7
    Rm = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]]) @ np.diag([1, -1])
    M = np.array([[1, 1], [0, 1]])  # another basis of the same lattice
    Gb = 1.5 * (M @ G) @ Rm.T  # rotated, reflected, scaled
    m = match_lattices(_frame(G), _frame(Gb))
    assert m.scale == pytest.approx(1.5, rel=1e-9)
    assert m.residual < 1e-9
    # alpha_b = alpha_a @ matrix: the basis of A in B coordinates reproduces A's metric
    Gr = m.matrix @ Gb / 1.5
    np.testing.assert_allclose(Gr @ Gr.T, G @ G.T, atol=1e-9)
    assert len(m.symmetries) == 2  # oblique: only +-identity


def test_symmetry_groups():
    assert len(lattice_symmetries([[1.0, 0.0], [0.0, 1.0]])) == 8
    assert len(lattice_symmetries([[1.0, 0.0], [0.5, np.sqrt(3) / 2]])) == 12
    assert len(lattice_symmetries([[1.0, 0.0], [0.0, 1.7]])) == 4
    assert len(lattice_symmetries([[1.0, 0.0], [0.3, 1.7]])) == 2


def test_phase_ambiguity_is_reported():
    # Two identical 4x4 square node sets: the 8 symmetries all overlap fully
    m = match_lattices(_frame(np.eye(2) * 10), _frame(np.eye(2) * 10))
    assert m.phase_ambiguous and len(m.alternatives) == 7
    assert m.overlap == 16


def test_incompatible_lattices_raise():
    with pytest.raises(IncompatibleLatticesError, match="not equivalent"):
        match_lattices(_frame(np.eye(2) * 10), _frame([[10.0, 0.0], [5.0, 8.66]]))
    with pytest.raises(InvalidParameterError, match="'tol'"):
        match_lattices(_frame(np.eye(2)), _frame(np.eye(2)), tol=0.0)
    with pytest.raises(InvalidParameterError, match="'source'"):
        match_lattices(None, _frame(np.eye(2)))
