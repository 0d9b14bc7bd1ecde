"""The application subcommands (``regrid regularize|substitute|complete|superres|correspond``).

End-to-end runs on small synthetic sheets (6K vertices, 150 landmarks: the
detection's smallest reliable setting) and the error paths: no grid, missing
or malformed element, bad output path -> non-zero exit, one line on stderr,
no file written.
"""

import json
import os

import numpy as np
import pytest

pytest.importorskip("pymeshlab")

from regrid import synthetic  # noqa: E402
from regrid.filters import REGISTRY, io  # noqa: E402
from regrid.filters.cli import APPLICATIONS, build_parser, main  # noqa: E402
from regrid.mesh import boundary_loops  # noqa: E402
from tests.regrid._app_helpers import cut_holes  # noqa: E402

FAST = ["--n-landmarks", "150", "--quiet"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("apps")
    sheet = synthetic.stamped_sheet(n_vertices=6_000, seed=1)
    io.write_ply(d / "sheet.ply", sheet.V, sheet.F)
    plain = synthetic.stamped_sheet(n_vertices=4_000, seed=2, stamp="none")
    io.write_ply(d / "plain.ply", plain.V, plain.F)
    return d, sheet


def _run(argv, capsys):
    rc = main(argv + FAST)
    return rc, capsys.readouterr().err


def test_application_subcommands_follow_their_declarations(capsys):
    sub = build_parser()._subparsers._group_actions[0].choices
    for cmd, name in APPLICATIONS.items():
        assert cmd in sub and name in REGISTRY
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        out = " ".join(capsys.readouterr().out.split())
        for flag in ("--report", "--figure", "-o OUTPUT.ply" if cmd != "correspond" else "-o A_CORR.ply"):
            assert flag in out
        for p in REGISTRY[name].params:
            if p.name != "target_layer":
                assert "--" + p.name.replace("_", "-") in out


@pytest.mark.slow  # ~6 s with its figure; .ci/run runs it
def test_regularize_writes_ply_report_and_figure(files, tmp_path, capsys):
    d, sheet = files
    out, rep, fig = tmp_path / "r.ply", tmp_path / "r.json", tmp_path / "r.png"
    rc, err = _run(["regularize", str(d / "sheet.ply"), "-o", str(out), "--report", str(rep), "--figure", str(fig)],
                   capsys)
    assert rc == 0, err
    m = io.read_mesh(out)
    assert len(m.V) == len(sheet.V) and np.array_equal(m.F, sheet.F)  # same connectivity
    r = json.loads(rep.read_text())
    assert r["filter"] == "meshing_regularize_elements" and r["result"]["changed_vertices"] > 0.8 * len(sheet.V)
    assert r["result"]["grids"] and fig.stat().st_size > 0
    # an already regular sheet stays where it was: within 5 % of the elevation (RMS)
    assert np.sqrt(np.mean(np.sum((m.V - sheet.V) ** 2, axis=1))) < 0.05 * sheet.elevation


@pytest.mark.slow
def test_substitute_stamp_npy_and_png_elements(files, tmp_path, capsys):
    d, sheet = files
    at_nodes = np.argmin(np.linalg.norm(sheet.flat[:, None] - sheet.nodes_flat[None], axis=2), axis=0)
    detail = lambda V: np.einsum("ij,ij->i", V - sheet.base, sheet.normals)  # noqa: E731
    rc, err = _run(["substitute", str(d / "sheet.ply"), "--element", "stamp:dimple", "-o", str(tmp_path / "s.ply")],
                   capsys)
    assert rc == 0, err
    V = io.read_mesh(tmp_path / "s.ply").V
    # the bumps became dimples of the input's own height (default element_height 0)
    assert np.median(detail(V)[at_nodes]) < -0.8 * sheet.elevation
    # a .npy height image in mesh units, 6 mm wide (a 3 mm radius cap), 0.5 mm high
    x = np.linspace(-3, 3, 61)
    r = np.hypot(*np.meshgrid(x, x))
    img = 0.5 * 0.5 * (1 + np.cos(np.pi * np.minimum(r / 3.0, 1.0)))
    np.save(tmp_path / "cap.npy", img)
    rc, err = _run(["substitute", str(d / "sheet.ply"), "--element", str(tmp_path / "cap.npy"), "--element-size", "6",
                    "-o", str(tmp_path / "n.ply")], capsys)
    assert rc == 0, err
    # peak 0.5 within the sampling error of the mesh at the cap top (edge ~1.1 mm: ~0.05)
    assert abs(np.median(detail(io.read_mesh(tmp_path / "n.ply").V)[at_nodes]) - 0.5) < 0.1
    # the same cap as an 8-bit PNG (grey 255 = element_height)
    from skimage import io as skio

    skio.imsave(tmp_path / "cap.png", np.round(img / img.max() * 255).astype(np.uint8), check_contrast=False)
    rc, err = _run(["substitute", str(d / "sheet.ply"), "--element", str(tmp_path / "cap.png"), "--element-size", "6",
                    "--element-height", "0.5", "-o", str(tmp_path / "p.ply")], capsys)
    assert rc == 0, err
    assert abs(np.median(detail(io.read_mesh(tmp_path / "p.ply").V)[at_nodes]) - 0.5) < 0.1


def test_regularise_is_a_deprecated_alias(files, tmp_path, capsys):
    d, _ = files
    with pytest.warns(DeprecationWarning, match="'regrid regularise' is deprecated; use 'regrid regularize'"):
        rc, err = _run(["regularise", str(d / "plain.ply"), "-o", str(tmp_path / "o.ply")], capsys)
    assert rc == 1 and "no grid found on plain" in err  # the same command underneath


@pytest.mark.parametrize("argv,rc_want,match", [
    (["regularize", "{d}/plain.ply"], 1, r"no grid found on plain"),
    (["superres", "{d}/plain.ply", "--element", "stamp:bump"], 1, r"no grid found on plain"),
    (["substitute", "{d}/sheet.ply", "--element", "{d}/missing.npy"], 2, r"missing\.npy: no such element file"),
    (["superres", "{d}/sheet.ply", "--element", "{d}/fine.ply"], 2, r"fine\.ply: no such element file"),
    (["substitute", "{d}/sheet.ply", "--element", "stamp:star"], 2, r"unknown stamp 'star'"),
    (["substitute", "{d}/sheet.ply", "--element", "{d}/e.txt"], 2, r"unsupported element file extension '\.txt'"),
    (["correspond", "{d}/sheet.ply", "{d}/plain.ply"], 1, r"no grid found on plain"),
    (["complete", "{d}/missing.ply"], 2, r"missing\.ply: no such file"),
])
def test_errors_exit_non_zero_and_write_nothing(files, tmp_path, capsys, argv, rc_want, match):
    d, _ = files
    out = tmp_path / "out"
    out.mkdir()
    argv = [a.format(d=d) for a in argv] + ["-o", str(out / "o.ply"), "--report", str(out / "r.json"),
                                            "--figure", str(out / "f.png")]
    rc, err = _run(argv, capsys)
    assert rc == rc_want
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert __import__("re").search(match, err), err
    assert os.listdir(out) == []


def test_complete_closes_the_holes(tmp_path, capsys):
    intact = synthetic.stamped_sheet(n_vertices=8_000, seed=0)
    V, F, _ = cut_holes(intact, fraction=0.1, n_holes=2, seed=0)
    io.write_ply(tmp_path / "holey.ply", V, F)
    rc, err = _run(["complete", str(tmp_path / "holey.ply"), "-o", str(tmp_path / "c.ply"), "--report",
                    str(tmp_path / "c.json")], capsys)
    assert rc == 0, err
    m = io.read_mesh(tmp_path / "c.ply")
    assert len(boundary_loops(m.F)) == 1 and len(m.V) > len(V)  # only the outer border left, fill refined
    rep = json.loads((tmp_path / "c.json").read_text())["result"]
    assert rep["holes_closed"] == 2 and rep["added_vertices"] == len(m.V) - len(V)
    # the 'filled' attribute the filter documents reaches the PLY: 1 on the filled vertices, 0 on the input's
    filled = m.attributes["filled"]
    assert set(np.unique(filled)) == {0.0, 1.0} and int(filled.sum()) == rep["filled_vertices"]
    assert rep["filled_vertices"] >= rep["added_vertices"]


def test_correspond_writes_corr_and_matches(files, tmp_path, capsys):
    import plyfile

    d, sheet = files
    cone = synthetic.stamped_sheet(n_vertices=6_000, seed=3, stamp="dimple", bend="cone")
    io.write_ply(tmp_path / "cone.ply", cone.V, cone.F)
    rc, err = _run(["correspond", str(d / "sheet.ply"), str(tmp_path / "cone.ply"), "-o", str(tmp_path / "a.ply"),
                    "--report", str(tmp_path / "m.json")], capsys)
    assert rc == 0, err
    corr = plyfile.PlyData.read(tmp_path / "a.ply")["vertex"]["corr"]
    assert corr.dtype == np.int32 and len(corr) == len(sheet.V)
    assert corr.min() >= -1 and corr.max() < len(cone.V) and np.mean(corr >= 0) > 0.8
    res = json.loads((tmp_path / "m.json").read_text())["result"]
    assert res["valid_vertices"] == int(np.sum(corr >= 0))
    nodes = res["nodes"]
    assert len(nodes) >= 0.8 * len(sheet.nodes_flat)
    assert abs(np.linalg.det(np.array(res["match"]["matrix"]))) == 1
    # matched nodes are distinct on both sides
    assert len({tuple(n["target_ij"]) for n in nodes}) == len(nodes)


@pytest.mark.slow  # ~30 s: three detections of a 6K-vertex row
def test_substitute_on_a_frieze_honours_kinds(tmp_path, capsys):
    # a row of 7 bumps: with --kinds lattice there is no grid to work on; with the default kinds
    # (every kind) every element of the row is turned into a dimple
    shape = synthetic.frieze_row(7, n_vertices=6_000, size=(110.0, 50.0))
    src, out, rep = tmp_path / "row.ply", tmp_path / "out.ply", tmp_path / "out.json"
    io.write_ply(src, shape.V, shape.F)
    rc, err = _run(["substitute", str(src), "-o", str(out), "--element", "stamp:dimple", "--kinds", "lattice"], capsys)
    assert rc != 0 and "no grid" in err
    rc, err = _run(["substitute", str(src), "-o", str(out), "--element", "stamp:dimple",
                    "--grid", "0", "--report", str(rep)], capsys)
    assert rc == 0, err
    r = json.loads(rep.read_text())
    assert [g["kind"] for g in r["result"]["grids"]] == ["frieze"] and r["result"]["grids"][0]["elements"] == 7
    V = io.read_mesh(out).V
    centre = np.argmin(np.linalg.norm(shape.flat[:, None] - shape.nodes_flat[None], axis=2), axis=0)
    detail = np.einsum("ij,ij->i", V - shape.base, shape.normals)
    assert np.all(detail[centre] < -0.5 * shape.elevation), detail[centre]
    # asking for a grid that is not there is a clear error
    rc, err = _run(["substitute", str(src), "-o", str(out), "--element", "stamp:dimple", "--kinds", "lattice,frieze",
                    "--grid", "1"], capsys)
    assert rc != 0 and "grid 1 asked for" in err
