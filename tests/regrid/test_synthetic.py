"""Tests of regrid.synthetic: the generated shapes carry exact ground truth."""

import functools
import json

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from regrid import synthetic
from regrid.errors import InvalidParameterError

N_SMALL = 8_000  # vertices for the per-shape checks
N_MEDIUM = 20_000  # vertices where a statistic needs more samples


# --------------------------------------------------------------------------
# helpers (independent re-implementations; none calls the module's privates)


def unique_edges(F, *, return_counts=False):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    n = int(F.max()) + 1
    keys, counts = np.unique(E[:, 0] * n + E[:, 1], return_counts=True)
    edges = np.stack([keys // n, keys % n], axis=1)
    return (edges, counts) if return_counts else edges


def n_components(F, n):
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    A = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    return connected_components(A, directed=False)[0]


def flat_area(P, F):
    a = P[F[:, 1]] - P[F[:, 0]]
    b = P[F[:, 2]] - P[F[:, 0]]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def min_angles_deg(P, F):
    out = np.full(len(F), 180.0)
    for k in range(3):
        u = P[F[:, (k + 1) % 3]] - P[F[:, k]]
        v = P[F[:, (k + 2) % 3]] - P[F[:, k]]
        c = np.sum(u * v, 1) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
        out = np.minimum(out, np.degrees(np.arccos(np.clip(c, -1, 1))))
    return out


def vertex_areas(P, F):
    A = np.abs(flat_area(P, F)) / 3.0
    return np.bincount(F.ravel(), weights=np.repeat(A, 3), minlength=len(P))


def normal_displacement(shape, V=None):
    V = shape.V if V is None else V
    return np.einsum("ij,ij->i", V - shape.base, shape.normals)


def cos2(t):
    t = np.minimum(np.abs(t), 1.0)
    return 0.5 * (1 + np.cos(np.pi * t))


def polyline_length(flat_a, flat_b, *, size, bend, bend_params=None, pieces=32):
    """Length of the bent image of flat segments, each subdivided into `pieces`."""
    t = np.linspace(0.0, 1.0, pieces + 1)
    P = flat_a[:, None, :] + t[None, :, None] * (flat_b - flat_a)[:, None, :]
    X, _ = synthetic.bend_sheet(P.reshape(-1, 2), size=size, bend=bend, bend_params=bend_params)
    X = X.reshape(len(flat_a), pieces + 1, 3)
    return np.linalg.norm(np.diff(X, axis=1), axis=2).sum(axis=1)


# --------------------------------------------------------------------------
# bends


ISOMETRIC_BENDS = [b for b in synthetic.BENDS if b != "sphere_cap"]


@pytest.mark.parametrize("bend", ISOMETRIC_BENDS)
def test_bends_are_isometries(bend):
    s = synthetic.stamped_sheet(n_vertices=5_000, stamp="none", bend=bend)
    size = s.params["size"]
    # the base is the bend of the flat coordinates, exactly
    P, N = synthetic.bend_sheet(s.flat, size=size, bend=bend)
    np.testing.assert_array_equal(P, s.base)
    # mesh edges: their bent image (a curve, measured as a 64-piece polyline) has the flat
    # length. Polyline error (piece * kappa)^2 / 24 < 3e-7 for edges < 2 mm (pieces < 0.03 mm)
    # and curvature <= 0.07 / mm; the sine roll's tabulated profile adds ~1e-9 mm.
    E = unique_edges(s.F)
    l2 = np.linalg.norm(s.flat[E[:, 0]] - s.flat[E[:, 1]], axis=1)
    l3 = polyline_length(s.flat[E[:, 0]], s.flat[E[:, 1]], size=size, bend=bend, pieces=64)
    assert np.max(np.abs(l3 / l2 - 1)) < 1e-6
    # chords never exceed the flat (geodesic) length
    chord = np.linalg.norm(s.base[E[:, 0]] - s.base[E[:, 1]], axis=1)
    assert np.all(chord <= l2 * (1 + 1e-9))
    # long random segments across the sheet, 2000 pieces each
    rng = np.random.default_rng(20100726)
    a = rng.uniform([0, 0], size, size=(100, 2))
    b = rng.uniform([0, 0], size, size=(100, 2))
    L = polyline_length(a, b, size=size, bend=bend, pieces=2000)
    np.testing.assert_allclose(L, np.linalg.norm(b - a, axis=1), rtol=1e-6)
    # unit normals, perpendicular to the surface (finite-difference tangents)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, rtol=1e-12)
    # central differences, step 0.01 mm: error ~ step^2 kappa^2 / 6 < 1e-8
    for e in ([1e-2, 0.0], [0.0, 1e-2]):
        Pp, _ = synthetic.bend_sheet(s.flat + e, size=size, bend=bend)
        Pm, _ = synthetic.bend_sheet(s.flat - e, size=size, bend=bend)
        tangent = (Pp - Pm) / 2e-2
        assert np.max(np.abs(np.sum(tangent * N, axis=1))) < 1e-6


@pytest.mark.parametrize("bend", ["cylinder", "sine_roll", "cone", "tilted_cylinder"])
def test_bends_bend_visibly_but_at_most_about_120_degrees(bend):
    s = synthetic.stamped_sheet(n_vertices=3_000, stamp="none", bend=bend)
    angles = np.degrees(np.arccos(np.clip(s.normals @ s.normals.T, -1, 1)))
    assert 45.0 < angles.max() < 125.0


def test_sphere_cap_is_the_exponential_map():
    s = synthetic.stamped_sheet(n_vertices=5_000, stamp="none", bend="sphere_cap")
    size = np.array(s.params["size"])
    R = s.params["bend_params"]["radius"]
    # radial geodesic distances from the sheet centre are exact: R * angle to the pole
    U = s.base + np.array([0.0, 0.0, R])
    np.testing.assert_allclose(np.linalg.norm(U, axis=1), R, rtol=1e-12)
    angle = np.arctan2(np.linalg.norm(U[:, :2], axis=1), U[:, 2])
    rho = np.linalg.norm(s.flat - size / 2, axis=1)
    np.testing.assert_allclose(R * angle, rho, rtol=1e-9, atol=1e-9)
    # ... but it is not an isometry: tangential lengths shrink by sin(rho/R)/(rho/R)
    c = size / 2
    t = np.linspace(0, 2 * np.pi, 9)[:-1]
    a = c + 40.0 * np.stack([np.cos(t), np.sin(t)], 1)
    b = c + 40.0 * np.stack([np.cos(t + 0.2), np.sin(t + 0.2)], 1)
    L3 = polyline_length(a, b, size=tuple(size), bend="sphere_cap", pieces=500)
    L2 = np.linalg.norm(b - a, axis=1)
    expected = np.sin(40.0 / R) / (40.0 / R)  # circumferential scale at geodesic radius 40
    np.testing.assert_allclose(L3 / L2, expected, rtol=1e-3)
    assert np.all(L3 / L2 < 0.995)


# --------------------------------------------------------------------------
# triangulation


@pytest.mark.parametrize("n", [2_000, 10_000])
def test_flat_plate_is_an_irregular_clean_rectangle(n):
    V, F = synthetic.flat_plate(size=(100.0, 80.0), n_vertices=n, seed=3)
    assert V.dtype == np.float64 and F.dtype == np.int64
    assert abs(len(V) - n) <= 0.05 * n
    assert np.all(V[:, 2] == 0)
    P = V[:, :2]
    A = flat_area(P, F)
    assert np.all(A > 0)  # counter-clockwise, none degenerate
    np.testing.assert_allclose(A.sum(), 100.0 * 80.0, rtol=1e-12)  # straight edges: exact area
    assert min_angles_deg(P, F).min() > 10.0
    E = unique_edges(F)
    lengths = np.linalg.norm(P[E[:, 0]] - P[E[:, 1]], axis=1)
    assert lengths.std() / lengths.mean() > 0.1  # irregular (a regular grid has cv 0 or ~0.2 in 2 classes)
    assert len(np.unique(np.round(lengths, 6))) > 0.5 * len(lengths)
    valence = np.bincount(E.ravel(), minlength=len(V))
    assert np.mean(valence == 6) < 0.95
    assert len(V) - len(E) + len(F) == 1  # a disc
    assert n_components(F, len(V)) == 1


def test_rolled_plate_is_isometric_to_its_flat_coordinates():
    V, F, flat = synthetic.rolled_plate(size=(100.0, 80.0), radius=30.0, n_vertices=4_000, seed=1)
    assert abs(len(V) - 4_000) <= 200
    # points lie on the cylinder of radius 30 with axis (0, t, 30)
    np.testing.assert_allclose(np.hypot(V[:, 0], V[:, 2] - 30.0), 30.0, rtol=1e-12)
    # arc length around the axis = flat x offset from the centre; y unchanged
    arc = 30.0 * np.arctan2(V[:, 0], 30.0 - V[:, 2])
    np.testing.assert_allclose(arc, flat[:, 0] - 50.0, atol=1e-9)
    np.testing.assert_allclose(V[:, 1], flat[:, 1] - 40.0, atol=1e-12)
    with pytest.raises(InvalidParameterError, match="'radius'"):
        synthetic.rolled_plate(size=(100.0, 80.0), radius=10.0)  # 100 / 10 > 2 pi: would overlap


def test_plate_with_hole_has_a_clean_round_hole():
    V, F = synthetic.plate_with_hole(size=(100.0, 80.0), hole_center=(40.0, 30.0), hole_radius=12.0,
                                     n_vertices=6_000, seed=2)
    d = np.hypot(V[:, 0] - 40.0, V[:, 1] - 30.0)
    assert d.min() > 12.0 * (1 - 1e-12)
    h = np.sqrt(100 * 80 / 6_000)  # about the sample spacing
    rim = np.abs(d - 12.0) < 1e-9
    assert rim.sum() >= 2 * np.pi * 12.0 / h * 0.8  # the rim is sampled at about the spacing
    E = unique_edges(F)
    assert len(V) - len(E) + len(F) == 0  # an annulus
    area = flat_area(V[:, :2], F).sum()
    # polygon inscribed in the hole circle: area between pi r^2 and (1 - (pi/n)^2 ... ) of it
    assert 100 * 80 - np.pi * 144 <= area <= 100 * 80 - np.pi * 144 * (1 - 0.05)
    with pytest.raises(InvalidParameterError, match="'hole_center'"):
        synthetic.plate_with_hole(hole_center=(5.0, 5.0), hole_radius=12.0)


# --------------------------------------------------------------------------
# stamps and truth


def nearest_true_node_cell(flat, generators, nodes):
    """Brute force: is a true node among each point's nearest lattice points (closed cells)?"""
    o = nodes[0]
    ij = np.stack(np.meshgrid(np.arange(-30, 31), np.arange(-30, 31), indexing="ij"), -1).reshape(-1, 2)
    lattice = o + ij @ generators
    d_lattice, _ = cKDTree(lattice).query(flat)
    d_node, _ = cKDTree(nodes).query(flat)
    return d_node <= d_lattice + 1e-9


@pytest.mark.parametrize("stamp", ["bump", "dimple"])
def test_stamp_displacement_is_the_profile_along_the_normal(stamp):
    s = synthetic.stamped_sheet(n_vertices=N_MEDIUM, stamp=stamp, elevation=0.8, seed=4)
    r = s.stamp_radius
    assert r == pytest.approx(3.0)  # default 0.3 x the 10 mm generator
    d = normal_displacement(s)
    # only along the normal
    np.testing.assert_allclose(s.V - s.base, d[:, None] * s.normals, atol=1e-12)
    dist, _ = cKDTree(s.nodes_flat).query(s.flat)
    sign = 1.0 if stamp == "bump" else -1.0
    np.testing.assert_allclose(d, sign * 0.8 * cos2(dist / r), atol=1e-12)
    # vertices farther than the stamp radius from every node are not displaced
    assert np.all(d[dist >= r] == 0)
    # at each node the largest |displacement| of the vertices within one edge length is ~ elevation
    h = s.edge_length
    near = cKDTree(s.flat).query_ball_point(s.nodes_flat, h)
    peak = np.array([np.abs(d[idx]).max() for idx in near])
    assert np.all(peak <= 0.8 + 1e-12)
    assert np.all(peak >= 0.8 * cos2(h / r))


def mesh_interpolator(P, F, values, centre, radius):
    """Piecewise-linear interpolation of per-vertex values on the flat mesh near `centre`."""
    F = F[np.all(np.linalg.norm(P[F] - centre, axis=2) < radius, axis=1)]
    A, B, C = P[F[:, 0]], P[F[:, 1]], P[F[:, 2]]
    T = np.stack([B - A, C - A], axis=2)  # (m, 2, 2)
    Tinv = np.linalg.inv(T)

    def interp(Q):
        lam = np.einsum("mij,qmj->qmi", Tinv, Q[:, None, :] - A[None])  # (q, m, 2)
        inside = (lam >= -1e-12).all(axis=2) & (lam.sum(axis=2) <= 1 + 1e-12)
        out = np.full(len(Q), np.nan)
        q, m = np.nonzero(inside)
        l1, l2 = lam[q, m, 0], lam[q, m, 1]
        out[q] = (1 - l1 - l2) * values[F[m, 0]] + l1 * values[F[m, 1]] + l2 * values[F[m, 2]]
        return out

    return interp


def test_asymmetric_stamp_has_no_point_symmetry_and_peaks_at_the_node():
    s = synthetic.stamped_sheet(n_vertices=N_MEDIUM, stamp="asymmetric", bend="flat", seed=5)
    d = normal_displacement(s)
    r = s.stamp_radius
    c = s.nodes_flat[len(s.nodes_flat) // 2]
    interp = mesh_interpolator(s.flat, s.F, d, c, 2 * r)
    rng = np.random.default_rng(0)
    off = rng.uniform(-r, r, size=(400, 2))
    a, b = interp(c + off), interp(c - off)
    # linear interpolation error ~ h^2 / 8 |f''| < 0.05 elevation; the asymmetry is ~ 0.6
    assert np.nanmax(np.abs(a - b)) > 0.3 * s.elevation  # not point symmetric
    assert np.nanmax(np.abs(a - interp(c + off * [1, -1]))) > 0.3 * s.elevation  # nor mirror symmetric
    # the peak is at the node: the main cap (radius 0.7 r) is highest there
    h = s.edge_length
    dist, _ = cKDTree(s.nodes_flat).query(s.flat)
    peak = d[dist < h].max()
    assert s.elevation * cos2(h / (0.7 * r)) <= peak <= s.elevation
    assert d.max() <= s.elevation * (1 + 1e-12)
    assert np.all(d[dist >= r] == 0)


def test_square_stamp_is_a_raised_plateau():
    s = synthetic.stamped_sheet(n_vertices=N_SMALL, stamp="square", bend="cylinder", seed=6)
    d = normal_displacement(s)
    dist, _ = cKDTree(s.nodes_flat).query(s.flat)
    r = s.stamp_radius
    np.testing.assert_allclose(d[dist < 0.3 * r], s.elevation, atol=1e-12)  # flat top
    assert np.all(d[dist >= r] == 0)
    assert np.all((d >= 0) & (d <= s.elevation + 1e-12))


def test_element_heights_are_the_stored_multipliers():
    s = synthetic.stamped_sheet(n_vertices=N_SMALL, element_heights=(0.7, 1.3), bend="flat", seed=7)
    assert np.all((s.node_heights >= 0.7) & (s.node_heights <= 1.3))
    assert s.node_heights.std() > 0.1  # actually varied (uniform [0.7, 1.3]: std 0.17)
    d = normal_displacement(s)
    dist, k = cKDTree(s.nodes_flat).query(s.flat)
    np.testing.assert_allclose(d, s.elevation * s.node_heights[k] * cos2(dist / s.stamp_radius), atol=1e-12)
    assert s.truth()["node_heights"] == s.node_heights.tolist()


def test_nodes_fit_inside_and_cover_the_lattice():
    s = synthetic.make("square", n_vertices=N_SMALL)
    W, H = s.params["size"]
    r = s.stamp_radius
    # origin None = sheet centre; every lattice node with its disc inside is present
    ij = np.stack(np.meshgrid(np.arange(-20, 21), np.arange(-20, 21), indexing="ij"), -1).reshape(-1, 2)
    L = np.array([W / 2, H / 2]) + ij @ np.array([[10.0, 0.0], [0.0, 10.0]])
    fits = (L[:, 0] >= r) & (L[:, 0] <= W - r) & (L[:, 1] >= r) & (L[:, 1] <= H - r)
    assert len(s.nodes_flat) == fits.sum() == 11 * 9
    d, _ = cKDTree(L[fits]).query(s.nodes_flat)
    assert np.all(d < 1e-9)
    P, _ = synthetic.bend_sheet(s.nodes_flat, size=(W, H), bend="sine_roll")
    np.testing.assert_allclose(s.nodes_xyz, P, atol=1e-12)


@pytest.mark.parametrize("name", ["square", "oblique", "partial", "wall"])
def test_structured_is_the_voronoi_cells_of_true_nodes(name):
    s = synthetic.make(name, n_vertices=N_SMALL)
    expected = nearest_true_node_cell(s.flat, s.generators, s.nodes_flat)
    np.testing.assert_array_equal(s.structured, expected)
    if name == "partial":
        # nodes at x = 5 ... 55 mm: cells cover x in [0, 60] of the 110 mm sheet; vertex-area
        # weighted fraction, tolerance ~ one sample spacing along the 90 mm cell border
        frac = vertex_areas(s.flat, s.F)[s.structured].sum() / vertex_areas(s.flat, s.F).sum()
        assert frac == pytest.approx(60.0 / 110.0, abs=2 * s.edge_length / 110.0)
        assert np.all(s.nodes_flat[:, 0] <= 0.55 * 110.0)
        assert np.all(normal_displacement(s)[s.flat[:, 0] > 0.55 * 110.0 + s.stamp_radius] == 0)


def test_oblique_truth_is_the_reduced_rotated_lattice():
    s = synthetic.make("oblique", n_vertices=N_SMALL)
    t = np.radians(15.0)
    R = np.array([[np.cos(t), np.sin(t)], [-np.sin(t), np.cos(t)]])
    G = np.array([[11.0, 0.0], [4.0, 9.5]]) @ R
    assert synthetic.lattice_error(s.generators, G) < 1e-12
    g = s.generators
    assert np.linalg.norm(g[0]) <= np.linalg.norm(g[1]) + 1e-12
    assert abs(g[0] @ g[1]) <= 0.5 * g[0] @ g[0] + 1e-12  # Lagrange-Gauss reduced
    assert abs(abs(np.linalg.det(g)) - abs(np.linalg.det(G))) < 1e-9


def test_reduce_generators_spans_the_same_lattice():
    rng = np.random.default_rng(11)
    for _ in range(50):
        B = rng.normal(size=(2, 2)) * 10
        U = np.array([[1, rng.integers(-5, 6)], [0, 1]]) @ np.array([[1, 0], [rng.integers(-5, 6), 1]])
        g = synthetic.reduce_generators(U @ B)
        M = g @ np.linalg.inv(B)  # integer unimodular when the lattice is the same
        np.testing.assert_allclose(M, np.round(M), atol=1e-6)
        assert abs(abs(np.linalg.det(np.round(M))) - 1) < 1e-9
        assert abs(g[0] @ g[1]) <= 0.5 * g[0] @ g[0] * (1 + 1e-9)
        assert g[0] @ g[0] <= g[1] @ g[1] * (1 + 1e-9)
    assert synthetic.lattice_error([[20.0, 0.0], [0.0, 10.0]], [[10.0, 0.0], [0.0, 10.0]]) > 0.5
    with pytest.raises(InvalidParameterError, match="'generators'"):
        synthetic.reduce_generators([[1.0, 2.0], [2.0, 4.0]])


# --------------------------------------------------------------------------
# named shapes


@pytest.mark.parametrize("name", synthetic.NAMES)
def test_named_shape(name):
    s = synthetic.make(name, n_vertices=N_SMALL, seed=1)
    assert s.name == name
    n = len(s.V)
    assert abs(n - N_SMALL) <= 0.05 * N_SMALL
    assert s.V.shape == (n, 3) and s.base.shape == (n, 3) and s.flat.shape == (n, 2)
    assert s.F.dtype == np.int64 and s.F.min() >= 0 and s.F.max() == n - 1
    assert np.all(np.bincount(s.F.ravel(), minlength=n) > 0)
    assert n_components(s.F, n) == 1
    assert np.all(flat_area(s.flat, s.F) > 0)
    assert min_angles_deg(s.flat, s.F).min() > 10.0  # no slivers, also along cut rims
    # manifold with boundary: edges in 1 or 2 faces, no bow-tie vertex (4+ boundary edges)
    edges, uses = unique_edges(s.F, return_counts=True)
    assert uses.max() <= 2
    per_vertex = np.bincount(edges[uses == 1].ravel(), minlength=n)
    assert set(np.unique(per_vertex)) <= {0, 2}
    assert s.nodes_flat.shape[0] == s.nodes_xyz.shape[0] == s.node_heights.shape[0]
    assert s.elevation > 0
    E = unique_edges(s.F)
    assert s.edge_length == pytest.approx(np.linalg.norm(s.base[E[:, 0]] - s.base[E[:, 1]], axis=1).mean())
    truth = json.loads(json.dumps(s.truth()))
    assert truth["name"] == name and len(truth["nodes_flat"]) == len(s.nodes_flat)
    # deterministic, reproducible from params, and seed-dependent
    again = synthetic.stamped_sheet(**s.params)  # params regenerate it, bit for bit
    np.testing.assert_array_equal(again.V, s.V)
    np.testing.assert_array_equal(again.F, s.F)
    np.testing.assert_array_equal(again.structured, s.structured)
    other = synthetic.make(name, n_vertices=N_SMALL, seed=2)
    assert other.V.shape != s.V.shape or not np.array_equal(other.V, s.V)
    if s.generators is not None:
        assert len(s.nodes_flat) > 0
        np.testing.assert_array_equal(s.generators, synthetic.reduce_generators(s.generators))


def test_random_bumps_have_no_lattice():
    s = synthetic.make("random_bumps", n_vertices=N_SMALL)
    assert s.generators is None and s.truth()["generators"] is None
    assert not s.structured.any() and len(s.nodes_flat) == 0
    P = s.elements_flat
    assert len(P) > 40  # about one per 10 x 10 mm on 110 x 90 mm
    dd, _ = cKDTree(P).query(P, k=2)
    assert dd[:, 1].min() >= 8.0 - 1e-9  # Poisson disc: >= 0.8 x spacing
    # not a lattice: nearest-neighbour distances vary
    assert dd[:, 1].std() > 0.5
    assert normal_displacement(s).max() == pytest.approx(1.0, abs=0.1)


def test_plain_has_no_elements():
    s = synthetic.make("plain", n_vertices=N_SMALL)
    np.testing.assert_array_equal(s.V, s.base)
    assert s.generators is None and len(s.nodes_flat) == 0 and not s.structured.any()


def test_missing_removes_about_35_percent_touching_the_boundary():
    s = synthetic.make("missing", n_vertices=N_SMALL)
    W, H = s.params["size"]
    removed = 1 - flat_area(s.flat, s.F).sum() / (W * H)
    assert removed == pytest.approx(0.35, abs=0.05)
    # part of the outer boundary is gone: perimeter points far from every vertex
    t = np.linspace(0, 1, 400)
    perim = np.concatenate([np.stack([t * W, 0 * t], 1), np.stack([t * W, H + 0 * t], 1),
                            np.stack([0 * t, t * H], 1), np.stack([W + 0 * t, t * H], 1)])
    d, _ = cKDTree(s.flat).query(perim)
    assert np.mean(d > 5.0) > 0.05
    # ... and there are interior holes: more than one boundary loop (Euler: b = 2 - chi)
    E = unique_edges(s.F)
    assert 2 - (len(s.V) - len(E) + len(s.F)) >= 3
    # nodes whose element is gone are dropped; the remaining ones keep most of theirs
    full = synthetic.make("square", n_vertices=N_SMALL)
    assert 0.4 * len(full.nodes_flat) < len(s.nodes_flat) < 0.8 * len(full.nodes_flat)
    tree = cKDTree(s.flat)
    for c in s.nodes_flat:
        assert len(tree.query_ball_point(c, s.stamp_radius)) > 0
    # the stamps of dropped nodes that survive in part are not 'structured'
    assert not np.any(s.structured & ~nearest_true_node_cell(s.flat, s.generators, s.nodes_flat))


def test_gaussian_noise_has_the_requested_std():
    s = synthetic.make("gaussian_noise", n_vertices=N_SMALL)
    clean = synthetic.make("gaussian_noise", n_vertices=N_SMALL, noise=0.0)
    np.testing.assert_array_equal(s.F, clean.F)  # same triangulation: independent random streams
    dn = np.einsum("ij,ij->i", s.V - clean.V, s.normals)
    np.testing.assert_allclose(s.V - clean.V, dn[:, None] * s.normals, atol=1e-12)
    # std of the sample std ~ 0.7 / sqrt(2 n) = 0.0055 for n = 8000: the tolerance is ~4 sigma
    assert dn.std() == pytest.approx(0.7 * s.elevation, rel=0.03)
    assert abs(dn.mean()) < 0.02


def test_shot_noise_spikes_one_percent():
    s = synthetic.make("shot_noise", n_vertices=N_SMALL)
    clean = synthetic.make("shot_noise", n_vertices=N_SMALL, shot_noise=0.0)
    dn = np.einsum("ij,ij->i", s.V - clean.V, s.normals)
    spiked = dn != 0
    assert spiked.sum() == round(0.01 * len(s.V))
    assert np.all((np.abs(dn[spiked]) >= 3 * s.elevation) & (np.abs(dn[spiked]) <= 6 * s.elevation))
    assert 0.3 < np.mean(dn[spiked] > 0) < 0.7  # random sign (80 spikes: 0.5 +- 3.6 sigma)


def test_wall_has_exact_rectangular_windows():
    s = synthetic.make("wall", n_vertices=N_SMALL)
    W, H = s.params["size"]
    assert len(s.nodes_flat) == 27  # 9 x 3 windows on the (16, 0), (0, 24) lattice
    r = s.stamp_radius
    w, h = 1.2 * r, 1.6 * r
    # corners are sampled, so the window polygons are exact rectangles
    np.testing.assert_allclose(flat_area(s.flat, s.F).sum(), W * H - 27 * w * h, rtol=1e-9)
    E = unique_edges(s.F)
    assert 2 - (len(s.V) - len(E) + len(s.F)) == 1 + 27  # boundary loops: outline + windows
    # no vertex inside a window; nodes_xyz are the window centres on the wall (cylinder, 120 degrees)
    d = np.abs(s.flat[:, None, :] - s.nodes_flat[None, :, :])
    inside = (d[..., 0] < w / 2 - 1e-9) & (d[..., 1] < h / 2 - 1e-9)
    assert not inside.any()
    R = s.params["bend_params"]["radius"]
    assert W / R == pytest.approx(2 * np.pi / 3)
    np.testing.assert_allclose(np.hypot(s.nodes_xyz[:, 0], s.nodes_xyz[:, 2] - R), R, rtol=1e-12)


def test_perforated_is_the_fine_pitch_case():
    s = synthetic.make("perforated", n_vertices=N_MEDIUM)
    np.testing.assert_allclose(s.generators, [[6.25, 0.0], [0.0, 6.25]])
    assert s.stamp_radius == pytest.approx(1.875)
    assert len(s.nodes_flat) == 25 * 19
    dist, k = cKDTree(s.nodes_flat).query(s.flat)
    assert dist.min() >= 1.875 * (1 - 1e-12)
    # every hole has a sampled round rim (>= 8 vertices exactly at the radius)
    rim = np.abs(dist - 1.875) < 1e-9
    assert np.bincount(k[rim], minlength=len(s.nodes_flat)).min() >= 8


# --------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize(
    "kwargs, param",
    [
        ({"stamp": "star"}, "stamp"),
        ({"bend": "twist"}, "bend"),
        ({"n_vertices": 10}, "n_vertices"),
        ({"n_vertices": 5000.0}, "n_vertices"),
        ({"elevation": 0.0}, "elevation"),
        ({"missing_fraction": 0.9}, "missing_fraction"),
        ({"noise": -1.0}, "noise"),
        ({"shot_noise": 0.7}, "shot_noise"),
        ({"generators": ((10, 0), (20, 0))}, "generators"),
        ({"size": (110.0, -1.0)}, "size"),
        ({"element_heights": (1.3, 0.7)}, "element_heights"),
        ({"pattern_region": (0, 0, 10)}, "pattern_region"),
        ({"bend": "cylinder", "bend_params": {"radius": -3.0}}, "bend_params"),
        ({"bend": "cone", "bend_params": {"wrap": 10.0}}, "bend_params"),
        ({"bend_params": {"nope": 1.0}}, "bend_params"),
        ({"stamp_radius": 60.0}, "stamp_radius"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_parameters_name_the_parameter(kwargs, param):
    with pytest.raises(InvalidParameterError, match=f"'{param}' parameter of stamped_sheet"):
        synthetic.stamped_sheet(**kwargs)


def test_make_rejects_unknown_names():
    with pytest.raises(InvalidParameterError, match="'name' parameter of make"):
        synthetic.make("colosseum")


# --------------------------------------------------------------------------
# per-lattice truth of the named shapes


@pytest.mark.parametrize("name", synthetic.NAMES)
def test_named_shapes_have_one_lattice_equal_to_the_top_level(name):
    s = synthetic.make(name, n_vertices=3_000)
    if s.generators is None:
        assert s.lattices == () and s.truth()["lattices"] == []
        return
    (lat,) = s.lattices
    assert isinstance(lat, synthetic.LatticeTruth)
    np.testing.assert_array_equal(lat.generators, s.generators)
    np.testing.assert_array_equal(lat.nodes_flat, s.nodes_flat)
    np.testing.assert_array_equal(lat.nodes_xyz, s.nodes_xyz)
    np.testing.assert_array_equal(lat.structured, s.structured)
    assert lat.stamp == s.params["stamp"] and lat.stamp_radius == s.stamp_radius
    assert lat.sign == (-1 if lat.stamp in ("dimple", "hole", "window") else 1)
    W, H = s.params["size"]
    np.testing.assert_allclose(lat.origin, [W / 2, H / 2])  # origin None: the sheet centre
    t = json.loads(json.dumps(s.truth()))["lattices"][0]
    assert t["generators"] == s.generators.tolist() and t["nodes_flat"] == s.nodes_flat.tolist()
    assert t["stamp"] == lat.stamp and t["sign"] == lat.sign and t["n_structured"] == int(s.structured.sum())


def test_stamp_none_and_empty_regions_keep_the_lattice_convention():
    s = synthetic.stamped_sheet(n_vertices=2_000, stamp="none", bend="flat")
    assert s.lattices == () and s.generators is not None  # the requested generators, no elements
    s = synthetic.stamped_sheet(n_vertices=2_000, bend="flat", pattern_region=(0.0, 0.0, 1.0, 1.0))
    (lat,) = s.lattices
    assert len(lat.nodes_flat) == 0 and not lat.structured.any()


# --------------------------------------------------------------------------
# parameterised families (every parameter drawn from the seed)

FAMILY_SEEDS = range(5)
N_FAMILY = 6_000


@functools.lru_cache(maxsize=None)
def family(name, seed):
    return synthetic.make_family(name, seed=seed, n_vertices=N_FAMILY)


def boundary_loop_count(F, n):
    edges, uses = unique_edges(F, return_counts=True)
    b = edges[uses == 1]
    A = coo_matrix((np.ones(len(b)), (b[:, 0], b[:, 1])), shape=(n, n))
    _, lab = connected_components(A, directed=False)
    return len(np.unique(lab[np.unique(b)]))


def star_radius(theta, r0, terms):
    return r0 * (1 + sum(a * np.cos(k * theta + ph) for k, a, ph in terms))


def star_outline(hole, m=1024):
    t = np.arange(m) * 2 * np.pi / m
    r = star_radius(t, hole["r0"], hole["terms"])
    return np.asarray(hole["centre"]) + r[:, None] * np.stack([np.cos(t), np.sin(t)], 1)


def grid_points(W, H, cell=0.25):
    x = np.arange(cell / 2, W, cell)
    y = np.arange(cell / 2, H, cell)
    return np.stack(np.meshgrid(x, y, indexing="ij"), -1).reshape(-1, 2)


def lattice_angle_deg(G):
    c = G[0] @ G[1] / np.linalg.norm(G[0]) / np.linalg.norm(G[1])
    return np.degrees(np.arccos(abs(c)))


def test_families_are_the_public_names():
    assert synthetic.FAMILIES == ("partial_family", "holes_family", "multi_family")
    for bad in ("partial", "holes", "", None):
        with pytest.raises(InvalidParameterError, match="'name' parameter of make_family"):
            synthetic.make_family(bad, seed=0)
    with pytest.raises(InvalidParameterError, match="'seed' parameter of make_family"):
        synthetic.make_family("holes_family", seed=-1)
    with pytest.raises(InvalidParameterError, match="'seed' parameter of make_family"):
        synthetic.make_family("holes_family", seed=1.0)
    with pytest.raises(InvalidParameterError, match="'n_vertices' parameter of make_family"):
        synthetic.make_family("holes_family", seed=0, n_vertices=10)
    with pytest.raises(InvalidParameterError, match="'name' parameter of make"):
        synthetic.make("holes_family")  # families only through make_family


@pytest.mark.parametrize("name", synthetic.FAMILIES)
@pytest.mark.parametrize("seed", FAMILY_SEEDS)
def test_family_mesh_and_truth(name, seed):
    s = family(name, seed)
    p = s.params
    assert s.name == name and p["family"] == name and p["seed"] == seed and p["n_vertices"] == N_FAMILY
    W, H = p["size"]
    assert 100 <= W <= 160 and 80 <= H <= 120
    assert p["bend"] in ("flat", "cylinder", "sine_roll", "cone")
    assert 0.7 <= s.elevation <= 1.3
    # a valid mesh: one component, CCW, no slivers, manifold, no bow-ties
    n = len(s.V)
    assert abs(n - N_FAMILY) <= 0.05 * N_FAMILY
    assert n_components(s.F, n) == 1
    assert np.all(np.bincount(s.F.ravel(), minlength=n) > 0)
    assert np.all(flat_area(s.flat, s.F) > 0)
    assert min_angles_deg(s.flat, s.F).min() > 10.0
    edges, uses = unique_edges(s.F, return_counts=True)
    assert uses.max() <= 2
    assert set(np.unique(np.bincount(edges[uses == 1].ravel(), minlength=n))) <= {0, 2}
    # the bend is an isometry of the flat coordinates
    P, _ = synthetic.bend_sheet(s.flat, size=(W, H), bend=p["bend"], bend_params=p["bend_params"])
    np.testing.assert_array_equal(P, s.base)
    # truth per lattice; top level = lattice 0, structured = union
    assert 1 <= len(s.lattices) <= 3
    np.testing.assert_array_equal(s.generators, s.lattices[0].generators)
    np.testing.assert_array_equal(s.nodes_flat, s.lattices[0].nodes_flat)
    np.testing.assert_array_equal(s.structured, np.logical_or.reduce([lat.structured for lat in s.lattices]))
    for lat, rec in zip(s.lattices, p["lattices"], strict=True):
        G = lat.generators
        np.testing.assert_array_equal(G, synthetic.reduce_generators(G))
        assert 8.0 - 1e-9 <= np.linalg.norm(G[0]) <= 14.0 + 1e-9
        assert 60.0 - 1e-6 <= lattice_angle_deg(G) <= 90.0 + 1e-6
        assert np.linalg.norm(G[1]) <= 1.25 * np.linalg.norm(G[0]) * (1 + 1e-9)
        assert synthetic.lattice_error(G, rec["drawn_generators"]) < 1e-9
        assert 0.25 * np.linalg.norm(G[0]) - 1e-9 <= lat.stamp_radius <= 0.35 * np.linalg.norm(G[0]) + 1e-9
        assert lat.sign in (-1, 1) and lat.stamp in ("bump", "dimple", "square", "asymmetric")
        assert lat.sign == -1 if lat.stamp == "dimple" else True
        assert len(lat.nodes_flat) >= 9
        np.testing.assert_array_equal(lat.structured, nearest_true_node_cell(s.flat, G, lat.nodes_flat))
        Pn, _ = synthetic.bend_sheet(lat.nodes_flat, size=(W, H), bend=p["bend"], bend_params=p["bend_params"])
        np.testing.assert_allclose(lat.nodes_xyz, Pn, atol=1e-12)
        # the origin is a lattice point: the nodes are origin + integer combinations
        ij = (lat.nodes_flat - lat.origin) @ np.linalg.inv(G)
        np.testing.assert_allclose(ij, np.round(ij), atol=1e-9)
        r = lat.stamp_radius
        assert np.all((lat.nodes_flat >= r - 1e-9) & (lat.nodes_flat <= np.array([W, H]) - r + 1e-9))
    truth = json.loads(json.dumps(s.truth()))
    assert len(truth["lattices"]) == len(s.lattices) and truth["params"]["family"] == name
    # displacement only along the normal, and only within the support of an element
    d = normal_displacement(s)
    np.testing.assert_allclose(s.V - s.base, d[:, None] * s.normals, atol=1e-12)
    radius = max([lat.stamp_radius for lat in s.lattices] + [q["stamp_radius"] for q in p.get("distractors", [])])
    centres = s.elements_flat
    if name == "holes_family":  # the elements mostly in holes, dropped from the truth, are stamped too
        lat = s.lattices[0]
        ij = np.stack(np.meshgrid(np.arange(-30, 31), np.arange(-30, 31), indexing="ij"), -1).reshape(-1, 2)
        L = lat.origin + ij @ lat.generators
        centres = L[np.all((L >= lat.stamp_radius) & (L <= np.array([W, H]) - lat.stamp_radius), axis=1)]
    dist, _ = cKDTree(centres).query(s.flat)
    assert np.all(d[dist >= radius] == 0)
    assert np.abs(d).max() <= s.elevation * 1.6 + 1e-12  # asymmetric cap + side cap: 1.6 at most


@pytest.mark.parametrize("seed", FAMILY_SEEDS)
def test_bond_family_is_periodic_across_courses_and_random_along_them(seed):
    s = family("bond_family", seed)
    bond = s.params["bond"]
    assert synthetic.NEGATIVE_FAMILIES == ("bond_family",)
    assert s.lattices == () or len(s.lattices) == 0
    assert s.generators is None and not s.structured.any() and len(s.nodes_flat) == 0
    h, r = bond["spacing"], bond["stamp_radius"]
    assert 8.0 <= h <= 14.0 and 0.25 * h - 1e-9 <= r <= 0.35 * h + 1e-9
    a = np.radians(bond["orientation_deg"])
    along, across = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    E = s.elements_flat
    assert len(E) == bond["n_elements"] >= 20
    W, H = s.params["size"]
    assert np.all((E >= r - 1e-9) & (E <= np.array([W, H]) - r + 1e-9))
    # courses: a constant spacing apart
    y = E @ across / h
    course = np.round(y - y.min())
    np.testing.assert_allclose(y - y.min(), course, atol=1e-9)
    # along a course: gaps of 1.1-2.3 spacings (a cut course at the outline may skip one)
    gaps = []
    for k in np.unique(course):
        x = np.sort(E[course == k] @ along)
        gaps.extend(np.diff(x) / h)
    gaps = np.array(gaps)
    assert gaps.min() >= 1.1 - 1e-9 and np.median(gaps) <= 2.3
    # random along the courses: positions on neighbouring courses do not line up
    # (the fractional positions in units of the median gap are spread out)
    frac = np.mod(E @ along / np.median(gaps) / h, 1.0)
    hist = np.histogram(frac, bins=4, range=(0, 1))[0]
    assert hist.min() >= 0.1 * len(E)


@pytest.mark.parametrize("name", synthetic.FAMILIES)
def test_family_is_deterministic_and_seed_dependent(name):
    s = family(name, 0)
    again = synthetic.make_family(name, seed=0, n_vertices=N_FAMILY)
    for field in ("V", "F", "flat", "structured", "nodes_flat", "elements_flat"):
        np.testing.assert_array_equal(getattr(again, field), getattr(s, field))
    assert json.dumps(again.truth()) == json.dumps(s.truth())
    other = family(name, 1)
    assert other.V.shape != s.V.shape or not np.array_equal(other.V, s.V)
    assert other.params["size"] != s.params["size"]
    # the layout does not depend on the resolution
    coarse = synthetic.make_family(name, seed=0, n_vertices=2_000)
    np.testing.assert_array_equal(coarse.lattices[0].generators, s.lattices[0].generators)
    layout, coarse_layout = s.truth()["params"], coarse.truth()["params"]
    for q in (layout, coarse_layout):
        q.pop("n_vertices")
    assert json.dumps(coarse_layout, sort_keys=True) == json.dumps(layout, sort_keys=True)


def partial_field(region, P):
    L = region["scale"]
    if region["kind"] == "band":
        phi = (P - region["centre"]) @ np.asarray(region["normal"]) / L
    else:
        phi = np.linalg.norm(P - region["centre"], axis=1) / L
    for kx, ky, a, ph in region["waves"]:
        phi = phi + a * np.cos(2 * np.pi * (P[:, 0] * kx + P[:, 1] * ky) + ph)
    return phi


@pytest.mark.parametrize("seed", FAMILY_SEEDS)
def test_partial_family_region_and_distractors(seed):
    s = family("partial_family", seed)
    p, region = s.params, s.params["region"]
    W, H = p["size"]
    (lat,) = s.lattices
    assert lat.stamp in ("bump", "dimple")
    # the region covers the drawn fraction (40-80 %) of the sheet, on an independent raster
    assert 0.4 <= region["fraction_target"] <= 0.8 and 0.4 <= region["fraction"] <= 0.8
    frac = np.mean(partial_field(region, grid_points(W, H)) < region["threshold"])
    assert frac == pytest.approx(region["fraction_target"], abs=0.01)
    # its border is one wavy curve: the waves' slopes stay below the base slope
    slope = sum(2 * np.pi * a * np.hypot(kx, ky) for kx, ky, a, _ in region["waves"]) * region["scale"]
    assert slope < 1.0
    # every lattice point whose support fits and whose centre is in the region is a node
    G, r = lat.generators, lat.stamp_radius
    ij = np.stack(np.meshgrid(np.arange(-30, 31), np.arange(-30, 31), indexing="ij"), -1).reshape(-1, 2)
    L = lat.origin + ij @ G
    fits = np.all((L >= r) & (L <= np.array([W, H]) - r), axis=1)
    inside = fits & (partial_field(region, L) < region["threshold"])
    assert len(lat.nodes_flat) == inside.sum()
    assert cKDTree(L[inside]).query(lat.nodes_flat)[0].max() < 1e-9
    # the structured part follows the region, up to about half a cell along its border
    area = vertex_areas(s.flat, s.F)
    assert area[s.structured].sum() / area.sum() == pytest.approx(region["fraction_target"], abs=0.12)
    # distractors: 0-8, stamped, never nodes, a spacing away from every node and each other
    D = p["distractors"]
    assert 0 <= len(D) == p["n_distractors"] <= p["n_distractors_drawn"] <= 8
    spacing = np.linalg.norm(G[0])
    np.testing.assert_array_equal(s.elements_flat[: len(lat.nodes_flat)], lat.nodes_flat)
    if not D:
        assert len(s.elements_flat) == len(lat.nodes_flat)
        return
    C = np.array([q["centre"] for q in D])
    np.testing.assert_array_equal(s.elements_flat[len(lat.nodes_flat):], C)
    assert cKDTree(lat.nodes_flat).query(C)[0].min() >= spacing
    if len(C) > 1:
        assert cKDTree(C).query(C, k=2)[0][:, 1].min() >= spacing
    assert np.all(partial_field(region, C) >= region["threshold"])  # in the plain part
    d = normal_displacement(s)
    for q in D:
        assert q["stamp"] in ("bump", "dimple", "square", "asymmetric")
        assert 0.8 * r - 1e-9 <= q["stamp_radius"] <= 1.2 * r + 1e-9
        near = np.linalg.norm(s.flat - q["centre"], axis=1) < q["stamp_radius"]
        assert not s.structured[near].any()  # a distractor never touches a true node's cell
        assert np.abs(d[near]).max() > 0.3 * s.elevation  # ... but it is stamped


@pytest.mark.parametrize("seed", FAMILY_SEEDS)
def test_holes_family_star_holes_touch_the_outline(seed):
    s = family("holes_family", seed)
    p = s.params
    W, H = p["size"]
    holes = p["holes"]
    # 30-45 % of the area removed, met within 1 % by the mesh itself
    assert 0.30 <= p["removed_fraction_target"] <= 0.45 and 0.30 <= p["removed_fraction"] <= 0.45
    assert p["removed_fraction"] == pytest.approx(p["removed_fraction_target"], abs=0.004)
    removed = 1 - flat_area(s.flat, s.F).sum() / (W * H)
    assert removed == pytest.approx(p["removed_fraction_target"], abs=0.01)
    # 6-12 star holes; at least 3 of them cross the sheet outline (recomputed from the profiles)
    assert 6 <= len(holes) == p["n_holes"] <= 12
    outlines = [star_outline(h) for h in holes]
    crossing = [bool(np.any((O < 0) | (O > [W, H]))) for O in outlines]
    assert crossing == [h["touches_outline"] for h in holes]
    assert sum(crossing) == p["n_touching"] >= 3
    # holes touching the outline merge with it: one outer loop plus one per interior hole
    assert boundary_loop_count(s.F, len(s.V)) == 1 + len(holes) - sum(crossing)
    # no vertex inside a hole; every hole rim is sampled on the true outline
    rim_count = []
    for h in holes:
        q = s.flat - h["centre"]
        rho = np.hypot(q[:, 0], q[:, 1])
        r = star_radius(np.arctan2(q[:, 1], q[:, 0]), h["r0"], h["terms"])
        assert np.all(rho >= r - 0.01)  # polygon of 1024 sides: chord error < 0.01 mm
        rim_count.append(np.sum(np.abs(rho - r) < 0.01))
    assert min(rim_count) >= 8
    # holes are pairwise apart, and interior ones clear of the outline, by the drawn gap
    gap = p["gap"]
    for i in range(len(holes)):
        if not crossing[i]:
            O = outlines[i]
            assert np.min(np.minimum.reduce([O[:, 0], W - O[:, 0], O[:, 1], H - O[:, 1]])) >= gap - 0.05
        for j in range(i):
            assert cKDTree(outlines[j]).query(outlines[i])[0].min() >= gap - 0.05
    # the lattice covers the whole sheet; nodes whose disc is mostly in holes are dropped
    (lat,) = s.lattices
    r = lat.stamp_radius
    inside_any = np.zeros(len(lat.nodes_flat))
    k = np.arange(61) + 0.5
    disc = np.sqrt(k / 61)[:, None] * np.stack([np.cos(k * 2.39996), np.sin(k * 2.39996)], 1) * r
    for h in holes:
        S = lat.nodes_flat[:, None, :] + disc[None] - h["centre"]
        rr = star_radius(np.arctan2(S[..., 1], S[..., 0]), h["r0"], h["terms"])
        inside_any += np.mean(np.hypot(S[..., 0], S[..., 1]) < rr, axis=1)
    assert np.all(inside_any <= 0.5 + 0.05)


def test_holes_family_draws_35_to_45_percent_missing_with_bites_into_the_outline():
    # the "missing" case: most draws remove 35-45 % with holes merged into the outline (seed-dependent:
    # of seeds 0-4, all but 3)
    draws = [family("holes_family", seed).params for seed in FAMILY_SEEDS]
    missing = [p for p in draws if 0.35 <= p["removed_fraction"] <= 0.45 and p["n_touching"] >= 3]
    assert len(missing) >= 3
    for p in missing:
        s = family("holes_family", p["seed"])
        W, H = p["size"]
        assert 1 - flat_area(s.flat, s.F).sum() / (W * H) >= 0.34  # the mesh itself is missing that much
        assert boundary_loop_count(s.F, len(s.V)) < 1 + p["n_holes"]  # some holes merged with the outline


def multi_margins(regions, P):
    if regions["layout"] == "bands":
        u = P @ np.asarray(regions["normal"])
        return np.stack([np.minimum(u - lo, hi - u) for lo, hi in regions["intervals"]], 1)
    Q, w = np.asarray(regions["sites"]), np.asarray(regions["weights"])
    score = -((P[:, None, :] - Q[None]) ** 2).sum(-1) + w
    out = []
    for i in range(len(Q) - 1):
        m = np.min([(score[:, i] - score[:, j]) / (2 * np.linalg.norm(Q[i] - Q[j])) for j in range(len(Q)) if j != i],
                   axis=0)
        out.append(m - regions["gap"] / 2)
    return np.stack(out, 1)


@pytest.mark.parametrize("seed", FAMILY_SEEDS)
def test_multi_family_lattices_on_separate_regions(seed):
    s = family("multi_family", seed)
    p, regions = s.params, s.params["regions"]
    W, H = p["size"]
    assert 2 <= len(s.lattices) == p["n_lattices"] <= 3
    # each region covers 25-50 % of the sheet (independent raster)
    margins = multi_margins(regions, grid_points(W, H))
    frac = np.mean(margins >= 0, axis=0)
    assert np.all((frac >= 0.25 - 0.002) & (frac <= 0.5 + 0.002))
    np.testing.assert_allclose(frac, regions["fractions"], atol=0.005)
    assert np.all(np.sum(margins >= 0, axis=1) <= 1)  # the regions do not overlap
    if regions["gap"] > 0:
        # a plain gap: points of different regions are at least `gap` apart (0.5 mm raster)
        G = grid_points(W, H, 0.5)
        inside = multi_margins(regions, G) >= 0
        for i in range(inside.shape[1]):
            for j in range(i):
                assert cKDTree(G[inside[:, j]]).query(G[inside[:, i]])[0].min() >= regions["gap"] - 0.75
    for i, lat in enumerate(s.lattices):
        # nodes and their structured vertices lie in their own region
        assert np.all(multi_margins(regions, lat.nodes_flat)[:, i] > 0)
        assert np.all(multi_margins(regions, s.flat[lat.structured])[:, i] >= -1e-9)
        for j, other in enumerate(s.lattices[:i]):
            assert not np.any(lat.structured & other.structured)  # disjoint masks
            dmin = cKDTree(other.nodes_flat).query(lat.nodes_flat)[0].min()
            assert dmin >= lat.stamp_radius + other.stamp_radius  # supports never overlap
    # each lattice is stamped with its own element and sign
    d = normal_displacement(s)
    for lat in s.lattices:
        dist, _ = cKDTree(lat.nodes_flat).query(s.flat)
        near = dist < 0.2 * lat.stamp_radius
        assert np.all(np.sign(d[near]) == lat.sign)
    assert len(s.elements_flat) == sum(len(lat.nodes_flat) for lat in s.lattices)


def test_sheet_pattern_region_test_and_element_centres():
    from regrid.synthetic.sheet import _element_centres, _region_test

    inside = _region_test((0.0, 0.0, 10.0, 5.0), "stamped_sheet")
    assert inside(np.array([[1.0, 1.0], [11.0, 1.0]])).tolist() == [True, False]
    assert _region_test(None, "stamped_sheet") is None
    G = np.array([[10.0, 0.0], [0.0, 10.0]])
    centres, ij = _element_centres("none", G, np.zeros(2), np.zeros(2), np.full(2, 30.0), 5.0, None)
    assert centres.shape == (0, 2) and ij.shape == (0, 2)
    centres, ij = _element_centres("bump", G, np.zeros(2), np.zeros(2), np.full(2, 30.0), 5.0, None)
    assert len(centres) == 16 and np.allclose(centres, ij @ G)


def test_hole_layout_scaling_meets_the_target_and_validity_needs_the_gaps():
    from regrid.synthetic.family_draws import sheet_raster
    from regrid.synthetic.holes import _layout_is_valid, _make_hole, _scaled_to_target

    grid = sheet_raster((40.0, 30.0))
    P = grid.reshape(-1, 2)
    holes = [dict(_make_hole(np.array([20.0, 15.0]), 4.0, []), kind="blob", touches_outline=False)]
    scaled, frac = _scaled_to_target(holes, P, 0.05)
    assert abs(frac - 0.05) <= 0.004 or scaled[0]["r0"] != holes[0]["r0"]
    assert _layout_is_valid(holes, grid, 2.0, 40.0, 30.0)
    twin = dict(_make_hole(np.array([24.0, 15.0]), 4.0, []), kind="blob", touches_outline=False)
    assert not _layout_is_valid(holes + [twin], grid, 2.0, 40.0, 30.0)  # overlapping holes


@pytest.mark.parametrize("seed", (0, 1, 2))
def test_scan_points_are_on_the_surface_and_spaced_like_a_scanners(seed):
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    R, L = rng.uniform(20, 60), rng.uniform(50, 150)
    # an open cylinder of radius R and length L: every point must lie on it
    t, z = np.meshgrid(np.linspace(0, 2 * np.pi, 120, endpoint=False), np.linspace(0, L, 60))
    V = np.c_[R * np.cos(t.ravel()), R * np.sin(t.ravel()), z.ravel()]
    i, j = np.meshgrid(np.arange(120), np.arange(59))
    a = (j * 120 + i).ravel()
    b = (j * 120 + (i + 1) % 120).ravel()
    F = np.r_[np.c_[a, b, a + 120], np.c_[b, b + 120, a + 120]]
    n = int(rng.integers(5_000, 20_000))
    P = synthetic.scan_points(V, F, n_points=n, seed=seed)
    assert 0.7 * n <= len(P) <= 1.3 * n
    # on the facets: within the chord's sagitta of the true cylinder
    sagitta = R * (1 - np.cos(np.pi / 120))
    assert np.all(np.abs(np.hypot(P[:, 0], P[:, 1]) - R) <= sagitta * 1.001)
    assert P[:, 2].min() >= 0 and P[:, 2].max() <= L
    # evenly spaced: one point per voxel of edge sqrt(area / n), so few close pairs and no wide gap
    voxel = np.sqrt(2 * np.pi * R * L / n)
    d = cKDTree(P).query(P, k=2)[0][:, 1]
    assert np.median(d) > 0.4 * voxel and np.quantile(d, 0.99) < 1.5 * voxel
    gaps = cKDTree(P).query(synthetic.scan_points(V, F, n_points=n, seed=seed + 10))[0]
    assert gaps.max() < 1.8 * voxel
    np.testing.assert_array_equal(P, synthetic.scan_points(V, F, n_points=n, seed=seed))


def test_scan_points_rejects_bad_parameters():
    s = synthetic.make("square", n_vertices=1000)
    with pytest.raises(InvalidParameterError, match="'n_points' parameter of scan_points"):
        synthetic.scan_points(s.V, s.F, n_points=2)
    with pytest.raises(InvalidParameterError, match="'seed' parameter of scan_points"):
        synthetic.scan_points(s.V, s.F, n_points=100, seed=-1)
