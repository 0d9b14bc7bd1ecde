"""The bodies of ``regrid detect`` and ``regrid run``, shared by the command line and ``regrid batch``.

:mod:`.cli` parses arguments and :mod:`.batch` schedules files; both call
these functions, which check every output path first, run the pipeline (or
an ``.mlx`` script) and write the labelled PLY, the report and the figure
atomically. Nothing here imports :mod:`.cli` or :mod:`.batch`.
"""

import os

import numpy as np

from . import io
from ._declare import REGISTRY
from .errors import InputFileError

__all__ = ["DETECT", "PREPARE", "REPORT_VERSION", "FIGURE_EXTENSIONS", "build_report", "detect_one", "run_mlx",
           "write_figure", "save_figure", "write_meshset_ply", "write_labelled_ply", "mesh_diagonal", "jsonable"]

DETECT = "compute_regularity_labels_per_vertex"
PREPARE = "meshing_prepare_scan"
REPORT_VERSION = 1
FIGURE_EXTENSIONS = (".png", ".pdf", ".svg", ".jpg")


def build_report(summary, *, input_path, n_vertices, n_faces, extra_parameters=None):
    """The REPORT.json object (version 1) from ``regrid.result.summary(result)``."""
    parameters = dict(summary.get("parameters", {}))
    if extra_parameters:
        parameters.update(extra_parameters)
    return {
        "version": REPORT_VERSION,
        "input": {"path": os.fspath(input_path), "vertices": int(n_vertices), "faces": int(n_faces)},
        "grids": summary.get("grids", []),
        "topology": summary.get("topology"),
        "timings": summary.get("timings", {}),
        "parameters": parameters,
    }


def write_figure(path, result, V, F):
    """The stage figure of ``result`` (:func:`regrid.figures.stages_figure`), written atomically."""
    from regrid.figures import stages_figure

    save_figure(path, stages_figure(result, V, F))


def save_figure(path, fig):
    """Save a matplotlib figure atomically in the format of the path's extension, then close it."""
    try:
        with io.atomic_path(path) as tmp:
            fig.savefig(tmp, format=os.path.splitext(path)[1][1:].lower(), dpi=110)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def write_meshset_ply(path, ms, *, ascii=False):
    """Write the current mesh of ``ms`` with its regrid attributes as a labelled PLY."""
    from . import meshset

    V, F = meshset.current_arrays(ms, caller="regrid")
    data = meshset.current_vertex_data(ms)
    write_labelled_ply(path, V, F, data["attributes"], quality=data["quality"], normals=data["normals"],
                       colors=data["colors"], ascii=ascii)


def write_labelled_ply(path, V, F, attributes, *, quality, normals, colors, ascii=False):
    """A labelled PLY from per-vertex regrid attributes (``label``, ``grid``, ``u``, ``v``, ``descriptor``,
    and the others of ``vertex_attributes.ATTRIBUTES``, such as ``filled`` and ``corr``)."""
    a = attributes
    named = ("label", "grid", "u", "v", "descriptor")
    uv = np.column_stack([a["u"], a["v"]]) if "u" in a and "v" in a else None
    labels = a.get("label")
    if labels is None and quality is not None:
        labels = quality
    io.write_ply(path, V, F, labels=None if labels is None else np.round(labels).astype(np.int32),
                 grid=None if "grid" not in a else np.round(a["grid"]).astype(np.int32), uv=uv,
                 descriptor=a.get("descriptor"),
                 normals=normals if normals is not None and normals.shape == V.shape else None,
                 colors=colors, attributes={k: v for k, v in a.items() if k not in named}, ascii=ascii)


