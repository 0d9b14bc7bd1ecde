"""The ``regrid`` command line (argparse); filter options are derived from REGISTRY.

Exit status: 0 on success (also when no grid is found), 2 for usage and input
errors, 1 for processing failures. Errors are one line on stderr naming the
file and the problem; ``--debug`` adds the traceback. Outputs are written to a
temporary file in the target directory, and all of a command's outputs are moved
into place only once every one was written, so a failed run leaves none.
Warnings print as one line, ``regrid detect: warning: ...`` (:func:`console`).
"""

import argparse
import functools
import gc
import os
import sys
import traceback
import warnings

from regrid.errors import InvalidMeshError, InvalidParameterError

from . import applications, commands, io, regularity
from ._cli_options import (
    ASCII_HELP,
    ASCII_HELP_BINARY_DEFAULT,
    add_common_options,
    add_filter_options,
    add_output_options,
    add_prepare_options,
    filter_values,
    print_status,
)
from ._declare import REGISTRY
from .commands import DETECT, FIGURE_EXTENSIONS, PREPARE, REPORT_VERSION
from .errors import InputFileError, MissingDependencyError, ScriptError
from .pages import VIEW_MAX_BYTES
from .progress import ProgressBar

__all__ = ["main", "console", "build_parser", "ProgressBar"]

PROG = "regrid"
_USAGE_ERRORS = (InputFileError, InvalidMeshError, InvalidParameterError, ScriptError, MissingDependencyError)


# ---------------------------------------------------------------- reporting


def _compiled_kernels_cached(roots=None):
    """Whether numba has cached regrid's fast-marching kernel (``cache=True`` files) under `roots`:
    by default wherever numba keeps them, next to the module, under ``NUMBA_CACHE_DIR`` or in
    the user-wide cache."""
    import glob

    if roots is None:
        import regrid

        roots = [os.path.join(os.path.dirname(regrid.__file__), "__pycache__")]
        roots += [d for d in (os.environ.get("NUMBA_CACHE_DIR"), os.path.expanduser("~/.cache/numba")) if d]
    name = "geodesic_march.distances_parallel-*.nbi"
    return any(glob.glob(os.path.join(root, "**", name), recursive=True) for root in roots)


def _first_run_notice(args):
    """One line on stderr before the first run after install, which compiles the numba kernels."""
    if not getattr(args, "quiet", False) and not _compiled_kernels_cached():
        print_status(args, "regrid: first run after installing: compiling the numba kernels "
                      "(about half a minute on 2 cores; later runs load them from the cache)")


# ----------------------------------------------------------------- commands
def _prepare_values(args):
    return filter_values(args, REGISTRY[PREPARE])


def cmd_detect(args):
    _first_run_notice(args)
    bar = ProgressBar(quiet=args.quiet)
    values = filter_values(args, REGISTRY[DETECT])
    prep = _prepare_values(args)
    try:
        rep, result = commands.detect_one(args.input, args.output, values=values, prepare_values=prep,
                                          report=args.report, figure=args.figure, export_mlx=args.export_mlx,
                                          ascii=args.ascii, progress=bar)
    finally:
        bar.close()
    n = sum(g["elements"] for g in rep["grids"])
    print_status(args, f"{os.path.basename(args.input)}: {_prepare_text(rep)}; "
                  + (f"{n} elements on {len(rep['grids'])} grid(s)" if result.detected else f"no grid ({result.reason})")
                  + f" -> {args.output}")
    return 0


def _prepare_text(rep):
    """``prepare auto: prepared 1642 -> 49876 vertices (long thin triangles: ...)``, from the report."""
    p = rep["prepare"]
    done = (f"prepared {p['vertices_before']} -> {p['vertices_after']} vertices" if p["applied"]
            else f"left as it is ({p['vertices_after']} vertices)")
    rec = rep.get("reconstruction")
    rec = f"reconstructed {rec['faces']} faces from {rec['points']} points (ball pivoting); " if rec else ""
    return f"{rec}prepare {p['mode']}: {done} ({p['why']})"


