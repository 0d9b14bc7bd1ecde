"""The data flows one way: regrid/ never imports pymeshlab or filters, a stage
imports only earlier stages and shared modules, applications never import each
other, no module borrows another's private names, and no modules import each
other in a cycle (docs/STYLE.md section 1)."""

import ast
import pathlib
import subprocess
import sys

import regrid

ROOT = pathlib.Path(regrid.__file__).parent
FILTERS = ROOT.parent / "filters"
APPLICATIONS = ROOT / "applications"
# The applications proper; the other modules of applications/ are shared by them.
APPLICATION_MODULES = {"detail_substitution", "scan_completion", "super_resolution", "correspondence"}

# Pipeline order; a stage may import only modules to its left.
# `lattice`, `grid_checks`, `element_signal`, `image_sampling` and `grid_geometry` are
# shared modules (lattice bases; input checks, element signal, image sampling and lattice
# geometry of the grid stages) placed before the first stage that uses them;
# `node_matching` and `lattice_tracking` are the refinement's steps. The multi-grid
# search (`search`, settled by `arbitration`) and the assembly of its result (`assembly`)
# come before `charts`, which may use them; `pipeline` only conducts.
STAGES = [
    "errors", "_checks", "_progress", "_threads", "result", "mesh", "_parallel", "lattice", "grid_checks", "element_signal",
    "image_sampling", "grid_geometry", "synthetic", "geodesic_records", "geodesic_march", "geodesics", "lmds",
    "descriptor", "descriptor_image", "accumulation", "repeats", "regional", "autocorrelation", "phase",
    "node_matching", "lattice_tracking", "refinement", "validation", "labels", "arbitration", "search",
    "rotational_centre", "ring_checks", "rotational", "parts", "assembly",
    "charts", "pipeline", "figures",
]
# `charts` is a package (regrid/charts/): each module may import earlier stages, and its
# siblings to its left here (by their public names, as every module does).
CHARTS_MODULES = ["topology", "creases", "relief", "chart", "metric", "cut", "cover", "bands", "maps", "stitch",
                  "per_vertex", "detect", "__init__"]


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
            # the project's own filters layer (filters, regrid.filters or a relative ..filters), not a
            # third party's module of that name (skimage.filters)
            parts = name.split(".")
            assert not (parts[0] in ("filters", "regrid", "") and "filters" in parts), \
                f"{path} imports the filters layer"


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


def test_charts_modules_import_only_siblings_to_their_left():
    package = ROOT / "charts"
    assert sorted(p.stem for p in package.glob("*.py")) == sorted(CHARTS_MODULES)
    for path in package.glob("*.py"):
        position = CHARTS_MODULES.index(path.stem)
        for name in _imports(path):
            if name.startswith(".") and not name.startswith(".."):
                sibling = name[1:].split(".")[0]
                if sibling:
                    assert CHARTS_MODULES.index(sibling) < position, f"charts/{path.name} imports charts/{sibling}"


def test_applications_never_import_each_other():
    for path in APPLICATIONS.glob("*.py"):
        for name in _imports(path):
            module = name.lstrip(".").split(".")[0] if name.startswith(".") and not name.startswith("..") else None
            if name.startswith("regrid.applications."):
                module = name.split(".")[2]
            if module in APPLICATION_MODULES and module != path.stem:
                assert path.stem not in APPLICATION_MODULES, f"application {path.name} imports application {module}"


def _python_files():
    yield from ROOT.rglob("*.py")
    yield from FILTERS.glob("*.py")


def _package(path):
    """The dotted package a file's relative imports start from."""
    me = _dotted(path)
    return me if path.stem == "__init__" else me.rsplit(".", 1)[0]


def _absolute(path, node):
    """The dotted module of ``from ... import`` statement `node` in `path`."""
    if not node.level:
        return node.module or ""
    parts = _package(path).split(".")
    parts = parts[: len(parts) - node.level + 1]
    return ".".join(parts + ([node.module] if node.module else []))


def _private_borrowings(path, source=None):
    """``(line, text)`` of each private name ``_x`` this file takes from another module, private
    module or not: ``from m import _x``, or ``m._x`` on a module bound by an import. A private
    module itself (``from . import _checks``) may be imported; its ``_names`` stay inside it."""
    tree = ast.parse(path.read_text() if source is None else source)
    modules = set()  # local names bound to imported modules
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = _absolute(path, node)
            for alias in node.names:
                if f"{base}.{alias.name}" in _ALL_MODULES:
                    modules.add(alias.asname or alias.name)  # `from . import _checks`, `from regrid import mesh`
                elif alias.name.startswith("_") and not alias.name.startswith("__"):
                    found.append((node.lineno, f"from {'.' * node.level}{node.module or ''} import {alias.name}"))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                modules.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules
                and node.attr.startswith("_") and not node.attr.startswith("__")):
            found.append((node.lineno, f"{node.value.id}.{node.attr}"))
    return found


