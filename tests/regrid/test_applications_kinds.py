"""The applications on friezes and rotational grids: frames, substitution, completion, correspondence.

Shapes with exact truth: a row of 7 bumps on a bent sheet (``synthetic.frieze_row``) and a rosette
(``synthetic.make_rotational``), each detected once (about 2 s). Measured properties: every true
element lies in one cell, that of its own validated node (at the rotational grid's angular cut too);
substitution turns every element and leaves the vertices outside the cells exactly in place;
completion of a flattened element restores its relief; correspondence pairs grids of one kind.
"""

import functools

import numpy as np
import pytest
from scipy.spatial import cKDTree

from regrid import detect_regularity, synthetic
from regrid.applications.correspondence import match_lattices, structural_correspondence
from regrid.applications.decomposition import lattice_coordinates, lattice_frame, lattice_to_uv, stamp_element
from regrid.applications.detail_substitution import substitute_detail
from regrid.applications.frames import LatticeFrame, cell_geometry, grid_line_distance, make_frame
from regrid.applications.scan_completion import complete_scan
from regrid.errors import IncompatibleLatticesError, InvalidParameterError
from tests.regrid._app_helpers import true_detail


@functools.lru_cache(maxsize=None)
def _frieze():
    shape = synthetic.frieze_row(7, n_vertices=8_000, size=(110.0, 50.0))
    return shape, detect_regularity(shape.V, shape.F, n_landmarks=200, seed=0, kinds="lattice,frieze")


@functools.lru_cache(maxsize=None)
def _rosette():
    shape = synthetic.make_rotational("rosette_family", seed=10, n_vertices=10_000)
    return shape, detect_regularity(shape.V, shape.F, n_landmarks=300, seed=10, kinds="lattice,rotational")


def _element_vertices(shape, k, factor=1.0):
    """Vertices of true element k: within `factor` stamp radii of its centre (flat coordinates)."""
    return np.linalg.norm(shape.flat - shape.nodes_flat[k], axis=1) < factor * shape.stamp_radius


def _cells_of_true_elements(shape, frame):
    """Per true element, the set of frame node rows its vertices fall in."""
    _, _, node, _ = cell_geometry(frame, lattice_coordinates(frame))
    return [set(np.unique(node[_element_vertices(shape, k)]).tolist()) for k in range(len(shape.nodes_flat))]


# ------------------------------------------------------------------------------------------ friezes


def test_frieze_frame_has_one_row_of_cells_sized_by_the_elements():
    shape, result = _frieze()
    assert result.detected and result.grids[0].kind == "frieze"
    frame = lattice_frame(result)
    t, across = frame.generators
    assert frame.kind == "frieze" and np.all(frame.node_ij[:, 1] == 0)
    assert abs(np.dot(t, across)) < 1e-9 * np.dot(t, t)  # perpendicular
    # the extent across is measured from the label image (square sector regions of the search):
    # within 5 % of the pitch, not a constant
    assert abs(np.linalg.norm(across) / np.linalg.norm(t) - 1.0) < 0.05
    cells = _cells_of_true_elements(shape, frame)
    # every true element's vertices all lie in one cell, of a validated node; one element per cell
    assert all(len(c) == 1 and -1 not in c for c in cells), cells
    rows = [c.pop() for c in cells]
    assert len(set(rows)) == len(rows) == int(frame.validated.sum())


def test_frieze_warp_is_piecewise_linear_along_the_row():
    t = np.array([10.0, 0.0])
    ij = np.c_[np.arange(5), np.zeros(5, int)]
    bend = np.array([0.0, 1.0, -1.0, 0.5, 0.0])  # node offsets across the row
    node_uv = ij[:, :1] * t + np.c_[np.zeros(5), bend]
    frame = make_frame(np.zeros((1, 2)), np.array([t, [0.0, 8.0]]), np.zeros(2), ij, node_uv, np.ones(5, bool),
                       "test", kind="frieze")
    assert np.allclose(lattice_to_uv(frame, ij), node_uv)
    mid = lattice_to_uv(frame, [[1.5, 0.0], [-2.0, 0.0], [9.0, 0.25]])
    assert np.allclose(mid, [[15.0, 0.0], [-20.0, 0.0], [90.0, 2.0]])  # halfway; the end values beyond
    uv = np.random.default_rng(0).uniform([-5, -4], [45, 4], (200, 2))
    assert np.allclose(lattice_to_uv(frame, lattice_coordinates(frame, uv)), uv, atol=1e-9)
    with pytest.raises(InvalidParameterError, match="frieze"):
        make_frame(np.zeros((1, 2)), np.eye(2), np.zeros(2), [[0, 1]], [[0.0, 0.0]], [True], "test", kind="frieze")


