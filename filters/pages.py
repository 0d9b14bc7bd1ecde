"""Offline HTML pages: the batch report ``index.html`` and the 3D viewer of a labelled PLY.

Both pages are single files with everything inline (styles, script, data,
images as base64): they open from ``file://`` with no server and no network.
The viewer is a small WebGL program of its own; the mesh travels as base64
typed arrays (float32 positions, int8 normals, uint32 triangles, uint8
colours per colouring).
"""

import base64
import html
import json
import os

import numpy as np

from . import io, raster
from .errors import InputFileError, InvalidParameterError

__all__ = ["read_report", "vertex_colorings", "write_thumbnail", "write_view", "write_index"]

_NONE_RGB = (70, 90, 200)           # vertices on no grid, in the grid colouring
_GRID_RGB = ((230, 120, 30), (40, 170, 90), (200, 50, 160), (220, 200, 40), (60, 190, 200), (150, 90, 40))
#: Descriptor ramp (low -> high), linear in between; no matplotlib needed.
_RAMP = np.array([(48, 18, 59), (40, 120, 220), (30, 200, 150), (220, 220, 40), (180, 20, 20)], dtype=np.float64)


def read_report(path):
    """A REPORT.json as a dict; raises InputFileError naming the file when it cannot be read."""
    try:
        with open(path) as fh:
            report = json.load(fh)
    except (OSError, ValueError) as exc:
        raise InputFileError(f"{os.path.basename(path)}: unreadable report ({exc}).") from exc
    if not isinstance(report, dict):
        raise InputFileError(f"{os.path.basename(path)}: a report is a JSON object; got {type(report).__name__}.")
    return report


def vertex_colorings(mesh):
    """``{name: (n, 3) uint8}`` for the viewer and thumbnail: ``label``, ``grid``, ``descriptor``, ``file``.

    Only the colourings the PLY carries data for are returned (``file`` is the PLY's own colours).
    """
    from regrid.labels import label_colors

    a = mesh.attributes
    n = len(mesh.V)
    out = {}
    labels = a.get("label", a.get("quality"))
    grid = a.get("grid")
    if labels is not None:
        labels = np.maximum(np.round(np.nan_to_num(labels)), 0).astype(np.int64)
        g = None if grid is None else np.round(grid).astype(np.int64)
        out["label"] = np.asarray(label_colors(labels, g))[:, :3].astype(np.uint8)
    if grid is not None:
        g = np.round(grid).astype(np.int64)
        rgb = np.tile(np.array(_NONE_RGB, np.uint8), (n, 1))
        on = g >= 0
        rgb[on] = np.array(_GRID_RGB, np.uint8)[g[on] % len(_GRID_RGB)]
        out["grid"] = rgb
    d = a.get("descriptor")
    if d is not None and np.isfinite(d).any():
        d = np.asarray(d, dtype=np.float64)
        lo, hi = np.nanpercentile(d, [2, 98])
        t = np.clip((np.nan_to_num(d, nan=lo) - lo) / max(hi - lo, 1e-12), 0, 1) * (len(_RAMP) - 1)
        k = np.minimum(t.astype(np.int64), len(_RAMP) - 2)
        rgb = _RAMP[k] + (t - k)[:, None] * (_RAMP[k + 1] - _RAMP[k])
        rgb[~np.isfinite(a["descriptor"])] = 128
        out["descriptor"] = np.round(rgb).astype(np.uint8)
    if mesh.colors is not None:
        out["file"] = np.asarray(mesh.colors)[:, :3].astype(np.uint8)
    if not out:
        out["file"] = np.full((n, 3), 200, np.uint8)
    return out


def write_thumbnail(path, mesh, *, width=192, height=144):
    """A PNG of the labelled surface (label colours where the PLY has labels), written atomically."""
    colorings = vertex_colorings(mesh)
    rgb = colorings.get("label", next(iter(colorings.values())))
    image = raster.render(mesh.V, mesh.F, rgb, width=width, height=height, normals=mesh.normals)
    with io.atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(raster.png_bytes(image))


# ------------------------------------------------------------------- viewer
def _b64(array, dtype):
    return base64.b64encode(np.ascontiguousarray(array, dtype=dtype).tobytes()).decode("ascii")


