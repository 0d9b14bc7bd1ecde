"""Tests of the near-regular synthetic families: the truth (nodes, local generators, drift) is exact."""

import functools
import json

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from regrid import synthetic

SEEDS = range(5)
N = 4_000  # vertices: the truth is analytic, the mesh only has to resolve the elements
N_WALL = 8_000  # a wall holds 100-500 beads: 15-80 vertices each


@functools.lru_cache(maxsize=None)
def draw(name, seed):
    return synthetic.make_family(name, seed=seed, n_vertices=N_WALL if name == "tapered_wall_family" else N)


def nearregular(seed):
    return draw("nearregular_family", seed)


BOTH = pytest.mark.parametrize("name", synthetic.NEARREGULAR_FAMILIES)


# --------------------------------------------------------------------------
# helpers (independent re-implementations; none calls the module's privates)


def edge_uses(F):
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    n = int(F.max()) + 1
    keys, counts = np.unique(E[:, 0] * n + E[:, 1], return_counts=True)
    return np.stack([keys // n, keys % n], axis=1), counts


def n_components(F, n):
    E = np.concatenate([F[:, [0, 1]], F[:, [1, 2]]])
    A = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    return connected_components(A, directed=False)[0]


def assert_manifold(F, n, *, closed):
    edges, uses = edge_uses(F)
    assert np.all(np.bincount(F.ravel(), minlength=n) > 0)
    assert n_components(F, n) == 1
    if closed:
        assert np.all(uses == 2)
    else:
        assert uses.max() <= 2
        # boundary vertices have exactly two boundary edges (no bow-ties on the outline)
        assert set(np.unique(np.bincount(edges[uses == 1].ravel(), minlength=n))) <= {0, 2}


def drift_of(T):
    """The drift of local generators (k, 2, 2), from its definition in the docstring of lattice_drift."""
    lengths = np.hypot(T[..., 0], T[..., 1])
    med = np.median(lengths, axis=0)
    ang = np.degrees(np.arccos(np.einsum("ni,ni->n", T[:, 0], T[:, 1]) / lengths.prod(axis=1)))
    return {"length": (np.ptp(lengths, axis=0) / (2 * med)).tolist(), "angle_deg": np.ptp(ang) / 2,
            "max_length_dev": np.abs(lengths / med - 1).max(), "max_angle_dev_deg": np.abs(ang - np.median(ang)).max()}


def central_differences(ij, X):
    """Per generator m: (rows, (X[ij + e_m] - X[ij - e_m]) / 2) for the nodes with both neighbours."""
    index = {tuple(k): r for r, k in enumerate(ij.tolist())}
    out = []
    for e in ((1, 0), (0, 1)):
        rows, diff = [], []
        for r, (i, j) in enumerate(ij.tolist()):
            a, b = index.get((i + e[0], j + e[1])), index.get((i - e[0], j - e[1]))
            if a is not None and b is not None:
                rows.append(r)
                diff.append(0.5 * (X[a] - X[b]))
        out.append((np.array(rows), np.array(diff)))
    return out


def cos2(t):
    t = np.minimum(np.abs(t), 1.0)
    return 0.5 * (1 + np.cos(np.pi * t))


# --------------------------------------------------------------------------
# nearregular_family


def test_nearregular_is_registered_and_keeps_the_old_families():
    assert synthetic.NEARREGULAR_FAMILIES[0] == "nearregular_family"
    assert not set(synthetic.NEARREGULAR_FAMILIES) & set(synthetic.FAMILIES)
    s = nearregular(0)
    assert s.name == s.params["family"] == "nearregular_family" and s.params["seed"] == 0


@pytest.mark.parametrize("seed", SEEDS)
def test_nearregular_mesh_and_node_truth(seed):
    s = nearregular(seed)
    p = s.params
    (lat,) = s.lattices
    rec = p["lattices"][0]
    W, H = p["size"]
    n = len(s.V)
    assert abs(n - N) <= 0.03 * N
    assert_manifold(s.F, n, closed=False)
    assert rec["kind"] in ("square", "oblique", "hexagonal", "staggered")
    assert (rec["element"], lat.stamp) in (("bead", "bump"), ("lug", "square"))
    # top level = the one lattice
    np.testing.assert_array_equal(s.generators, lat.generators)
    np.testing.assert_array_equal(s.nodes_flat, lat.nodes_flat)
    np.testing.assert_array_equal(s.structured, lat.structured)
    assert len(lat.nodes_flat) == len(lat.ij) == len(lat.local_generators) >= 30
    P, _ = synthetic.bend_sheet(lat.nodes_flat, size=(W, H), bend=p["bend"], bend_params=p["bend_params"])
    np.testing.assert_allclose(lat.nodes_xyz, P, atol=1e-12)
    # a plain surround of at least one spacing between the elements and the outline
    spacing = np.linalg.norm(lat.generators, axis=1).max()
    edge = np.minimum.reduce([lat.nodes_flat[:, 0], W - lat.nodes_flat[:, 0], lat.nodes_flat[:, 1],
                              H - lat.nodes_flat[:, 1]])
    assert edge.min() >= 0.88 * spacing + lat.stamp_radius
    # the nodes are not a regular lattice: the best affine fit misses them by more than 2 % of the spacing
    A = np.c_[lat.ij, np.ones(len(lat.ij))]
    fit, *_ = np.linalg.lstsq(A, lat.nodes_flat, rcond=None)
    assert np.abs(A @ fit - lat.nodes_flat).max() > 0.02 * spacing
    json.dumps(s.truth())  # serialisable, the near-regular fields included


@BOTH
@pytest.mark.parametrize("seed", SEEDS)
def test_local_generators_are_the_node_differences(name, seed):
    lat = draw(name, seed).lattices[0]
    T = lat.local_generators
    for m, (rows, diff) in enumerate(central_differences(lat.ij, lat.nodes_flat)):
        assert len(rows) >= 10
        err = np.linalg.norm(diff - T[rows, m], axis=1) / np.linalg.norm(T[rows, m], axis=1)
        assert err.max() < 0.01  # central differences: third-order error, ~0.2 % measured
    # the median generators are the component-wise median of the local ones, a basis reduced within 5 %
    np.testing.assert_allclose(lat.generators, np.median(T, axis=0), atol=1e-12)
    G = lat.generators
    assert np.linalg.norm(G[0]) <= np.linalg.norm(G[1]) * 1.05
    assert abs(G[0] @ G[1]) <= 0.5 * G[0] @ G[0] * 1.05


@BOTH
@pytest.mark.parametrize("seed", SEEDS)
def test_drift_is_that_of_the_local_generators(name, seed):
    lat = draw(name, seed).lattices[0]
    d = drift_of(lat.local_generators)
    assert set(lat.drift) == {"length", "angle_deg", "max_length_dev", "max_angle_dev_deg"}
    np.testing.assert_allclose(lat.drift["length"], d["length"], rtol=1e-9)
    for key in ("angle_deg", "max_length_dev", "max_angle_dev_deg"):
        assert lat.drift[key] == pytest.approx(d[key], rel=1e-9)
    stored = json.loads(json.dumps(draw(name, seed).truth()))["lattices"][0]["drift"]
    assert set(stored) == set(lat.drift)
    for key, value in lat.drift.items():  # pytest.approx takes no nested containers (pytest >= 9.1)
        np.testing.assert_allclose(stored[key], value, rtol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_nearregular_drift_is_in_the_drawn_range(seed):
    s = nearregular(seed)
    d = s.lattices[0].drift
    assert 0.06 <= max(d["length"]) <= 0.12
    assert 3.0 <= d["angle_deg"] <= 6.0
    target = s.params["lattices"][0]["drift_target"]
    assert max(d["length"]) == pytest.approx(target["length"], rel=0.15)
    assert d["angle_deg"] == pytest.approx(target["angle_deg"], rel=0.15)


def element_profile(stamp, d, r, t1):
    """Unit stamp profile at offsets d (k, 2): a bead (cos^2 of the distance) or a lug (rounded square,
    superellipse of exponent 6, sides along the unit vectors t1 (k, 2), plateau out to half its radius)."""
    if stamp == "bump":
        return cos2(np.hypot(d[:, 0], d[:, 1]) / r)
    x = np.einsum("ij,ij->i", d, t1)
    y = d[:, 1] * t1[:, 0] - d[:, 0] * t1[:, 1]
    q = (np.abs(x) ** 6 + np.abs(y) ** 6) ** (1 / 6) * 2 ** (0.5 - 1 / 6) / r
    return cos2(np.maximum(q - 0.5, 0.0) / 0.5)


@BOTH
@pytest.mark.parametrize("seed", SEEDS)
def test_elements_are_centred_on_the_nodes_and_aligned_with_the_local_lattice(name, seed):
    s = draw(name, seed)
    lat = s.lattices[0]
    r = lat.stamp_radius
    h = np.einsum("ij,ij->i", s.V - s.base, s.normals)
    dist, near = cKDTree(lat.nodes_flat).query(s.flat)
    assert np.all(h[dist >= r] == 0)
    # the profile about the node, lugs turned to their node's local t1: exact
    t1 = lat.local_generators[:, 0] / np.linalg.norm(lat.local_generators[:, 0], axis=1, keepdims=True)
    inside = dist < r
    d = s.flat[inside] - lat.nodes_flat[near[inside]]
    np.testing.assert_allclose(h[inside], s.elevation * element_profile(lat.stamp, d, r, t1[near[inside]]),
                               rtol=0, atol=1e-12)
    if lat.stamp == "bump":  # a bead's profile decreases with the distance: the nearest vertex is the peak
        _, vn = cKDTree(s.flat).query(lat.nodes_flat)
        top = np.full(len(lat.nodes_flat), -np.inf)
        np.maximum.at(top, near[inside], h[inside])
        np.testing.assert_array_equal(h[vn], top)


@BOTH
@pytest.mark.parametrize("seed", SEEDS)
def test_structured_is_the_warped_cells(name, seed):
    s = draw(name, seed)
    lat = s.lattices[0]
    T = lat.local_generators
    tree = cKDTree(lat.nodes_flat)
    d, near = tree.query(s.flat)
    shortest = np.linalg.norm(T, axis=2).min()
    longest = np.linalg.norm(T, axis=2).max()
    assert np.all(s.structured[d < 0.4 * shortest])  # well inside a cell
    assert not np.any(s.structured & (d > 0.8 * longest))  # beyond the farthest corner of any cell
    # the structured area is the sum of the local cell areas |det T| (mesh-resolution tolerance)
    a = s.flat[s.F[:, 1]] - s.flat[s.F[:, 0]]
    b = s.flat[s.F[:, 2]] - s.flat[s.F[:, 0]]
    area = 0.5 * np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    per_vertex = np.bincount(s.F.ravel(), weights=np.repeat(area / 3, 3), minlength=len(s.V))
    cells = np.abs(np.linalg.det(T)).sum()
    assert per_vertex[s.structured].sum() == pytest.approx(cells, rel=0.05)


def test_nearregular_is_deterministic_and_seed_dependent():
    a = nearregular(1)
    b = synthetic.make_family("nearregular_family", seed=1, n_vertices=N)
    np.testing.assert_array_equal(a.V, b.V)
    np.testing.assert_array_equal(a.nodes_flat, b.nodes_flat)
    assert not np.array_equal(a.nodes_flat[:5], nearregular(2).nodes_flat[:5])
    # the layout does not depend on the vertex count
    c = synthetic.make_family("nearregular_family", seed=1, n_vertices=2_000)
    np.testing.assert_array_equal(a.nodes_flat, c.nodes_flat)


def test_nearregular_covers_every_kind_and_element():
    kinds, elements = set(), set()
    for seed in range(12):
        s = synthetic.make_family("nearregular_family", seed=seed, n_vertices=500)
        kinds.add(s.params["lattices"][0]["kind"])
        elements.add(s.params["lattices"][0]["element"])
    assert kinds == {"square", "oblique", "hexagonal", "staggered"} and elements == {"bead", "lug"}


def test_lattice_drift_of_a_regular_lattice_is_zero():
    T = np.tile([[10.0, 0.0], [3.0, 9.0]], (7, 1, 1))
    d = synthetic.lattice_drift(T)
    assert d == {"length": [0.0, 0.0], "angle_deg": pytest.approx(0.0, abs=1e-12), "max_length_dev": 0.0,
                 "max_angle_dev_deg": pytest.approx(0.0, abs=1e-12)}


# --------------------------------------------------------------------------
# tapered_wall_family


@pytest.mark.parametrize("seed", SEEDS)
def test_tapered_wall_is_a_developed_cone_band(seed):
    s = draw("tapered_wall_family", seed)
    w = s.params["lattices"][0]
    n = len(s.V)
    assert abs(n - N_WALL) <= 0.03 * N_WALL
    assert_manifold(s.F, n, closed=False)
    a = s.flat[s.F[:, 1]] - s.flat[s.F[:, 0]]
    b = s.flat[s.F[:, 2]] - s.flat[s.F[:, 0]]
    assert np.all(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] > 0)  # counter-clockwise in the development
    c = b - a
    cosines = [np.einsum("ij,ij->i", u, v) / np.linalg.norm(u, axis=1) / np.linalg.norm(v, axis=1)
               for u, v in ((a, b), (-a, c), (-b, -c))]
    assert np.degrees(np.arccos(np.clip(np.max(cosines, axis=0), -1, 1))).min() > 10.0  # no slivers
    # the development is exact: distance to the apex = |flat|, angle around the axis * sin(alpha) = polar angle
    sin_a = w["sin_half_angle"]
    cos_a = np.sqrt(1 - sin_a**2)
    apex = np.array([0.0, 0.0, -w["rho_bottom"] * cos_a])
    np.testing.assert_allclose(np.linalg.norm(s.base - apex, axis=1), np.hypot(*s.flat.T), rtol=1e-12)
    theta = np.arctan2(s.base[:, 1], s.base[:, 0])
    np.testing.assert_allclose(theta * sin_a, np.arctan2(s.flat[:, 0], s.flat[:, 1]), atol=1e-12)
    span = np.degrees(np.ptp(theta))
    assert 150 <= span <= 220 and span == pytest.approx(w["span_deg"], rel=1e-6)
    # outward normals: away from the axis
    assert np.all(np.einsum("ij,ij->i", s.normals[:, :2], s.base[:, :2]) > 0)
    # beads raised along the normal only
    h = np.einsum("ij,ij->i", s.V - s.base, s.normals)
    np.testing.assert_allclose(s.V - s.base, h[:, None] * s.normals, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_tapered_wall_rows_have_the_same_count_and_drifting_pitch(seed):
    s = draw("tapered_wall_family", seed)
    w = s.params["lattices"][0]
    lat = s.lattices[0]
    X = lat.nodes_xyz
    radius = np.hypot(X[:, 0], X[:, 1])
    rows = np.round((radius - radius.min()) / (w["row_spacing"] * w["sin_half_angle"])).astype(int)
    counts = np.bincount(rows)
    assert len(counts) == w["n_rows"] >= 8 and np.all(counts == counts[0]) and counts[0] >= 8
    theta = np.degrees(np.arctan2(X[:, 1], X[:, 0]))
    starts = []
    for k in range(len(counts)):
        t = np.sort(theta[rows == k])
        np.testing.assert_allclose(np.diff(t), w["step_deg"], rtol=1e-9)  # the same angular step in every row
        starts.append(t[0])
    # staggered: odd rows start half a step later
    np.testing.assert_allclose(np.diff(starts) * (-1) ** np.arange(len(starts) - 1), 0.5 * w["step_deg"], rtol=1e-9)
    # rows along the slant, row_spacing apart; the pitch along a row grows with the radius
    r_rows = np.array([radius[rows == k].mean() for k in range(len(counts))])
    pitch = r_rows * np.radians(w["step_deg"])
    drift = np.ptp(pitch) / (2 * np.median(pitch))
    assert 0.08 <= drift <= 0.12 and drift == pytest.approx(w["row_pitch_drift"], rel=1e-9)
    z = X[:, 2]
    slant = np.hypot(np.diff([z[rows == k].mean() for k in range(len(counts))]), np.diff(r_rows))
    np.testing.assert_allclose(slant, w["row_spacing"], rtol=1e-9)
    # every node is a bead on the wall, a plain band of one spacing around
    assert lat.stamp == "bump" and w["kind"] == "staggered"
    longest = np.linalg.norm(lat.local_generators, axis=2).max()
    rho = np.hypot(*lat.nodes_flat.T)
    assert rho.min() - w["rho_bottom"] >= longest + lat.stamp_radius - 1e-9
    assert w["rho_top"] - rho.max() >= longest + lat.stamp_radius - 1e-9


# --------------------------------------------------------------------------
# cup_family (closed)

N_CUP = 6_000


@functools.lru_cache(maxsize=None)
def cup(seed):
    return synthetic.make_closed("cup_family", seed=seed, n_vertices=N_CUP)


def profile_points(segments, per_mm=400):
    """Dense samples (k, 2) of the recorded profile (lines and arcs in the (r, z) half plane)."""
    out = []
    for seg in segments:
        if seg[0] == "line":
            a, b = np.asarray(seg[1]), np.asarray(seg[2])
            t = np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) * per_mm)))
            out.append(a + t[:, None] * (b - a))
        else:
            c, f, a0, a1 = np.asarray(seg[1]), seg[2], seg[3], seg[4]
            t = np.linspace(a0, a1, max(2, int(f * abs(a1 - a0) * per_mm)))
            out.append(c + f * np.c_[np.cos(t), np.sin(t)])
    return np.concatenate(out)