def cmd_synth(args):
    from regrid import synthetic

    families = (synthetic.FAMILIES + synthetic.NEGATIVE_FAMILIES + synthetic.NEARREGULAR_FAMILIES
                + synthetic.FRIEZE_FAMILIES + synthetic.FRIEZE_NEGATIVE_FAMILIES)
    rotational = synthetic.ROTATIONAL_FAMILIES + synthetic.ROTATIONAL_NEGATIVE_FAMILIES
    parts = synthetic.PARTS_FAMILIES + synthetic.PARTS_NEGATIVE_FAMILIES
    known = synthetic.NAMES + families + synthetic.CLOSED_FAMILIES + rotational + parts
    if args.name not in known:
        from ._declare import unknown_name_message

        raise InvalidParameterError("synth: " + unknown_name_message("shape", args.name, known))
    io.check_output_path(args.output, (".ply",), "output mesh")
    if args.truth:
        io.check_output_path(args.truth, (".json",), "truth file")
    if args.name in synthetic.CLOSED_FAMILIES:
        shape = synthetic.make_closed(args.name, n_vertices=args.n_vertices, seed=args.seed)
    elif args.name in families:
        shape = synthetic.make_family(args.name, n_vertices=args.n_vertices, seed=args.seed)
    elif args.name in rotational:
        shape = synthetic.make_rotational(args.name, n_vertices=args.n_vertices, seed=args.seed)
    elif args.name in parts:
        shape = synthetic.make_parts(args.name, n_vertices=args.n_vertices, seed=args.seed)
    else:
        shape = synthetic.make(args.name, n_vertices=args.n_vertices, seed=args.seed)
    io.write_ply(args.output, shape.V, shape.F, ascii=args.ascii)
    if args.truth:
        io.write_json(args.truth, shape.truth())
    print_status(args, f"{args.name}: {len(shape.V)} vertices, {len(shape.F)} faces -> {args.output}")
    return 0


def cmd_demo(args):
    from regrid import synthetic

    out = args.out_dir
    os.makedirs(out, exist_ok=True)
    shape = synthetic.make("square", n_vertices=args.n_vertices, seed=args.seed)
    mesh_path = os.path.join(out, "square.ply")
    io.write_ply(mesh_path, shape.V, shape.F)
    io.write_json(os.path.join(out, "square_truth.json"), shape.truth())
    _first_run_notice(args)
    bar = ProgressBar(quiet=args.quiet)
    values = filter_values(args, REGISTRY[DETECT])
    try:
        rep, result = commands.detect_one(mesh_path, os.path.join(out, "square_labels.ply"), values=values,
                                          prepare_values=None, report=os.path.join(out, "report.json"),
                                          figure=None if args.no_figure else os.path.join(out, "stages.png"),
                                          export_mlx=os.path.join(out, "detect.mlx"), progress=bar)
    finally:
        bar.close()
    n = sum(g["elements"] for g in rep["grids"])
    print_status(args, f"demo: {n} elements found (truth: {len(shape.truth()['nodes_flat'])} bumps); files in {out}/")
    return 0


def cmd_filters(args):
    from . import docs

    sys.stdout.write(docs.markdown() if args.markdown else docs.text_list())
    return 0


def cmd_docs(args):
    from . import docs

    io.check_output_path(args.output, (".md",), "docs file")
    with io.atomic_path(args.output) as tmp:
        with open(tmp, "w") as fh:
            fh.write(docs.markdown())
    print_status(args, f"wrote {args.output}")
    return 0


