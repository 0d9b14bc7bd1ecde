"""`regrid detect` on real scans (tests/data/scans, see its NOTICE): meshes as they come from a scanner's
publisher, decimated, with long thin triangles, holes and closed topology."""

import json
import os
import subprocess
import sys

import numpy as np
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


@pytest.mark.slow  # ~10-20 s on 2 shared cores
def test_the_keyboards_keypad_is_a_lattice_and_its_staggered_rows_friezes(tmp_path):
    """The scanned keyboard is a closed slab with rounded edges (no crease): split into its flat panels,
    its top is one flattening holding the keys on the standard 19.05 mm pitch. The numeric keypad's keys
    form a square lattice; the main block's rows are each shifted along from the one before by a
    different amount (a half, a quarter key), so they are friezes, one per row. Before 2026-12-24 its
    charts held two or three keys each and it gave no grid; until 2026-12-25 the main block was one
    lattice over its staggered rows. Measured: a lattice of 36 keys and 5 friezes of 8-15 keys at
    18.98-19.03 mm, every labelled vertex on the top."""
    out = subprocess.run([sys.executable, "-m", "regrid.filters", "detect", os.path.join(SCANS, "keyboard.obj"),
                          "-o", str(tmp_path / "l.ply"), "--report", str(tmp_path / "r.json"), "--quiet"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    rep = json.loads((tmp_path / "r.json").read_text())
    assert "flat panels split it" in rep["topology"]["why"]
    lattices = [g for g in rep["grids"] if g["kind"] == "lattice"]
    friezes = [g for g in rep["grids"] if g["kind"] == "frieze"]
    assert len(lattices) == 1 and lattices[0]["elements"] >= 30  # the keypad: 4 x 4 keys and more
    assert 0.0185 <= min(np.linalg.norm(lattices[0]["generators"], axis=1)) <= 0.0196
    assert len(friezes) >= 4 and all(g["elements"] >= 4 for g in friezes)
    t = np.array([g["generators"][0] for g in friezes])
    assert np.all((0.0185 <= np.linalg.norm(t, axis=1)) & (np.linalg.norm(t, axis=1) <= 0.0196))
    unit = t / np.linalg.norm(t, axis=1, keepdims=True)
    assert np.all(np.abs(unit @ unit[0]) >= np.cos(np.radians(2.0)))  # parallel rows
    assert sum(g["elements"] for g in rep["grids"]) >= 80  # of about 100 keys
    labelled = io.read_mesh(tmp_path / "l.ply")
    P = labelled.V - labelled.V.mean(axis=0)
    thin = np.linalg.svd(P, full_matrices=False)[2][2]  # the slab's normal
    h = P @ thin
    on = np.asarray(labelled.attributes["label"]) > 0
    side = np.sign(np.median(h[on]))
    assert np.all(side * h[on] > 0.0)  # the keys' side of the slab only


@pytest.mark.slow  # ~20 s on 2 shared cores
def test_the_keyboards_rows_are_friezes_after_another_remeshing(tmp_path):
    """Remeshed with 5 iterations instead of 6, the main block's lattice over its staggered rows holds
    only 82 % of its element matches on its lattice (each row's keys sit at the row's own phase), under
    the 87.5 % that rejects chance alignments: it gave no grid until that test left such a lattice to
    the frieze search. Measured: 5 friezes of 8-15 keys at 19.04-19.35 mm."""
    out = subprocess.run([sys.executable, "-m", "regrid.filters", "detect", os.path.join(SCANS, "keyboard.obj"),
                          "-o", str(tmp_path / "l.ply"), "--report", str(tmp_path / "r.json"), "--iterations", "5",
                          "--quiet"], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    friezes = [g for g in json.loads((tmp_path / "r.json").read_text())["grids"] if g["kind"] == "frieze"]
    assert len(friezes) >= 4 and sum(g["elements"] for g in friezes) >= 50
    t = np.array([g["generators"][0] for g in friezes])
    assert np.all((0.0185 <= np.linalg.norm(t, axis=1)) & (np.linalg.norm(t, axis=1) <= 0.0196))


def _outer_wall(V, F, half_angle_deg):
    """The faces of a bowl's outer wall (normals pointing away from the axis) within `half_angle_deg` of
    +x around the axis, in the bowl's principal frame (the axis is its thinnest direction), their largest
    component: (V', F')."""
    from regrid.mesh import face_normals, largest_component

    P = V - V.mean(axis=0)
    P = P @ np.linalg.svd(P, full_matrices=False)[2].T
    axis = int(np.argmin(np.ptp(P, axis=0)))
    a, b = [k for k in range(3) if k != axis]
    centre = P[F].mean(axis=1)
    radial = centre[:, [a, b]] / np.linalg.norm(centre[:, [a, b]], axis=1, keepdims=True)
    N = face_normals(P, F)
    outward = N[:, a] * radial[:, 0] + N[:, b] * radial[:, 1]
    around = np.degrees(np.abs(np.arctan2(radial[:, 1], radial[:, 0])))
    Fs = F[(outward > 0.3) & (around < half_angle_deg)]
    used, Fs = np.unique(Fs, return_inverse=True)
    Vs, Fs = P[used], Fs.reshape(-1, 3)
    keep = largest_component(Fs, len(Vs))
    Fs = Fs[keep[Fs].all(axis=1)]
    used, Fs = np.unique(Fs, return_inverse=True)
    return Vs[used], Fs.reshape(-1, 3)


@pytest.mark.slow  # ~40 s on 2 shared cores
def test_the_bead_bowls_wall_cut_open_is_one_near_regular_grid():
    """The bead bowl's flared outer wall, 200 degrees of it cut open and prepared as the CLI does (50K
    vertices): its faint beads (~0.3 mm) drift by a fifth along a row and turn with the developed cone.
    Found on the descriptor's detail band (the curvature drowns them in the descriptor; before
    2026-12-24: no repeat at all): one grid (measured: 360 beads, generators 5.55 / 5.10 mm, turning
    72 degrees across the wall). Cut with ~400 more faces at the rim and foot (every face whose corners
    are on the wall), it finds none: the wall's edges still matter."""
    import pymeshlab

    from regrid import detect_regularity
    from regrid.filters.meshset import current_arrays
    from regrid.filters.regularity import meshing_prepare_scan

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(os.path.join(SCANS, "beadbowl.obj"))
    meshing_prepare_scan(ms, prepare="auto", reconstruct=False, target_vertices=50_000,
                         min_component_diameter=10.0, iterations=6)
    V, F = current_arrays(ms)
    Vw, Fw = _outer_wall(V, F, 100.0)
    result = detect_regularity(Vw, Fw)
    assert result.detected and result.parameters["descriptor_band"] == "detail"
    sizes = sorted((len(g.ij) for g in result.grids), reverse=True)
    assert sizes[0] >= 250 and (len(sizes) == 1 or sizes[1] <= 0.1 * sizes[0])
    big = max(result.grids, key=lambda g: len(g.ij))
    assert np.all((np.linalg.norm(big.generators, axis=1) > 0.004) & (np.linalg.norm(big.generators, axis=1) < 0.007))


@pytest.mark.slow  # ~25 s on 2 shared cores
def test_the_file_sorters_dividers_are_one_frieze_of_five(tmp_path):
    """The scanned file sorter: 5 arched dividers standing on a closed base, ~57 mm apart. They are parts of
    their own (thin against the base), no relief: the frieze comes from the parts stage. Before
    2026-12-25 it gave no grid. Measured: one frieze of 5, pitch 57.8 mm, gaps 56.5-58.8 mm, each divider
    ~3,000 of the prepared mesh's vertices, the base unlabelled."""
    out = subprocess.run([sys.executable, "-m", "regrid.filters", "detect", os.path.join(SCANS, "file_sorter.obj"),
                          "-o", str(tmp_path / "l.ply"), "--report", str(tmp_path / "r.json"), "--quiet"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    rep = json.loads((tmp_path / "r.json").read_text())
    assert [(g["kind"], g["source"], g["elements"]) for g in rep["grids"]] == [("frieze", "parts", 5)]
    g = rep["grids"][0]
    assert 0.052 <= g["generator_lengths"][0] <= 0.062  # ~57 mm
    assert max(abs(x / g["generator_lengths"][0] - 1) for x in g["gaps"]) <= 0.12
    labelled = io.read_mesh(tmp_path / "l.ply")
    label = np.asarray(labelled.attributes["label"])
    assert sorted(np.unique(label[label > 0])) == [1, 2, 3, 4, 5]
    counts = np.bincount(label[label > 0])[1:]
    assert counts.min() >= 0.8 * counts.max()  # five alike dividers
    # the base (everything else, most of the mesh) is unlabelled
    assert np.count_nonzero(label <= 0) > 0.5 * len(label)


def _scan_cloud(tmp_path, name, n_points=60_000):
    """The scan as a scanner's point cloud: about `n_points` evenly spaced points on it, no faces, no normals."""
    from regrid.synthetic import scan_points

    mesh = io.read_mesh(os.path.join(SCANS, name))
    P = scan_points(mesh.V, mesh.F, n_points=n_points, seed=0)
    path = tmp_path / (os.path.splitext(name)[0] + ".cloud.ply")
    io.write_ply(path, P, np.zeros((0, 3), np.int64))
    return path, len(P)


def _detect_cloud(tmp_path, cloud):
    out = subprocess.run([sys.executable, "-m", "regrid.filters", "detect", str(cloud), "--reconstruct",
                          "-o", str(tmp_path / "l.ply"), "--report", str(tmp_path / "r.json"), "--quiet"],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return json.loads((tmp_path / "r.json").read_text())


@pytest.mark.slow  # ~15 s on 2 shared cores
def test_the_file_sorter_as_a_point_cloud_gives_its_frieze_of_five(tmp_path):
    """Issue 19, point clouds: the file sorter sampled as 61,718 points (no faces) and rebuilt by ball
    pivoting (--reconstruct) gives the frieze of its mesh: measured one frieze of 5 parts at 57.5 mm (the
    mesh: 57.8 mm). The rebuilt mesh (114,995 faces) has long thin triangles where two points fell
    close, so --prepare auto resamples it, as it does a decimated scan."""
    cloud, n = _scan_cloud(tmp_path, "file_sorter.obj")
    rep = _detect_cloud(tmp_path, cloud)
    rec = rep["reconstruction"]
    assert rec["method"] == "ball pivoting" and rec["points"] == n and rec["normals_computed"] is True
    assert [(g["kind"], g["source"], g["elements"]) for g in rep["grids"]] == [("frieze", "parts", 5)]
    assert 0.052 <= rep["grids"][0]["generator_lengths"][0] <= 0.062
    assert rep["prepare"]["applied"] is True and "long thin triangles" in rep["prepare"]["why"]
    labelled = io.read_mesh(tmp_path / "l.ply")
    assert len(labelled.V) == rep["prepare"]["vertices_after"]
    label = np.asarray(labelled.attributes["label"])
    assert sorted(np.unique(label[label > 0])) == [1, 2, 3, 4, 5]


@pytest.mark.slow  # ~15 s on 2 shared cores
def test_a_plain_mug_as_a_point_cloud_gives_no_grid(tmp_path):
    cloud, _ = _scan_cloud(tmp_path, "re_mug.obj")
    rep = _detect_cloud(tmp_path, cloud)
    assert rep["detected"] is False and not rep["grids"] and rep["reason"]
    assert np.all(np.asarray(io.read_mesh(tmp_path / "l.ply").attributes["label"]) <= 0)