def wall_frame(s):
    """(theta around the axis, radius, z) of the base surface and the wall's sin(alpha)."""
    c = s.params["lattices"][0]
    return np.arctan2(s.base[:, 1], s.base[:, 0]), np.hypot(s.base[:, 0], s.base[:, 1]), s.base[:, 2], c


def once_around(P, c, k):
    """Developed points `P` moved `k` times around the wall: rotated by 2 pi sin(alpha) on a cone, shifted
    by the circumference on a cylinder."""
    if not c["tapered"]:
        return P + [k * 2 * np.pi * c["bottom_row_radius"], 0.0]
    t = k * 2 * np.pi * c["sin_half_angle"]
    return P @ np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])


def bezier(P, t):
    t = t[:, None]
    return (1 - t) ** 3 * P[0] + 3 * (1 - t) ** 2 * t * P[1] + 3 * (1 - t) * t**2 * P[2] + t**3 * P[3]


@pytest.mark.parametrize("seed", SEEDS)
def test_cup_is_a_watertight_oriented_torus_of_the_profile_and_a_handle(seed):
    s = cup(seed)
    n, F = len(s.V), s.F
    assert abs(n - N_CUP) <= 0.03 * N_CUP
    assert_manifold(F, n, closed=True)
    D = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    assert len(np.unique(D[:, 0] * n + D[:, 1])) == len(D)  # each directed edge once: consistently oriented
    assert n - len(D) // 2 + len(F) == 0  # Euler characteristic of a torus (genus 1)
    assert s.params["topology"] == "torus"
    handle = s.params["handle"]
    cupv = np.arange(n) < handle["first_vertex"]
    # the cup's vertices on the surface of revolution of the recorded profile
    prof = profile_points(s.params["profile"])
    d, _ = cKDTree(prof).query(np.c_[np.hypot(s.base[cupv, 0], s.base[cupv, 1]), s.base[cupv, 2]])
    assert d.max() < 0.005  # samples 0.0025 mm apart
    # the handle's vertices on a tube of its radius about its centre curve
    curve = bezier(np.asarray(handle["control_points"]), np.linspace(0, 1, 20001))
    d, _ = cKDTree(curve).query(s.base[~cupv])
    np.testing.assert_allclose(d, handle["radius"], rtol=1e-3)
    assert 4.0 <= handle["radius"] <= 6.0
    # no element near the handle's roots: they are on the plain wall
    roots = np.asarray(handle["roots"])
    assert cKDTree(s.lattices[0].nodes_xyz).query(roots)[0].min() > handle["hole_radius"] + s.stamp_radius
    # outward: face normals agree with the vertex normals, the volume is the profile's (Pappus) plus the tube's
    fn = np.cross(s.base[F[:, 1]] - s.base[F[:, 0]], s.base[F[:, 2]] - s.base[F[:, 0]])
    on_cup = cupv[F].all(axis=1)
    assert np.all(np.einsum("ij,ij->i", fn, s.normals[F].sum(axis=1))[on_cup] > 0)
    vol = np.einsum("ij,ij->i", s.base[F[:, 0]], np.cross(s.base[F[:, 1]], s.base[F[:, 2]])).sum() / 6
    r, z = prof[:, 0], prof[:, 1]
    pappus = -np.pi * np.sum(0.5 * (r[1:] ** 2 + r[:-1] ** 2) * np.diff(z))  # closed by the axis (r = 0)
    tube = np.pi * handle["radius"] ** 2 * handle["length"]
    assert vol == pytest.approx(pappus + tube, rel=0.03)  # inscribed polygons: below by ~(h / R)^2
    assert vol > pappus
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_cup_wall_development_and_beads(seed):
    s = cup(seed)
    theta, radius, z, c = wall_frame(s)
    lat = s.lattices[0]
    wall = np.isfinite(s.flat[:, 0])
    assert 0.15 < wall.mean() < 0.6 and np.all(np.isnan(s.flat[~wall]))
    assert not np.any(wall[s.params["handle"]["first_vertex"]:])
    sin_a = c["sin_half_angle"]
    if c["tapered"]:
        # developed: |flat| = slant distance to the apex, polar angle = theta sin(alpha)
        cos_a = np.sqrt(1 - sin_a**2)
        z_apex = (z - radius * cos_a / sin_a)[wall]
        np.testing.assert_allclose(z_apex, z_apex[0], atol=1e-9)  # one apex: the wall is a cone
        np.testing.assert_allclose(np.hypot(*s.flat[wall].T), np.hypot(radius, z - z_apex[0])[wall], rtol=1e-12)
        np.testing.assert_allclose(np.arctan2(*s.flat[wall].T), theta[wall] * sin_a, atol=1e-12)
        assert 0.08 <= c["pitch_drift"] <= 0.12
    else:
        R = c["bottom_row_radius"]
        np.testing.assert_allclose(radius[wall], R, rtol=1e-12)
        np.testing.assert_allclose(s.flat[wall], np.c_[R * theta, z][wall], atol=1e-9)
        assert lat.drift == {"length": [0.0, 0.0], "angle_deg": 0.0, "max_length_dev": 0.0, "max_angle_dev_deg": 0.0}
    # beads: cos^2 of the developed distance to the nearest node (across the seam too), on the wall only
    h = np.einsum("ij,ij->i", s.V - s.base, s.normals)
    assert np.all(h[~wall] == 0)
    nodes = np.concatenate([once_around(lat.nodes_flat, c, k) for k in (-1, 0, 1)])
    dist, _ = cKDTree(nodes).query(s.flat[wall])
    np.testing.assert_allclose(h[wall], s.elevation * cos2(dist / lat.stamp_radius), atol=1e-9)
    # the nodes on the base surface
    P = lat.nodes_xyz
    developed = np.arctan2(*lat.nodes_flat.T) / sin_a if c["tapered"] else lat.nodes_flat[:, 0] / c["bottom_row_radius"]
    np.testing.assert_allclose(np.arctan2(P[:, 1], P[:, 0]), developed, atol=1e-9)
    assert not np.any(lat.structured & ~wall)


