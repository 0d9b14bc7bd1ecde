"""The ``regrid`` command: help/docs consistency, error paths, end-to-end runs of the real pipeline."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from regrid import synthetic
from regrid.filters import REGISTRY, io
from regrid.filters.cli import build_parser, main

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SCRIPTS = os.path.join(ROOT, "meshlab_scripts")
FAST = ["--n-landmarks", "150", "--quiet"]


def _help(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def _subcommands():
    return sorted(build_parser()._subparsers._group_actions[0].choices)


def test_console_script_help():
    out = subprocess.run([sys.executable, "-m", "regrid.filters", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for cmd in ("detect", "synth", "demo", "filters", "apply", "run", "batch", "export-mlx", "docs"):
        assert cmd in out.stdout


def test_console_entry_is_main_with_the_collector_frozen(tmp_path):
    # the installed script and `python -m regrid.filters` run console(): main's exit
    # status and output, with the objects of the imports frozen out of the collector
    import tomllib

    with open(Path(__file__).parents[2] / "pyproject.toml", "rb") as f:
        assert tomllib.load(f)["project"]["scripts"]["regrid"] == "regrid.filters.cli:console"
    code = ("import gc, sys\nfrom regrid.filters.cli import console\n"
            "status = console(sys.argv[1:])\nprint('frozen', gc.get_freeze_count())\nsys.exit(status)")
    out = subprocess.run([sys.executable, "-c", code, "synth", "square", "-o", str(tmp_path / "s.ply"),
                          "--n-vertices", "2000"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.split("frozen")[-1]) > 10_000 and (tmp_path / "s.ply").is_file()
    bad = subprocess.run([sys.executable, "-c", code, "detect", str(tmp_path / "missing.ply"),
                          "-o", str(tmp_path / "o.ply")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "missing.ply" in bad.stderr


@pytest.mark.parametrize("cmd", ["detect", "synth", "demo", "filters", "docs", "run", "batch", "export-mlx", "apply",
                                 "view"])
def test_every_subcommand_has_help(cmd, capsys):
    assert cmd in _subcommands()
    out = _help([cmd], capsys)
    assert "usage: regrid " + cmd in out


@pytest.mark.parametrize("name", list(REGISTRY))
def test_apply_help_lists_every_param_as_in_docs(name, capsys):
    """Every param under its group's heading, the groups in the order of GROUPS, in --help as in the docs."""
    out = _help(["apply", name], capsys)
    doc = open(os.path.join(ROOT, "docs", "filters.md")).read()
    section = doc.split(f"## `{name}`\n")[1].split("\n## ")[0]
    headings = [out.index(f"\n{g} parameters:\n") for g, _ in REGISTRY[name].params_by_group()]
    assert headings == sorted(headings)
    for (group, params), start, end in zip(REGISTRY[name].params_by_group(), headings, headings[1:] + [len(out)]):
        for p in params:
            flag = "--" + p.name.replace("_", "-")
            assert out.find(flag, start, end) > 0, f"{flag} not under '{group} parameters'"
            assert p.help.split(";")[0][:30] in " ".join(out.split())
            assert f"| {group} | `{p.name}` | `{flag}` |" in section
            if p.optional:
                assert f"{flag} {p.type_name.upper() if p.type_name != 'percentage' else 'PERCENT'}|auto" in out


def test_detect_help_has_detect_params(capsys):
    out = _help(["detect"], capsys)
    for flag in ("--n-landmarks", "--seed", "--report", "--figure", "--quiet", "--debug", "--prepare",
                 "--no-prepare", "--target-vertices", "--export-mlx"):
        assert flag in out


def test_docs_are_current(tmp_path):
    from regrid.filters import docs

    assert open(os.path.join(ROOT, "docs", "filters.md")).read() == docs.markdown(), \
        "docs/filters.md is stale: run `regrid docs`"
    assert main(["docs", "-o", str(tmp_path / "f.md"), "--quiet"]) == 0
    assert (tmp_path / "f.md").read_text() == docs.markdown()


