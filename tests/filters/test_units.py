"""No absolute length in the detection or the shipped scripts: one scan in mm, m and inches gives the
same labels, and generators scaled by the unit factor."""

import glob
import json
import os

import numpy as np
import pytest

from regrid import detect_regularity, synthetic
from regrid.filters import io
from regrid.filters.cli import main

SCRIPTS = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "..", "..", "meshlab_scripts", "*.mlx")))
#: Mesh units per millimetre.
UNITS = {"mm": 1.0, "m": 1e-3, "in": 1.0 / 25.4}


@pytest.fixture(scope="module")
def scan():
    """A stamped sheet in mm, with a tiny floating piece (what cleaning removes) 20 mm beyond its edge."""
    shape = synthetic.make("square", n_vertices=4000)
    V, F = shape.V, shape.F
    corner = V.max(axis=0) + [20.0, 20.0, 0.0]
    piece = corner + np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0]])
    return np.vstack([V, piece]), np.vstack([F, [[len(V), len(V) + 1, len(V) + 2]]]), shape


def _generators(report):
    return [np.array(g["generators"]) for g in report.get("grids", [])]


def test_detection_is_unit_free(scan):
    _, _, shape = scan
    results = {u: detect_regularity(shape.V * k, shape.F, n_landmarks=150) for u, k in UNITS.items()}
    assert results["mm"].detected
    for unit, k in UNITS.items():
        r = results[unit]
        np.testing.assert_array_equal(r.labels, results["mm"].labels, err_msg=unit)
        for g, g_mm in zip(r.grids, results["mm"].grids):
            np.testing.assert_allclose(g.generators, k * g_mm.generators, rtol=1e-6, err_msg=unit)


def _has_piece(mesh, V):
    """Whether the floating piece (beyond the sheet's x extent) is still in the output."""
    return bool(mesh.V[:, 0].max() > V[:-3, 0].max() * 1.0001 + 1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("script", SCRIPTS, ids=os.path.basename)
def test_shipped_scripts_are_unit_free(scan, script, tmp_path):
    """Every script gives the same output in every unit: the same labels and the generators scaled by the
    unit factor; a script that resamples (MeshLab's remeshing is not bit-reproducible across scales) the
    same vertex count within 1 % and the scaled bounding box; the cleaning script drops the piece in all."""
    V, F, shape = scan
    cleans = "Regularity: Prepare Scan" in open(script).read()  # the others do not drop pieces: no piece
    if not cleans:
        V, F = shape.V, shape.F
    out = {}
    for unit, k in UNITS.items():
        io.write_ply(tmp_path / f"{unit}.ply", V * k, F)
        assert main(["run", script, str(tmp_path / f"{unit}.ply"), "-o", str(tmp_path / f"{unit}_out.ply"),
                     "--report", str(tmp_path / f"{unit}.json"), "--quiet"]) == 0
        out[unit] = (io.read_mesh(tmp_path / f"{unit}_out.ply"), json.loads((tmp_path / f"{unit}.json").read_text()))
    mesh_mm, rep_mm = out["mm"]
    resampled = len(mesh_mm.V) not in (len(V), len(V) - 3)
    for unit, k in UNITS.items():
        mesh, rep = out[unit]
        if cleans:
            assert not _has_piece(mesh, V * k), unit  # 3.5 % of the diagonal, whatever the unit
        if resampled:
            assert abs(len(mesh.V) - len(mesh_mm.V)) <= 0.01 * len(mesh_mm.V), unit
            box, box_mm = (np.ptp(m.V, axis=0) for m in (mesh, mesh_mm))
            np.testing.assert_allclose(box, k * box_mm, rtol=1e-3, err_msg=unit)
            continue
        assert np.array_equal(mesh.F, mesh_mm.F), unit
        np.testing.assert_allclose(mesh.V, k * mesh_mm.V, rtol=1e-5, atol=1e-6 * k, err_msg=unit)
        np.testing.assert_array_equal(mesh.attributes["label"], mesh_mm.attributes["label"], err_msg=unit)
        assert len(_generators(rep)) == len(_generators(rep_mm)) >= 1
        for g, g_mm in zip(_generators(rep), _generators(rep_mm)):
            np.testing.assert_allclose(g, k * g_mm, rtol=1e-5, err_msg=unit)
