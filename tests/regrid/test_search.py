"""The steps of the multi-grid search that carry a decision: a known lattice, a failure, a grid taken."""

import numpy as np

from regrid.result import DescriptorImage, GridGenerators
from regrid.search import GridAttempt, GridSearch, resample_mask


def _image(size, pixel_size):
    z = np.zeros((size, size))
    return DescriptorImage(values=z, covered=z == 0, domain=z == 0, hole=z, face=np.zeros(z.shape, np.int64),
                           bary=np.zeros(z.shape + (3,)), origin=np.zeros(2), pixel_size=pixel_size)


class _Clock:
    def lap(self, name):
        pass


def _search(known=None, min_elements=4):
    return GridSearch(_image(20, 1.0), _image(40, 0.5), patch=5, sigma=0.075, min_elements=min_elements,
                      max_grids=8, clock=_Clock(), progress=lambda f, m: None, known=known)


def _generators(region=None):
    return GridGenerators(vectors=np.eye(2) * 4.0, confidence=0.9, detected=True, region=region,
                          support=None if region is None else np.ones(3), crowded=region is not None)


def _failed(n_valid=3):
    return GridAttempt(grid=object(), elements=type("E", (), {"reason": ""})(), n_valid=n_valid, failed=True,
                       tracked=False, outside_2x=None)


def test_a_known_lattice_is_searched_over_the_whole_surface_with_its_vectors_only():
    region = np.zeros((20, 20), bool)
    region[:5] = True
    search = _search(known=_generators(region))
    accumulation, generators, taken_1x = search.next_hypothesis()
    assert accumulation is None and taken_1x is None
    assert generators.full_support and generators.region is None and not generators.crowded
    np.testing.assert_array_equal(generators.vectors, np.eye(2) * 4.0)
    assert generators.info == {} and search.first == (None, generators)


def test_a_failure_before_any_grid_ends_the_search_with_its_reason():
    search = _search()
    assert not search.record_failure(_generators(), _failed(), need=4)
    assert search.reason == "only 3 structural elements validated (at least 4 needed)"


def test_after_a_grid_a_failed_region_is_left_out_until_the_third_failure():
    search = _search()
    search.found.append(None)  # a grid was found
    region = np.zeros((20, 20), bool)
    region[:5] = True
    for _ in range(2):
        assert search.record_failure(_generators(region), _failed(), need=8)
    np.testing.assert_array_equal(search.skipped, resample_mask(region, search.image, search.image_2x))
    assert not search.record_failure(_generators(region), _failed(), need=8)
    # a failure on the whole surface (no region) ends it at once
    search = _search()
    search.found.append(None)
    assert not search.record_failure(_generators(), _failed(), need=8)