def test_filters_lists_every_filter_and_param(capsys):
    assert main(["filters"]) == 0
    out = capsys.readouterr().out
    for f in REGISTRY.values():
        assert f.name in out and f.label in out
        for p in f.params:
            assert f"    {p.name} : " in out
    assert main(["filters", "--markdown"]) == 0
    assert capsys.readouterr().out.startswith("# regrid filter reference")


@pytest.mark.parametrize("make,match", [
    (lambda d: d / "missing.ply", r"missing\.ply: no such file\."),
    (lambda d: _w(d / "m.txt", "x"), r"m\.txt: unsupported mesh file extension '\.txt'"),
    (lambda d: _w(d / "t.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 10\nproperty float x\n"
                              "property float y\nproperty float z\nend_header\n\x00\x01"),
     r"t\.ply: unreadable or truncated PLY file"),
    (lambda d: _cloud(d), r"c\.ply: mesh has 0 faces \(a point cloud\)"),
    (lambda d: _nan(d), r"n\.ply: 1 of 3 vertices have NaN"),
    (lambda d: _w(d / "e.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                              "property float z\nend_header\n"), r"e\.ply: mesh has 0 vertices"),
])
def test_detect_input_errors_exit_2_without_output(tmp_path, capsys, make, match):
    inp = make(tmp_path)
    out = tmp_path / "out" / "o.ply"
    out.parent.mkdir()
    rc = main(["detect", str(inp), "-o", str(out), "--report", str(tmp_path / "out" / "r.json")] + FAST)
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert __import__("re").search(match, err), err
    assert os.listdir(out.parent) == []


def test_wrong_output_extension_and_bad_param(tmp_path, capsys, plate):
    V, F = plate
    io.write_ply(tmp_path / "p.ply", V, F)
    assert main(["detect", str(tmp_path / "p.ply"), "-o", str(tmp_path / "o.obj")] + FAST) == 2
    assert "o.obj: unsupported output mesh extension '.obj'" in capsys.readouterr().err
    assert main(["detect", str(tmp_path / "p.ply"), "-o", str(tmp_path / "o.ply"), "--n-landmarks", "x"]) == 2
    assert "The 'n_landmarks' parameter of compute_regularity_labels_per_vertex must be an int" \
        in capsys.readouterr().err
    assert not (tmp_path / "o.ply").exists()
    _w(tmp_path / "bad.mlx", "<FilterScript><oops></FilterScript>")
    assert main(["run", str(tmp_path / "bad.mlx"), str(tmp_path / "p.ply"), "-o", str(tmp_path / "o.ply")]) == 2
    assert "bad.mlx: not a valid XML file" in capsys.readouterr().err
    assert not (tmp_path / "o.ply").exists()


def test_debug_shows_traceback(tmp_path, capsys):
    assert main(["detect", str(tmp_path / "missing.ply"), "-o", str(tmp_path / "o.ply"), "--debug"]) == 2
    assert "Traceback" in capsys.readouterr().err


def test_synth_writes_mesh_and_truth(tmp_path, capsys):
    assert main(["synth", "square", "-o", str(tmp_path / "s.ply"), "--truth", str(tmp_path / "t.json"),
                 "--n-vertices", "3000", "--quiet"]) == 0
    m = io.read_mesh(tmp_path / "s.ply")
    truth = json.loads((tmp_path / "t.json").read_text())
    assert abs(len(m.V) - 3000) < 0.2 * 3000 and truth["name"] == "square"
    assert main(["synth", "squar", "-o", str(tmp_path / "x.ply")]) == 2
    assert "did you mean 'square'" in capsys.readouterr().err
    # a parts family: a rack of posts, its truth one lattice of every post
    assert main(["synth", "parts_lattice_family", "--seed", "1", "-o", str(tmp_path / "p.ply"), "--truth",
                 str(tmp_path / "p.json"), "--n-vertices", "4000", "--quiet"]) == 0
    (rack,) = json.loads((tmp_path / "p.json").read_text())["lattices"]
    assert rack["kind"] == "lattice" and len(io.read_mesh(tmp_path / "p.ply").V) > 3000


def _w(path, text):
    path.write_text(text)
    return path


def _cloud(d):
    io.write_ply(d / "c.ply", np.random.default_rng(0).random((10, 3)), np.zeros((0, 3), int))
    return d / "c.ply"


def _nan(d):
    V = np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]])
    io.write_ply(d / "n.ply", V, np.array([[0, 1, 2]]), normals=np.zeros((3, 3)))
    return d / "n.ply"


