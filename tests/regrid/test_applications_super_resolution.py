"""Super-resolution (paper section 4, fig. 7).

Bar (issue): against a known fine truth, the super-resolved surface's RMS
point-to-surface error is >= 2x lower than the coarse scan's. Shown here with
the true lattice (detection-based super-resolution does not reach the bar
yet: the detected node positions limit it, see the report).
"""

import numpy as np
import pytest

from regrid import synthetic
from regrid.applications.decomposition import (
    decompose,
    point_to_surface_distance,
    sample_surface,
    stamp_element,
)
from regrid.applications.super_resolution import super_resolve
from regrid.errors import InvalidParameterError
from tests.regrid.test_applications_decomposition import truth_frame


def _rms(V, F, truth, n=20_000):
    d = point_to_surface_distance(sample_surface(V, F, n, seed=2), truth.V, truth.F)
    return float(np.sqrt(np.mean(d**2)))


def test_super_resolution_halves_the_error_of_a_coarse_scan():
    # "square" stamps (raised rounded squares) have edges a 5K-vertex scan
    # cannot represent; the same continuous surface sampled at 40K is the truth.
    fine = synthetic.stamped_sheet(n_vertices=40_000, seed=5, stamp="square")
    coarse = synthetic.stamped_sheet(n_vertices=5_000, seed=6, stamp="square")
    element = decompose(fine.V, fine.F, truth_frame(fine)).element
    out = super_resolve(coarse.V, coarse.F, truth_frame(coarse), element, n_subdivisions=2)
    assert len(out.F) == 16 * len(coarse.F)
    rms_coarse = _rms(coarse.V, coarse.F, fine)
    rms_super = _rms(out.V, out.F, fine)
    assert rms_super * 2 <= rms_coarse


def test_super_resolution_default_subdivisions_follow_element_resolution():
    coarse = synthetic.stamped_sheet(n_vertices=2_000, seed=1)
    frame = truth_frame(coarse)
    sharp = stamp_element("bump", frame.generators, height=1.0, resolution=64)
    out = super_resolve(coarse.V, coarse.F, frame, sharp)
    # edge ~1.9 vs element sample 10/64: log2(1.9/0.156) = 3.6 -> capped at 3
    assert out.n_subdivisions == 3
    with pytest.raises(InvalidParameterError, match="'n_subdivisions'"):
        super_resolve(coarse.V, coarse.F, frame, sharp, n_subdivisions=7)
    with pytest.raises(InvalidParameterError, match="'element'"):
        super_resolve(coarse.V, coarse.F, frame, None)
