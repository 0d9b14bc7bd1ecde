"""The viewer's display mesh: decimated past a byte budget, every label and label boundary kept.

Known answer: a synthetic lattice shape labelled from its truth (a vertex within
0.35 spacings of a true node, in flat coordinates, carries that node's label),
decimated with a budget well below its size; the labels a display vertex
carries are checked against the nearest full-resolution vertex.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from regrid import synthetic
from regrid.filters import display
from regrid.mesh import boundary_edges

N_COLORINGS = 3


def truth_labels(shape):
    """Per-vertex element label (1..k, 0 off the elements) from the shape's true nodes."""
    spacing = float(np.linalg.norm(shape.generators, axis=1).min())
    d, k = cKDTree(shape.nodes_flat).query(np.nan_to_num(shape.flat, nan=np.inf))
    return np.where(d < 0.35 * spacing, k + 1, 0)


def _strip(F, labels):
    """Faces whose vertices carry two labels (the one-triangle strip along every label boundary)."""
    L = labels[F]
    return ~((L[:, 0] == L[:, 1]) & (L[:, 1] == L[:, 2]))


@pytest.fixture(scope="module", params=[("square", 0), ("wall", 1)], ids=lambda p: f"{p[0]}-{p[1]}")
def decimated(request):
    name, seed = request.param
    shape = synthetic.make(name, n_vertices=60_000, seed=seed)
    labels = truth_labels(shape)
    # a budget of a third of the faces, and above what the boundary strip alone takes
    budget = display.page_bytes(len(shape.F) // 6, len(shape.F) // 3, N_COLORINGS)
    shown = display.display_mesh(shape.V, shape.F, labels, max_bytes=budget, n_colorings=N_COLORINGS)
    return shape, labels, budget, shown


def test_the_display_mesh_fits_the_budget(decimated):
    shape, labels, budget, shown = decimated
    border = len(np.unique(boundary_edges(shape.F)))
    assert shown.decimated and len(shown.F) <= display.face_budget(budget, N_COLORINGS, border)
    assert 0.9 * budget <= display.page_bytes(len(shown.V), len(shown.F), N_COLORINGS) <= 1.02 * budget
    assert len(shown.V) < 0.4 * len(shape.V)


def test_display_vertices_carry_the_label_of_the_nearest_full_vertex(decimated):
    shape, labels, _, shown = decimated
    carried = labels[shown.source]
    assert set(np.unique(carried)) == set(np.unique(labels))              # every label present
    dist, nearest = cKDTree(shape.V).query(shown.V)
    # away from the boundaries: farther than two mean edge lengths from any full vertex of the strip
    strip_vertices = np.unique(shape.F[_strip(shape.F, labels)])
    away = cKDTree(shape.V[strip_vertices]).query(shown.V)[0] > 2 * shape.edge_length
    assert away.mean() > 0.2                                          # most of the rest is the strip
    assert np.mean(carried[away] == labels[nearest[away]]) >= 0.99
    assert np.mean(carried == labels[nearest]) >= 0.97
    assert np.all(dist < 3 * shape.edge_length * np.sqrt(len(shape.V) / len(shown.V)))   # no vertex strays


def test_label_boundaries_and_the_border_are_kept(decimated):
    shape, labels, _, shown = decimated
    position = {int(s): k for k, s in enumerate(shown.source)}
    strip = _strip(shape.F, labels)
    # every vertex of the strip and of the mesh border is a display vertex, where it was
    kept = np.union1d(np.unique(shape.F[strip]), np.unique(boundary_edges(shape.F)))
    at = np.array([position.get(int(v), -1) for v in kept])
    assert np.all(at >= 0)
    np.testing.assert_array_equal(shown.V[at], shape.V[kept])
    # ... and so is every triangle of the strip
    shown_faces = {tuple(sorted(f)) for f in shown.source[shown.F].tolist()}
    assert all(tuple(sorted(f)) in shown_faces for f in shape.F[strip].tolist())


def test_a_mesh_within_the_budget_passes_unchanged():
    shape = synthetic.make("square", n_vertices=4000)
    budget = display.page_bytes(len(shape.V), len(shape.F), N_COLORINGS)
    shown = display.display_mesh(shape.V, shape.F, truth_labels(shape), max_bytes=budget, n_colorings=N_COLORINGS)
    assert not shown.decimated and shown.V is not None
    np.testing.assert_array_equal(shown.F, shape.F)
    np.testing.assert_array_equal(shown.source, np.arange(len(shape.V)))


def test_region_keys_separate_label_and_grid():
    keys = display.region_keys(np.array([0, 1, 1, 2, 2]), np.array([-1, 0, 1, 0, 0]))
    assert len(np.unique(keys)) == 4 and keys[3] == keys[4] and keys[1] != keys[2]
    assert display.region_keys(None, None) is None