# ---------------------------------------------------------- end to end (real pipeline)
@pytest.fixture(scope="module")
def detected(square_mesh, tmp_path_factory):
    """One real `regrid detect` run on the ~10K-vertex 'square' shape, shared by the tests below."""
    path, shape = square_mesh
    out = tmp_path_factory.mktemp("detect")
    rc = main(["detect", str(path), "-o", str(out / "l.ply"), "--report", str(out / "r.json"),
               "--figure", str(out / "stages.png"), "--export-mlx", str(out / "d.mlx")] + FAST)
    return rc, out, path, shape


def test_detect_end_to_end(detected):
    rc, out, path, shape = detected
    assert rc == 0
    m = io.read_mesh(out / "l.ply")
    labels = m.attributes["label"]
    assert len(labels) == len(shape.V)
    np.testing.assert_array_equal(m.attributes["quality"], labels)
    rep = json.loads((out / "r.json").read_text())
    assert set(rep) == {"version", "input", "grids", "topology", "timings", "parameters", "prepare", "detected",
                        "reason"}
    assert rep["detected"] is True and rep["reason"] == ""
    assert rep["version"] == 1
    assert rep["input"] == {"path": str(path), "vertices": len(shape.V), "faces": len(shape.F)}
    # a well-shaped 10K sheet is left as it is by --prepare auto (the default), and the report says why
    assert rep["prepare"]["mode"] == "auto" and rep["prepare"]["applied"] is False
    assert rep["prepare"]["why"].startswith("well sampled: mean edge")
    assert rep["prepare"]["vertices_before"] == rep["prepare"]["vertices_after"] == len(shape.V)
    assert "total" in rep["timings"] and rep["parameters"]["n_landmarks"] == 150
    n_truth = len(shape.truth()["nodes_flat"])
    assert len(rep["grids"]) >= 1
    g = rep["grids"][0]
    assert set(g) >= {"generators", "generator_lengths", "angle_deg", "confidence", "nodes", "elements"}
    assert set(g["nodes"][0]) >= {"ij", "uv", "xyz", "vertex", "score"}
    # the square lattice has |t1| = |t2| = 10 mm at 90 degrees (synthetic.make docs); 5 % tolerance
    assert np.allclose(sorted(g["generator_lengths"]), [10, 10], rtol=0.05)
    assert abs(g["angle_deg"] - 90) < 5
    # at least half the bumps become elements, each a distinct label in the PLY
    assert g["elements"] >= n_truth // 2 and len(np.unique(labels[labels > 0])) == g["elements"]
    assert (out / "stages.png").stat().st_size > 1000
    assert sorted(os.listdir(out)) == ["d.mlx", "l.ply", "r.json", "stages.png"]   # no temp files left


def test_exported_mlx_reproduces_labels(detected, tmp_path):
    rc, out, path, _ = detected
    assert rc == 0
    assert main(["run", str(out / "d.mlx"), str(path), "-o", str(tmp_path / "again.ply"), "--quiet"]) == 0
    a = io.read_mesh(out / "l.ply").attributes["label"]
    b = io.read_mesh(tmp_path / "again.ply").attributes["label"]
    np.testing.assert_array_equal(a, b)


def test_scripts_lists_every_shipped_script(capsys):
    assert main(["scripts"]) == 0
    lines = capsys.readouterr().out.splitlines()
    shipped = sorted(f[:-4] for f in os.listdir(SCRIPTS) if f.endswith(".mlx"))
    assert [ln.split()[0] for ln in lines] == shipped
    assert all(len(ln.split()) > 2 for ln in lines)               # each with its header's description
    assert main(["scripts", "--paths"]) == 0
    paths = [ln.split()[1] for ln in capsys.readouterr().out.splitlines()]
    assert [os.path.realpath(p) for p in paths] == [os.path.realpath(os.path.join(SCRIPTS, n + ".mlx"))
                                                     for n in shipped]


