"""Tests of regrid.lmds: landmark-MDS flattening (paper section 3.1).

Meshes are irregular (Delaunay of jittered points) and bent by exact
isometries, so the true flat coordinates are known; the spherical cap, the
window wall and the 35 %-missing sheet come from ``regrid.synthetic``.
"""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from regrid import synthetic
from regrid.errors import InvalidMeshError, InvalidParameterError, RegridWarning
from regrid.geodesics import GeodesicSolver
from regrid.lmds import classical_scaling, flatten, flattening_distortion, interpolate, smacof

RNG_SEED = 20100726
SIZE = (110.0, 90.0)


# --------------------------------------------------------------------------
# test geometry


def _jittered_sheet(n_vertices, keep=None, seed=RNG_SEED):
    """Delaunay triangulation of jittered grid points in [0, 110] x [0, 90]; optional face filter."""
    rng = np.random.default_rng(seed)
    W, H = SIZE
    h = np.sqrt(W * H / n_vertices)
    nx, ny = int(round(W / h)) + 1, int(round(H / h)) + 1
    xs, ys = np.meshgrid(np.linspace(0, W, nx), np.linspace(0, H, ny))
    P = np.c_[xs.ravel(), ys.ravel()]
    inner = (P[:, 0] > 0) & (P[:, 0] < W) & (P[:, 1] > 0) & (P[:, 1] < H)
    P[inner] += rng.uniform(-0.35, 0.35, (int(inner.sum()), 2)) * h
    F = Delaunay(P).simplices
    if keep is not None:
        F = F[keep(P[F].mean(axis=1))]
        used = np.zeros(len(P), bool)
        used[F.ravel()] = True
        P, F = P[used], (np.cumsum(used) - 1)[F]
    return P, F


def _bend(P, *, a=0.5, L=40.0, R=80.0):
    """Generalised cylinder: profile tangent angle a sin(2 pi s / L) + s / R, extruded along y.

    An isometry of the plane (arc length s = x), so ``P`` stays the exact flat
    coordinates. Returns ``(V, N)``, the surface and its unit normals.
    """
    s = np.linspace(0.0, P[:, 0].max(), 20001)
    th = a * np.sin(2 * np.pi * s / L) + s / R
    ds = s[1] - s[0]
    x = np.r_[0.0, np.cumsum(0.5 * (np.cos(th[1:]) + np.cos(th[:-1])) * ds)]
    z = np.r_[0.0, np.cumsum(0.5 * (np.sin(th[1:]) + np.sin(th[:-1])) * ds)]
    T = np.interp(P[:, 0], s, th)
    V = np.c_[np.interp(P[:, 0], s, x), P[:, 1], np.interp(P[:, 0], s, z)]
    N = np.c_[-np.sin(T), np.zeros(len(P)), np.cos(T)]
    return V, N


def _bumps(P, spacing=10.0, height=1.0, sigma=2.0):
    """Gaussian bumps of `height` mm on a `spacing` mm square lattice (flat coordinates)."""
    g = P / spacing - np.round(P / spacing)
    return height * np.exp(-(g**2).sum(axis=1) * spacing**2 / (2 * sigma**2))


def _rigid_rms(uv, flat):
    """RMS distance after the best rotation/reflection + translation (Kabsch, no scaling)."""
    a = uv - uv.mean(axis=0)
    b = flat - flat.mean(axis=0)
    U, _, Wt = np.linalg.svd(a.T @ b)
    return float(np.sqrt(((a @ (U @ Wt) - b) ** 2).sum(axis=1).mean()))


def _diameter(flat):
    return float(np.linalg.norm(flat.max(axis=0) - flat.min(axis=0)))