def cmd_apply(args):
    from . import meshset

    fdef = REGISTRY[args.filter]
    values = filter_values(args, fdef)
    io.check_output_path(args.output, (".ply",), "output mesh")
    if args.report:
        io.check_output_path(args.report, (".json",), "report")
    ms, _ = io.load_meshset(args.input, allow_points=True)   # the filter refuses a point cloud it cannot use
    bar = ProgressBar(quiet=args.quiet)
    try:
        res = meshset.run_filter(ms, fdef, values, progress=bar)
    finally:
        bar.close()
    with io.atomic_paths([args.output, args.report]) as (ply_tmp, report_tmp):   # both or neither
        commands.write_meshset_ply(ply_tmp, ms, ascii=args.ascii)
        if args.report:
            io.write_json(report_tmp, {"version": REPORT_VERSION, "filter": fdef.name, "result": res})
    print_status(args, f"{fdef.name}: {os.path.basename(args.input)} -> {args.output}")
    return 0


def cmd_scripts(args):
    from . import mlx

    shipped = mlx.shipped_scripts()
    width = max((len(n) for n in shipped), default=0)
    for name, (path, about) in shipped.items():
        print(f"{name:<{width}}  {about}" if not args.paths else f"{name:<{width}}  {path}")
    return 0


def cmd_run(args):
    from . import mlx

    args.script = mlx.resolve_script(args.script)
    bar = ProgressBar(quiet=args.quiet)
    try:
        rep = commands.run_mlx(args.script, args.input, args.output, report=args.report, ascii=args.ascii,
                               progress=bar)
    finally:
        bar.close()
    print_status(args, f"{os.path.basename(args.script)}: {len(rep['steps'])} filters on "
                  f"{os.path.basename(args.input)} -> {args.output}")
    return 0


def cmd_export_mlx(args):
    from . import mlx

    values = filter_values(args, REGISTRY[DETECT])
    prep = _prepare_values(args)
    io.check_output_path(args.output, (".mlx",), "script")
    mesh = io.read_mesh(args.input, allow_points=prep["reconstruct"])
    steps = [] if len(mesh.F) else [(PREPARE, prep)]  # a point cloud: reconstruction, then prepare as given
    if len(mesh.F) and regularity.prepare_decision(mesh.V, mesh.F, mode=prep["prepare"])["applied"]:
        steps.append((PREPARE, {**prep, "prepare": "on"}))     # what `regrid detect` runs on this mesh
    steps.append((DETECT, values))
    mlx.write_script(args.output, steps, diagonal=commands.mesh_diagonal(mesh.V),
                     header=f"Exported by regrid export-mlx for {os.path.basename(args.input)} "
                            "(Percentage values in its mesh units).")
    print_status(args, f"wrote {args.output}")
    return 0


def cmd_batch(args):
    from . import batch

    from . import mlx

    values = filter_values(args, REGISTRY[DETECT])
    prep = _prepare_values(args)
    if args.script:
        args.script = mlx.resolve_script(args.script)
    _first_run_notice(args)
    return batch.run_batch(args.input, args.output, script=args.script, jobs=args.jobs, scheduler=args.scheduler,
                           force=args.force, values=values, prepare_values=prep, figures=args.figures,
                           views=args.views, quiet=args.quiet)


def cmd_view(args):
    from . import pages

    io.check_output_path(args.output, (".html",), "viewer page")
    if not args.max_mb > 0:
        raise InvalidParameterError(f"view: --max-mb must be > 0 (megabytes of the page's mesh); got {args.max_mb}.")
    report = None
    if args.report:
        report = pages.read_report(args.report)
    mesh = io.read_mesh(args.input)
    shown = pages.write_view(args.output, mesh, report=report, title=os.path.basename(args.input),
                             max_bytes=args.max_mb * 1e6)
    what = f"a display mesh of {len(shown.V)} of {len(mesh.V)} vertices" if shown.decimated else \
        f"{len(mesh.V)} vertices"
    print_status(args, f"view: {os.path.basename(args.input)} ({what}) -> {args.output}")
    return 0