@pytest.mark.parametrize("seed", SEEDS)
def test_cup_rows_close_around_the_wall(seed):
    s = cup(seed)
    c = s.params["lattices"][0]
    lat = s.lattices[0]
    P = lat.nodes_xyz
    radius, z = np.hypot(P[:, 0], P[:, 1]), P[:, 2]
    rows = np.round((z - z.min()) / (c["row_spacing"] * np.sqrt(1 - c["sin_half_angle"] ** 2))).astype(int)
    counts = np.bincount(rows)
    assert len(counts) == c["n_rows"] and np.all(counts == c["n_per_row"])
    wrap = np.array(s.params["wrap"])
    np.testing.assert_allclose(wrap @ lat.generators, s.params["wrap_vector"], atol=1e-9)
    for k in range(len(counts)):
        order = np.argsort(np.arctan2(P[rows == k, 1], P[rows == k, 0]))
        ij = lat.ij[rows == k][order]
        step = np.diff(ij, axis=0)
        # one step along the row everywhere; n steps are the wrap (the lattice closes around the wall)
        assert len(np.unique(step, axis=0)) == 1 and np.array_equal(len(ij) * step[0], wrap)
        theta = np.sort(np.degrees(np.arctan2(P[rows == k, 1], P[rows == k, 0])))
        np.testing.assert_allclose(np.diff(theta), c["step_deg"], rtol=1e-9)
    # local generators: the node differences (central, within one chart), and the drift recomputed
    for m, (rows_m, diff) in enumerate(central_differences(lat.ij, lat.nodes_flat)):
        err = np.linalg.norm(diff - lat.local_generators[rows_m, m], axis=1)
        assert len(rows_m) >= 10 and np.max(err / np.linalg.norm(lat.local_generators[rows_m, m], axis=1)) < 0.01
    d = drift_of(lat.local_generators)
    assert max(d["length"]) == pytest.approx(max(lat.drift["length"]), abs=1e-12)
    assert d["angle_deg"] == pytest.approx(lat.drift["angle_deg"], abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5, 25))
