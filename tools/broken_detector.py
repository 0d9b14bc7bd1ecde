"""Run tests against a deliberately broken detector, to show that they can fail.

Usage: python3 tools/broken_detector.py MODE [pytest arguments ...]

MODE is one of
  none   the detector's result without its grids (the reason says it was broken);
  shift  the detector's result with every node moved by a third of its cell's
         long diagonal (at least sqrt(2)/3 of the shortest spacing, beyond the
         scorer's match radius);
  grid   one grid of 3 x 3 nodes on the mesh's first vertices, without running
         the detector (a false grid on a negative);
  lax    not the detector but the scorer: score_detection matching nodes
         within 0.7 (not 0.35) of the shortest generator and reporting no
         offset (for the scorer's own tests).

``regrid.detect_regularity`` is replaced before pytest imports the tests, in
this process only; nothing in ``regrid/`` changes. A test that can fail
fails here: e.g. ``python3 tools/broken_detector.py none tests/regrid/test_charts.py -m slow -k patterned``.
"""

import sys
from dataclasses import replace

import numpy as np

import regrid
from regrid import evaluation, pipeline
from regrid.result import Grid, RegularityResult, ValidatedElements

MODES = ("none", "shift", "grid", "lax")


def _no_grid(n, result=None):
    if result is None:
        result = RegularityResult(detected=False, reason="", flattening=None, descriptor=None, image=None,
                                  accumulation=None, generators=None, grids=(), labels=np.zeros(n, np.int32),
                                  grid_per_vertex=np.full(n, -1, np.int32))
    return replace(result, detected=False, reason="broken detector: no grid", grids=(), elements=(), node_xyz=(),
                   node_vertex=(), labels=np.zeros(n, np.int32), grid_per_vertex=np.full(n, -1, np.int32),
                   wraps=())


def _step(ij, X, axis):
    """Per node, the 3D step to the next node along lattice `axis` (its neighbour's, else the median step)."""
    key = {tuple(k): r for r, k in enumerate(np.asarray(ij).tolist())}
    e = np.eye(2, dtype=int)[axis]
    step = np.full(X.shape, np.nan)
    for r, (i, j) in enumerate(np.asarray(ij).tolist()):
        fwd, back = key.get((i + e[0], j + e[1])), key.get((i - e[0], j - e[1]))
        if fwd is not None:
            step[r] = X[fwd] - X[r]
        elif back is not None:
            step[r] = X[r] - X[back]
    ok = np.all(np.isfinite(step), axis=1)
    step[~ok] = np.median(step[ok], axis=0) if ok.any() else 0.0
    return step


def _shifted(result):
    moved = []
    for grid, X in zip(result.grids, result.node_xyz):
        X = np.asarray(X, float)
        a, b = _step(grid.ij, X, 0), _step(grid.ij, X, 1)
        plus, minus = np.median(np.linalg.norm(a + b, axis=1)), np.median(np.linalg.norm(a - b, axis=1))
        moved.append(X + ((a + b) if plus >= minus else (a - b)) / 3.0)
    return replace(result, node_xyz=tuple(moved))


def _false_grid(V):
    n, k = len(V), 9
    ij = np.array([(i, j) for i in range(3) for j in range(3)])
    grid = Grid(generators=np.eye(2), origin=np.zeros(2), ij=ij, uv=ij.astype(float), score=np.ones(k),
                edges=np.zeros((0, 2), np.int64), confidence=1.0)
    elements = ValidatedElements(label_image=np.zeros((1, 1), np.int32), validated=np.ones(k, bool),
                                 node_label=np.arange(1, k + 1, dtype=np.int32), score=np.ones(k),
                                 template=np.zeros((1, 1)))
    labels, per = np.zeros(n, np.int32), np.full(n, -1, np.int32)
    labels[:k], per[:k] = np.arange(1, k + 1), 0
    return replace(_no_grid(n), detected=True, reason="", grids=(grid,), elements=(elements,),
                   node_xyz=(np.asarray(V[:k], float),), node_vertex=(np.arange(k),), labels=labels,
                   grid_per_vertex=per, wraps=(None,))


def broken(mode):
    """``detect_regularity`` broken in `mode` (see the module docstring)."""
    real = pipeline.detect_regularity

    def detect_regularity(V, F, *args, **kwargs):
        if mode == "grid":
            return _false_grid(np.asarray(V))
        result = real(V, F, *args, **kwargs)
        return _no_grid(len(V), result) if mode == "none" else _shifted(result)

    return detect_regularity


def main(argv):
    if not argv or argv[0] not in MODES:
        sys.exit(f"usage: broken_detector.py {{{','.join(MODES)}}} [pytest arguments ...]")
    import pytest

    if argv[0] == "lax":
        real = evaluation.score_detection

        def score_detection(shape, result, *, tolerance=None):
            out = real(shape, result, tolerance=0.7)
            for m in out["lattices"]:
                m["offset"] = 0.0
            return out

        evaluation.score_detection = score_detection
    else:
        regrid.detect_regularity = pipeline.detect_regularity = broken(argv[0])
    return pytest.main(["-p", "no:cacheprovider", "-o", "addopts=", *argv[1:]])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