# ------------------------------------------------------- application commands
#: Application subcommands (paper section 4) -> their filter declaration.
APPLICATIONS = {
    "regularize": "meshing_regularize_elements",
    "substitute": "meshing_substitute_elements",
    "complete": "meshing_complete_scan",
    "superres": "meshing_super_resolution",
    "correspond": "compute_structural_correspondence",
}
#: Old subcommand -> current one; the old one still runs and warns with DeprecationWarning.
DEPRECATED_COMMANDS = {"regularise": "regularize"}
_APP_HELP = {
    "regularize": "Replace every element by the consensus element (conceal irregularities).",
    "substitute": "Replace every element by another (mesh file, height image or stamp:KIND).",
    "complete": "Close the holes of a scan (MeshLab) and heal them by consensus transfer along the grid.",
    "superres": "Super-resolve a coarse scan with a high-resolution element.",
    "correspond": "Dense structural correspondence between two meshes with equivalent lattices.",
}


def cmd_application(args):
    """``regularize``, ``substitute``, ``complete``, ``superres``, ``correspond``: one filter, PLY out."""
    from . import meshset

    if args.command in DEPRECATED_COMMANDS:
        old, args.command = args.command, DEPRECATED_COMMANDS[args.command]
        warnings.warn(f"'{PROG} {old}' is deprecated; use '{PROG} {args.command}'", DeprecationWarning, stacklevel=2)
    fdef = REGISTRY[APPLICATIONS[args.command]]
    values = filter_values(args, fdef, skip=("element",))
    if "element" in fdef.param_map:
        values = fdef.check_params({**values, "element": args.element})
        applications.check_element_spec(values["element"], fdef.name)
    io.check_output_path(args.output, (".ply",), "output mesh")
    if args.report:
        io.check_output_path(args.report, (".json",), "report")
    if args.figure:
        io.check_output_path(args.figure, FIGURE_EXTENSIONS, "figure")
    ms, mesh = io.load_meshset(args.input)
    inputs = {"path": os.fspath(args.input), "vertices": len(mesh.V), "faces": len(mesh.F)}
    if args.command == "correspond":
        target, tmesh = io.load_meshset(args.target)
        source_id = ms.current_mesh_id()
        t = target.current_mesh()
        tdata = meshset.current_vertex_data(target)
        meshset.add_mesh(ms, tmesh.V, tmesh.F, name=t.label(), attributes=tdata["attributes"])
        values = fdef.check_params({**values, "target_layer": ms.current_mesh_id()})
        ms.set_current_mesh(source_id)
        inputs["target"] = {"path": os.fspath(args.target), "vertices": len(tmesh.V), "faces": len(tmesh.F)}
    bar = ProgressBar(quiet=args.quiet)
    try:
        res, state = meshset.run_filter_with_details(ms, fdef, values, progress=bar)
    finally:
        bar.close()
    with io.atomic_paths([args.output, args.report, args.figure]) as (ply_tmp, report_tmp, figure_tmp):
        commands.write_meshset_ply(ply_tmp, ms, ascii=args.ascii)  # with 'corr' or 'filled' where the filter wrote them
        if args.report:
            io.write_json(report_tmp, {"version": REPORT_VERSION, "filter": fdef.name, "input": inputs,
                                       "parameters": {k: commands.jsonable(v) for k, v in values.items()},
                                       "result": res})
        if args.figure:
            _write_application_figure(figure_tmp, state, title=f"{args.command}: {os.path.basename(args.input)}")
    print_status(args, f"{args.command}: {os.path.basename(args.input)} -> {args.output}")
    return 0


def _write_application_figure(path, state, *, title):
    commands.save_figure(path, applications.application_figure(state, title=title))


