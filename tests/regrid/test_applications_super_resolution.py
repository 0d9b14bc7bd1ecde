"""Super-resolution (paper section 4, fig. 7).

Bar (issue): against a known fine truth, the super-resolved surface's RMS
point-to-surface error is >= 2x lower than the coarse scan's. Shown with the
true lattice (fast) and, marked slow, on a detected 12K-vertex coarse scan with
the consensus element of a detected close-up scan (registered globally and per
cell to the coarse detail).
"""

import numpy as np
import pytest

from regrid import detect_regularity, synthetic
from regrid.applications.decomposition import decompose
from regrid.applications.elements import stamp_element
from regrid.applications.sampling import point_to_surface_distance, sample_surface
from regrid.applications.super_resolution import super_resolve
from regrid.errors import InvalidParameterError
from tests.regrid._app_helpers import truth_frame


def _rms(V, F, truth, n=20_000):
    d = point_to_surface_distance(sample_surface(V, F, n, seed=2), truth.V, truth.F)
    return float(np.sqrt(np.mean(d**2)))


@pytest.mark.slow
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_super_resolution_of_a_detected_scan_with_a_close_up_element():
    # Truth: 40K vertices of the continuous surface (the benchmark uses 200K).
    # Coarse scan: 12K vertices,
    # detected (150 landmarks). Element: consensus of a detected flat 50 x 50 mm
    # close-up scan at 10K vertices, pooling the samples of all its cells
    # (``pool_cells``): sharper than the median of per-cell interpolations.
    # Measured ratio 2.60 (2.15 without pooling); with the benchmark's 200K
    # truth (coarse seed 6, patch seed 7): 2.9 (1.8 without).
    fine = synthetic.stamped_sheet(n_vertices=40_000, seed=5, stamp="square")
    coarse = synthetic.stamped_sheet(n_vertices=12_000, seed=6, stamp="square")
    patch = synthetic.stamped_sheet(size=(50.0, 50.0), n_vertices=10_000, seed=7, stamp="square", bend="flat")
    detected_patch = detect_regularity(patch.V, patch.F, n_landmarks=150)
    assert detected_patch.detected
    element = decompose(patch.V, patch.F, detected_patch, pool_cells=True).element
    result = detect_regularity(coarse.V, coarse.F, n_landmarks=150, seed=6)
    assert result.detected
    out = super_resolve(coarse.V, coarse.F, result, element, n_subdivisions=2)
    assert _rms(out.V, out.F, fine) * 2 <= _rms(coarse.V, coarse.F, fine)


def test_registration_recovers_a_shifted_element():
    from regrid.applications.elements import cell_sample_offsets, Element, evaluate_element

    coarse = synthetic.stamped_sheet(n_vertices=4_000, seed=2)
    frame = truth_frame(coarse)
    element = stamp_element("bump", frame.generators, height=coarse.elevation, resolution=64)
    shift = np.array([0.125, -0.0625])  # whole samples: no resampling blur
    moved = Element(evaluate_element(element, cell_sample_offsets(64) + shift).reshape(64, 64), element.generators)
    out = super_resolve(coarse.V, coarse.F, frame, moved, n_subdivisions=0)
    # moved(s + delta) ~ consensus(s) = element(s): delta = -shift within a tenth of a sample
    np.testing.assert_allclose(out.info["global_shift"], -shift, atol=0.1 / 64)
    plain = super_resolve(coarse.V, coarse.F, frame, moved, n_subdivisions=0, register=False)
    # same connectivity (no subdivision): vertex-wise error against the input, whose element is the bump
    err = lambda V: np.sqrt(np.mean(np.sum((V - coarse.V) ** 2, axis=1)))  # noqa: E731
    assert err(out.V) * 3 < err(plain.V)
    with pytest.raises(InvalidParameterError, match="'pool_cells'"):
        decompose(coarse.V, coarse.F, frame, pool_cells=1)
    with pytest.raises(InvalidParameterError, match="'register'"):
        super_resolve(coarse.V, coarse.F, frame, moved, register=1)


@pytest.mark.slow
def test_pooled_element_is_sharper_than_the_per_cell_median():
    # Flat sheet of raised squares at 4K vertices (edge ~1.7, a cell holds
    # ~35 vertices); reference: the same surface's element at 30K vertices.
    # Pooling ~80 cells' samples is ~9x denser than one cell, so it must track
    # the reference's square edges better than the median of per-cell
    # piecewise-linear interpolations.
    from regrid.applications.elements import cell_sample_offsets, evaluate_element

    coarse = synthetic.stamped_sheet(n_vertices=4_000, seed=3, stamp="square", bend="flat")
    fine = synthetic.stamped_sheet(n_vertices=30_000, seed=4, stamp="square", bend="flat")
    ref = decompose(fine.V, fine.F, truth_frame(fine)).element
    s = cell_sample_offsets(ref.resolution)
    errors = {}
    for pool in (False, True):
        el = decompose(coarse.V, coarse.F, truth_frame(coarse), pool_cells=pool).element
        errors[pool] = np.sqrt(np.mean((evaluate_element(el, s) - ref.heights.ravel()) ** 2))
    # measured (seeds 3, 8): 0.078 -> 0.013-0.015 elevation; bars at half the margin
    assert errors[True] * 3 <= errors[False]
    assert errors[True] <= 0.03 * coarse.elevation