def test_run_refuses_an_unknown_script_name_listing_the_shipped(tmp_path, capsys):
    io.write_ply(tmp_path / "m.ply", np.eye(3), np.array([[0, 1, 2]]))
    assert main(["run", "detekt", str(tmp_path / "m.ply"), "-o", str(tmp_path / "o.ply")]) == 2
    err = capsys.readouterr().err
    assert "detekt" in err and "detect_noisy" in err and "regrid scripts" in err
    assert not (tmp_path / "o.ply").exists()


def test_shipped_detect_script(detected, tmp_path):
    _, out, path, shape = detected
    # by name, as `regrid scripts` lists it: the shipped meshlab_scripts/detect.mlx
    assert main(["run", "detect", str(path), "-o", str(tmp_path / "d.ply"),
                 "--report", str(tmp_path / "r.json"), "--quiet"]) == 0
    labels = io.read_mesh(tmp_path / "d.ply").attributes["label"]
    n_truth = len(shape.truth()["nodes_flat"])
    assert len(np.unique(labels[labels > 0])) >= n_truth // 2      # header: labels 1..N on the bumps
    rep = json.loads((tmp_path / "r.json").read_text())
    assert [s["kind"] for s in rep["steps"]] == ["meshlab", "meshlab", "regrid"]
    assert os.path.realpath(rep["script"]) == os.path.realpath(os.path.join(SCRIPTS, "detect.mlx"))


@pytest.mark.slow
def test_shipped_noisy_script(tmp_path):
    # the noise level: normal noise with std 0.7 x the bump elevation
    shape = synthetic.make("gaussian_noise", n_vertices=30_000)
    io.write_ply(tmp_path / "n.ply", shape.V, shape.F)
    assert main(["run", os.path.join(SCRIPTS, "detect_noisy.mlx"), str(tmp_path / "n.ply"),
                 "-o", str(tmp_path / "o.ply"), "--report", str(tmp_path / "r.json"), "--quiet"]) == 0
    labels = io.read_mesh(tmp_path / "o.ply").attributes["label"]
    # header: at least 80 % of the true bumps labelled, the lattice within 5 %
    assert len(np.unique(labels[labels > 0])) >= 0.8 * len(shape.nodes_flat)
    grid = json.loads((tmp_path / "r.json").read_text())["grids"][0]
    np.testing.assert_allclose(sorted(grid["generator_lengths"]), [10.0, 10.0], rtol=0.05)


def test_shipped_clean_resample_script(tmp_path, plate):
    V, F = plate
    # a raw scan: duplicated vertices, an unreferenced vertex and a tiny floating piece
    V2 = np.vstack([V, V[:5], [[100, 100, 100]], [[50, 50, 0], [50.5, 50, 0], [50, 50.5, 0]]])
    F2 = np.vstack([F, [[len(V) + 6, len(V) + 7, len(V) + 8]]])
    io.write_ply(tmp_path / "raw.ply", V2, F2)
    assert main(["run", os.path.join(SCRIPTS, "clean_resample.mlx"), str(tmp_path / "raw.ply"),
                 "-o", str(tmp_path / "c.ply"), "--report", str(tmp_path / "r.json"), "--quiet"]) == 0
    m = io.read_mesh(tmp_path / "c.ply")
    assert abs(len(m.V) - 20000) <= 0.15 * 20000                  # header: 20000 within 15 %
    assert m.V[:, 0].max() < 41                                  # far piece and stray vertex gone
    assert len(np.unique(m.F)) == len(m.V)                       # nothing unreferenced