def _scale(uv, flat, seed=RNG_SEED):
    """Median ratio of uv to true flat distances over random pairs more than 10 mm apart."""
    rng = np.random.default_rng(seed)
    i = rng.integers(len(flat), size=20000)
    j = rng.integers(len(flat), size=20000)
    d = np.linalg.norm(flat[i] - flat[j], axis=1)
    sel = d > 10.0
    return float(np.median(np.linalg.norm(uv[i[sel]] - uv[j[sel]], axis=1) / d[sel]))


def _affine_stretch(uv, flat):
    """Singular values of the least-squares linear map flat -> uv (1, 1 for an isometry)."""
    A = np.c_[flat - flat.mean(axis=0)]
    M, *_ = np.linalg.lstsq(A, uv - uv.mean(axis=0), rcond=None)
    return np.linalg.svd(M, compute_uv=False)


@pytest.fixture(scope="module")
def sheet():
    P, F = _jittered_sheet(10000)
    V, N = _bend(P)
    return V, F, P, N


@pytest.fixture(scope="module")
def stamped(sheet):
    """The bent sheet with 1 mm bumps on a 10 mm lattice (the stamp elevation is 1 mm)."""
    V, F, P, N = sheet
    return V + _bumps(P)[:, None] * N, F, P, N


# --------------------------------------------------------------------------
# isometric sheets


def test_bent_sheet_is_flattened_isometrically(sheet):
    V, F, P, _ = sheet
    res = flatten(V, F, n_landmarks=200)
    assert res.uv.shape == (len(V), 2) and res.flattened.all()
    # the bend is an exact isometry: uv must match the flat coordinates up to a
    # rigid motion, within 0.5 % of the diameter (the bar; FMM and the
    # interpolation are far more accurate on this mesh, h ~ 0.9 mm)
    assert _rigid_rms(res.uv, P) <= 0.005 * _diameter(P)
    assert res.distortion < 0.005
    np.testing.assert_allclose(res.uv[res.landmarks], res.landmark_uv)
    assert set(res.timings) >= {"fps", "distances", "classical", "smacof", "interpolation"}
    assert res.info["iterations"] == len(res.stress) - 1


def test_flattening_is_invariant_to_rigid_motion_and_vertex_order(sheet):
    P, F = _jittered_sheet(3000)
    V, _ = _bend(P)
    a = flatten(V, F, n_landmarks=60)
    rng = np.random.default_rng(RNG_SEED)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    perm = rng.permutation(len(V))
    inv = np.argsort(perm)
    b = flatten(V[perm] @ Q.T + [5.0, -3.0, 2.0], inv[F], n_landmarks=60)
    # a different first landmark and rounding change the result slightly; both
    # are isometric to the truth, so they agree with each other to 0.5 % too
    assert _rigid_rms(b.uv[inv], a.uv) <= 0.005 * _diameter(P)


HOLES = [((25, 25), 6), ((55, 45), 8), ((85, 25), 6), ((30, 68), 7), ((80, 68), 5)]


def _outside_holes(c):
    keep = np.ones(len(c), bool)
    for (x, y), r in HOLES:
        keep &= np.hypot(c[:, 0] - x, c[:, 1] - y) > r
    return keep


def test_sheet_with_holes(sheet):
    P, F = _jittered_sheet(10000, keep=_outside_holes)
    V, _ = _bend(P)
    full = flatten(V, F, n_landmarks=150)
    plain = flatten(V, F, n_landmarks=150, close_holes=False, constrained=False)
    diam = _diameter(P)
    assert full.info["n_holes_closed"] == len(HOLES)
    assert plain.info["n_holes_closed"] == 0 and plain.info["n_pairs_dropped"] == 0
    err_full, err_plain = _rigid_rms(full.uv, P), _rigid_rms(plain.uv, P)
    assert err_full <= 0.01 * diam
    # measured: full 0.06 %, plain 0.42 % of the diameter (geodesics bend around the holes)
    assert err_plain > 1.5 * err_full