def test_substituting_a_frieze_turns_every_element_and_keeps_the_surround():
    shape, result = _frieze()
    frame = lattice_frame(result)
    out = substitute_detail(shape.V, shape.F, frame, stamp_element("dimple", frame.generators, height=1.0))
    centre = cKDTree(shape.flat).query(shape.nodes_flat)[1]
    before, after = true_detail(shape)[centre], true_detail(shape, out.V)[centre]
    # every bump (detail +0.96..0.99 at its centre) became a dimple of depth 1 (-0.97..-1.01 measured)
    assert np.all(before > 0.9) and np.all(np.abs(after + 1.0) < 0.06), (before, after)
    outside = ~out.changed_per_vertex
    # the changed share is the cells' share of the sheet (7 cells of |t| x |w| on 110 x 50; 0.217 measured)
    cells = 7 * abs(np.linalg.det(frame.generators)) / (110.0 * 50.0)
    assert abs(out.changed_per_vertex.mean() - cells) < 0.02
    assert np.array_equal(out.V[outside], shape.V[outside])
    # inside the cells, off the elements (two edge lengths beyond a stamp radius), nothing moves (0.0 measured)
    far = np.min(np.linalg.norm(shape.flat[:, None] - shape.nodes_flat[None], axis=2), axis=1) > \
        shape.stamp_radius + 2 * shape.edge_length
    assert np.abs(out.V - shape.V)[far & out.changed_per_vertex].max() < 1e-3 * shape.elevation


def test_completing_a_flattened_frieze_element_restores_its_relief():
    shape, result = _frieze()
    frame = lattice_frame(result)
    lost = _element_vertices(shape, 3, 1.3)
    V = np.where(lost[:, None], shape.base, shape.V)  # the element pressed flat: deficit RMS 0.32 elevation
    truth = true_detail(shape)
    assert np.sqrt(np.mean(truth[lost] ** 2)) > 0.3 * shape.elevation
    out = complete_scan(V, shape.F, lost, frame, refine=False, method="bilaplace")
    err = true_detail(shape, out.V[: len(shape.V)])[lost] - truth[lost]
    # within 3 % of the elevation of the intact element (0.016 measured; regularising the intact
    # sheet with its consensus element, the same error: 0.015)
    assert np.sqrt(np.mean(err**2)) < 0.03 * shape.elevation
    # consensus transfer, not a copy: the relief at the element equals the consensus element on its base
    dec = out.decomposition
    n = len(shape.V)
    from regrid.applications.elements import evaluate_element

    own = np.einsum("ij,ij->i", out.V[:n][lost] - dec.base[:n][lost], dec.normals[:n][lost])
    assert np.allclose(own, evaluate_element(dec.element, dec.offset[:n][lost]), atol=1e-9)


# ------------------------------------------------------------------------------------ rotational


def test_rotational_frame_cells_hold_their_true_elements():
    shape, result = _rosette()
    assert result.detected and result.grids[0].kind == "rotational"
    frame = lattice_frame(result)
    g = result.grids[0]
    assert frame.kind == "rotational" and frame.order == g.order == shape.params["rotational"]["order"]
    assert np.all((frame.node_ij[:, 0] >= 0) & (frame.node_ij[:, 0] < frame.order))
    # radial cell extent from the label image: the sector regions reach half an arc spacing each side
    arc = 2 * np.pi * g.radii[0] / g.order
    assert abs((frame.borders[1] - frame.borders[0]) / arc - 1.0) < 0.1
    cells = _cells_of_true_elements(shape, frame)
    validated_rows = set(np.flatnonzero(frame.validated).tolist())
    # the true elements (20) against the validated nodes (19): each validated node's cell holds exactly one
    # whole true element, and every true element lies in a single cell
    assert all(len(c) == 1 for c in cells), cells
    rows = [next(iter(c)) for c in cells]
    assert set(rows) - {-1} == validated_rows and len(set(rows) - {-1}) == len([r for r in rows if r >= 0])