def test_batch_with_a_failing_file_and_skip(detected, tmp_path, capsys):
    _, _, path, _ = detected
    src = tmp_path / "in"
    src.mkdir()
    os.symlink(path, src / "a.ply")
    (src / "broken.ply").write_text("ply\ngarbage")
    out = tmp_path / "out"
    rc = main(["batch", str(src), "-o", str(out), "--script", os.path.join(SCRIPTS, "detect.mlx")] + ["--quiet"])
    assert rc == 1                                               # one failed, the other finished
    summary = json.loads((out / "summary.json").read_text())
    status = {os.path.basename(r["input"]): r["status"] for r in summary["files"]}
    assert status == {"a.ply": "ok", "broken.ply": "failed"}
    assert sorted(os.listdir(out)) == ["a.json", "a.ply", "a.thumb.png", "index.html", "summary.json"]
    mtime = os.stat(out / "a.ply").st_mtime_ns
    main(["batch", str(src), "-o", str(out), "--quiet"])
    summary = json.loads((out / "summary.json").read_text())
    assert {os.path.basename(r["input"]): r["status"] for r in summary["files"]}["a.ply"] == "skipped"
    assert os.stat(out / "a.ply").st_mtime_ns == mtime


@pytest.mark.slow
def test_batch_in_parallel_processes(detected, tmp_path):
    """--jobs 2: files are spread over worker processes; results equal the serial run's."""
    _, _, path, _ = detected
    src = tmp_path / "in"
    src.mkdir()
    for name in ("a.ply", "b.ply"):
        os.symlink(path, src / name)
    (src / "broken.ply").write_text("ply\ngarbage")
    out = tmp_path / "out"
    rc = main(["batch", str(src), "-o", str(out), "--jobs", "2", "--n-landmarks", "150", "--quiet"])
    assert rc == 1
    summary = json.loads((out / "summary.json").read_text())
    status = {os.path.basename(r["input"]): r["status"] for r in summary["files"]}
    assert status == {"a.ply": "ok", "b.ply": "ok", "broken.ply": "failed"}
    la = io.read_mesh(out / "a.ply").attributes["label"]
    lb = io.read_mesh(out / "b.ply").attributes["label"]
    assert la.max() > 0 and np.array_equal(la, lb)               # same input, same seed: same labels


# ------------------------------------------------ the detect path without MeshLab
_MODULES = r"""
import json, sys
from regrid.filters.cli import main
rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, **{m: m in sys.modules for m in ("pymeshlab", "matplotlib", "plyfile")}}))
"""


def _modules_after(argv):
    out = subprocess.run([sys.executable, "-c", _MODULES] + [str(a) for a in argv], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_detect_does_not_import_pymeshlab(tmp_path):
    # 6000 vertices: well sampled, so --prepare auto (the default) leaves it to the arrays path
    shape = synthetic.make("square", n_vertices=6000)
    io.write_ply(tmp_path / "s.ply", shape.V, shape.F)
    base = ["detect", tmp_path / "s.ply", "-o", tmp_path / "l.ply", "--n-landmarks", "100", "--quiet"]
    plain = _modules_after(base + ["--report", tmp_path / "r.json", "--export-mlx", tmp_path / "d.mlx"])
    assert plain == {"rc": 0, "pymeshlab": False, "matplotlib": False, "plyfile": False}
    # the same check sees MeshLab when a MeshLab filter runs, matplotlib when a figure is drawn
    prepared = _modules_after(base + ["--prepare", "--target-vertices", "auto"])
    assert prepared["rc"] == 0 and prepared["pymeshlab"] and not prepared["matplotlib"]
    figure = _modules_after(base + ["--figure", tmp_path / "f.png"])
    assert figure["rc"] == 0 and figure["matplotlib"] and not figure["pymeshlab"]


def _vertex_table(path):
    from regrid.filters import ply

    return ply.read(path)[0]


@pytest.mark.parametrize("name", [n if n in ("square", "plain") else pytest.param(n, marks=pytest.mark.slow)
                                  for n in synthetic.NAMES])
def test_detect_writes_what_the_meshset_filter_writes(tmp_path, name):
    """`regrid detect` (arrays) against "Detect and Label" on a MeshSet (`regrid apply`, the former path):
    the same vertices, faces, labels, grids, quality, colours, u, v and descriptor; the input's normals."""
    shape = synthetic.make(name, n_vertices=6000)
    io.write_ply(tmp_path / "in.ply", shape.V, shape.F)
    opts = ["--n-landmarks", "150", "--quiet"]
    assert main(["apply", "compute_regularity_labels_per_vertex", str(tmp_path / "in.ply"),
                 "-o", str(tmp_path / "meshset.ply")] + opts) == 0
    # the same input on both paths: `detect` would resample a coarse mesh (--prepare auto)
    assert main(["detect", str(tmp_path / "in.ply"), "-o", str(tmp_path / "arrays.ply"), "--prepare", "off"]
                + opts) == 0
    a, b, given = (_vertex_table(tmp_path / f) for f in ("meshset.ply", "arrays.ply", "in.ply"))
    np.testing.assert_array_equal(a["face"]["vertex_indices"], b["face"]["vertex_indices"])
    assert list(a["vertex"]) == list(b["vertex"])
    for prop in a["vertex"]:
        if prop not in ("nx", "ny", "nz"):                          # MeshLab recomputes normals, unnormalised
            np.testing.assert_array_equal(a["vertex"][prop], b["vertex"][prop], err_msg=prop)
        else:
            np.testing.assert_array_equal(b["vertex"][prop], given["vertex"][prop], err_msg=prop)
    if name in ("square", "plain"):
        assert (b["vertex"]["label"].max() > 0) == (name == "square")


def test_detect_without_normals_or_colours(tmp_path):
    """A bare PLY (x, y, z, faces): unit normals; --no-color-by-label keeps MeshLab's default white."""
    import plyfile

    shape = synthetic.make("square", n_vertices=3000)
    vert = np.empty(len(shape.V), dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    vert["x"], vert["y"], vert["z"] = shape.V.T
    face = np.empty(len(shape.F), dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = shape.F
    plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex"),
                     plyfile.PlyElement.describe(face, "face")]).write(str(tmp_path / "bare.ply"))
    assert main(["detect", str(tmp_path / "bare.ply"), "-o", str(tmp_path / "l.ply"), "--no-color-by-label",
                 "--n-landmarks", "100", "--prepare", "off", "--quiet"]) == 0
    m = io.read_mesh(tmp_path / "l.ply")
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-6)
    assert np.all(m.colors == 255) and m.attributes["label"].max() > 0