def test_flattening_distortion_is_flattens_without_the_uv(sheet):
    # the same steps up to the landmarks' embedding: the same number, on a
    # bent sheet with closed holes and on a large piece of a sphere (distorted)
    P, F = _jittered_sheet(6000, keep=_outside_holes)
    V, _ = _bend(P)
    assert flattening_distortion(V, F, n_landmarks=80, seed=3) == flatten(V, F, n_landmarks=80, seed=3).distortion
    a, b = (P - P.mean(axis=0)).T / np.ptp(P[:, 0]) * 2.0  # about a radian each way
    C = np.c_[np.cos(b) * np.sin(a), np.sin(b), np.cos(b) * np.cos(a)]
    d = flattening_distortion(C, F, n_landmarks=60)
    assert d == flatten(C, F, n_landmarks=60).distortion and d > 0.01
    with pytest.raises(InvalidParameterError, match="n_landmarks"):
        flattening_distortion(V, F, n_landmarks=2)

@pytest.fixture(scope="module")
def fine_stamped():
    """A 30K-vertex bent, stamped sheet: with 60 landmarks (spacing ~14 mm) it is much finer than they need."""
    P, F = _jittered_sheet(30000)
    V, N = _bend(P)
    return V + _bumps(P)[:, None] * N, F, P


def test_coarse_to_fine_matches_the_flat_coordinates(fine_stamped):
    V, F, P = fine_stamped
    res = flatten(V, F, n_landmarks=60)
    full = flatten(V, F, n_landmarks=60, coarse_to_fine=False)
    n_copy = res.info["n_coarse_vertices"]
    assert 0 < n_copy < len(V) / 4 and full.info["n_coarse_vertices"] == 0  # the copy was used, and not
    diam = _diameter(P)
    # the bar of the full-resolution test above; measured 0.18 % (copy) and 0.17 % (mesh itself)
    assert _rigid_rms(res.uv, P) <= 0.005 * diam
    assert _rigid_rms(res.uv, P) <= 1.25 * _rigid_rms(full.uv, P)
    assert abs(_scale(res.uv, P) - 1) < 0.005
    np.testing.assert_allclose(res.uv[res.landmarks], res.landmark_uv)
    assert res.flattened.all() and np.isfinite(res.uv).all()


def test_coarse_to_fine_keeps_the_holes():
    P, F = _jittered_sheet(30000, keep=_outside_holes)
    V, _ = _bend(P)
    res = flatten(V, F, n_landmarks=60)
    assert res.info["n_coarse_vertices"] > 0
    # the copy's holes are the mesh's loops mapped to clusters (its own boundary has clustering
    # defects); measured 0.10 % of the diameter, as on the mesh itself
    assert res.info["n_holes_closed"] == len(HOLES)
    assert _rigid_rms(res.uv, P) <= 0.005 * _diameter(P)


def test_coarse_copy_carries_linear_maps_exactly():
    from regrid.lmds.coarse import CoarseCopy

    P, F = _jittered_sheet(8000)
    Q, _ = np.linalg.qr(np.random.default_rng(RNG_SEED).standard_normal((3, 3)))
    V = np.c_[P, np.zeros(len(P))] @ Q.T
    copy = CoarseCopy(V, F, 4.0)
    A = np.array([[0.3, -1.2, 0.0], [2.0, 0.5, 0.0]]) @ Q.T  # linear along the plane
    values = copy.V @ A.T + [1.0, -2.0]
    np.testing.assert_allclose(copy.to_fine(values), V @ A.T + [1.0, -2.0], atol=1e-9)
    # the plain blend (no gradients) would be off by a fraction of a cell
    assert len(copy.V) < len(V) / 8