def _overlays(mesh, report):
    """Nodes ``[[x, y, z, grid], ...]`` and grid lines ``[[i, j], ...]`` (node indices) in mesh coordinates.

    With a report: its validated nodes, and a line between nodes of one grid
    whose lattice indices differ by one generator. Without: one node at the
    centre of each label's vertices, no lines.
    """
    nodes, lines = [], []
    if report is not None:
        for g, grid in enumerate(report.get("grids", [])):
            at = {}
            for node in grid.get("nodes", []):
                at[tuple(node["ij"])] = len(nodes)
                nodes.append([*map(float, node["xyz"]), g])
            for (i, j), k in at.items():
                for step in ((i + 1, j), (i, j + 1)):
                    if step in at:
                        lines.append([k, at[step]])
        return nodes, lines
    labels = mesh.attributes.get("label")
    if labels is not None:
        labels = np.round(labels).astype(np.int64)
        grid = mesh.attributes.get("grid")
        for k in np.unique(labels[labels > 0]):
            members = labels == k
            g = int(np.round(grid[members][0])) if grid is not None else 0
            nodes.append([*map(float, mesh.V[members].mean(axis=0)), g])
    return nodes, lines


#: Byte budget of a viewer page's mesh arrays; a larger mesh is shown as a decimated display mesh.
VIEW_MAX_BYTES = 12_000_000


def write_view(path, mesh, *, report=None, title="", max_bytes=VIEW_MAX_BYTES):
    """Write the interactive viewer page of a labelled mesh (:class:`.io.MeshFile`), atomically.

    The mesh is moved to its view frame (:func:`.raster.view_frame`, looking at
    its widest side) and scaled to unit radius; overlays get the same transform.
    A mesh whose arrays would take more than ``max_bytes`` is shown as a
    decimated display mesh (:func:`.display.display_mesh`: label boundaries
    kept, each display vertex carrying its own full-mesh vertex's colours);
    the page says so. Colourings, nodes and grid lines come from the full mesh.
    """
    from regrid.mesh import vertex_normals

    from . import display

    io.check_output_path(path, (".html",), "viewer page")
    if not max_bytes > 0:
        raise InvalidParameterError(f"write_view: max_bytes (the page's mesh budget) must be > 0; got {max_bytes}.")
    colorings = vertex_colorings(mesh)
    a = mesh.attributes
    keys = display.region_keys(a.get("label", a.get("quality")), a.get("grid"))
    shown = display.display_mesh(mesh.V, mesh.F, keys, max_bytes=max_bytes, n_colorings=len(colorings))
    center, R = raster.view_frame(mesh.V, tilt_deg=0.0, normals=mesh.normals)
    P = (shown.V - center) @ R.T
    radius = max(float(np.linalg.norm((mesh.V - center) @ R.T, axis=1).max()), 1e-12)
    P /= radius
    N = vertex_normals(P, shown.F)
    nodes, lines = _overlays(mesh, report)
    if nodes:
        xyz = (np.array([n[:3] for n in nodes]) - center) @ R.T / radius
        nodes = [[*map(float, p), int(n[3])] for p, n in zip(xyz, nodes)]
    data = {
        "title": title,
        "vertices": len(P), "faces": len(shown.F),
        "full_vertices": len(mesh.V), "full_faces": len(mesh.F), "decimated": shown.decimated,
        "positions": _b64(P, "<f4"),
        "normals": _b64(np.round(np.clip(N, -1, 1) * 127), "i1"),
        "indices": _b64(shown.F, "<u4"),
        "colorings": {k: _b64(v[shown.source], "u1") for k, v in colorings.items()},
        "nodes": nodes, "lines": lines,
        "grids": [{"kind": g.get("kind", "lattice"), "elements": g.get("elements"),
                   "generator_lengths": g.get("generator_lengths"), "angle_deg": g.get("angle_deg"),
                   "order": g.get("order"), "radius": g.get("radius")}
                  for g in (report or {}).get("grids", [])],
    }
    page = _VIEW_HTML.replace("__TITLE__", html.escape(title or "regrid view"))
    page = page.replace("__DATA__", json.dumps(data).replace("</", "<\\/"))
    with io.atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(page)
    return shown


