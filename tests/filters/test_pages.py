"""The batch report ``index.html``, the viewer ``regrid view`` and the thumbnail rasteriser.

The pages are opened in a real headless Chromium from ``file://`` with the
network off (``_chromium``); those tests skip, saying so, where no Chromium
is installed, and fail under ``CI=true`` (``.ci/run`` sets it and installs a
Chromium first).
"""

import base64
import io as _bytes_io
import json
import re

import numpy as np
import pytest

from regrid import synthetic
from regrid.errors import InvalidParameterError
from regrid.filters import io, pages, raster
from regrid.filters.cli import main

from tests.filters import _chromium
from tests.filters.test_display import truth_labels

FAST = ["--n-landmarks", "150", "--quiet"]
NAMES = ["a.ply", "b.ply"]


def _png(data):
    import matplotlib.pyplot as plt

    return np.round(plt.imread(_bytes_io.BytesIO(data), format="png") * 255).astype(np.uint8)


@pytest.fixture(scope="module")
def batch_out(tmp_path_factory):
    """A batch with --views and --figures over two synthetic scans and one broken file."""
    root = tmp_path_factory.mktemp("pages")
    src = root / "in"
    src.mkdir()
    for seed, name in enumerate(NAMES):
        shape = synthetic.make("square" if seed == 0 else "oblique", n_vertices=8000, seed=seed)
        io.write_ply(src / name, shape.V, shape.F)
    (src / "broken.ply").write_text("ply\ngarbage")
    out = root / "out"
    assert main(["batch", str(src), "-o", str(out), "--views", "--figures"] + FAST) == 1
    return out


@pytest.fixture(scope="module")
def large_scan(tmp_path_factory):
    """A 60K-vertex scan labelled from its truth, as a PLY with labels, grid and descriptor."""
    root = tmp_path_factory.mktemp("large")
    shape = synthetic.make("square", n_vertices=60_000, seed=2)
    labels = truth_labels(shape)
    height = np.linalg.norm(shape.V - shape.base, axis=1)
    io.write_ply(root / "large.ply", shape.V, shape.F, labels=labels, grid=np.where(labels > 0, 0, -1),
                 descriptor=height)
    return root / "large.ply"


@pytest.fixture(scope="module")
def browser():
    exe = _chromium.find()
    if exe is None:
        why = ("no Chromium found (chromium, chromium-browser, google-chrome or $REGRID_CHROMIUM); "
               "install the Debian 'chromium' package to run the page tests")
        if _chromium.required():
            pytest.fail(why + " (CI=true: a missing browser fails the run)")
        pytest.skip(why)
    with _chromium.Browser(exe) as b:
        yield b


# ------------------------------------------------------------ without a browser
def test_rasteriser_keeps_the_nearest_surface():
    # two 1 x 1 squares stacked 0.2 apart, seen from +z (their normals): only the upper one shows
    g = np.linspace(0, 1, 11)
    X, Y = np.meshgrid(g, g)
    V0 = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
    F0 = np.array([[i * 11 + j, i * 11 + j + 1, (i + 1) * 11 + j] for i in range(10) for j in range(10)]
                  + [[i * 11 + j + 1, (i + 1) * 11 + j + 1, (i + 1) * 11 + j] for i in range(10) for j in range(10)])
    V = np.vstack([V0, V0 + [0, 0, 0.2]])
    F = np.vstack([F0, F0 + len(V0)])
    colors = np.repeat(np.array([[255, 0, 0], [0, 255, 0]], np.uint8), len(V0), axis=0)
    normals = np.tile([0.0, 0.0, 1.0], (len(V), 1))
    image = raster.render(V, F, colors, width=64, height=48, normals=normals, tilt_deg=0.0)
    covered = image[..., 3] == 255
    assert covered.mean() > 0.4 and not covered[0, 0]             # the squares fill the middle; corners empty
    rgb = image[covered][:, :3].astype(int)
    assert np.all(rgb[:, 1] > 0) and np.all(rgb[:, 0] == 0)       # every covered pixel is the upper (green) one
    assert np.array_equal(_png(raster.png_bytes(image)), image)   # the PNG encoder round-trips