def test_rotational_wrap_at_the_cut_does_not_split_an_element():
    # node 0 on the negative x axis: atan2's cut (theta = +-pi) runs through its element, and
    # alpha_0 = -0.5 / order - 0.5 (the periodic cut of the lattice coordinates) through the gap before it
    order, R = 12, 30.0
    theta = np.pi + 2 * np.pi * np.arange(order) / order
    node_uv = R * np.c_[np.cos(theta), np.sin(theta)]
    ij = np.c_[np.arange(order), np.zeros(order, int)]
    arc = 2 * np.pi * R / order
    frame = make_frame(np.zeros((1, 2)), [[arc, 0.0], [0.0, arc]], node_uv[0], ij, node_uv, np.ones(order, bool),
                       "test", kind="rotational", centre=np.zeros(2), order=order, radii=[R],
                       borders=[R - arc / 2, R + arc / 2])
    rng = np.random.default_rng(1)
    for k in (0, order - 1):
        # the element: a disc of 0.3 arc about node k, points on both sides of theta = pi for k = 0
        p = node_uv[k] + 0.3 * arc * rng.uniform(-1, 1, (500, 2)) / np.sqrt(2)
        alpha = lattice_coordinates(frame, p)
        cell, offset, node, _ = cell_geometry(frame, alpha)
        assert np.all(node == k) and np.all(np.abs(offset) < 0.5)
        assert np.allclose(lattice_to_uv(frame, alpha), p, atol=1e-9)
    # points straddling atan2's cut land on both sides of s0 = 0 in node 0's cell
    p = R * np.c_[np.cos(np.pi + np.array([-0.1, 0.1])), np.sin(np.pi + np.array([-0.1, 0.1]))]
    a = lattice_coordinates(frame, p)
    assert np.allclose(a[:, 0], np.array([-0.1, 0.1]) / (2 * np.pi / order))


def test_rotational_grid_line_distance_is_arc_length_across_and_radial_along():
    order, R, w = 8, 20.0, 6.0
    theta = 2 * np.pi * np.arange(order) / order
    node_uv = R * np.c_[np.cos(theta), np.sin(theta)]
    frame = make_frame(np.zeros((1, 2)), [[2 * np.pi * R / order, 0.0], [0.0, 2 * w]], node_uv[0],
                       np.c_[np.arange(order), np.zeros(order, int)], node_uv, np.ones(order, bool), "test",
                       kind="rotational", centre=np.zeros(2), order=order, radii=[R], borders=[R - w, R + w])
    step = 2 * np.pi / order
    r, dt = np.array([20.0, 20.5, 25.0, 16.0]), np.array([0.4, 0.3, 0.02, -0.3]) * step
    p = r[:, None] * np.c_[np.cos(dt), np.sin(dt)]
    d = grid_line_distance(frame, lattice_coordinates(frame, p))
    across = r * (0.5 * step - np.abs(dt))
    along = np.minimum(r - (R - w), (R + w) - r)
    assert np.allclose(d, np.minimum(across, along))
    assert np.allclose(d[:2], across[:2]) and np.allclose(d[2:], along[2:])


def test_substituting_a_rosette_turns_every_validated_element():
    shape, result = _rosette()
    frame = lattice_frame(result)
    out = substitute_detail(shape.V, shape.F, frame, stamp_element("dimple", frame.generators, height=1.0))
    cells = _cells_of_true_elements(shape, frame)
    kept = [k for k, c in enumerate(cells) if -1 not in c]
    centre = cKDTree(shape.flat).query(shape.nodes_flat[kept])[1]
    before, after = true_detail(shape)[centre], true_detail(shape, out.V)[centre]
    assert len(kept) == int(frame.validated.sum())
    # the relief at every validated element's centre goes from up (the stamp) to down (the dimple)
    assert np.all(before > 0.3 * shape.elevation) and np.all(after < -0.5), (before, after)
    outside = ~out.changed_per_vertex
    assert np.array_equal(out.V[outside], shape.V[outside])