# -------------------------------------------------------------------- index
def _fmt(x, digits=3):
    return "" if x is None else f"{x:.{digits}g}" if isinstance(x, float) else str(x)


def _index_row(row, out_dir):
    name = os.path.basename(row["input"])
    stem = os.path.splitext(name)[0]
    report = {}
    if row.get("report") and os.path.exists(row["report"]):
        report = read_report(row["report"])
    grids = report.get("grids", [])
    lengths = "; ".join((f"{g['kind']} " if g.get("kind", "lattice") != "lattice" else "")
                        + (f"order {g.get('order')}, radius " + ", ".join(_fmt(v) for v in g.get("radius", []))
                           if g.get("kind") == "rotational" else
                           ", ".join(_fmt(v) for v in g.get("generator_lengths", []))) for g in grids)
    angles = "; ".join(_fmt(g.get("angle_deg"), 4) for g in grids)
    cells = [("scan", name, html.escape(name))]
    status = row["status"]
    cells.append(("status", status, f'<span class="{html.escape(status)}">{html.escape(status)}</span>'))
    for key, value in (("grids", row.get("grids")), ("elements", row.get("elements"))):
        cells.append((key, "" if value is None else value, _fmt(value)))
    cells.append(("lengths", grids[0]["generator_lengths"][0] if grids else "", html.escape(lengths)))
    cells.append(("angle", grids[0]["angle_deg"] if grids else "", html.escape(angles)))
    seconds = row.get("seconds")
    cells.append(("time", "" if seconds is None else round(seconds, 3), "" if seconds is None else f"{seconds:.1f}"))
    cells.append(("worker", row.get("worker", ""), html.escape(str(row.get("worker", "")))))
    thumb = os.path.join(out_dir, stem + ".thumb.png")
    img = ""
    if status != "failed" and os.path.exists(thumb):
        with open(thumb, "rb") as fh:
            img = f'<img alt="{html.escape(stem)}" src="data:image/png;base64,{base64.b64encode(fh.read()).decode()}">'
    cells.append(("thumbnail", "", img))
    links = []
    for label, file in (("figure", stem + ".png"), ("viewer", stem + ".html"), ("PLY", stem + ".ply"),
                        ("report", stem + ".json")):
        if status != "failed" and os.path.exists(os.path.join(out_dir, file)):
            links.append(f'<a href="{html.escape(file)}">{label}</a>')
    detail = " ".join(links) if status != "failed" else f'<span class="error">{html.escape(row.get("error", ""))}</span>'
    cells.append(("detail", "", detail))
    tds = "".join(f'<td data-sort="{html.escape(str(sort))}">{content}</td>' for _, sort, content in cells)
    return f'<tr class="scan">{tds}</tr>'


def write_index(path, summary, out_dir):
    """Write the batch report ``index.html`` (one row per scan, sortable by column), atomically."""
    header = ["scan", "status", "grids", "elements", "generator lengths", "angle (deg)", "time (s)", "worker",
              "thumbnail", "files / error"]
    rows = "\n".join(_index_row(r, out_dir) for r in summary["files"])
    ths = "".join(f'<th data-col="{k}">{html.escape(h)}</th>' for k, h in enumerate(header))
    counts = f'{summary["inputs"]} scans: {summary["ok"]} done, {summary["skipped"]} skipped, ' \
             f'{summary["failed"]} failed'
    page = _INDEX_HTML.replace("__HEAD__", ths).replace("__ROWS__", rows).replace("__COUNTS__", html.escape(counts))
    with io.atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(page)