def test_view_command_embeds_the_mesh_and_the_grid(batch_out, tmp_path):
    page = tmp_path / "v.html"
    assert main(["view", str(batch_out / "a.ply"), "-o", str(page), "--report", str(batch_out / "a.json"),
                 "--quiet"]) == 0
    text = page.read_text()
    assert "http://" not in text and "https://" not in text      # nothing to fetch: offline by construction
    data = json.loads(re.search(r'<script id="data" type="application/json">(.*?)</script>', text, re.S).group(1))
    mesh = io.read_mesh(batch_out / "a.ply")
    P = np.frombuffer(base64.b64decode(data["positions"]), "<f4").reshape(-1, 3)
    F = np.frombuffer(base64.b64decode(data["indices"]), "<u4").reshape(-1, 3)
    assert P.shape == mesh.V.shape and np.array_equal(F, mesh.F)
    # positions are the mesh moved rigidly and scaled to unit radius: pairwise distances scale uniformly
    d_mesh = np.linalg.norm(mesh.V[F[:, 0]] - mesh.V[F[:, 1]], axis=1)
    d_page = np.linalg.norm(P[F[:, 0]] - P[F[:, 1]], axis=1)
    np.testing.assert_allclose(d_page / d_page.mean(), d_mesh / d_mesh.mean(), rtol=1e-4, atol=1e-5)
    report = json.loads((batch_out / "a.json").read_text())
    assert len(data["nodes"]) == report["grids"][0]["elements"] > 0
    assert 0 < len(data["lines"]) <= 2 * len(data["nodes"])
    assert set(data["colorings"]) >= {"label", "grid", "descriptor"}
    label_rgb = np.frombuffer(base64.b64decode(data["colorings"]["label"]), "u1").reshape(-1, 3)
    np.testing.assert_array_equal(label_rgb, pages.vertex_colorings(mesh)["label"])


def test_view_without_report_puts_nodes_at_label_centres(batch_out, tmp_path):
    page = tmp_path / "v.html"
    assert main(["view", str(batch_out / "a.ply"), "-o", str(page), "--quiet"]) == 0
    data = json.loads(re.search(r'type="application/json">(.*?)</script>', page.read_text(), re.S).group(1))
    labels = io.read_mesh(batch_out / "a.ply").attributes["label"]
    assert len(data["nodes"]) == len(np.unique(labels[labels > 0])) and data["lines"] == []


def test_view_errors_name_the_file(batch_out, tmp_path, capsys):
    assert main(["view", str(batch_out / "a.ply"), "-o", str(tmp_path / "v.png"), "--quiet"]) == 2
    assert "v.png: unsupported viewer page extension" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "none.ply"), "-o", str(tmp_path / "v.html"), "--quiet"]) == 2
    assert "none.ply: no such file" in capsys.readouterr().err
    (tmp_path / "bad.json").write_text("{")
    assert main(["view", str(batch_out / "a.ply"), "-o", str(tmp_path / "v.html"), "--report",
                 str(tmp_path / "bad.json"), "--quiet"]) == 2
    assert "bad.json: unreadable report" in capsys.readouterr().err


def test_view_of_a_large_scan_shows_a_decimated_display_mesh(large_scan, tmp_path, capsys):
    before = large_scan.read_bytes()
    page = tmp_path / "v.html"
    assert main(["view", str(large_scan), "-o", str(page), "--max-mb", "1"]) == 0
    assert large_scan.read_bytes() == before                     # the full-resolution PLY is untouched
    mesh = io.read_mesh(large_scan)
    data = json.loads(re.search(r'type="application/json">(.*?)</script>', page.read_text(), re.S).group(1))
    assert data["decimated"] and data["full_vertices"] == len(mesh.V) and data["vertices"] < len(mesh.V) / 3
    assert page.stat().st_size < 1.1e6                           # the budget holds the page, not just the mesh
    assert f"a display mesh of {data['vertices']} of {len(mesh.V)} vertices" in capsys.readouterr().err
    P = np.frombuffer(base64.b64decode(data["positions"]), "<f4").reshape(-1, 3)
    rgb = np.frombuffer(base64.b64decode(data["colorings"]["label"]), "u1").reshape(-1, 3)
    assert len(P) == len(rgb) == data["vertices"]
    # every label's colour is on the page (nodes at label centres come from the full mesh)
    full = pages.vertex_colorings(mesh)["label"]
    assert {tuple(c) for c in np.unique(rgb, axis=0)} == {tuple(c) for c in np.unique(full, axis=0)}
    assert len(data["nodes"]) == len(np.unique(mesh.attributes["label"])) - 1


def test_view_budget_must_be_positive(batch_out, tmp_path, capsys):
    assert main(["view", str(batch_out / "a.ply"), "-o", str(tmp_path / "v.html"), "--max-mb", "0",
                 "--quiet"]) == 2
    assert "--max-mb must be > 0" in capsys.readouterr().err
    with pytest.raises(InvalidParameterError, match="max_bytes"):
        pages.write_view(tmp_path / "v.html", io.read_mesh(batch_out / "a.ply"), max_bytes=-1)
    assert not (tmp_path / "v.html").exists()


def test_batch_writes_thumbnails_views_and_figures(batch_out):
    for stem in ("a", "b"):
        for ext in (".thumb.png", ".html", ".png", ".json", ".ply"):
            assert (batch_out / (stem + ext)).exists(), stem + ext
    assert not list(batch_out.glob("broken.*"))                  # a failed scan writes nothing
    thumb = _png((batch_out / "a.thumb.png").read_bytes())
    labelled = pages.vertex_colorings(io.read_mesh(batch_out / "a.ply"))["label"]
    assert (thumb[..., 3] == 255).mean() > 0.3
    # shading scales a colour; the brightest thumbnail pixels of a hue are label colours
    assert _share_of_label_colours(thumb[thumb[..., 3] == 255][:, :3], labelled) > 0.5