def test_demo_writes_what_the_readme_lists(tmp_path, capsys):
    """`regrid demo` (the README's first command) on a small sheet: every file it lists, a detected grid."""
    out = tmp_path / "demo_out"
    assert main(["demo", str(out), "--n-vertices", "6000", "--n-landmarks", "150"]) == 0
    assert sorted(os.listdir(out)) == ["detect.mlx", "report.json", "square.ply", "square_labels.ply",
                                      "square_truth.json", "stages.png"]
    rep = json.loads((out / "report.json").read_text())
    assert rep["grids"] and rep["grids"][0]["elements"] > 0
    assert io.read_mesh(out / "square_labels.ply").attributes["label"].max() > 0
    assert "elements found" in capsys.readouterr().err


def test_batch_help_lists_the_cluster_and_page_options(capsys):
    out = _help(["batch"], capsys)
    for flag in ("--scheduler", "--figures", "--views", "--jobs", "--force"):
        assert flag in out
    assert "regrid[dask]" in out



def test_first_run_notice_only_without_compiled_kernels(tmp_path, monkeypatch, capsys):
    """The first run after install compiles the numba kernels: one line says so; none once they are cached."""
    import argparse

    from regrid.filters import cli as cli_module

    assert not cli_module._compiled_kernels_cached([str(tmp_path)])
    cached = tmp_path / "regrid" / "__pycache__" / "geodesic_march.distances_parallel-12.py311.nbi"
    cached.parent.mkdir(parents=True)
    cached.write_bytes(b"")
    assert cli_module._compiled_kernels_cached([str(tmp_path)])
    for cached_now, quiet, says in ((False, False, True), (True, False, False), (False, True, False)):
        monkeypatch.setattr(cli_module, "_compiled_kernels_cached", lambda roots=None, c=cached_now: c)
        cli_module._first_run_notice(argparse.Namespace(quiet=quiet))
        assert ("compiling the numba kernels" in capsys.readouterr().err) == says