def test_many_draws_are_valid(seed):
    # the properties the fast tests check on seeds 0-4, on 20 more draws of each family (coarse meshes)
    for name in synthetic.NEARREGULAR_FAMILIES:
        s = synthetic.make_family(name, seed=seed, n_vertices=3_000)
        lat = s.lattices[0]
        assert_manifold(s.F, len(s.V), closed=False)
        assert abs(len(s.V) - 3_000) <= 90 and len(lat.nodes_flat) >= 30
        d = drift_of(lat.local_generators)
        np.testing.assert_allclose(lat.drift["length"], d["length"], rtol=1e-9)
        if name == "nearregular_family":
            assert 0.06 <= max(d["length"]) <= 0.12 and 3.0 <= d["angle_deg"] <= 6.0
        else:
            assert 0.08 <= s.params["lattices"][0]["row_pitch_drift"] <= 0.12
        for m, (rows, diff) in enumerate(central_differences(lat.ij, lat.nodes_flat)):
            err = np.linalg.norm(diff - lat.local_generators[rows, m], axis=1)
            assert np.max(err / np.linalg.norm(lat.local_generators[rows, m], axis=1)) < 0.01
    c = synthetic.make_closed("cup_family", seed=seed, n_vertices=3_000)
    assert_manifold(c.F, len(c.V), closed=True)
    assert len(c.V) - 3 * len(c.F) // 2 + len(c.F) == 0
    assert json.loads(json.dumps(c.truth()))["params"]["topology"] == "torus"