# ---------------------------------------------------------------------------------- correspondence


def _row_frame(n, pitch, start=0):
    t = np.array([pitch, 0.0])
    ij = np.c_[np.arange(start, start + n), np.zeros(n, int)]
    uv = ij[:, :1] * t
    return make_frame(uv.astype(float), [t, [0.0, pitch]], np.zeros(2), ij, uv.astype(float), np.ones(n, bool),
                      "test", kind="frieze")


def _ring_frame(order, R=20.0):
    theta = 2 * np.pi * np.arange(order) / order
    uv = R * np.c_[np.cos(theta), np.sin(theta)]
    arc = 2 * np.pi * R / order
    return make_frame(uv, [[arc, 0.0], [0.0, arc]], uv[0], np.c_[np.arange(order), np.zeros(order, int)], uv,
                      np.ones(order, bool), "test", kind="rotational", centre=np.zeros(2), order=order, radii=[R],
                      borders=[R - arc / 2, R + arc / 2])


def test_frieze_correspondence_is_a_shift_with_the_reflections_reported():
    a, b = _row_frame(6, 10.0), _row_frame(4, 15.0, start=3)
    m = match_lattices(a, b)
    assert m.kind == "frieze" and m.overlap == 4 and np.isclose(m.scale, 1.5)
    # the identity-most map, and the row reversed / mirrored across as equally good alternatives
    assert np.array_equal(m.matrix, np.eye(2)) and m.phase_ambiguous
    mats = [np.asarray(M) for M, _ in m.alternatives]
    assert any(np.array_equal(M, np.diag([1, -1])) for M in mats)
    assert any(np.array_equal(M, np.diag([-1, 1])) for M in mats)
    hits = {tuple(x) for x in np.rint(m.map(a.node_ij)).astype(int).tolist()}
    assert len(hits & {tuple(x) for x in b.node_ij.tolist()}) == 4


def test_rotational_correspondence_is_dihedral_at_one_order():
    m = match_lattices(_ring_frame(9), _ring_frame(9, R=30.0))
    assert m.kind == "rotational" and m.order == 9 and m.overlap == 9 and np.isclose(m.scale, 1.5)
    assert len(m.alternatives) == 2 * 9 - 1  # D_9: 9 rotations, each with or without the reflection
    assert np.all(m.map([[8.4, 0.0]])[:, 0] < 8.5) and np.isclose(m.map([[8.6, 0.0]])[0, 0], -0.4)
    with pytest.raises(IncompatibleLatticesError, match="orders.*9.*10"):
        match_lattices(_ring_frame(9), _ring_frame(10))


def test_correspondence_between_kinds_is_refused_naming_both():
    lattice = LatticeFrame(np.zeros((4, 2)), np.eye(2) * 10, np.zeros(2), np.array([[0, 0], [1, 0], [0, 1], [1, 1]]),
                           np.array([[0.0, 0], [10, 0], [0, 10], [10, 10]]), np.ones(4, bool))
    with pytest.raises(IncompatibleLatticesError, match="lattice grid and the target a frieze grid.*one kind"):
        match_lattices(lattice, _row_frame(5, 10.0))
    with pytest.raises(IncompatibleLatticesError, match="frieze grid and the target a rotational"):
        structural_correspondence(np.c_[np.zeros((5, 2)), np.zeros(5)] + np.c_[np.arange(5), np.zeros((5, 2))],
                                  np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4]]), _row_frame(5, 10.0),
                                  np.c_[np.arange(9), np.arange(9) % 2, np.zeros(9)].astype(float),
                                  np.array([[i, i + 1, i + 2] for i in range(7)]), _ring_frame(9))


def test_the_package_name_lattice_frame_stays_the_function_after_its_modules_are_imported():
    """A submodule named like the function would replace it on the package once imported."""
    import importlib

    import regrid.applications as apps

    for name in ("scan_completion", "correspondence", "super_resolution", "detail_substitution", "frames"):
        importlib.import_module(f"regrid.applications.{name}")
    assert callable(apps.lattice_frame) and apps.lattice_frame.__name__ == "lattice_frame"
