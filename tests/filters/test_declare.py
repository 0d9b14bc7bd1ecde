"""Declarations: signature check at import, one error format, tests walking REGISTRY."""

import inspect

import numpy as np
import pytest

from regrid.errors import InvalidParameterError
from regrid.filters import REGISTRY, Absolute, apply
from regrid.filters._declare import (AUTO, GROUPS, Bool, Category, Enum, Float, Int, Percentage, Subset, filter_def,
                                     suggest, unknown_name_message)


def test_registry_has_every_filter():
    assert set(REGISTRY) >= {
        "compute_intrinsic_flattening", "compute_regularity_descriptor", "compute_intrinsic_grid",
        "compute_structure_labels", "compute_regularity_labels_per_vertex", "meshing_prepare_scan"}
    assert REGISTRY["compute_regularity_labels_per_vertex"].label == "Regularity: Detect and Label"
    assert REGISTRY["meshing_prepare_scan"].label == "Regularity: Prepare Scan"


@pytest.mark.parametrize("fdef", list(REGISTRY.values()), ids=list(REGISTRY))
def test_public_function_signature_matches_declaration(fdef):
    import regrid.filters as rf

    func = getattr(rf, fdef.name)
    params = list(inspect.signature(func).parameters.values())
    assert params[0].name == "ms"
    declared = [(p.name, p.default) for p in fdef.params] + [("progress", None)]
    assert [(q.name, q.default) for q in params[1:]] == declared
    assert all(q.kind is inspect.Parameter.KEYWORD_ONLY for q in params[1:])
    for p in fdef.params:
        assert p.help and p.name in func.__doc__
        assert p.check(p.default, fdef.name) == p.default or isinstance(p, Percentage)


def _bad_values(p):
    """(wrong type, out of range) per param type; "auto" only where None is no value."""
    if isinstance(p, Bool):
        bad = [1, "yes"]
    elif isinstance(p, Enum):
        bad = [3, "no_such_choice"]
    elif isinstance(p, Subset):
        bad = [3, "no_such_choice", "", "lattice,no_such_choice"]
    elif isinstance(p, (Int, Float, Percentage)):
        bad = ["3", "auto"]
        if p.min is not None:
            bad += [p.min - 1, p.min - 2] + ([p.min] if getattr(p, "min_exclusive", False) else [])
        if p.max is not None:
            bad.append(p.max + 1)
        if isinstance(p, Int):
            bad.append(1.5)
    else:
        bad = [3]
    if not p.optional:
        bad.append(None)
    # the former sentinel still means auto (with a DeprecationWarning; test_legacy_sentinel_...)
    return [v for v in bad if not (p.optional and isinstance(v, (int, float)) and v == p.mlx_auto)]


@pytest.mark.parametrize("name,param", [(f.name, p) for f in REGISTRY.values() for p in f.params],
                         ids=[f"{f.name}.{p.name}" for f in REGISTRY.values() for p in f.params])
def test_bad_values_raise_naming_the_parameter(plate_ms, name, param):
    n_before = plate_ms.current_mesh().vertex_number()
    for bad in _bad_values(param):
        with pytest.raises(InvalidParameterError, match=rf"The '{param.name}' parameter of {name} must be"):
            apply(plate_ms, name, **{param.name: bad})
    from regrid.filters import meshset

    # nothing was applied: no attribute written, geometry untouched
    assert all(meshset.get_vertex_attribute(plate_ms, a) is None for a in meshset.ATTRIBUTES)
    assert plate_ms.current_mesh().vertex_number() == n_before


def test_unknown_parameter_suggests_nearest(plate_ms):
    with pytest.raises(InvalidParameterError, match=r"unknown parameter 'n_landmark'; did you mean "
                                                    r"'n_landmarks'\? known: n_landmarks, seed"):
        apply(plate_ms, "compute_intrinsic_grid", n_landmark=300)


def test_unknown_filter_suggests_nearest(plate_ms):
    with pytest.raises(InvalidParameterError, match=r"unknown filter 'compute_intrinsic_grd'; did you mean "
                                                    r"'compute_intrinsic_grid'"):
        apply(plate_ms, "compute_intrinsic_grd")


