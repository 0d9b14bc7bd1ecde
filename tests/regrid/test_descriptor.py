"""Tests of regrid.descriptor (paper section 3.2, eq. 4 and the descriptor c)."""

import numpy as np
import pytest
from scipy.spatial import Delaunay, cKDTree

from regrid import synthetic
from regrid.descriptor import compute_descriptor, default_n_smooth
from regrid.errors import InvalidMeshError, InvalidParameterError

SEED = 20100726


def _sheet(size, n, seed=SEED):
    """Irregular triangulation of a size x size square: jittered grid + Delaunay."""
    rng = np.random.default_rng(seed)
    h = size / np.sqrt(n)
    k = int(round(size / h)) + 1
    x, y = np.meshgrid(np.linspace(0, size, k), np.linspace(0, size, k))
    P = np.c_[x.ravel(), y.ravel()]
    inner = np.all((P > 0) & (P < size), axis=1)
    P[inner] += rng.uniform(-0.35, 0.35, (inner.sum(), 2)) * h
    return P, Delaunay(P).simplices


def _bumps(P, nodes, radius):
    d, _ = cKDTree(nodes).query(P)
    return np.exp(-0.5 * (d / (radius / 2)) ** 2) * (d < 2 * radius)


def _square_nodes(pitch, size):
    g = np.arange(pitch / 2, size, pitch)
    return np.array(np.meshgrid(g, g)).reshape(2, -1).T