# ------------------------------------------- --prepare auto|on|off, --reconstruct, all or nothing, warnings
def test_prepare_takes_auto_on_off_and_the_old_flags():
    parse = build_parser().parse_args
    base = ["detect", "in.ply", "-o", "o.ply"]
    assert parse(base).prepare is None                              # left out: the declared default, auto
    assert REGISTRY["meshing_prepare_scan"].param_map["prepare"].default == "auto"
    for extra, want in ((["--prepare"], "on"), (["--no-prepare"], "off"), (["--prepare", "auto"], "auto"),
                        (["--prepare", "on"], "on"), (["--prepare", "off"], "off")):
        assert parse(base + extra).prepare == want, extra
    for cmd in (["batch", "d", "-o", "o"], ["export-mlx", "in.ply", "-o", "x.mlx"]):
        assert parse(cmd + ["--prepare"]).prepare == "on" and parse(cmd + ["--no-prepare"]).prepare == "off"


def test_prepare_rejects_other_values(tmp_path, capsys):
    assert main(["detect", str(tmp_path / "in.ply"), "-o", str(tmp_path / "o.ply"), "--prepare", "always"]) == 2
    assert "The 'prepare' parameter of meshing_prepare_scan must be one of 'auto', 'on', 'off'" \
           in capsys.readouterr().err


def test_detect_auto_prepare_resamples_a_coarse_mesh(tmp_path, capsys):
    # 3000 vertices: a mean edge of 0.020 sqrt(area), coarser than COARSE_EDGE (two descriptor pixels)
    shape = synthetic.make("square", n_vertices=3000)
    io.write_ply(tmp_path / "s.ply", shape.V, shape.F)
    rc = main(["detect", str(tmp_path / "s.ply"), "-o", str(tmp_path / "l.ply"), "--report", str(tmp_path / "r.json"),
               "--export-mlx", str(tmp_path / "d.mlx"), "--target-vertices", "6000", "--n-landmarks", "150"])
    err = capsys.readouterr().err
    assert rc == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    p = rep["prepare"]
    assert p["mode"] == "auto" and p["applied"] is True and p["why"].startswith("coarse: mean edge")
    assert p["vertices_before"] == len(shape.V) and abs(p["vertices_after"] - 6000) <= 0.15 * 6000
    assert len(io.read_mesh(tmp_path / "l.ply").V) == p["vertices_after"]
    assert f"prepare auto: prepared {len(shape.V)} -> {p['vertices_after']} vertices (coarse: mean edge" in err
    # the exported script reproduces the run: Prepare Scan with prepare 'on' (index 1), then detection
    script = (tmp_path / "d.mlx").read_text()
    assert script.index('"Regularity: Prepare Scan"') < script.index('"Regularity: Detect and Label"')
    assert 'name="prepare" type="RichEnum" value="1"' in script


def _point_cloud(tmp_path, n_vertices):
    shape = synthetic.make("square", n_vertices=n_vertices)
    io.write_ply(tmp_path / "cloud.ply", shape.V, np.zeros((0, 3), int))     # vertices only, no faces
    assert len(io.read_mesh(tmp_path / "cloud.ply", allow_points=True).F) == 0
    return tmp_path / "cloud.ply", shape


def test_detect_refuses_a_point_cloud_naming_reconstruct(tmp_path, capsys):
    cloud, _ = _point_cloud(tmp_path, 3000)
    (tmp_path / "out").mkdir()
    assert main(["detect", str(cloud), "-o", str(tmp_path / "out" / "l.ply")] + FAST) == 2
    err = capsys.readouterr().err
    assert "cloud.ply: mesh has 0 faces (a point cloud); pass --reconstruct to build a triangle mesh" in err
    assert os.listdir(tmp_path / "out") == []