def test_cup_draws_tapered_and_straight_walls():
    tapered = set()
    for k in range(6):
        s = synthetic.make_closed("cup_family", seed=k, n_vertices=2_000)  # the coarsest allowed
        tapered.add(s.params["lattices"][0]["tapered"])
        assert_manifold(s.F, len(s.V), closed=True)
        assert len(s.V) - 3 * len(s.F) // 2 + len(s.F) == 0  # genus 1 even at the coarsest
    assert tapered == {True, False}


# --------------------------------------------------------------------------
# decimated variants

N_FINE = 8_000


@functools.lru_cache(maxsize=None)
def fine(name, seed):
    return synthetic.make_family(name, seed=seed, n_vertices=N_FINE)


def flat_areas(P, F):
    a, b = P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]]
    return 0.5 * (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])


def boundary_vertex_count(F, n):
    edges, uses = edge_uses(F)
    return len(np.unique(edges[uses == 1]))


@pytest.mark.parametrize("name, seed, n", [("nearregular_family", 0, 2_000), ("holes_family", 1, 2_500),
                                           ("tapered_wall_family", 2, 3_000)])
def test_decimate_keeps_vertices_and_truth_with_long_thin_triangles(name, seed, n):
    s = fine(name, seed)
    d = synthetic.decimate(s, n, seed=seed)
    m = len(d.V)
    assert abs(m - n) <= 0.03 * n
    assert_manifold(d.F, m, closed=False)
    assert np.all(flat_areas(d.flat, d.F) > 0)
    # every kept vertex is an original one, with its truth
    dist, src = cKDTree(s.flat).query(d.flat)
    assert np.all(dist == 0)
    for a, b in ((d.V, s.V), (d.base, s.base), (d.normals, s.normals)):
        np.testing.assert_array_equal(a, b[src])
    np.testing.assert_array_equal(d.structured, s.structured[src])
    for la, lb in zip(d.lattices, s.lattices, strict=True):
        np.testing.assert_array_equal(la.structured, lb.structured[src])
        np.testing.assert_array_equal(la.nodes_flat, lb.nodes_flat)
        np.testing.assert_array_equal(la.generators, lb.generators)
    # the same domain: area within the outline's chord error, holes kept (the same number of outline loops)
    assert flat_areas(d.flat, d.F).sum() == pytest.approx(flat_areas(s.flat, s.F).sum(), rel=0.02)
    from regrid.mesh import boundary_loops
    assert len(boundary_loops(d.F)) == len(boundary_loops(s.F))
    # stretched: half the triangles are at least twice as long as they are high (isotropic Delaunay: ~1.2)
    dec = d.params["decimation"]
    assert dec["median_aspect"] > 2.0 and 3.0 <= dec["aspect"] <= 6.0
    E = np.concatenate([d.F[:, [0, 1]], d.F[:, [1, 2]], d.F[:, [2, 0]]])
    length = np.linalg.norm(d.V[E[:, 0]] - d.V[E[:, 1]], axis=1)
    relief = np.abs(np.einsum("ij,ij->i", d.V - d.base, d.normals)) > 0
    on = relief[E[:, 0]] & relief[E[:, 1]]
    assert dec["edges_per_element"] == pytest.approx(2 * s.stamp_radius / length[on].mean())
    # denser on the elements: (kept / original) vertices on the relief over the same on the plain interior
    # (the outline keeps a dense band one cell length wide)
    edges, uses = edge_uses(s.F)
    inner = lambda P: cKDTree(s.flat[np.unique(edges[uses == 1])]).query(P)[0] > dec["cell"][0]
    h0 = np.einsum("ij,ij->i", s.V - s.base, s.normals)
    kept_on = np.count_nonzero(relief) / np.count_nonzero(h0 != 0)
    kept_off = np.count_nonzero(~relief & inner(d.flat)) / np.count_nonzero((h0 == 0) & inner(s.flat))
    assert 2.0 <= dec["density"] <= 4.0 and kept_on / kept_off > 1.4


