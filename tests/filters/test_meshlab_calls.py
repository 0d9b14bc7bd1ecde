"""pymeshlab filters as regrid runs them: a scan's preparation does not depend on what ran before it.

pymeshlab keeps the last value a filter parameter was explicitly given as its default for later calls in
the process (filters/meshlab_calls.py). A user's script that remeshed without edge collapse, or with other
flags, before calling regrid must not change regrid's preparation.
"""

import numpy as np
import pymeshlab

import regrid.filters as rf
from regrid.filters import Absolute, meshset
from regrid.filters.meshlab_calls import PINNED


def _prepared(V, F):
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F.astype(np.int32)))
    rf.meshing_prepare_scan(ms, prepare="on", target_vertices=6000, min_component_diameter=Absolute(5.0))
    return meshset.current_arrays(ms)


def _their_script(V, F):
    """A user's own pymeshlab calls, each with parameters regrid leaves at MeshLab's defaults set otherwise."""
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F.astype(np.int32)))
    ms.apply_filter("meshing_isotropic_explicit_remeshing", iterations=1, collapseflag=False, swapflag=False,
                    smoothflag=False, reprojectflag=False, featuredeg=5.0, adaptive=True)
    ms.apply_filter("meshing_remove_connected_component_by_diameter", removeunref=False)
    ms.apply_filter("meshing_repair_non_manifold_vertices", vertdispratio=0.5)


def test_a_prepared_scan_is_the_same_after_a_script_set_other_parameters(plate):
    V, F = plate
    before = _prepared(V, F)
    _their_script(V, F)
    after = _prepared(V, F)
    assert np.array_equal(after[0], before[0]) and np.array_equal(after[1], before[1])


def test_every_pinned_parameter_is_one_of_the_filters():
    ms = pymeshlab.MeshSet()
    t = np.linspace(0.0, 1.0, 5)
    X, Y = np.meshgrid(t, t)
    V = np.c_[X.ravel(), Y.ravel(), np.zeros(25)]
    F = np.array([[i * 5 + j, i * 5 + j + 1, i * 5 + j + 5] for i in range(4) for j in range(4)], np.int32)
    ms.add_mesh(pymeshlab.Mesh(V, F))
    for name, params in PINNED.items():
        assert set(params) <= set(ms.filter_parameter_values(name)), name
