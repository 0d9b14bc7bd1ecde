"""Resolution invariance: one surface sampled at 50K and at 250K vertices gives the same answer.

Known answer: the 50K detection of the same synthetic shape (same parameters,
only the sampling differs). Bars: the same number of grids, each lattice within
1 % and 1 degree of the 50K one, element counts within 2 %, structured vertices
agreeing at IoU >= 0.9 (nearest vertex). The hole-element shapes (a wall with
windows, a perforated plate) are the ones whose hole channel and rims depend
most on the sampling; ``benchmarks/resolution.py`` runs the stamped ones and 1M.
"""

import pytest

from regrid import detect_regularity, synthetic
from regrid.evaluation import agreement


@pytest.mark.slow
@pytest.mark.parametrize("name", ("wall", "perforated"))
def test_the_250k_answer_is_the_50k_answer(name):
    ref = synthetic.make(name, n_vertices=50_000)
    fine = synthetic.make(name, n_vertices=250_000)
    r_ref, r_fine = detect_regularity(ref.V, ref.F), detect_regularity(fine.V, fine.F)
    assert r_ref.detected and r_fine.detected, (r_ref.reason, r_fine.reason)
    m = agreement(ref.V, r_ref, fine.V, r_fine)
    assert m["lattice"] <= 0.01 and m["angle"] <= 1.0, m
    assert m["elements"] <= 0.02, m
    assert m["iou"] >= 0.9, m