def test_decimate_is_deterministic_and_seeded():
    s = nearregular(0)
    a, b = synthetic.decimate(s, 600, seed=4), synthetic.decimate(s, 600, seed=4)
    np.testing.assert_array_equal(a.F, b.F)
    np.testing.assert_array_equal(a.V, b.V)
    assert synthetic.decimate(s, 600, seed=5).params["decimation"]["aspect"] != a.params["decimation"]["aspect"]


def test_decimate_rejects_what_it_cannot_do():
    from regrid.errors import InvalidParameterError

    closed = synthetic.make_closed("cup_family", seed=0, n_vertices=2_000)
    with pytest.raises(InvalidParameterError, match="'shape' parameter of decimate"):
        synthetic.decimate(closed, 200)
    s = nearregular(0)
    with pytest.raises(InvalidParameterError, match="'n_vertices' parameter of decimate"):
        synthetic.decimate(s, len(s.V))
    with pytest.raises(InvalidParameterError, match="'seed' parameter of decimate"):
        synthetic.decimate(s, 500, seed=-1)
    with pytest.raises(InvalidParameterError, match="'name' parameter of make_decimated"):
        synthetic.make_decimated("tube_family", seed=0)  # closed, and no planar chart: only the cup
    with pytest.raises(InvalidParameterError, match="'seed' parameter of make_decimated"):
        synthetic.make_decimated("cup_family", seed=-2)
    with pytest.raises(InvalidParameterError, match="'n_fine' parameter of make_decimated"):
        synthetic.make_decimated("holes_family", seed=0, n_fine=3_000)