def test_detect_reconstructs_a_point_cloud_and_finds_its_grid(tmp_path):
    from regrid.synthetic.basis import reduce_generators

    cloud, shape = _point_cloud(tmp_path, 20_000)
    out = subprocess.run([sys.executable, "-m", "regrid.filters", "detect", str(cloud), "-o", str(tmp_path / "l.ply"),
                          "--report", str(tmp_path / "r.json"), "--reconstruct", "--n-landmarks", "150", "--quiet"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["reconstruction"]["method"] == "ball pivoting" and rep["reconstruction"]["points"] == len(shape.V)
    assert len(rep["grids"]) >= 1
    # the recovered lattice is the truth's (reduced bases, up to sign and order) within 3 % of its length
    got = np.abs(np.asarray(reduce_generators(np.asarray(rep["grids"][0]["generators"]))))
    want = np.abs(np.asarray(reduce_generators(shape.generators)))
    order = np.argsort(-got[:, 0])
    np.testing.assert_allclose(got[order], want[np.argsort(-want[:, 0])], atol=0.03 * np.linalg.norm(want[0]))
    assert len(io.read_mesh(tmp_path / "l.ply").F) == rep["reconstruction"]["faces"]


def test_a_failing_figure_leaves_no_output(tmp_path, capsys, monkeypatch):
    from regrid.filters import commands

    shape = synthetic.make("square", n_vertices=3000)
    io.write_ply(tmp_path / "s.ply", shape.V, shape.F)
    out = tmp_path / "out"
    out.mkdir()

    def broken(path, *args, **kwargs):
        with open(path, "wb") as fh:                    # a figure half-written, then the renderer fails
            fh.write(b"\x89PNG")
        raise RuntimeError("renderer crashed")

    monkeypatch.setattr(commands, "write_figure", broken)
    rc = main(["detect", str(tmp_path / "s.ply"), "-o", str(out / "l.ply"), "--report", str(out / "r.json"),
               "--export-mlx", str(out / "d.mlx"), "--figure", str(out / "f.png"), "--prepare", "off"] + FAST)
    assert rc == 1 and "renderer crashed" in capsys.readouterr().err
    assert os.listdir(out) == []                         # no PLY, report, script, figure or temporary file
    # an existing output is left as it was
    (out / "l.ply").write_text("old")
    assert main(["detect", str(tmp_path / "s.ply"), "-o", str(out / "l.ply"), "--figure", str(out / "f.png"),
                 "--prepare", "off"] + FAST) == 1
    assert os.listdir(out) == ["l.ply"] and (out / "l.ply").read_text() == "old"


def test_a_warning_prints_as_one_line_without_source(tmp_path):
    # two components: the sheet and a small far triangle patch; flatten warns about the second
    shape = synthetic.make("square", n_vertices=3000)
    V = np.vstack([shape.V, shape.V[:3] + [500.0, 0, 0]])
    F = np.vstack([shape.F, [[len(shape.V), len(shape.V) + 1, len(shape.V) + 2]]])
    io.write_ply(tmp_path / "two.ply", V, F)
    out = subprocess.run([sys.executable, "-m", "regrid.filters", "detect", str(tmp_path / "two.ply"),
                          "-o", str(tmp_path / "l.ply"), "--prepare", "off", "--n-landmarks", "100", "--quiet"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    lines = out.stderr.strip().splitlines()
    warned = [ln for ln in lines if "warning" in ln.lower()]
    assert warned and all(ln.startswith("regrid detect: warning: ") for ln in warned), out.stderr
    assert any("outside the mesh's largest connected component" in ln for ln in warned)
    # the warning speaks of the mesh, not of the function that noticed it
    assert not any("flatten" in ln.split("warning: ", 1)[1].split()[0] for ln in warned), out.stderr
    assert not any(".py:" in ln or "warn(" in ln or ln.startswith(" ") for ln in lines), out.stderr


def test_the_output_options_are_declared_once_and_mean_the_same_everywhere():
    parser = build_parser()
    args = parser.parse_args(["detect", "in.ply", "-o", "out.ply", "--report", "r.json", "--ascii"])
    assert (args.output, args.report, args.ascii) == ("out.ply", "r.json", True)
    args = parser.parse_args(["run", "s.mlx", "in.ply", "-o", "out.ply"])
    assert (args.output, args.report, args.ascii) == ("out.ply", None, False)
    assert parser.parse_args(["docs"]).output == os.path.join("docs", "filters.md")
    with pytest.raises(SystemExit):
        parser.parse_args(["synth", "square"])  # -o is required where a mesh is written
