"""`regrid detect` on real scans (tests/data/scans, see its NOTICE): meshes as they come from a scanner's
publisher, decimated, with long thin triangles, holes and closed topology."""

import json
import os
import subprocess
import sys

import pytest

from regrid.filters import io

SCANS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "scans")


NAMES = ("mosaic.obj", "hammer_peg.obj", "re_mug.obj")


@pytest.mark.slow  # 18-38 s each on 2 shared cores
@pytest.mark.parametrize("name", NAMES)
def test_detect_on_a_real_scan(tmp_path, name):
    """As a process, at the defaults but a smaller resampling (10K vertices) and 150 landmarks: exit 0
    (these scans raised an internal n_landmarks error in the charts before 2026-12-23),
    a grid or a "no grid" reason in the report, a labelled PLY of the prepared mesh, --prepare auto's
    decision (each of these decimated scans has long thin triangles) in the report."""
    out = subprocess.run([sys.executable, "-m", "regrid.filters", "detect", os.path.join(SCANS, name),
                          "-o", str(tmp_path / "l.ply"), "--report", str(tmp_path / "r.json"),
                          "--target-vertices", "10000", "--n-landmarks", "150", "--quiet"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["grids"] or rep["reason"]
    assert rep["detected"] == bool(rep["grids"])
    assert rep["prepare"]["applied"] is True and "long thin triangles" in rep["prepare"]["why"]
    labelled = io.read_mesh(tmp_path / "l.ply")
    assert len(labelled.V) == rep["prepare"]["vertices_after"] and "label" in labelled.attributes
    assert not [ln for ln in out.stderr.splitlines() if "warning" in ln and not ln.startswith("regrid detect: ")]


@pytest.mark.parametrize("name", NAMES)
def test_auto_prepare_resamples_each_decimated_scan(name):
    """The publishers' decimation left long thin triangles on every scan: --prepare auto resamples them."""
    from regrid.filters.regularity import THIN_SHARE, prepare_decision

    mesh = io.read_mesh(os.path.join(SCANS, name))
    d = prepare_decision(mesh.V, mesh.F, mode="auto")
    assert d["applied"] is True and d["thin_face_share"] > THIN_SHARE and "long thin triangles" in d["why"]


def test_the_scans_are_the_ones_the_notice_names():
    import hashlib

    notice = open(os.path.join(SCANS, "NOTICE")).read()
    assert "CC BY 4.0" in notice
    for name in sorted(f for f in os.listdir(SCANS) if f.endswith(".obj")):
        digest = hashlib.sha256(open(os.path.join(SCANS, name), "rb").read()).hexdigest()
        assert f"{digest}  {name}" in notice, name