def test_filter_def_rejects_signature_drift():
    with pytest.raises(TypeError, match=r"must match the declared params exactly.*missing \['b'\]"):
        @filter_def(name="x_test_drift", label="X drift", category=Category.MEASURE, description="d",
                    params=[Int("a", 1, help="a.", group="output"), Int("b", 2, help="b.", group="output")])
        def f(ms, *, a, progress=None):
            pass
    with pytest.raises(TypeError, match=r"undeclared \['c'\]"):
        @filter_def(name="x_test_drift2", label="X drift2", category=Category.MEASURE, description="d",
                    params=[Int("a", 1, help="a.", group="output")])
        def g(ms, *, a, c=0, progress=None):
            pass
    with pytest.raises(TypeError, match="needs a one-line help"):
        filter_def(name="x_nohelp", label="X nohelp", category=Category.MEASURE, description="d",
                   params=[Int("a", 1, group="output")])
    with pytest.raises(TypeError, match="snake_case"):
        filter_def(name="x_case", label="X case", category=Category.MEASURE, description="d",
                   params=[Int("nLandmarks", 1, help="a.", group="output")])
    assert not any(n.startswith("x_") for n in REGISTRY)


def test_percentage_resolves_to_mesh_units():
    p = Percentage("radius", 1.0, help="r.")
    assert p.resolve(p.check(2.5, "f"), 200.0) == pytest.approx(5.0)      # 2.5 % of 200
    assert p.resolve(p.check(Absolute(0.7), "f"), 200.0) == pytest.approx(0.7)
    import pymeshlab

    assert p.resolve(p.check(pymeshlab.PureValue(0.7), "f"), 200.0) == pytest.approx(0.7)
    assert p.resolve(p.check(pymeshlab.PercentageValue(10.0), "f"), 200.0) == pytest.approx(20.0)
    assert p.parse_text("0.25abs", "f") == Absolute(0.25)
    with pytest.raises(InvalidParameterError, match="'radius'"):
        p.check(Absolute(-1.0), "f")


def test_text_parsing_and_mlx_values():
    e = Enum("mode", "a", choices=("a", "b"), help="m.")
    assert e.parse_text("1", "f") == "b" and e.parse_text("a", "f") == "a" and e.to_text("b") == "1"
    b = Bool("flag", True, help="f.")
    assert b.parse_text("false", "f") is False and b.to_text(True) == "true"
    with pytest.raises(InvalidParameterError, match="'flag'"):
        b.parse_text("maybe", "f")
    assert Int("n", 3, help="n.").parse_text(" 12 ", "f") == 12
    assert suggest("n_landmark", ["n_landmarks", "seed"]) == ["n_landmarks"]
    assert "known: a, b" in unknown_name_message("parameter", "zz", ["a", "b"])


PARAMS = [(f, p) for f in REGISTRY.values() for p in f.params]
PARAM_IDS = [f"{f.name}.{p.name}" for f, p in PARAMS]
OPTIONAL = [(f, p) for f, p in PARAMS if p.optional]
OPTIONAL_IDS = [f"{f.name}.{p.name}" for f, p in OPTIONAL]


@pytest.mark.parametrize("fdef,param", PARAMS, ids=PARAM_IDS)
def test_every_param_belongs_to_a_group(fdef, param):
    assert param.group in GROUPS
    groups = [g for g, _ in fdef.params_by_group()]
    assert groups == [g for g in GROUPS if g in groups]               # listed in the order of GROUPS
    assert sorted(p.name for _, ps in fdef.params_by_group() for p in ps) == sorted(q.name for q in fdef.params)


def test_no_param_keeps_a_sentinel_in_its_help():
    """-1 / 0 "means auto" is what ``auto=`` declares now; a help text that still says it is stale."""
    import re

    stale = [f"{f.name}.{p.name}" for f, p in PARAMS
             if re.search(r"(^|[ ;(])(-1|0)( is|:| means| derives| follows| closes| keeps| searches)", p.help)]
    assert not stale