def _auc(pos, neg):
    """Probability that a random positive exceeds a random negative."""
    x = np.r_[pos, neg]
    r = np.argsort(np.argsort(x)) + 1
    return (r[: len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


@pytest.fixture(scope="module")
def stamped():
    P, F = _sheet(200.0, 12000)
    z = _bumps(P, _square_nodes(10.0, 200.0), 3.0)  # 10 mm lattice of 1 mm high bumps
    return np.c_[P, z], F, z


def test_invariant_to_rigid_motion_and_permutation(stamped):
    V, F, _ = stamped
    c = compute_descriptor(V, F)
    rng = np.random.default_rng(SEED)
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    if np.linalg.det(Q) < 0:  # a proper rotation keeps the face orientation
        Q[:, 0] *= -1
    perm = rng.permutation(len(V))
    inv = np.argsort(perm)
    V2 = V[perm] @ Q.T + np.array([40.0, -7.0, 300.0])
    F2 = inv[F]
    c2 = compute_descriptor(V2, F2)
    # linear smoothing commutes with rigid motions: equal to rounding (1e-9 of the 1 mm height)
    np.testing.assert_allclose(c2, c[perm], atol=1e-9)


def test_stamps_separate_from_plain_and_are_positive_outward(stamped):
    V, F, z = stamped
    c = compute_descriptor(V, F)
    stamp, plain = z > 0.3, z < 0.01
    assert _auc(c[stamp], c[plain]) > 0.99
    assert c[stamp].mean() > 0.2  # bumps on the normal side (+z, CCW faces) are positive
    # flipping the face orientation flips the sign
    np.testing.assert_allclose(compute_descriptor(V, F[:, ::-1]), -c, atol=1e-12)


@pytest.mark.parametrize("size,n,pitch", [(160.0, 6000, 10.0), (250.0, 20000, 10.0), (160.0, 20000, 6.25)])
def test_contrast_across_sizes_and_resolutions(size, n, pitch):
    P, F = _sheet(size, n, seed=SEED + n)
    z = _bumps(P, _square_nodes(pitch, size), 0.3 * pitch)
    V = np.c_[P, 0.1 * z]
    c = compute_descriptor(V, F)
    assert _auc(c[z > 0.3], c[z < 0.01]) > 0.98
    # the default smoothing radius is a fixed fraction of the surface: s = 2 (0.04 L / h)^2
    h = np.mean(np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1))
    expected = 2 * (0.04 * size / h) ** 2
    assert abs(default_n_smooth(V, F) - expected) < 0.15 * expected  # h from one edge per face


def test_bending_is_not_detail():
    P, F = _sheet(200.0, 8000)
    th = P[:, 0] / 60.0  # rolled onto a cylinder of radius 60 (isometric)
    V = np.c_[60 * np.sin(th), P[:, 1], 60 * np.cos(th)]
    c = compute_descriptor(V, F)
    bump = 1.0  # the stamp height used above
    interior = np.all((P > 30) & (P < 170), axis=1)
    # smoothing a cylinder by r = 0.04 * 200 = 8 leaves an offset r^2 / (2 R) ~ 0.53, nearly
    # uniform: its spread (triangulation jitter) is a small fraction of a stamp height
    assert abs(c[interior].mean() - 8.0 ** 2 / (2 * 60)) < 0.1
    assert c[interior].std() < 0.03 * bump


def test_flat_sheet_has_zero_descriptor():
    P, F = _sheet(50.0, 2000)
    c = compute_descriptor(np.c_[P, np.zeros(len(P))], F)
    np.testing.assert_allclose(c, 0.0, atol=1e-12)


def test_unreferenced_vertex_is_zero():
    P, F = _sheet(50.0, 500)
    V = np.r_[np.c_[P, np.sin(P[:, 0])], [[1e3, 1e3, 1e3]]]
    assert compute_descriptor(V, F, n_smooth=5)[-1] == 0.0


def test_errors():
    P, F = _sheet(10.0, 100)
    V = np.c_[P, np.zeros(len(P))]
    with pytest.raises(InvalidParameterError, match="'n_smooth'"):
        compute_descriptor(V, F, n_smooth=0)
    with pytest.raises(InvalidParameterError, match="'n_smooth'"):
        compute_descriptor(V, F, n_smooth=2.5)
    with pytest.raises(InvalidMeshError, match="0 faces"):
        compute_descriptor(V, np.zeros((0, 3), int))


def test_spikes_are_removed_and_the_rest_kept(stamped):
    # 1 % of the vertices pushed off the surface by 3-6 stamp heights (scanner outliers)
    V, F, z = stamped
    clean = compute_descriptor(V, F)
    rng = np.random.default_rng(SEED)
    spikes = rng.random(len(V)) < 0.01
    Vs = V.copy()
    Vs[spikes, 2] += rng.uniform(3.0, 6.0, spikes.sum())
    c = compute_descriptor(Vs, F)
    raw = compute_descriptor(Vs, F, despike_k=0.0)
    assert raw[spikes].min() > 2.0  # without despiking a spike is its own height
    # despiked: spikes carry the one-ring median, i.e. the local stamp profile. The spikes
    # also lift the smoothed base by their mean (1 % x 4.5 heights spread over the smoothing
    # radius), a nearly uniform offset of ~0.1 height that NCC ignores: compare after
    # removing the median offset
    off = np.median(c - clean)
    assert abs(off) < 0.15
    err = np.abs(c - off - clean)
    # (on this coarse mesh a bump, std 1.5 mm, spans about one 1.8 mm edge: on a bump the
    # one-ring median can miss the centre value by up to about half the height)
    assert np.percentile(err[spikes], 95) < 0.6 and np.median(err[spikes]) < 0.1
    # elsewhere a tenth of a height for 95 % of the vertices (the rest: spike neighbours,
    # whose base the smoothing lifted locally)
    assert np.percentile(err[~spikes], 95) < 0.1
    # the stamps separate from the plain part as on the clean surface
    assert _auc(c[z > 0.3], c[z < 0.01]) > 0.98
    # a clean surface is left as it is: stamps are smooth over one edge
    np.testing.assert_array_equal(compute_descriptor(V, F, despike_k=0.0), clean)


def test_despike_errors():
    P, F = _sheet(10.0, 100)
    V = np.c_[P, np.zeros(len(P))]
    with pytest.raises(InvalidParameterError, match="'despike_k'"):
        compute_descriptor(V, F, despike_k=-1.0)


def test_detail_band_takes_the_curvature_out_of_a_flared_wall():
    # faint beads on a flared cone: the descriptor's own smooth part (the
    # wall's curvature, varying along the slant) is larger than the beads'
    # contrast; the detail band keeps the beads and drops most of it
    from regrid.descriptor import detail_band

    shape = synthetic.make_family("flared_wall_family", seed=1, n_vertices=20_000)
    c = compute_descriptor(shape.V, shape.F)
    d = detail_band(shape.V, shape.F, c)
    plain = ~shape.structured

    def contrast(x):
        return np.ptp(np.percentile(x[shape.structured], [5, 95])) / np.std(x[plain])

    assert contrast(d) > 1.5 * contrast(c)
    assert abs(np.mean(d)) < 0.1 * np.std(c)
    with pytest.raises(InvalidParameterError, match="descriptor"):
        detail_band(shape.V, shape.F, c[:-1])