def test_window_wall_lattice_stretch():
    """The issue's case: a 120-degree wall with a grid of windows, stretch of the two lattice directions."""
    s = synthetic.make("wall", n_vertices=10000)
    full = flatten(s.V, s.F, n_landmarks=200)
    plain = flatten(s.V, s.F, n_landmarks=200, close_holes=False, constrained=False)
    assert full.info["n_holes_closed"] >= 20  # 27 windows, those cut by the border merge with it
    stretch_full = np.abs(_affine_stretch(full.uv, s.flat) - 1).max()
    stretch_plain = np.abs(_affine_stretch(plain.uv, s.flat) - 1).max()
    # issue: plain landmark SMACOF +6 / +10 %, closed loops +0.2 / +0.8 %
    assert stretch_full < 0.01
    assert stretch_plain > 0.03


def test_sheet_with_a_third_missing():
    s = synthetic.make("missing", n_vertices=10000)  # side bite + two holes, 35 % of the area
    full = flatten(s.V, s.F, n_landmarks=150)
    plain = flatten(s.V, s.F, n_landmarks=150, close_holes=False, constrained=False)
    diam = _diameter(s.flat)
    assert full.info["n_pairs_dropped"] > 0
    # measured: full 0.2 %, plain 2.1 % (pairs wrapping around the bite)
    assert _rigid_rms(full.uv, s.flat) <= 0.01 * diam
    assert _rigid_rms(plain.uv, s.flat) > 0.01 * diam
    # the constraint alone (holes left open) also fixes the bite
    open_holes = flatten(s.V, s.F, n_landmarks=150, close_holes=False)
    assert _rigid_rms(open_holes.uv, s.flat) <= 0.01 * diam


def test_constraint_keeps_interior_pairs_of_a_convex_sheet(sheet):
    V, F, P, _ = sheet
    res = flatten(V, F, n_landmarks=100, denoise=False)
    # only pairs whose geodesic grazes the straight border (both ends within a
    # few percent of their separation from it) may be dropped: a small share
    # (measured 7 %; the lower bound d(i, bd) + d(j, bd) <= d(i, j) alone drops ~75 %)
    assert res.info["n_pairs_dropped"] < 0.15 * res.info["n_pairs"]


# --------------------------------------------------------------------------
# noise


def test_denoise_does_not_bias_a_clean_sheet(stamped):
    V, F, P, _ = stamped
    on = flatten(V, F, n_landmarks=150)
    off = flatten(V, F, n_landmarks=150, denoise=False)
    assert on.info["denoise"]["n_taubin_steps"] <= 10  # stops once roughness stalls
    # The relief low-pass measures geodesics on the base: closer to the true
    # flat scale than the raw surface, whose bumps lengthen paths (measured at
    # 10K vertices: raw +0.53 %, denoised -0.33 %; at 50K +0.58 % / -0.08 %).
    assert abs(_scale(on.uv, P) - 1) < 0.004
    assert abs(_scale(on.uv, P) - 1) < abs(_scale(off.uv, P) - 1)


def test_gaussian_noise_keeps_scale(stamped):
    V, F, P, N = stamped
    rng = np.random.default_rng(RNG_SEED)
    noisy = V + rng.normal(0.0, 0.7, len(V))[:, None] * N  # 0.7 x the 1 mm elevation
    res = flatten(noisy, F, n_landmarks=150)
    raw = flatten(noisy, F, n_landmarks=150, denoise=False)
    assert np.all(np.isfinite(res.uv))
    # the bar: within 2 %; without denoising, noise alone inflates paths by ~18 %
    assert abs(_scale(res.uv, P) - 1) < 0.02
    assert _scale(raw.uv, P) > 1.05


