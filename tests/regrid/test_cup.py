"""A cup (issue 19): a closed genus-1 surface whose lattice is a band of beads on its outer wall only.

Known answers: ``regrid.synthetic.make_closed("cup_family")`` (floor, inner
wall, rim, outer wall, handle tube; staggered beads on the outer wall's
middle band, the wall tapered on two thirds of the draws) and its decimated
versions. The structured region must be the bead band (an annulus), not the
rim, the foot or the handle's roots, whose relief is stronger than the
beads'. Developed on seeds 0-2 and 10-12 (10: split at a crease, no grid;
12: no wrap, see below); the slow cases assert on seeds 13-19, not looked at
while developing.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from regrid import detect_regularity, synthetic
from regrid.charts import descriptor_relief, region_pieces, structured_region, surface_topology
from regrid.descriptor import compute_descriptor
from regrid.evaluation import score_detection


def _beads(s):
    return np.linalg.norm(s.V - s.base, axis=1) > 1e-3 * s.elevation


def _handle(s):
    return np.arange(len(s.V)) >= s.params["handle"]["first_vertex"]


def test_cup_structured_region_is_the_bead_band():
    # the rim and the foot (ridges of 10-12 descriptor radii) hold most of the
    # strong relief; left out, the region is a band (an annulus) holding every
    # bead and not the handle (but for its roots), under half the surface
    s = synthetic.make_closed("cup_family", seed=3, n_vertices=50_000)
    region = structured_region(s.V, s.F, descriptor_relief(s.F, compute_descriptor(s.V, s.F)))
    assert region is not None and region.mean() < 0.5
    assert np.all(region[_beads(s)]) and region[_handle(s)].mean() < 0.5  # but for its roots
    piece = region_pieces(s.V, s.F, region)[0]
    assert surface_topology(piece.V, piece.F).kind == "annulus"
    assert np.all(np.isin(np.flatnonzero(_beads(s)), piece.surface_vertices))


def _assert_cup_bars(s, r, *, recall):
    """Issue 19's bars: one grid with the wrap, recall, no node twice, the handle and the plain parts unlabelled."""
    assert r.detected, r.reason
    assert len(r.grids) == 1
    (m,) = score_detection(s, r)["lattices"]
    assert m["recall"] >= recall, m
    X = np.asarray(r.node_xyz[0])
    short = float(np.linalg.norm(r.grids[0].generators, axis=1).min())
    assert cKDTree(X).query(X, k=2)[0][:, 1].min() >= 0.5 * short
    assert len(np.unique(r.grids[0].ij, axis=0)) == len(r.grids[0].ij)
    assert r.wraps[0] is not None
    assert sorted(np.abs(r.wraps[0]).tolist()) == sorted(np.abs(s.params["wrap"]).tolist())
    # the handle and the plain parts unlabelled: but for a vertex or two where
    # a bead's cell at the wall's edge reaches over (seed 16: 1 of 13838)
    labelled = r.labels > 0
    off_wall = ~np.isfinite(s.flat).all(axis=1)
    assert np.count_nonzero(labelled & (off_wall | _handle(s))) <= 1e-3 * np.count_nonzero(labelled)
    # (almost) no node on the plain bands above and below the rows
    assert m["precision"] >= 0.98, m


@pytest.mark.slow
@pytest.mark.parametrize("seed", (13, 14, 15, 16, 17, 18, 19))
def test_cup_bead_band_found_with_its_wrap_at_50k(seed):
    s = synthetic.make_closed("cup_family", seed=seed, n_vertices=50_000)
    _assert_cup_bars(s, detect_regularity(s.V, s.F), recall=0.85)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="decimated cups (2K-10K vertices) split at the rim's creases into pieces, "
                                       "and their beads' relief stays under the noise threshold (99th percentile "
                                       "0.3 of it, seed 0): no region, no grid (issue 19, open)")
@pytest.mark.parametrize("seed", (13, 14, 15, 16, 17))
def test_cup_bead_band_found_with_its_wrap_decimated(seed):
    s = synthetic.make_decimated("cup_family", seed=seed)
    _assert_cup_bars(s, detect_regularity(s.V, s.F), recall=0.85)
