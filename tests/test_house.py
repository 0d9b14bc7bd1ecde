"""The house rules of issue 22 that a reader can check by counting: no function body over 80 lines of
code (docstring aside) and no module over 600 lines, in regrid/ and filters/."""

import ast
import pathlib

import regrid

ROOT = pathlib.Path(regrid.__file__).parent
PACKAGE_ROOTS = (ROOT, ROOT.parent / "filters")
MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 600

def _relative(path):
    return path.relative_to(ROOT.parent).as_posix()


def _modules():
    for root in PACKAGE_ROOTS:
        yield from sorted(root.rglob("*.py"))


def body_lines(function):
    """Lines of code of a function's body: the distinct lines its statements span, docstring excluded."""
    body = function.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        body = body[1:]
    lines = set()
    for statement in body:
        for node in ast.walk(statement):
            if hasattr(node, "lineno") and node.end_lineno is not None:
                lines.update(range(node.lineno, node.end_lineno + 1))
    return len(lines)


def test_body_lines_counts_code_not_the_docstring():
    tree = ast.parse('def f(x):\n    """Doc.\n\n    More.\n    """\n    y = (x +\n         1)\n    return y\n')
    assert body_lines(tree.body[0]) == 3


def test_no_function_body_over_the_limit():
    long = []
    for path in _modules():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and body_lines(node) > MAX_FUNCTION_LINES:
                long.append(f"{_relative(path)}:{node.lineno} {node.name} ({body_lines(node)} lines)")
    assert not long, "functions over the limit:\n" + "\n".join(long)


def test_no_module_over_the_limit():
    long = [f"{_relative(path)} ({n} lines)" for path in _modules()
            if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES]
    assert not long, "modules over the limit:\n" + "\n".join(long)


def test_importing_regrid_leaves_numba_configuration_alone():
    import subprocess
    import sys

    code = ("import numba; before = list(numba.config.THREADING_LAYER_PRIORITY); "
            "import regrid, regrid.pipeline, regrid.geodesics, regrid.lmds, regrid.filters; "
            "print(list(numba.config.THREADING_LAYER_PRIORITY) == before)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True"]


def test_the_threading_layer_is_chosen_before_the_first_parallel_kernel():
    import subprocess
    import sys

    code = ("import numba, numpy as np; from regrid import mesh; "
            "mesh.face_areas(np.zeros((3, 3)), np.array([[0, 1, 2]])); "
            "from regrid._threads import PREFERRED_THREADING_LAYERS as p, prefer_threading_layer; "
            "prefer_threading_layer(); "
            "print(tuple(numba.config.THREADING_LAYER_PRIORITY) == p, numba.threading_layer() in p)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True"]


def test_every_package_is_in_the_wheel():
    """A module split into a package must join pyproject's `packages`, or `pip install .` leaves it out."""
    tomllib = __import__("pytest").importorskip("tomllib")
    project = ROOT.parent / "pyproject.toml"
    packages = set(tomllib.loads(project.read_text())["tool"]["setuptools"]["packages"])
    found = set()
    for root, dotted in ((ROOT, "regrid"), (ROOT.parent / "filters", "regrid.filters")):
        for init in root.rglob("__init__.py"):
            parts = init.parent.relative_to(root).parts
            found.add(".".join((dotted,) + parts))
    assert found <= packages, sorted(found - packages)
