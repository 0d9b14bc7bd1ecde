"""The data flows one way: regrid/ never imports pymeshlab or filters, and a
stage imports only earlier stages (STYLE.md section 1)."""

import ast
import pathlib
import subprocess
import sys

import regrid

ROOT = pathlib.Path(regrid.__file__).parent

# Pipeline order; a stage may import only modules to its left.
STAGES = [
    "errors", "_checks", "_progress", "result", "mesh", "synthetic", "geodesics", "lmds",
    "descriptor", "descriptor_image", "accumulation", "repeats", "autocorrelation", "phase",
    "refinement", "validation", "labels", "pipeline", "figures",
]


def _imports(path):
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = "." * node.level + (node.module or "")
            names.add(base)
            if node.module is None:
                names.update("." * node.level + a.name for a in node.names)
    return names


def _local_module(name):
    if name.startswith("regrid."):
        return name.split(".")[1]
    if name.startswith(".") and not name.startswith(".."):
        return name.lstrip(".").split(".")[0] or None
    return None


def test_import_regrid_does_not_load_pymeshlab():
    code = "import sys, regrid, regrid.pipeline; print('pymeshlab' in sys.modules, 'matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_no_pymeshlab_or_filters_in_regrid():
    for path in ROOT.rglob("*.py"):
        for name in _imports(path):
            assert not name.startswith("pymeshlab"), f"{path} imports pymeshlab"
            assert "filters" not in name.split("."), f"{path} imports the filters layer"


def _stage_modules():
    """(stage, path, depth): the top-level modules, and the modules of a stage package (regrid/synthetic/)."""
    for path in ROOT.glob("*.py"):
        yield path.stem, path, 1
    for init in ROOT.glob("*/__init__.py"):
        for path in init.parent.glob("*.py"):
            yield init.parent.name, path, 2


def test_stages_import_only_earlier_stages():
    for stage, path, depth in _stage_modules():
        if stage not in STAGES:
            continue
        position = STAGES.index(stage)
        for name in _imports(path):
            if depth == 2:
                if name.startswith(".") and not name.startswith(".."):
                    continue  # a sibling inside the package
                if name.startswith(".."):
                    name = name[1:]  # relative to regrid/
            module = _local_module(name)
            if module is None or module not in STAGES:
                continue
            assert STAGES.index(module) < position, f"{path.name} imports later stage {module}"


FILTERS = ROOT.parent / "filters"


def _filters_graph():
    """module -> the filters modules it imports (relative imports, at the top or inside a function)."""
    modules = {path.stem for path in FILTERS.glob("*.py")}
    graph = {}
    for path in FILTERS.glob("*.py"):
        edges = set()
        for name in _imports(path):
            if name.startswith("regrid.filters."):
                name = "." + name[len("regrid.filters."):]
            module = _local_module(name) if name.startswith(".") else None
            if module in modules and module != path.stem:
                edges.add(module)
        graph[path.stem] = edges
    return graph


def _cycle(graph):
    """One import cycle of ``graph`` as a list of modules, or None (depth-first search)."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_filters_layer_has_no_import_cycle():
    graph = _filters_graph()
    assert {"cli", "batch", "commands"} <= graph.keys()
    assert "commands" in graph["batch"] and "commands" in graph["cli"]      # the scan sees lazy imports
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_cycle_search_finds_a_planted_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
