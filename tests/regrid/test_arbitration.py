"""The arbitration between grids: the shared drop-and-refit step and the decisions that feed it."""

from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from regrid.arbitration import arbitrate_by_support, drop_nodes, fit_validated, independent, owned_pixels
from regrid.lattice import nearest_node_mask
from regrid.result import DescriptorImage, Grid, ValidatedElements


def _image(size=40):
    z = np.zeros((size, size))
    return DescriptorImage(values=z, covered=z == 0, domain=z == 0, hole=z, face=np.zeros(z.shape, np.int64),
                           bary=np.zeros(z.shape + (3,)), origin=np.zeros(2), pixel_size=1.0)


def _grid(origin, n=4, step=4.0, shape=(40, 40)):
    G = np.array([[step, 0.0], [0.0, step]])
    ij = np.array([(i, j) for i in range(n) for j in range(n)], np.int64)
    uv = np.asarray(origin, float) + ij @ G
    grid = Grid(generators=G, origin=np.asarray(origin, float), ij=ij, uv=uv, score=np.ones(len(ij)),
                edges=np.zeros((0, 2), np.int64), confidence=1.0)
    elements = ValidatedElements(label_image=np.zeros(shape, np.int32), validated=np.ones(len(ij), bool),
                                 node_label=np.arange(1, len(ij) + 1, dtype=np.int32), score=np.ones(len(ij)),
                                 template=np.zeros((3, 3)))
    return grid, elements


def _support(mask, strength):
    return SimpleNamespace(mask=mask, at=lambda uv: np.full(len(uv), strength))


def test_owned_pixels_are_the_cells_of_the_kept_nodes_and_the_elements():
    # the element pixels are owned without a look-up; the others are the kept nodes' cells over
    # the whole image, however few pixels are looked up
    image = _image()
    grid, elements = _grid((6.0, 6.0))
    validated = elements.validated.copy()
    validated[:3] = False
    labels = np.zeros((40, 40), np.int32)
    labels[5:8, 5:30] = 1
    labels[:, :] = np.where(np.arange(40)[None, :] < 30, labels, 2)  # most of the image labelled
    elements = replace(elements, validated=validated, label_image=labels)
    rr, cc = np.mgrid[0:40, 0:40]
    uv = image.pixel_to_uv(np.c_[rr.ravel(), cc.ravel()])
    cells = nearest_node_mask(uv, grid.uv, validated, grid.generators, grid.origin).reshape(40, 40)
    assert np.array_equal(owned_pixels(image, grid, elements), cells | (labels > 0))


def test_drop_nodes_renumbers_the_validated_labels():
    _, elements = _grid((2.0, 2.0), n=2)
    out = drop_nodes(elements, np.array([False, True, False, False]))
    assert out.validated.tolist() == [True, False, True, True]
    assert out.node_label.tolist() == [1, 0, 2, 3]
    assert drop_nodes(elements, np.zeros(4, bool)) is elements  # nothing dropped: the same record


def test_fit_validated_needs_six_nodes_and_two_directions():
    grid, elements = _grid((2.0, 2.0), n=2)  # four nodes: kept as is
    assert fit_validated(grid, elements) is grid
    grid, elements = _grid((2.0, 2.0), n=3)
    moved = replace(grid, generators=grid.generators * 1.1)
    np.testing.assert_allclose(fit_validated(moved, elements).generators, grid.generators, atol=1e-9)
    assert not independent([[1.0, 0.0], [1.0, 0.01]])


def test_the_better_supported_grid_keeps_the_nodes_and_the_other_is_removed():
    """Two regional grids claim the same nodes: the one whose references support them more keeps them;
    the other, left with no node, leaves the result (the shared drop-and-refit step)."""
    image = _image()
    everywhere = np.ones((40, 40), bool)
    weak, strong = _grid((2.0, 2.0)), _grid((2.0, 2.0))
    found = [(*weak, _support(everywhere, 0.3)), (*strong, _support(everywhere, 0.9))]
    out = arbitrate_by_support(found, image)
    assert len(out) == 1 and out[0][2] is found[1][2]
    assert out[0][1].validated.all()


def test_equal_support_leaves_both_grids_whole():
    image = _image()
    everywhere = np.ones((40, 40), bool)
    found = [(*_grid((2.0, 2.0)), _support(everywhere, 0.6)), (*_grid((2.0, 2.0)), _support(everywhere, 0.6))]
    out = arbitrate_by_support(found, image)
    assert len(out) == 2 and all(e.validated.all() for _, e, _ in out)