def test_optional_params_are_declared_as_such():
    """Every optional param says what auto means and has an out-of-range ``.mlx`` number for it."""
    assert {p.name for _, p in OPTIONAL} >= {"n_smooth", "max_grids", "target_vertices", "element_size",
                                             "element_height", "band", "max_hole_size", "feather",
                                             "n_subdivisions", "target_layer"}
    for f, p in OPTIONAL:
        with pytest.raises(InvalidParameterError):
            p._check(p.mlx_auto, f.name)          # the .mlx number for auto is no explicit value


@pytest.mark.parametrize("fdef,param", OPTIONAL, ids=OPTIONAL_IDS)
def test_auto_is_the_same_value_in_python_cli_and_mlx(tmp_path, fdef, param):
    """None (Python), ``--x auto`` (command line), the ``.mlx`` auto number, and ``value="auto"``: all None;
    with a default of None the same as leaving the parameter out."""
    from regrid.filters import cli, mlx

    omitted = fdef.check_params({})
    python = fdef.check_params({param.name: None})
    argv = ["apply", fdef.name, "in.ply", "-o", "out.ply", "--" + param.name.replace("_", "-"), AUTO]
    if "element" in fdef.param_map:
        argv += ["--element", "stamp:bump"]
    command_line = cli.filter_values(cli.build_parser().parse_args(argv), fdef)
    text = mlx.script_text([(fdef.name, {param.name: None})], diagonal=40.0)
    written = next(line for line in text.splitlines() if f'name="{param.name}"' in line)
    number = param.mlx_attributes(None, diagonal=40.0)["value"]
    assert f'value="{number}"' in written and float(number) == param.mlx_auto    # a number MeshLab reads
    from_mlx = mlx.parse_script(tmp_path / "a.mlx", text=text)[0].params
    word = text.replace(f'name="{param.name}" type="{param.mlx_type}" value="{number}"',
                        f'name="{param.name}" type="{param.mlx_type}" value="{AUTO}"')
    assert word != text
    from_word = mlx.parse_script(tmp_path / "b.mlx", text=word)[0].params
    for values in (python, command_line, from_mlx, from_word):
        assert values[param.name] is None
    if param.default is None:
        assert python == command_line == omitted
        assert fdef.check_params(from_mlx) == fdef.check_params(from_word) == omitted


@pytest.mark.parametrize("fdef,param", OPTIONAL, ids=OPTIONAL_IDS)
def test_legacy_sentinel_means_auto_and_warns(fdef, param):
    with pytest.warns(DeprecationWarning, match=rf"{param.name}=.* for auto is deprecated; pass None"):
        assert fdef.check_params({param.name: param.mlx_auto})[param.name] is None
    text = {Int: "{:d}", Float: "{:g}", Percentage: "{:g}"}[type(param)].format(param.mlx_auto)
    with pytest.warns(DeprecationWarning):
        assert param.parse_text(text, fdef.name) is None
    assert param.from_mlx(text, fdef.name) is None                   # the .mlx encoding: no warning


@pytest.mark.parametrize("fdef,param", OPTIONAL, ids=OPTIONAL_IDS)
def test_invalid_value_of_an_optional_param_names_it_and_auto(fdef, param):
    with pytest.raises(InvalidParameterError, match=rf"The '{param.name}' parameter of {fdef.name} must be .* "
                                                    rf"or None \(auto: "):
        fdef.check_params({param.name: "three"})
    with pytest.raises(InvalidParameterError, match=rf"The '{param.name}' parameter of {fdef.name} must be"):
        param.parse_text("autox", fdef.name)


def test_non_optional_param_rejects_auto_and_none():
    p = REGISTRY["compute_intrinsic_flattening"].param_map["n_landmarks"]
    with pytest.raises(InvalidParameterError, match=r"The 'n_landmarks' parameter of f must be an int in the "
                                                    r"range \[\d+, 20000\]\. Got 'auto' instead\."):
        p.parse_text("auto", "f")
    with pytest.raises(InvalidParameterError, match=r"'n_landmarks' .* Got None instead"):
        p.check(None, "f")
    with pytest.raises(InvalidParameterError, match="'n_landmarks'"):
        p.from_mlx("auto", "f")