def detect_one(input_path, output, *, values, prepare_values, report=None, figure=None, export_mlx=None,
               ascii=False, progress=None):
    """Shared by ``detect``, ``demo`` and ``batch``: returns (report dict, result).

    ``prepare_values`` are the values of "Regularity: Prepare Scan" (None: ``prepare="off"``, no
    reconstruction). When its ``prepare`` decides against resampling (:func:`.regularity.prepare_decision`)
    and the file has faces, no MeshLab filter runs: the mesh goes from the file to the pipeline and back
    as arrays and pymeshlab is never imported; the PLY written is the one "Detect and Label" on a
    MeshSet gives. Otherwise the filter runs on a MeshSet first (reconstruction, cleaning, resampling).
    Every output is written to a temporary file and all are moved into place only once all succeeded.
    """
    from . import regularity

    io.check_output_path(output, (".ply",), "output mesh")
    for path, exts, what in ((report, (".json",), "report"), (figure, FIGURE_EXTENSIONS, "figure"),
                             (export_mlx, (".mlx",), "script")):
        if path is not None:
            io.check_output_path(path, exts, what)
    pvalues = REGISTRY[PREPARE].check_params(prepare_values if prepare_values is not None else {"prepare": "off"})
    params = REGISTRY[DETECT].check_params(values)
    mesh = io.read_mesh(input_path, allow_points=True)
    cloud = len(mesh.F) == 0
    if cloud and not pvalues["reconstruct"]:
        raise InputFileError(regularity.point_cloud_message(os.path.basename(os.fspath(input_path))))
    decision = None if cloud else regularity.prepare_decision(mesh.V, mesh.F, mode=pvalues["prepare"])
    steps = []
    prep = None
    if not cloud and not decision["applied"]:
        V, F = mesh.V, mesh.F
        diagonal = mesh_diagonal(V)
        color_by_label = params.pop("color_by_label")
        result = regularity.detect_arrays(V, F, progress=progress, **params)
        attributes, quality, colors = regularity.label_attributes(result, len(V), color_by_label=color_by_label)
        if colors is None:                      # kept colours; MeshLab's default is white
            colors = mesh.colors if mesh.colors is not None else np.full((len(V), 4), 255, np.uint8)

        def write_mesh(path):
            write_labelled_ply(path, V, F, attributes, quality=quality, normals=mesh.normals, colors=colors,
                               ascii=ascii)
    else:
        from . import meshset

        ms = io.meshset_of(mesh)
        diagonal = meshset.mesh_diagonal(ms)
        if progress is not None:
            progress(0.0, "reconstructing" if cloud else "preparing")
        prep = meshset.run_filter(ms, REGISTRY[PREPARE], pvalues, progress=None)
        # the script reproduces what ran: reconstruction, and cleaning + resampling where they were applied
        steps.append((PREPARE, {**pvalues, "prepare": "on" if prep["prepare"]["applied"] else "off"}))
        decision = prep["prepare"]
        _, detail = meshset.run_filter_with_details(ms, REGISTRY[DETECT], values, progress=progress)
        result, V, F = detail["result"], detail["V"], detail["F"]

        def write_mesh(path):
            write_meshset_ply(path, ms, ascii=ascii)
    steps.append((DETECT, values))
    from regrid.result import summary

    extra = {"filter": DETECT, **{k: jsonable(v) for k, v in values.items()}}
    if prep is not None:
        extra["prepare"] = prep
    rep = build_report(summary(result), input_path=input_path, n_vertices=len(mesh.V), n_faces=len(mesh.F),
                       extra_parameters=extra)
    rep["prepare"] = {**{k: decision[k] for k in ("mode", "applied", "why")},
                      "vertices_before": len(mesh.V) if prep is None else prep["vertices_before"],
                      "vertices_after": len(V), "faces_after": len(F),
                      **{k: decision[k] for k in ("edge_over_sqrt_area", "thin_face_share")}}
    if prep is not None and prep["reconstruction"] is not None:
        rep["reconstruction"] = prep["reconstruction"]
    rep.update(detected=bool(result.detected), reason=result.reason)
    rep_out = dict(rep)
    with io.atomic_paths([output, report, figure, export_mlx]) as (ply_tmp, report_tmp, figure_tmp, mlx_tmp):
        write_mesh(ply_tmp)
        if report is not None:
            io.write_json(report_tmp, rep)
        if figure is not None:
            write_figure(figure_tmp, result, V, F)
        if export_mlx is not None:
            from . import mlx

            mlx.write_script(mlx_tmp, steps, diagonal=diagonal,
                             header=f"Exported by regrid detect from {os.path.basename(input_path)}.\n"
                                    f"Expected result: {_expected(result)}")
    return rep_out, result


def mesh_diagonal(V):
    """Bounding-box diagonal (what Percentage parameters refer to; MeshLab's value)."""
    return float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))


def jsonable(v):
    """A parameter value as the report writes it (an absolute length as ``{"absolute": value}``)."""
    from ._declare import Absolute

    return {"absolute": v.value} if isinstance(v, Absolute) else v


def _expected(result):
    if not result.detected:
        return f"no grid ({result.reason})."
    return f"{int(np.max(result.labels))} structural elements labelled 1..N in vertex quality; 0 elsewhere."


def run_mlx(script, input_path, output, *, report=None, ascii=False, progress=None):
    """Validate ``script`` fully, then run it on ``input_path`` and write ``output`` (and ``report``)."""
    from . import meshset, mlx

    steps = mlx.parse_script(script)
    io.check_output_path(output, (".ply",), "output mesh")
    if report:
        io.check_output_path(report, (".json",), "report")
    ms, mesh = io.load_meshset(input_path, allow_points=True)   # a script may start by reconstructing it
    results, details = mlx.run_script_with_details(ms, steps, path=script, progress=progress)
    meshset.current_arrays(ms, caller=os.path.basename(script))
    rep = {"version": REPORT_VERSION, "script": os.fspath(script),
           "input": {"path": os.fspath(input_path), "vertices": len(mesh.V), "faces": len(mesh.F)},
           "steps": results}
    last = next((d["result"] for d in reversed(details) if d is not None), None)  # the last detection
    if last is not None:
        from regrid.result import summary

        s = summary(last)
        rep.update(grids=s["grids"], timings=s["timings"], parameters=s["parameters"])
    with io.atomic_paths([output, report]) as (ply_tmp, report_tmp):   # both or neither
        write_meshset_ply(ply_tmp, ms, ascii=ascii)
        if report:
            io.write_json(report_tmp, rep)
    return rep