_INDEX_HTML = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>regrid batch</title>
<style>
body { font: 14px sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; }
th, td { border-bottom: 1px solid #ddd; padding: 4px 8px; text-align: left; vertical-align: middle; }
th { cursor: pointer; background: #f2f2f2; user-select: none; }
th.up::after { content: " \\25B2"; } th.down::after { content: " \\25BC"; }
.ok { color: #176d2c; } .skipped { color: #555; } .failed, .error { color: #b00020; }
img { display: block; width: 192px; height: 144px; }
</style></head>
<body><h1>regrid batch</h1><p id="counts">__COUNTS__</p>
<table id="scans"><thead><tr>__HEAD__</tr></thead>
<tbody>
__ROWS__
</tbody></table>
<script>
"use strict";
(function () {
  var table = document.getElementById("scans");
  var heads = table.tHead.rows[0].cells;
  function key(row, col) {
    var text = row.cells[col].getAttribute("data-sort");
    var num = parseFloat(text);
    return text !== "" && isFinite(text) ? num : text.toLowerCase();
  }
  function sortBy(col, dir) {
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = key(a, col), y = key(b, col);
      if (typeof x !== typeof y) { return (typeof x === "number" ? -1 : 1) * dir; }
      return (x < y ? -1 : x > y ? 1 : 0) * dir;
    });
    rows.forEach(function (r) { body.appendChild(r); });
    for (var k = 0; k < heads.length; k++) { heads[k].className = ""; }
    heads[col].className = dir > 0 ? "up" : "down";
  }
  for (var k = 0; k < heads.length; k++) {
    heads[k].addEventListener("click", function (ev) {
      var col = Number(ev.currentTarget.getAttribute("data-col"));
      sortBy(col, ev.currentTarget.className === "up" ? -1 : 1);
    });
  }
  window.regridSort = sortBy;
})();
</script></body></html>
"""

_VIEW_HTML = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<style>
html, body { margin: 0; height: 100%; overflow: hidden; font: 13px sans-serif; background: #1e1f24; color: #eee; }
#view { position: absolute; left: 0; top: 0; width: 100%; height: 100%; display: block; }
#panel { position: absolute; left: 10px; top: 10px; background: rgba(0,0,0,0.55); padding: 8px 10px;
         border-radius: 4px; }
#panel label { margin-right: 8px; }
#info { margin-top: 4px; color: #bbb; white-space: pre; }
</style></head>
<body><canvas id="view"></canvas>
<div id="panel"><b>__TITLE__</b><br>
<label>colour <select id="coloring"></select></label>
<label><input type="checkbox" id="nodes" checked> nodes</label>
<label><input type="checkbox" id="lines" checked> grid lines</label>
<div id="info"></div></div>
<script id="data" type="application/json">__DATA__</script>
<script>
"use strict";
(function () {
  var D = JSON.parse(document.getElementById("data").textContent);
  function bytes(s) {
    var bin = atob(s), out = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) { out[i] = bin.charCodeAt(i); }
    return out;
  }
  var positions = new Float32Array(bytes(D.positions).buffer);
  var normals = new Int8Array(bytes(D.normals).buffer);
  var indices = new Uint32Array(bytes(D.indices).buffer);
  var canvas = document.getElementById("view");
  var gl = canvas.getContext("webgl2") || canvas.getContext("webgl");
  var info = document.getElementById("info");
  if (!gl) { info.textContent = "WebGL is not available in this browser."; return; }
  var webgl2 = typeof WebGL2RenderingContext !== "undefined" && gl instanceof WebGL2RenderingContext;
  if (!webgl2 && !gl.getExtension("OES_element_index_uint")) {
    info.textContent = "This browser cannot draw meshes of more than 65536 vertices."; return;
  }
  function shader(type, src) {
    var s = gl.createShader(type);
    gl.shaderSource(s, src); gl.compileShader(s);
    if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) { throw new Error(gl.getShaderInfoLog(s)); }
    return s;
  }
  function program(vs, fs) {
    var p = gl.createProgram();
    gl.attachShader(p, shader(gl.VERTEX_SHADER, vs)); gl.attachShader(p, shader(gl.FRAGMENT_SHADER, fs));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) { throw new Error(gl.getProgramInfoLog(p)); }
    return p;
  }
  var surface = program(
    "attribute vec3 pos; attribute vec3 nrm; attribute vec3 col; uniform mat4 mv; uniform mat4 proj;" +
    "varying vec3 vcol; varying vec3 vn;" +
    "void main() { vn = (mv * vec4(nrm, 0.0)).xyz; vcol = col; gl_Position = proj * mv * vec4(pos, 1.0); }",
    "precision mediump float; varying vec3 vcol; varying vec3 vn;" +
    "void main() { vec3 n = normalize(vn); float l = 0.3 + 0.7 * abs(dot(n, normalize(vec3(0.35, 0.45, 0.82))));" +
    " gl_FragColor = vec4(vcol * l, 1.0); }");
  var flat = program(
    "attribute vec3 pos; uniform mat4 mv; uniform mat4 proj; uniform float size;" +
    "void main() { gl_Position = proj * mv * vec4(pos, 1.0); gl_PointSize = size; }",
    "precision mediump float; uniform vec3 color; void main() { gl_FragColor = vec4(color, 1.0); }");
  function buffer(target, data) {
    var b = gl.createBuffer(); gl.bindBuffer(target, b); gl.bufferData(target, data, gl.STATIC_DRAW); return b;
  }
  var posBuf = buffer(gl.ARRAY_BUFFER, positions);
  var nrmBuf = buffer(gl.ARRAY_BUFFER, normals);
  var idxBuf = buffer(gl.ELEMENT_ARRAY_BUFFER, indices);
  var colBufs = {};
  var select = document.getElementById("coloring");
  Object.keys(D.colorings).forEach(function (name) {
    colBufs[name] = buffer(gl.ARRAY_BUFFER, bytes(D.colorings[name]));
    var opt = document.createElement("option"); opt.value = name; opt.textContent = name; select.appendChild(opt);
  });
  var nodeXYZ = new Float32Array(D.nodes.length * 3);
  D.nodes.forEach(function (n, k) { nodeXYZ[3 * k] = n[0]; nodeXYZ[3 * k + 1] = n[1]; nodeXYZ[3 * k + 2] = n[2]; });
  var lineXYZ = new Float32Array(D.lines.length * 6);
  D.lines.forEach(function (l, k) {
    for (var c = 0; c < 3; c++) { lineXYZ[6 * k + c] = nodeXYZ[3 * l[0] + c]; lineXYZ[6 * k + 3 + c] = nodeXYZ[3 * l[1] + c]; }
  });
  var nodeBuf = buffer(gl.ARRAY_BUFFER, nodeXYZ), lineBuf = buffer(gl.ARRAY_BUFFER, lineXYZ);
  var text = D.decimated ?
    "decimated display mesh: " + D.vertices + " of " + D.full_vertices + " vertices, " + D.faces + " of " +
    D.full_faces + " faces\\n(label boundaries kept; the PLY holds the full mesh), " + D.nodes.length + " nodes" :
    D.vertices + " vertices, " + D.faces + " faces, " + D.nodes.length + " nodes";
  D.grids.forEach(function (g, k) {
    text += "\\ngrid " + (k + 1) + " (" + (g.kind || "lattice") + "): " + g.elements + " elements, |g| " +
      (g.generator_lengths || []).map(function (v) { return v.toPrecision(4); }).join(", ") +
      (g.kind === "frieze" ? ", one row" : g.kind === "rotational" ? ", order " + g.order + ", radius " +
        (g.radius || []).map(function (v) { return v.toPrecision(4); }).join(", ") :
        ", angle " + (g.angle_deg === null ? "?" : g.angle_deg.toFixed(1)) + " deg");
  });
  info.textContent = text + "\\ndrag: rotate, wheel: zoom";

  var yaw = 0, pitch = -0.5, dist = 3.0;
  function mul(a, b) {
    var o = new Float32Array(16);
    for (var i = 0; i < 4; i++) { for (var j = 0; j < 4; j++) {
      var s = 0; for (var k = 0; k < 4; k++) { s += a[k * 4 + j] * b[i * 4 + k]; } o[i * 4 + j] = s;
    } }
    return o;
  }
  function rotX(t) { var c = Math.cos(t), s = Math.sin(t); return new Float32Array([1,0,0,0, 0,c,s,0, 0,-s,c,0, 0,0,0,1]); }
  function rotY(t) { var c = Math.cos(t), s = Math.sin(t); return new Float32Array([c,0,-s,0, 0,1,0,0, s,0,c,0, 0,0,0,1]); }
  function perspective(aspect) {
    var f = 1 / Math.tan(0.4), n = 0.05, fa = 50;
    return new Float32Array([f / aspect,0,0,0, 0,f,0,0, 0,0,(fa + n) / (n - fa),-1, 0,0,2 * fa * n / (n - fa),0]);
  }
  function attrib(prog, name, buf, size, type, norm) {
    var loc = gl.getAttribLocation(prog, name);
    gl.bindBuffer(gl.ARRAY_BUFFER, buf); gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, size, type, norm, 0, 0);
    return loc;
  }
  function draw() {
    var w = canvas.clientWidth * (window.devicePixelRatio || 1), h = canvas.clientHeight * (window.devicePixelRatio || 1);
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(0.118, 0.122, 0.141, 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    var mv = mul(new Float32Array([1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,-dist,1]), mul(rotX(pitch), rotY(yaw)));
    var proj = perspective(canvas.width / Math.max(canvas.height, 1));
    gl.enable(gl.DEPTH_TEST);
    gl.useProgram(surface);
    gl.uniformMatrix4fv(gl.getUniformLocation(surface, "mv"), false, mv);
    gl.uniformMatrix4fv(gl.getUniformLocation(surface, "proj"), false, proj);
    var locs = [attrib(surface, "pos", posBuf, 3, gl.FLOAT, false), attrib(surface, "nrm", nrmBuf, 3, gl.BYTE, true),
                attrib(surface, "col", colBufs[select.value], 3, gl.UNSIGNED_BYTE, true)];
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, idxBuf);
    gl.drawElements(gl.TRIANGLES, indices.length, gl.UNSIGNED_INT, 0);
    locs.forEach(function (l) { gl.disableVertexAttribArray(l); });
    gl.disable(gl.DEPTH_TEST);                   // overlays stay visible over the relief
    gl.useProgram(flat);
    gl.uniformMatrix4fv(gl.getUniformLocation(flat, "mv"), false, mv);
    gl.uniformMatrix4fv(gl.getUniformLocation(flat, "proj"), false, proj);
    if (document.getElementById("lines").checked && D.lines.length) {
      var l = attrib(flat, "pos", lineBuf, 3, gl.FLOAT, false);
      gl.uniform3f(gl.getUniformLocation(flat, "color"), 1.0, 1.0, 1.0);
      gl.drawArrays(gl.LINES, 0, 2 * D.lines.length); gl.disableVertexAttribArray(l);
    }
    if (document.getElementById("nodes").checked && D.nodes.length) {
      var p = attrib(flat, "pos", nodeBuf, 3, gl.FLOAT, false);
      gl.uniform3f(gl.getUniformLocation(flat, "color"), 0.05, 0.05, 0.05);
      gl.uniform1f(gl.getUniformLocation(flat, "size"), 7.0);
      gl.drawArrays(gl.POINTS, 0, D.nodes.length); gl.disableVertexAttribArray(p);
    }
  }
  var dragging = null;
  canvas.addEventListener("mousedown", function (e) { dragging = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", function () { dragging = null; });
  window.addEventListener("mousemove", function (e) {
    if (!dragging) { return; }
    yaw += (e.clientX - dragging[0]) * 0.01; pitch += (e.clientY - dragging[1]) * 0.01;
    pitch = Math.max(-1.57, Math.min(1.57, pitch)); dragging = [e.clientX, e.clientY]; draw();
  });
  canvas.addEventListener("wheel", function (e) {
    e.preventDefault(); dist = Math.max(0.3, Math.min(20, dist * Math.exp(e.deltaY * 0.001))); draw();
  }, { passive: false });
  ["coloring", "nodes", "lines"].forEach(function (id) { document.getElementById(id).addEventListener("change", draw); });
  window.addEventListener("resize", draw);
  draw();
  window.regridView = { vertices: D.vertices, faces: D.faces, full_vertices: D.full_vertices,
                        full_faces: D.full_faces, decimated: D.decimated, info: info.textContent,
                        nodes: D.nodes.length, lines: D.lines.length,
                        colorings: Object.keys(D.colorings), drawn: true,
                        ready_ms: Math.round(performance.now()) };   // since navigation: parsed, uploaded, drawn
})();
</script></body></html>
"""