def test_no_module_borrows_private_names_of_another():
    """Shared helpers get public names in the module that owns them; ``_x`` stays inside its module,
    in regrid/ and filters/ alike (sibling modules of a package and private modules included)."""
    bad = []
    for path in _python_files():
        bad += [f"{path.relative_to(ROOT.parent)}:{line}: {text}" for line, text in _private_borrowings(path)]
    assert not bad, "private names used across modules:\n" + "\n".join(bad)


def test_borrowing_scan_finds_planted_borrowings():
    code = ("from .. import _checks, _lazy_exports\n"
            "from . import steps\n"
            "from .._checks import raise_parameter_error, _hidden\n"
            "from .steps import _landmark_rows as rows\n"
            "from regrid.synthetic.sheet import _shape\n"
            "from .. import mesh as _mesh\n"
            "a = _checks._secret(_mesh.largest_submesh, steps._private, _mesh._edges)\n")
    found = [text for _, text in _private_borrowings(ROOT / "lmds" / "planted.py", code)]
    assert found == ["from .. import _lazy_exports", "from .._checks import _hidden",
                     "from .steps import _landmark_rows",
                     "from regrid.synthetic.sheet import _shape", "_checks._secret", "steps._private", "_mesh._edges"]


def _module_graph(files, package_of):
    """{module: set of local modules it imports, anywhere in the file (lazy imports included)}."""
    graph = {}
    for path in files:
        me = package_of(path)
        deps = set()
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level:
                parts = me.split(".")[: len(me.split(".")) - node.level]
                base = ".".join(parts + ([node.module] if node.module else []))
                names = [base] if node.module else []
                names += [f"{base}.{a.name}" for a in node.names]
                deps.update(n for n in names if n in graph or n in _ALL_MODULES)
            elif isinstance(node, ast.ImportFrom) and node.module:
                deps.update(n for n in (node.module, *(f"{node.module}.{a.name}" for a in node.names))
                            if n in _ALL_MODULES)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names if a.name in _ALL_MODULES)
        deps.discard(me)
        graph[me] = {d for d in deps if not me.startswith(d + ".") and d != me.rsplit(".", 1)[0]}
    return graph


def _dotted(path):
    if path.parent == FILTERS:
        return "regrid.filters" + ("" if path.stem == "__init__" else "." + path.stem)
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


_ALL_MODULES = {_dotted(p) for p in _python_files()}

ALLOWED_CYCLES = []


def _cycles(graph):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    graph = _module_graph(list(_python_files()), _dotted)
    cycles = [c for c in _cycles(graph) if c not in ALLOWED_CYCLES]
    assert not cycles, f"modules importing each other: {cycles}"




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


# Modules that read a stage result's ``info`` (diagnostics): they draw, evaluate or report it.
DIAGNOSTICS_CONSUMERS = {ROOT / "figures.py", ROOT / "evaluation.py", ROOT / "result.py"}
# (module, key) reads of diagnostics outside those, each with its reason: the stitched grid's
# elements carry the median lattice share of its windows (a diagnostic of diagnostics).
DIAGNOSTICS_READS_ALLOWED = {(ROOT / "assembly.py", "lattice_share")}


def _info_reads(tree):
    """``(line, key)`` of each read of ``x.info[key]``, ``x.info.get(key)`` or ``key in x.info``."""
    def key(node):
        return node.value if isinstance(node, ast.Constant) else ast.unparse(node)

    found = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Subscript) and isinstance(node.ctx, ast.Load)
                and isinstance(node.value, ast.Attribute) and node.value.attr == "info"):
            found.append((node.lineno, key(node.slice)))
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "get"
              and isinstance(node.func.value, ast.Attribute) and node.func.value.attr == "info" and node.args):
            found.append((node.lineno, key(node.args[0])))
        elif isinstance(node, ast.Compare) and any(isinstance(op, (ast.In, ast.NotIn)) for op in node.ops):
            if any(isinstance(c, ast.Attribute) and c.attr == "info" for c in node.comparators):
                found.append((node.lineno, key(node.left)))
    return found


def test_no_stage_reads_another_stages_info():
    """What a later stage reads is a typed field of the stage result; ``info`` is diagnostics only
    (read by figures, evaluation and the result's summary). Applications read their own records."""
    bad = []
    for path in ROOT.rglob("*.py"):
        if path in DIAGNOSTICS_CONSUMERS or APPLICATIONS in path.parents:
            continue
        for line, key in _info_reads(ast.parse(path.read_text())):
            if (path, key) not in DIAGNOSTICS_READS_ALLOWED:
                bad.append(f"{path.relative_to(ROOT.parent)}:{line}: info[{key!r}]")
    assert not bad, "stages reading diagnostics (make them typed fields of the result):\n" + "\n".join(bad)


def test_info_scan_finds_planted_reads():
    code = "a = g.info['region']\nb = g.info.get('crowded')\nc = 'split' in g.info\ninfo['x'] = 1\nd = info['x']\n"
    assert _info_reads(ast.parse(code)) == [(1, "region"), (2, "crowded"), (3, "split")]