def test_filter_def_rejects_a_missing_group_and_an_ambiguous_mlx_auto():
    kw = dict(category=Category.MEASURE, description="d")
    with pytest.raises(TypeError, match=r"parameter 'a' has group ''; groups: scan preparation, flattening"):
        filter_def(name="x_group", label="X group", params=[Int("a", 1, help="a.")], **kw)
    with pytest.raises(TypeError, match="needs a number mlx_auto"):
        filter_def(name="x_auto", label="X auto", params=[Int("a", None, min=0, help="a.", group="output",
                                                              auto="derived")], **kw)
    with pytest.raises(TypeError, match=r"mlx_auto 0 of 'a' is a valid value"):
        filter_def(name="x_auto2", label="X auto2", params=[Int("a", None, min=0, help="a.", group="output",
                                                                auto="derived", mlx_auto=0)], **kw)
    assert not any(n.startswith("x_") for n in REGISTRY)


def test_auto_gives_the_same_result_as_omitting_it_end_to_end(tmp_path, plate_ms, plate):
    """compute_regularity_descriptor with n_smooth left out, None, ``--n-smooth auto`` and the .mlx auto number
    (-1, also what older scripts hold): the same descriptor; an explicit value gives another."""
    import pymeshlab

    from regrid.filters import io, meshset, mlx
    from regrid.filters.cli import main

    def descriptor(ms):
        return meshset.get_vertex_attribute(ms, "descriptor")

    def fresh():
        ms = pymeshlab.MeshSet()
        ms.add_mesh(plate_ms.current_mesh())
        return ms

    runs = {}
    for how, kwargs in (("omitted", {}), ("None", {"n_smooth": None})):
        ms = fresh()
        apply(ms, "compute_regularity_descriptor", **kwargs)
        runs[how] = descriptor(ms)
    io.write_ply(tmp_path / "in.ply", *plate)
    assert main(["apply", "compute_regularity_descriptor", str(tmp_path / "in.ply"), "-o", str(tmp_path / "o.ply"),
                 "--n-smooth", "auto", "--quiet"]) == 0
    runs["--n-smooth auto"] = io.read_mesh(tmp_path / "o.ply").attributes["descriptor"]
    for value in ("-1", "auto"):
        script = tmp_path / "d.mlx"
        script.write_text('<!DOCTYPE FilterScript>\n<FilterScript>\n <filter name="Regularity: Detail Descriptor">\n'
                          f'  <Param name="n_smooth" type="RichInt" value="{value}"/>\n </filter>\n</FilterScript>\n')
        ms = fresh()
        mlx.run_script(ms, mlx.parse_script(script))
        runs[f".mlx {value}"] = descriptor(ms)
    for how, d in runs.items():
        np.testing.assert_allclose(d, runs["omitted"], rtol=1e-6, atol=1e-9, err_msg=how)
    ms = fresh()
    apply(ms, "compute_regularity_descriptor", n_smooth=2)
    assert np.abs(descriptor(ms) - runs["omitted"]).max() > 1e-3 * np.abs(runs["omitted"]).max()


def test_declared_defaults_are_the_librarys():
    """A param the filters pass straight to a regrid function has that function's default (auto is None in both)."""
    import regrid
    from regrid import applications as apps

    library = {
        "compute_intrinsic_grid": regrid.detect_regularity,
        "meshing_regularize_elements": apps.regularize_detail,
        "meshing_super_resolution": apps.super_resolve,
        "meshing_complete_scan": apps.complete_scan,
    }
    compared = 0
    for name, func in library.items():
        defaults = {k: q.default for k, q in inspect.signature(func).parameters.items()
                    if q.default is not inspect.Parameter.empty}
        for p in REGISTRY[name].params:
            if p.name in defaults:
                assert p.default == defaults[p.name], (name, p.name)
                compared += 1
    assert compared >= 10