def _add_application_parsers(sub):
    for cmd, name in [*APPLICATIONS.items(), *((o, APPLICATIONS[n]) for o, n in DEPRECATED_COMMANDS.items())]:
        fdef = REGISTRY[name]
        help_ = _APP_HELP[cmd] if cmd in _APP_HELP else f"Deprecated alias of '{DEPRECATED_COMMANDS[cmd]}'."
        a = sub.add_parser(cmd, help=help_, description=f"{fdef.label}. {fdef.description}")
        a.add_argument("input", metavar="A" if cmd == "correspond" else "INPUT",
                       help="Source mesh file (.ply, .obj, .stl, .off)." if cmd == "correspond"
                       else "Mesh file (.ply, .obj, .stl, .off).")
        if cmd == "correspond":
            a.add_argument("target", metavar="B", help="Target mesh file with an equivalent lattice.")
        out = "A_CORR.ply" if cmd == "correspond" else "OUTPUT.ply"
        add_output_options(a, out,
                           output_help="PLY to write" + (" (the source with a per-vertex int32 'corr': target vertex, "
                                                   "-1 none)." if cmd == "correspond" else "."),
                           report=("MATCHES.json" if cmd == "correspond" else "REPORT.json",
                             "Write the JSON report" + (" (lattice match and matched nodes)." if cmd == "correspond"
                                                        else " (the filter's result and the grid).")),
                           ascii_help=ASCII_HELP_BINARY_DEFAULT)
        a.add_argument("--figure", metavar="FIGURE.png", help="Write a before/after figure.")
        skip = ("target_layer",)
        if "element" in fdef.param_map:
            p = fdef.param_map["element"]
            a.add_argument("--element", required=True, metavar="ELEMENT", help=p.help)
            skip += ("element",)
        add_filter_options(a, fdef, skip=skip)
        add_common_options(a)
        a.set_defaults(func=cmd_application)


# ------------------------------------------------------------------- parser


def _add_detect_parser(sub):
    d = sub.add_parser("detect", help="Detect the grid and write a labelled PLY (+ report, figure).",
                       description=REGISTRY[DETECT].description)
    d.add_argument("input", metavar="INPUT", help="Mesh file (.ply, .obj, .stl, .off).")
    add_output_options(d, "OUTPUT.ply", output_help="Labelled PLY to write.",
                       report=("REPORT.json", "Write the JSON report (grids, timings, parameters)."),
                       ascii_help=ASCII_HELP_BINARY_DEFAULT)
    d.add_argument("--figure", metavar="STAGES.png", help="Write a figure of the pipeline stages.")
    d.add_argument("--export-mlx", metavar="X.mlx", help="Write the pipeline run as a MeshLab script.")
    add_filter_options(d, REGISTRY[DETECT])
    add_prepare_options(d)
    add_common_options(d)
    d.set_defaults(func=cmd_detect)


def _add_synth_parser(sub):
    s = sub.add_parser("synth", help="Generate a synthetic test shape with its ground truth.")
    s.add_argument("name", metavar="NAME", help="Shape name (regrid.synthetic.NAMES, e.g. square) or family "
                                                "(regrid.synthetic.FAMILIES, NEARREGULAR_FAMILIES, FRIEZE_FAMILIES, CLOSED_FAMILIES, "
                                                "ROTATIONAL_FAMILIES, PARTS_FAMILIES, "
                                                "e.g. tapered_wall_family: parameters drawn from --seed).")
    add_output_options(s, "mesh.ply", ascii_help=ASCII_HELP)
    s.add_argument("--truth", metavar="truth.json", help="Write the ground truth as JSON.")
    s.add_argument("--n-vertices", type=int, default=50_000, help="Target vertex count (default: 50000).")
    s.add_argument("--seed", type=int, default=0, help="Seed (default: 0).")
    add_common_options(s)
    s.set_defaults(func=cmd_synth)


