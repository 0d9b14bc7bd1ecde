"""Declarations: signature check at import, one error format, tests walking REGISTRY."""

import inspect

import pytest

from regrid.errors import InvalidParameterError
from regrid.filters import REGISTRY, Absolute, apply
from regrid.filters._declare import (Bool, Category, Enum, Float, Int, Percentage, filter_def, suggest,
                                     unknown_name_message)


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
    """(wrong type, out of range) per param type."""
    if isinstance(p, Bool):
        return [1, "yes"]
    if isinstance(p, Enum):
        return [3, "no_such_choice"]
    if isinstance(p, (Int, Float, Percentage)):
        bad = ["3"]
        if p.min is not None:
            bad.append(p.min - 1)
        if p.max is not None:
            bad.append(p.max + 1)
        if isinstance(p, Int):
            bad.append(1.5)
        return bad
    return [3]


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
                    params=[Int("a", 1, help="a."), Int("b", 2, help="b.")])
        def f(ms, *, a, progress=None):
            pass
    with pytest.raises(TypeError, match=r"undeclared \['c'\]"):
        @filter_def(name="x_test_drift2", label="X drift2", category=Category.MEASURE, description="d",
                    params=[Int("a", 1, help="a.")])
        def g(ms, *, a, c=0, progress=None):
            pass
    with pytest.raises(TypeError, match="needs a one-line help"):
        filter_def(name="x_nohelp", label="X nohelp", category=Category.MEASURE, description="d",
                   params=[Int("a", 1)])
    with pytest.raises(TypeError, match="snake_case"):
        filter_def(name="x_case", label="X case", category=Category.MEASURE, description="d",
                   params=[Int("nLandmarks", 1, help="a.")])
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
