"""Tests of regrid.labels: per-vertex labels, node positions on the surface, colours.

Meshes are Delaunay triangulations of jittered points (irregular connectivity)
whose uv is known exactly: the planar coordinates themselves.
"""

import numpy as np
import pytest
from scipy.spatial import Delaunay

from regrid.errors import InvalidMeshError, InvalidParameterError
from regrid.labels import grid_per_vertex, label_colors, labels_per_vertex, node_positions
from regrid.result import DescriptorImage, ValidatedElements

RNG_SEED = 20100726


def _plane(extent, h, rng, holes=(), hole_radius=0.0):
    """Jittered points with spacing ~h on [0, ex] x [0, ey]; points and faces in holes removed."""
    xs = np.arange(0.0, extent[0] + 1e-9, h)
    ys = np.arange(0.0, extent[1] + 1e-9, h * np.sqrt(3) / 2)
    X, Y = np.meshgrid(xs, ys)
    X = X + 0.5 * h * (np.arange(len(ys))[:, None] % 2)
    P = np.stack([X.ravel(), Y.ravel()], 1) + rng.uniform(-0.3 * h, 0.3 * h, (X.size, 2))
    P = P[(P[:, 0] >= 0) & (P[:, 0] <= extent[0]) & (P[:, 1] >= 0) & (P[:, 1] <= extent[1])]
    for c in holes:
        P = P[np.linalg.norm(P - c, axis=1) > hole_radius]
    F = Delaunay(P).simplices
    for c in holes:  # triangles spanning a window are not part of the surface
        F = F[np.linalg.norm(P[F].mean(axis=1) - c, axis=1) > hole_radius]
    return P, F


def _image(extent, px, F=None, uv=None, origin=(0.0, 0.0)):
    H, W = int(round(extent[1] / px)) + 1, int(round(extent[0] / px)) + 1
    face = np.full((H, W), -1, np.int64)
    if F is not None:
        rr, cc = np.mgrid[0:H, 0:W]
        pts = np.asarray(origin) + np.stack([cc.ravel() * px, rr.ravel() * px], 1)
        tri = Delaunay(uv)
        s = tri.find_simplex(pts)
        # Delaunay(uv) has the faces F plus those spanning windows: match by sorted vertex triple
        n = len(uv)
        key = lambda T: (np.sort(T, axis=1) * np.array([n * n, n, 1])).sum(axis=1)  # noqa: E731
        kf, ks = key(F), key(tri.simplices)
        order = np.argsort(kf)
        pos = np.clip(np.searchsorted(kf[order], ks), 0, len(F) - 1)
        simplex_face = np.where(kf[order][pos] == ks, order[pos], -1)
        face = np.where(s >= 0, simplex_face[s], -1).reshape(H, W)
    covered = face >= 0 if F is not None else np.ones((H, W), bool)
    return DescriptorImage(values=np.zeros((H, W)), covered=covered, domain=np.ones((H, W), bool),
                           hole=(~covered).astype(float), face=face, bary=np.zeros((H, W, 3)),
                           origin=np.asarray(origin, float), pixel_size=float(px))