def _add_listing_parsers(sub):
    """The commands that print or write the package's own material: demo, filters, docs."""
    m = sub.add_parser("demo", help="Synthesise the 'square' shape, detect, write PLY + report + figure.")
    m.add_argument("out_dir", nargs="?", default="regrid_demo", metavar="OUT_DIR",
                   help="Output directory (default: regrid_demo).")
    m.add_argument("--n-vertices", type=int, default=50_000, help="Vertices of the shape (default: 50000).")
    m.add_argument("--seed", type=int, default=0, help="Seed of the shape (default: 0).")
    m.add_argument("--no-figure", action="store_true", help="Skip the stage figure.")
    add_filter_options(m, REGISTRY[DETECT], skip=("seed",))
    add_common_options(m)
    m.set_defaults(func=cmd_demo)

    f = sub.add_parser("filters", help="List every regrid filter with its parameters.")
    f.add_argument("--markdown", action="store_true", help="Print the Markdown reference (docs/filters.md).")
    add_common_options(f)
    f.set_defaults(func=cmd_filters)

    g = sub.add_parser("docs", help="Regenerate the filter reference docs/filters.md.")
    add_output_options(g, "FILE.md", output_help="Output file (default: docs/filters.md).", required=False,
                       default=os.path.join("docs", "filters.md"))
    add_common_options(g)
    g.set_defaults(func=cmd_docs)


def _add_apply_parser(sub):
    a = sub.add_parser("apply", help="Apply one regrid filter to a mesh file.")
    asub = a.add_subparsers(dest="filter", metavar="FILTER")
    asub.required = True
    for fdef in REGISTRY.values():
        fa = asub.add_parser(fdef.name, help=fdef.label, description=f"{fdef.label}. {fdef.description}")
        fa.add_argument("input", metavar="INPUT")
        add_output_options(fa, "OUTPUT.ply", report=("R.json", "Write the filter's returned dict as JSON."),
                           ascii_help=ASCII_HELP)
        add_filter_options(fa, fdef)
        add_common_options(fa)
        fa.set_defaults(func=cmd_apply)


def _add_script_parsers(sub):
    """The MeshLab script commands: run, scripts."""
    r = sub.add_parser("run", help="Run a MeshLab .mlx script (MeshLab and regrid filters) on a mesh.")
    r.add_argument("script", metavar="SCRIPT.mlx",
                   help="A script file, or the name of a shipped script (`regrid scripts` lists them).")
    r.add_argument("input", metavar="INPUT")
    add_output_options(r, "OUTPUT.ply", report=("R.json", "Write each step's result (and the grid) as JSON."),
                       ascii_help=ASCII_HELP)
    add_common_options(r)
    r.set_defaults(func=cmd_run)

    t = sub.add_parser("scripts", help="List the shipped .mlx scripts (regrid run NAME runs one by name).")
    t.add_argument("--paths", action="store_true", help="Print each script's file instead of its description.")
    add_common_options(t)
    t.set_defaults(func=cmd_scripts)


def _add_batch_parser(sub):
    b = sub.add_parser("batch", help="Detect (or run a script) on many files, skipping finished ones.")
    b.add_argument("input", metavar="INPUT_GLOB_OR_DIR", help="A directory or a glob like 'scans/*.ply'.")
    add_output_options(b, "OUT_DIR")
    b.add_argument("--script", metavar="S.mlx",
                   help="Run this .mlx (a file or a shipped script's name) instead of the default detection.")
    b.add_argument("--jobs", type=int, default=1, help="Parallel worker processes (default: 1).")
    b.add_argument("--scheduler", metavar="tcp://HOST:PORT|local:N",
                   help="Run the files on a dask.distributed cluster: a running scheduler's address, or local:N "
                        "for N single-threaded worker processes here (needs pip install 'regrid[dask]').")
    b.add_argument("--figures", action="store_true", help="Also write each scan's stage figure NAME.png.")
    b.add_argument("--views", action="store_true", help="Also write each scan's 3D viewer page NAME.html.")
    b.add_argument("--force", action="store_true", help="Redo files whose outputs exist.")
    add_filter_options(b, REGISTRY[DETECT])
    add_prepare_options(b)
    add_common_options(b)
    b.set_defaults(func=cmd_batch)


