""".mlx scripts: whole-script validation with file/step/line/param errors, the MeshLab names table."""


import numpy as np
import pymeshlab
import pytest

from regrid.filters import REGISTRY, mlx
from regrid.filters.errors import ScriptError

HEAD = '<!DOCTYPE FilterScript>\n<FilterScript>\n'


def _script(tmp_path, body, name="s.mlx"):
    path = tmp_path / name
    path.write_text(HEAD + body + "</FilterScript>\n")
    return path


def test_unknown_parameter_names_file_step_line_and_suggests(tmp_path):
    body = (' <filter name="Remove Duplicate Vertices"/>\n'          # line 3
            ' <filter name="Regularity: Detect and Label">\n'       # line 4
            '  <Param name="seed" type="RichInt" value="1"/>\n'     # line 5
            '  <Param name="n_landmark" type="RichInt" value="300"/>\n'   # line 6
            ' </filter>\n')
    path = _script(tmp_path, body, "detect.mlx")
    with pytest.raises(ScriptError) as exc:
        mlx.parse_script(path)
    assert str(exc.value).startswith(
        'detect.mlx, filter 2 ("Regularity: Detect and Label"), line 6: unknown parameter \'n_landmark\'; '
        "did you mean 'n_landmarks'? known: n_landmarks, seed")


@pytest.mark.parametrize("body,match", [
    (' <filter name="Remove Duplicate Vertice"/>\n',
     r'filter 1 \("Remove Duplicate Vertice"\), line 3: unknown filter .*did you mean \'Remove Duplicate Vertices\''),
    (' <filter name="Laplacian Smooth">\n  <Param name="stepSmoothNun" type="RichInt" value="3"/>\n </filter>\n',
     r'line 4: unknown parameter \'stepSmoothNun\'; did you mean \'stepSmoothNum\''),
    (' <filter name="Laplacian Smooth">\n  <Param name="stepSmoothNum" type="RichInt" value="three"/>\n </filter>\n',
     r"line 4: parameter 'stepSmoothNum' \(RichInt\) must be an int"),
    (' <filter name="Laplacian Smooth">\n  <Param name="stepSmoothNum" type="RichFloat" value="3"/>\n </filter>\n',
     r"line 4: parameter 'stepSmoothNum' has type RichFloat; 'Laplacian Smooth' expects RichInt"),
    (' <filter name="Regularity: Detect and Label">\n  <Param name="n_landmarks" type="RichInt" value="2"/>\n'
     ' </filter>\n', r"line 4: The 'n_landmarks' parameter of Regularity: Detect and Label must be an int in the "
                     r"range \[3, 20000\]\. Got 2 instead\."),
    (' <filter name="Regularity: Detect and Label">\n  <Param name="n_landmarks" type="RichFloat" value="200"/>\n'
     ' </filter>\n', r"line 4: parameter 'n_landmarks' has type RichFloat; Regularity: Detect and Label declares "
                     r"RichInt"),
    (' <filter name="Regularity: Detect and Label">\n  <Param name="geodesic_backend" type="RichEnum" value="7"/>\n'
     ' </filter>\n', r"'geodesic_backend' parameter .* must be one of 'fmm', 'pymeshlab'"),
    (' <filter name="Repair non Manifold Edges">\n  <Param name="method" type="RichEnum" value="5"/>\n </filter>\n',
     r"must be an index in \[0, 1\] \(Remove Faces, Split Vertices\)"),
])
def test_validation_errors(tmp_path, body, match):
    with pytest.raises(ScriptError, match=match):
        mlx.parse_script(_script(tmp_path, body))


def test_not_xml_and_wrong_root(tmp_path):
    p = tmp_path / "bad.mlx"
    p.write_text("<FilterScript><filter name='x'></FilterScript>")
    with pytest.raises(ScriptError, match=r"^bad\.mlx: not a valid XML file \(line 1, column \d+: mismatched tag\)"):
        mlx.parse_script(p)
    p.write_text("<Other/>")
    with pytest.raises(ScriptError, match=r"bad\.mlx, line 1: root element is <Other>"):
        mlx.parse_script(p)
    with pytest.raises(ScriptError, match=r"^gone\.mlx: no such file\.$"):
        mlx.parse_script(tmp_path / "gone.mlx")
    p.write_text(HEAD + "</FilterScript>")
    with pytest.raises(ScriptError, match="contains no <filter> elements"):
        mlx.parse_script(p)


def test_validation_happens_before_anything_runs(tmp_path, plate_ms):
    body = (' <filter name="Laplacian Smooth">\n  <Param name="stepSmoothNum" type="RichInt" value="3"/>\n'
            ' </filter>\n <filter name="No Such Filter"/>\n')
    V0 = plate_ms.current_mesh().vertex_matrix().copy()
    with pytest.raises(ScriptError, match="filter 2"):
        mlx.run_script(plate_ms, mlx.parse_script(_script(tmp_path, body)))
    np.testing.assert_array_equal(plate_ms.current_mesh().vertex_matrix(), V0)   # smoothing never ran