def test_labels_per_vertex_reads_the_label_image():
    rng = np.random.default_rng(RNG_SEED)
    uv, F = _plane((64.0, 64.0), 1.0, rng)
    image = _image((64.0, 64.0), 0.5)
    H, W = image.values.shape
    rr, cc = np.mgrid[0:H, 0:W]
    centres = np.array([(8.0 + 16 * i, 8.0 + 16 * j) for j in range(4) for i in range(4)])
    L = np.zeros((H, W), np.int32)
    for k, (x, y) in enumerate(centres, start=1):
        L[np.hypot(cc * 0.5 - x, rr * 0.5 - y) < 4.0] = k
    el = ValidatedElements(label_image=L, validated=np.ones(16, bool), node_label=np.arange(1, 17, dtype=np.int32),
                  score=np.ones(16), template=np.zeros((3, 3)))
    lab = labels_per_vertex(uv, image, el)
    assert lab.dtype == np.int32 and lab.shape == (len(uv),)
    d = np.linalg.norm(uv[:, None] - centres[None], axis=2)
    nearest = np.argmin(d, axis=1)
    dist = d[np.arange(len(uv)), nearest]
    # nearest-pixel lookup: exact away from the disk edge by more than half a pixel diagonal
    inner, outer = dist < 4.0 - 0.36, dist > 4.0 + 0.36
    assert np.array_equal(lab[inner], nearest[inner] + 1)
    assert np.all(lab[outer] == 0)
    # not flattened (NaN uv or flattened=False) and outside the image -> 0
    uv2 = uv.copy()
    uv2[:10] = np.nan
    uv2[10:20] = -50.0
    flattened = np.ones(len(uv), bool)
    flattened[inner.nonzero()[0][:5]] = False
    lab2 = labels_per_vertex(uv2, image, el, flattened=flattened)
    assert np.all(lab2[:20] == 0) and np.all(lab2[inner.nonzero()[0][:5]] == 0)
    keep = np.ones(len(uv), bool)
    keep[:20] = False
    keep[inner.nonzero()[0][:5]] = False
    assert np.array_equal(lab2[keep], lab[keep])
    rejected = ValidatedElements(**{**el.__dict__, "detected": False, "reason": "too few"})
    assert not labels_per_vertex(uv, image, rejected).any()
    with pytest.raises(InvalidParameterError, match="'elements'"):
        labels_per_vertex(uv, _image((32.0, 32.0), 0.5), el)
    with pytest.raises(InvalidParameterError, match="'uv'"):
        labels_per_vertex(uv[:, :1], image, el)
    with pytest.raises(InvalidParameterError, match="'flattened'"):
        labels_per_vertex(uv, image, el, flattened=np.ones(3, bool))


def test_grid_per_vertex():
    a = np.array([0, 1, 0, 2, 0])
    b = np.array([3, 0, 0, 1, 4])
    assert np.array_equal(grid_per_vertex([a, b]), [1, 0, -1, 0, 1])
    assert np.array_equal(grid_per_vertex(a), [-1, 0, -1, 0, -1])
    with pytest.raises(InvalidParameterError, match="'labels_per_grid'"):
        grid_per_vertex([a, -b])


def _cylinder(P, R):
    u, v = P[:, 0], P[:, 1]
    return np.stack([R * np.sin(u / R), v, R * (1.0 - np.cos(u / R))], 1)


@pytest.mark.parametrize("use_image", [False, True])
def test_node_positions_on_a_cylinder_with_windows(use_image):
    # plane 60 x 40 rolled onto a cylinder of radius 20; lattice spacing 10,
    # windows (holes, radius 3) at four nodes; mesh edge ~0.8
    rng = np.random.default_rng(RNG_SEED)
    spacing, R = 10.0, 20.0
    windows = np.array([[20.0, 20.0], [30.0, 20.0], [40.0, 10.0], [40.0, 30.0]])
    uv, F = _plane((60.0, 40.0), 0.8, rng, holes=windows, hole_radius=3.0)
    V = _cylinder(uv, R)
    nodes = np.array([(spacing * i + 0.37, spacing * j + 0.21) for i in range(1, 6) for j in range(1, 4)])
    nodes = np.concatenate([nodes, windows])
    # pixel centres off the mesh border (Qhull's point location is slow on its hull)
    image = _image((59.5, 39.5), 0.5, F=F, uv=uv, origin=(0.25, 0.25)) if use_image else None
    xyz, vertex = node_positions(V, F, uv, nodes, image=image)
    err = np.linalg.norm(xyz - _cylinder(nodes, R), axis=1)
    # contract: error < 1% of the spacing, window centres included (chord
    # sagitta of a 0.8 edge on R = 20 is 0.004; the quadratic hole fit ~0.01)
    assert np.all(err < 0.01 * spacing)
    assert np.all(err[:-4] < 0.005 * spacing)
    # the nearest vertex would be off by about the window radius: the fit matters
    assert np.all(np.linalg.norm(V[vertex[-4:]] - _cylinder(windows, R), axis=1) > 2.0)
    # vertex: nearest vertex in uv, by brute force
    brute = np.argmin(np.linalg.norm(uv[None] - nodes[:, None], axis=2), axis=1)
    assert np.array_equal(vertex, brute)