def test_make_decimated_draws_2_to_4_edges_per_element():
    d = synthetic.make_decimated("multi_family", seed=1, n_fine=12_000)
    dec = d.params["decimation"]
    assert 2.0 <= dec["edges_per_element_target"] <= 4.0
    assert 2_000 * 0.97 <= len(d.V) <= 6_000 * 1.03  # at most half of n_fine
    assert 2_000 * 1.03 < len(d.V) < 6_000 * 0.97  # this draw is not at a bound (seed-dependent) ...
    assert dec["edges_per_element"] == pytest.approx(dec["edges_per_element_target"], rel=0.15)  # ... so met
    assert dec["median_aspect"] > 2.0 and dec["n_fine"] == 12_000


def test_make_decimated_cup_is_the_same_cup_with_stretched_triangles():
    d = synthetic.make_decimated("cup_family", seed=2)
    s = cup(2)
    dec = d.params["decimation"]
    assert 2_000 * 0.97 <= len(d.V) <= 10_000 * 1.03 and 3.0 <= dec["aspect"] <= 6.0
    assert_manifold(d.F, len(d.V), closed=True)
    assert len(d.V) - 3 * len(d.F) // 2 + len(d.F) == 0  # still genus 1
    assert dec["median_aspect"] > 2.5  # the ring-zipped cup alone: ~1.2
    # the same draw: nodes, generators and drift as the cup at another vertex count
    np.testing.assert_allclose(d.nodes_xyz, s.nodes_xyz, atol=1e-9)
    np.testing.assert_allclose(d.generators, s.generators, atol=1e-9)
    assert set(d.lattices[0].drift) == set(s.lattices[0].drift)
    for key, value in s.lattices[0].drift.items():  # approx takes no nested containers (pytest >= 9.1)
        np.testing.assert_allclose(d.lattices[0].drift[key], value, rtol=1e-6)
    assert dec["edges_per_element"] == pytest.approx(2 * d.stamp_radius / dec["element_edge"])