def test_meshlab_filters_run_with_translated_params(tmp_path, plate_ms):
    """A MeshLab-only script: same result as calling pymeshlab directly."""
    body = (' <filter name="Laplacian Smooth">\n  <Param name="stepSmoothNum" type="RichInt" value="4"/>\n'
            '  <Param name="cotangentWeight" type="RichBool" value="false"/>\n </filter>\n'
            ' <filter name="Remove Isolated pieces (wrt Diameter)">\n'
            '  <Param name="MinComponentDiag" type="RichAbsPerc" value="0.5" min="0" max="100"/>\n </filter>\n')
    ref = pymeshlab.MeshSet()
    ref.add_mesh(plate_ms.current_mesh())
    ref.apply_coord_laplacian_smoothing(stepsmoothnum=4, cotangentweight=False)
    out = mlx.run_script(plate_ms, mlx.parse_script(_script(tmp_path, body)))
    assert [o["kind"] for o in out] == ["meshlab", "meshlab"]
    np.testing.assert_allclose(plate_ms.current_mesh().vertex_matrix(), ref.current_mesh().vertex_matrix())


def test_names_table_matches_pymeshlab():
    table = mlx.meshlab_names()["filters"]
    assert len(table) > 150
    listed = set(pymeshlab.filter_list())
    assert all(v["python"] in listed for v in table.values())
    assert table["Remove Duplicate Vertices"]["python"] == "meshing_remove_duplicate_vertices"
    lap = table["Laplacian Smooth"]
    assert lap["python"] == "apply_coord_laplacian_smoothing"
    assert lap["params"]["stepSmoothNum"] == {"python": "stepsmoothnum", "type": "RichInt"}
    assert table["Taubin Smooth"]["params"]["lambda"]["python"] == "lambda_"
    ms = pymeshlab.MeshSet()
    ms.create_sphere(subdiv=1)
    for display in ("Remeshing: Isotropic Explicit Remeshing", "Remove Isolated pieces (wrt Diameter)"):
        entry = table[display]
        pyparams = set(ms.filter_parameter_values(entry["python"]))
        assert {p["python"] for p in entry["params"].values()} == pyparams


def test_regrid_filters_round_trip_through_mlx(tmp_path):
    """write -> parse gives back the values for every filter (Percentages as mesh units)."""
    from regrid.filters import Absolute
    from regrid.filters._declare import Percentage

    steps = [(name, {}) for name in REGISTRY]
    path = tmp_path / "all.mlx"
    mlx.write_script(path, steps, diagonal=50.0, header="round trip")
    parsed = mlx.parse_script(path)
    assert [s.target for s in parsed] == list(REGISTRY)
    for s in parsed:
        fdef = REGISTRY[s.target]
        for p in fdef.params:
            want = Absolute(p.default / 100 * 50.0) if isinstance(p, Percentage) and p.default is not None \
                else p.default
            got = s.params[p.name]
            if isinstance(want, Absolute):
                assert got.value == pytest.approx(want.value)
            else:
                assert got == want


def test_deprecated_label_still_parses_and_warns(tmp_path):
    body = ' <filter name="Regularity: Regularise Elements">\n  <Param name="n_landmarks" type="RichInt" value="200"/>\n </filter>\n'
    with pytest.warns(DeprecationWarning, match="'Regularity: Regularise Elements' is deprecated"):
        steps = mlx.parse_script(_script(tmp_path, body))
    assert [s.target for s in steps] == ["meshing_regularize_elements"]


def test_percentage_values_are_relative_absolute_values_mesh_units(tmp_path):
    """RichPercentage: % of the bounding-box diagonal (resolved when the filter runs); RichAbsPerc: mesh units."""
    from regrid.filters import Absolute

    def parsed(ptype, value):
        body = (' <filter name="Regularity: Prepare Scan">\n'
                f'  <Param name="min_component_diameter" type="{ptype}" value="{value}"/>\n </filter>\n')
        return mlx.parse_script(_script(tmp_path, body))[0].params["min_component_diameter"]

    assert parsed("RichPercentage", "3.5") == 3.5
    assert parsed("RichAbsPerc", "5") == Absolute(5.0)
    with pytest.raises(ScriptError, match="must be a percentage of the bounding-box diagonal"):
        parsed("RichPercentage", "abc")


def test_a_script_reconstructs_a_point_cloud_with_prepare_scan(tmp_path):
    """`regrid run` on a file without faces: "Regularity: Prepare Scan" with reconstruct true builds the
    mesh (ball pivoting); without it the step stops with the point-cloud message and nothing is written."""
    from regrid import synthetic
    from regrid.filters import io
    from regrid.filters.cli import main

    shape = synthetic.make("square", n_vertices=3000)
    io.write_ply(tmp_path / "cloud.ply", shape.V, np.zeros((0, 3), int))
    step = (' <filter name="Regularity: Prepare Scan">\n'
            '  <Param name="reconstruct" type="RichBool" value="{}"/>\n'
            '  <Param name="prepare" type="RichEnum" value="2"/>\n </filter>\n')   # 2: off
    script = _script(tmp_path, step.format("true"), "rec.mlx")
    assert main(["run", str(script), str(tmp_path / "cloud.ply"), "-o", str(tmp_path / "m.ply"), "--quiet"]) == 0
    m = io.read_mesh(tmp_path / "m.ply")
    # nearly every point becomes a vertex (ball pivoting may leave a few corner points out), ~2 faces each
    assert len(m.V) >= 0.99 * len(shape.V) and abs(len(m.F) - 2 * len(m.V)) < 0.05 * 2 * len(m.V)
    refused = _script(tmp_path, step.format("false"), "norec.mlx")
    assert main(["run", str(refused), str(tmp_path / "cloud.ply"), "-o", str(tmp_path / "n.ply"), "--quiet"]) == 2
    assert not (tmp_path / "n.ply").exists()