def test_node_positions_unflattened_vertices_and_errors():
    rng = np.random.default_rng(RNG_SEED)
    uv, F = _plane((20.0, 20.0), 1.0, rng)
    V = np.column_stack([uv, np.zeros(len(uv))])
    uv2 = uv.copy()
    far = uv[:, 0] > 15
    uv2[far] = np.nan  # not flattened: never returned, never used
    xyz, vertex = node_positions(V, F, uv2, np.array([[5.0, 5.0], [10.0, 12.0]]))
    assert np.allclose(xyz, [[5.0, 5.0, 0.0], [10.0, 12.0, 0.0]], atol=1e-9)
    assert not np.any(far[vertex])
    xyz, vertex = node_positions(V, F, np.full_like(uv, np.nan), np.array([[5.0, 5.0]]))
    assert np.all(np.isnan(xyz)) and vertex[0] == -1
    with pytest.raises(InvalidParameterError, match="'uv'"):
        node_positions(V, F, uv[:-1], np.zeros((1, 2)))
    with pytest.raises(InvalidParameterError, match="'node_uv'"):
        node_positions(V, F, uv, np.zeros(3))
    with pytest.raises(InvalidParameterError, match="'radius'"):
        node_positions(V, F, uv, np.zeros((1, 2)), radius=-1.0)
    with pytest.raises(InvalidMeshError):
        node_positions(V, np.zeros((0, 3), int), uv, np.zeros((1, 2)))


def test_label_colors():
    labels = np.arange(0, 201)
    c = label_colors(labels)
    assert c.dtype == np.uint8 and c.shape == (201, 4)
    assert tuple(c[0]) == (0, 0, 255, 255)
    assert np.all(c[:, 3] == 255)
    rgb = c[1:, :3].astype(float)
    # no element is blue: blue never the clearly dominant channel
    assert not np.any((rgb[:, 2] > rgb[:, 0] + 40) & (rgb[:, 2] > rgb[:, 1] + 40))
    assert len(np.unique(c[1:], axis=0)) == 200  # distinct
    # consecutive labels (neighbouring elements) well separated in RGB
    assert np.min(np.linalg.norm(np.diff(rgb, axis=0), axis=1)) > 60
    # deterministic and per label, not per position
    assert np.array_equal(label_colors(np.array([5, 0, 5])), c[[5, 0, 5]])
    with pytest.raises(InvalidParameterError, match="'labels'"):
        label_colors(np.array([0, -1]))
    with pytest.raises(InvalidParameterError, match="'labels'"):
        label_colors(np.array([0.5]))


def test_plane_grid_queries_are_exact():
    from regrid.labels import _PlaneGrid

    rng = np.random.default_rng(7)
    P = np.r_[rng.random((5000, 2)) * [40.0, 10.0], [[200.0, -30.0]]]  # a far outlier stretches the grid
    grid = _PlaneGrid(P)
    for q in np.r_[rng.random((30, 2)) * [60.0, 30.0] - 10.0, [[150.0, 0.0]]]:  # inside, outside, far
        d = np.linalg.norm(P - q, axis=1)
        dist, idx = grid.nearest(q, k=12)
        np.testing.assert_allclose(dist, np.sort(d)[:12])
        np.testing.assert_allclose(d[idx], dist)
        assert set(grid.within(q, 3.0).tolist()) == set(np.flatnonzero(d <= 3.0).tolist())