def _add_view_parsers(sub):
    """The commands that write a view of a run rather than a mesh: view, export-mlx."""
    w = sub.add_parser("view", help="Write an interactive 3D view (one offline HTML file) of a labelled PLY.")
    w.add_argument("input", metavar="LABELS.ply", help="A labelled PLY (regrid detect / batch output).")
    add_output_options(w, "VIEW.html", output_help="The HTML page to write.",
                       report=("REPORT.json", "The detection report: draws its nodes and grid lines "
                                        "(default: nodes at label centres)."))
    w.add_argument("--max-mb", type=float, default=VIEW_MAX_BYTES / 1e6, metavar="MB",
                   help="Byte budget of the page's mesh (default %(default)g MB); a larger mesh is shown decimated "
                        "with its label boundaries kept (the PLY stays whole).")
    add_common_options(w)
    w.set_defaults(func=cmd_view)

    e = sub.add_parser("export-mlx", help="Write the detection pipeline as a MeshLab .mlx script.")
    e.add_argument("input", metavar="INPUT", help="Mesh the script is for (Percentage values use its size).")
    add_output_options(e, "X.mlx")
    add_filter_options(e, REGISTRY[DETECT])
    add_prepare_options(e)
    add_common_options(e)
    e.set_defaults(func=cmd_export_mlx)


def build_parser():
    """The argparse parser of ``regrid`` (subcommands and filter options from REGISTRY)."""
    p = argparse.ArgumentParser(
        prog=PROG,
        description="Intrinsic regularity detection on 3D meshes (Mitra, Bronstein & Bronstein 2010): "
                    "regrid's pymeshlab filters from the command line.",
        epilog="Exit status: 0 success (also when no grid is found), 2 usage/input error, 1 processing failure.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_detect_parser(sub)
    _add_synth_parser(sub)
    _add_listing_parsers(sub)
    _add_apply_parser(sub)
    _add_script_parsers(sub)
    _add_batch_parser(sub)
    _add_view_parsers(sub)
    _add_application_parsers(sub)
    return p


def main(argv=None):
    """Entry point of the ``regrid`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except _USAGE_ERRORS as exc:
        return _error(args, exc, 2)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # top level: any processing failure is one line (traceback with --debug)
        return _error(args, exc, 1)


def _error(args, exc, code):
    if getattr(args, "debug", False):
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    msg = str(exc).strip().replace("\n", " ") or type(exc).__name__
    print(f"{PROG} {args.command}: error: {msg}", file=sys.stderr)
    return code


def console(argv=None):
    """The ``regrid`` console script: :func:`main` in a process that ends when it returns, each
    warning printed as one line (``regrid detect: warning: ...``; in-process callers of :func:`main`
    keep their own warning handling, pytest's included).

    Python's cyclic garbage collector would otherwise walk every object of
    numpy, scipy and numba, once per full collection during the run and once
    more at exit (~0.25 s of a 50K-vertex ``regrid detect``). Freezing moves
    the objects that exist into a generation the collector skips: once after
    the imports, and once before exit. Objects are still freed by reference
    counting; only cycles that existed at a freeze stay until the process
    ends, which is why in-process callers (tests, ``python -c``) call
    :func:`main`, not this.
    """
    gc.freeze()
    try:
        with warnings.catch_warnings():
            warnings.showwarning = functools.partial(_show_warning, _command_name(argv))
            return main(argv)
    finally:
        gc.freeze()


def _command_name(argv):
    """``regrid detect``: the program and its subcommand, as error lines name them."""
    words = sys.argv[1:] if argv is None else list(argv)
    command = next((w for w in words if not str(w).startswith("-")), None)
    return f"{PROG} {command}" if command else PROG


def _show_warning(prog, message, category, filename, lineno, file=None, line=None):
    """A warning as one line, ``regrid detect: warning: ...``: no file, line number or source line
    (Python's default format prints the line of code that warned)."""
    text = " ".join(str(message).split()) or category.__name__
    print(f"{prog}: warning: {text}", file=sys.stderr if file is None else file)


if __name__ == "__main__":
    sys.exit(console())