def test_shot_noise_keeps_scale(stamped):
    V, F, P, N = stamped
    rng = np.random.default_rng(RNG_SEED + 1)
    spiked = V.copy()
    k = rng.choice(len(V), len(V) // 100, replace=False)
    spiked[k] += (rng.uniform(3.0, 6.0, len(k)) * rng.choice([-1.0, 1.0], len(k)))[:, None] * N[k]
    res = flatten(spiked, F, n_landmarks=150)
    assert np.all(np.isfinite(res.uv))
    assert res.info["denoise"]["n_spikes"] >= 0.9 * len(k)
    assert abs(_scale(res.uv, P) - 1) < 0.02


# --------------------------------------------------------------------------
# MDS building blocks


@pytest.fixture(scope="module")
def cap_distances():
    """Landmark geodesic distances on the spherical cap (not flat: stress > 0)."""
    s = synthetic.make("sphere_cap", n_vertices=6000, stamp="none", generators=None)
    solver = GeodesicSolver(s.V, s.F)
    idx = solver.farthest_point_sampling(150).indices
    D = solver.distances(idx, out_dtype=np.float64)
    DL = D[:, idx]
    return 0.5 * (DL + DL.T), D


def test_classical_scaling_recovers_planar_points():
    P = np.random.default_rng(RNG_SEED).random((40, 2)) * 50
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    X = classical_scaling(D)
    np.testing.assert_allclose(np.linalg.norm(X[:, None] - X[None], axis=2), D, atol=1e-9)
    np.testing.assert_allclose(X.mean(axis=0), 0, atol=1e-9)


def test_smacof_stress_never_increases_and_matches_sklearn(cap_distances):
    manifold = pytest.importorskip("sklearn.manifold")
    DL, _ = cap_distances
    X0 = classical_scaling(DL)
    X, stress = smacof(DL, X0, tol=1e-9, max_iter=300)
    assert len(stress) > 2
    assert np.all(np.diff(stress) <= 0)  # at every iteration
    assert stress[-1] < stress[0]
    E = np.linalg.norm(X[:, None] - X[None], axis=2)
    ours = np.sqrt(((E - DL) ** 2).sum() / (DL**2).sum())
    assert ours == pytest.approx(stress[-1], rel=1e-9)

    def sk_stress(**kw):
        Y = manifold.smacof(DL, metric=True, n_components=2, n_init=1, max_iter=300, eps=1e-9, **kw)[0]
        F = np.linalg.norm(Y[:, None] - Y[None], axis=2)
        return np.sqrt(((F - DL) ** 2).sum() / (DL**2).sum())

    # same start, and sklearn's own random start
    assert ours <= sk_stress(init=X0) * (1 + 1e-3) + 1e-9
    assert ours <= sk_stress(random_state=0) * (1 + 1e-3) + 1e-9


def test_weighted_smacof_is_monotone_and_ignores_dropped_pairs(cap_distances):
    DL, _ = cap_distances
    m = len(DL)
    rng = np.random.default_rng(RNG_SEED)
    W = (rng.random((m, m)) > 0.3).astype(float)
    W = np.triu(W, 1) + np.triu(W, 1).T
    corrupt = np.where(W > 0, DL, DL * 5.0)  # dropped pairs carry garbage
    X, stress = smacof(corrupt, classical_scaling(DL), weights=W, tol=1e-9, max_iter=200)
    assert np.all(np.diff(stress) <= 0)
    Y, _ = smacof(DL, classical_scaling(DL), weights=W, tol=1e-9, max_iter=200)
    np.testing.assert_allclose(X, Y, atol=1e-8 * DL.max())


def test_smacof_rejects_bad_input(cap_distances):
    DL, _ = cap_distances
    X0 = classical_scaling(DL)
    with pytest.raises(InvalidParameterError, match="'tol'"):
        smacof(DL, X0, tol=0.0)
    with pytest.raises(InvalidParameterError, match="'D'"):
        smacof(DL[:-1], X0)
    W = np.zeros_like(DL)
    W[0, 1] = W[1, 0] = 1
    with pytest.raises(InvalidParameterError, match="'weights'"):
        smacof(DL, X0, weights=W)


def test_interpolated_landmarks_land_on_their_smacof_positions(cap_distances):
    DL, _ = cap_distances
    U, _ = smacof(DL, classical_scaling(DL), tol=1e-7)
    spacing = np.median(np.where(np.eye(len(DL), dtype=bool), np.inf, DL).min(axis=1))
    raw = interpolate(DL, U, DL, refine=False)
    refined = interpolate(DL, U, DL)
    err_raw = np.linalg.norm(raw - U, axis=1).max()
    err = np.linalg.norm(refined - U, axis=1).max()
    # the paper's formula alone is biased after SMACOF on a curved surface;
    # the refinement must bring every landmark within 0.5 % of the spacing
    assert err < 0.005 * spacing
    assert err < err_raw


def test_interpolation_formula_is_exact_for_classical_coordinates():
    P = np.random.default_rng(RNG_SEED).random((60, 2)) * 30
    L, Q = P[:20], P[20:]
    DL = np.linalg.norm(L[:, None] - L[None], axis=2)
    U = classical_scaling(DL)
    Dq = np.linalg.norm(L[:, None] - Q[None], axis=2)
    got = interpolate(DL, U, Dq, refine=False)
    # U is the truth up to a rigid motion: the distances to the landmarks must match
    np.testing.assert_allclose(np.linalg.norm(U[:, None] - got[None], axis=2), Dq, atol=1e-8)


def test_spherical_cap_reports_distortion():
    s = synthetic.make("sphere_cap", n_vertices=8000)
    res = flatten(s.V, s.F, n_landmarks=150)
    # a sphere has no isometric flattening: distortion is positive but small
    # for this cap (R = 132 mm, ~ 0.4 rad radius)
    assert 0 < res.distortion < 0.05
    assert np.all(np.diff(res.stress) <= 0)
    assert res.stress[-1] <= res.stress[0]
    assert _rigid_rms(res.uv, s.flat) <= 0.01 * _diameter(s.flat)
    assert res.info["interpolation_error"] < 0.005


# --------------------------------------------------------------------------
# errors and degraded input


def _small_mesh(n=400, offset=0.0):
    P = np.random.default_rng(RNG_SEED).random((n, 2)) * 10 + offset
    return np.c_[P, np.zeros(n)], Delaunay(P).simplices


def test_too_many_landmarks():
    V, F = _small_mesh(50)
    with pytest.raises(InvalidParameterError, match="'n_landmarks'"):
        flatten(V, F, n_landmarks=51)
    with pytest.raises(InvalidParameterError, match="'n_landmarks'"):
        flatten(V, F, n_landmarks=2)
    with pytest.raises(InvalidParameterError, match="'n_landmarks'"):
        flatten(V, F, n_landmarks=10.0)


def test_bad_options():
    V, F = _small_mesh(50)
    with pytest.raises(InvalidParameterError, match="'tol'"):
        flatten(V, F, n_landmarks=10, tol=-1.0)
    with pytest.raises(InvalidParameterError, match="'close_holes'"):
        flatten(V, F, n_landmarks=10, close_holes=1)


def test_nan_vertex_is_an_invalid_mesh():
    V, F = _small_mesh(50)
    V[3, 1] = np.nan
    with pytest.raises(InvalidMeshError):
        flatten(V, F, n_landmarks=10)


def test_two_components_warn_and_leave_nan():
    V1, F1 = _small_mesh(400)
    V2, F2 = _small_mesh(30, offset=100.0)
    V = np.concatenate([V1, V2])
    F = np.concatenate([F1, F2 + len(V1)])
    with pytest.warns(RegridWarning, match="30 of 430"):
        res = flatten(V, F, n_landmarks=30)
    assert np.isnan(res.uv[400:]).all() and not res.flattened[400:].any()
    assert np.isfinite(res.uv[:400]).all() and res.flattened[:400].all()
    assert res.landmarks.max() < 400
    # the flat square comes out isometric
    assert _rigid_rms(res.uv[:400], V1[:, :2]) < 0.01 * 10


def test_duplicate_vertices_are_merged_and_mapped_back():
    P, F = _jittered_sheet(2000)
    V, _ = _bend(P)
    # split the sheet along a column of vertices: duplicates with their own faces
    n = len(V)
    right = P[F].mean(axis=1)[:, 0] > 55
    in_right = np.zeros(n, bool)
    in_left = np.zeros(n, bool)
    in_right[F[right].ravel()] = True
    in_left[F[~right].ravel()] = True
    dup = np.flatnonzero(in_right & in_left)  # seam vertices, duplicated for the right faces
    V2 = np.concatenate([V, V[dup]])
    new = np.arange(n)
    new[dup] = n + np.arange(len(dup))
    F2 = F.copy()
    F2[right] = new[F[right]]
    F2 = np.concatenate([F2, [[0, 0, 1]]])  # a degenerate face too
    res = flatten(V2, F2, n_landmarks=60)
    assert res.info["n_duplicates_merged"] == len(dup)
    np.testing.assert_allclose(res.uv[n:], res.uv[dup])
    assert _rigid_rms(res.uv[:n], P) <= 0.005 * _diameter(P)


def test_progress_is_reported_in_order():
    V, F = _small_mesh(400)
    calls = []
    flatten(V, F, n_landmarks=20, progress=lambda f, msg="": calls.append(f))
    assert calls and calls[-1] == 1.0
    assert all(0.0 <= f <= 1.0 for f in calls)
    assert np.all(np.diff(calls) >= 0)


def test_only_degenerate_faces_is_an_invalid_mesh():
    V, _ = _small_mesh(10)
    with pytest.raises(InvalidMeshError, match="repeated vertex"):
        flatten(V, np.array([[0, 0, 1], [2, 3, 3]]), n_landmarks=3)


# --------------------------------------------------------------------------
# large-mesh mode: full rows for a few anchors, bounded fronts for the rest


def test_anchor_rows_flatten_as_accurately_as_full_rows(sheet):
    V, F, P, _ = sheet
    full = flatten(V, F, n_landmarks=200)
    anchored = flatten(V, F, n_landmarks=200, n_anchors=40)
    assert full.info["n_anchors"] == 200 and anchored.info["n_anchors"] == 40
    diam = _diameter(P)
    # same bar as the full-row flattening (0.5 % of the diameter; both measured ~0.09 %)
    assert _rigid_rms(anchored.uv, P) <= 0.005 * diam
    assert anchored.distortion < 0.005
    # and the two agree far below it (measured 0.002 %): the bounded fronts are exact prefixes
    assert _rigid_rms(anchored.uv, full.uv) <= 0.001 * diam
    np.testing.assert_allclose(anchored.uv[anchored.landmarks], anchored.landmark_uv)


def test_anchor_rows_keep_the_topological_constraint():
    s = synthetic.make("missing", n_vertices=10000)  # side bite + two holes
    diam = _diameter(s.flat)
    res = flatten(s.V, s.F, n_landmarks=150, n_anchors=30)
    # the bite's wrapping pairs are still found (anchor lower bounds only drop more)
    assert res.info["n_pairs_dropped"] > 0 and not res.info["constraint_fallback"]
    # bar of test_sheet_with_a_third_missing (measured 0.22 % with anchors, 0.21 % full)
    assert _rigid_rms(res.uv, s.flat) <= 0.01 * diam
    open_holes = flatten(s.V, s.F, n_landmarks=150, close_holes=False, n_anchors=30)
    assert _rigid_rms(open_holes.uv, s.flat) <= 0.01 * diam


@pytest.mark.parametrize("n_anchors", [2, 0, 1.5, "10", True])
def test_bad_n_anchors(n_anchors):
    P, F = _jittered_sheet(400)
    with pytest.raises(InvalidParameterError, match="'n_anchors'"):
        flatten(np.c_[P, np.zeros(len(P))], F, n_landmarks=20, n_anchors=n_anchors)