def _share_of_label_colours(pixels, label_rgb, tol=0.06):
    """Fraction of pixels whose colour is a label colour up to brightness (rgb / max channel)."""
    def direction(c):
        c = np.asarray(c, dtype=np.float64)
        return c / np.maximum(c.max(axis=1, keepdims=True), 1.0)

    palette = np.unique(direction(np.unique(label_rgb, axis=0)).round(2), axis=0)
    bright = pixels[pixels.max(axis=1) > 60]
    d = direction(bright)
    near = np.min(np.abs(d[:, None, :] - palette[None, :, :]).max(axis=2), axis=1) < tol
    return float(near.mean()) if len(near) else 0.0


# ------------------------------------------------------------------ in Chromium
def test_index_page_in_chromium(batch_out, browser):
    page = browser.open((batch_out / "index.html").as_uri())
    assert page.errors() == [] and page.remote_requests() == []
    rows = page.evaluate("Array.from(document.querySelectorAll('tr.scan')).map(r => r.cells[0].textContent)")
    assert rows == ["a.ply", "b.ply", "broken.ply"]              # one row per scan, input order
    failed = page.evaluate("document.querySelectorAll('tr.scan')[2].textContent")
    assert "failed" in failed and "unreadable or truncated PLY file" in failed
    assert page.evaluate("document.querySelectorAll('tr.scan img').length") == 2
    assert page.evaluate("Array.from(document.querySelectorAll('tr.scan img')).every(i => i.naturalWidth > 0)")
    links = page.evaluate("Array.from(document.querySelectorAll('tr.scan')[0].querySelectorAll('a'))"
                          ".map(a => a.getAttribute('href'))")
    assert links == ["a.png", "a.html", "a.ply", "a.json"]
    page.evaluate("document.querySelector('th[data-col=\"0\"]').click()")      # scan, ascending
    page.evaluate("document.querySelector('th[data-col=\"0\"]').click()")      # then descending
    rows = page.evaluate("Array.from(document.querySelectorAll('tr.scan')).map(r => r.cells[0].textContent)")
    assert rows == ["broken.ply", "b.ply", "a.ply"]
    page.evaluate("document.querySelector('th[data-col=\"3\"]').click()")      # elements, numbers first
    rows = page.evaluate("Array.from(document.querySelectorAll('tr.scan')).map(r => r.cells[3].textContent)")
    counts = [int(r) for r in rows[:2]]
    assert counts == sorted(counts) and rows[2] == ""
    assert page.errors() == []


def test_viewer_page_in_chromium(batch_out, browser):
    page = browser.open((batch_out / "a.html").as_uri(), settle=1.0)
    assert page.errors() == [] and page.remote_requests() == []
    state = page.evaluate("window.regridView")
    mesh = io.read_mesh(batch_out / "a.ply")
    assert state["drawn"] and state["vertices"] == len(mesh.V) and state["nodes"] > 0
    shot = _png(page.screenshot())[..., :3]
    background = np.array([30, 31, 36])
    lit = np.abs(shot.astype(int) - background).max(axis=2) > 12
    assert lit.mean() > 0.1                                      # the canvas shows a surface, not only the panel
    labelled = pages.vertex_colorings(mesh)["label"]
    assert _share_of_label_colours(shot[lit], labelled) > 0.5    # ... in the label colours
    # the grid colouring repaints it: now the grid colours dominate
    page.evaluate("var s = document.getElementById('coloring'); s.value = 'grid';"
                  "s.dispatchEvent(new Event('change'))")
    shot = _png(page.screenshot())[..., :3]
    grid_rgb = pages.vertex_colorings(mesh)["grid"]
    assert _share_of_label_colours(shot[lit], grid_rgb) > 0.5
    assert page.errors() == []


def test_decimated_viewer_page_in_chromium(large_scan, browser, tmp_path):
    page_path = tmp_path / "v.html"
    assert main(["view", str(large_scan), "-o", str(page_path), "--max-mb", "1", "--quiet"]) == 0
    page = browser.open(page_path.as_uri(), settle=1.0)
    assert page.errors() == [] and page.remote_requests() == []
    state = page.evaluate("window.regridView")
    mesh = io.read_mesh(large_scan)
    assert state["drawn"] and state["decimated"] and state["full_vertices"] == len(mesh.V)
    assert f"decimated display mesh: {state['vertices']} of {len(mesh.V)} vertices" in state["info"]
    shot = _png(page.screenshot())[..., :3]
    lit = np.abs(shot.astype(int) - np.array([30, 31, 36])).max(axis=2) > 12
    assert lit.mean() > 0.1
    assert _share_of_label_colours(shot[lit], pages.vertex_colorings(mesh)["label"]) > 0.5
