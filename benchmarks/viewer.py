"""The viewer page at scale: `regrid view` on a large labelled scan, page size and load time in Chromium.

Usage: python3 benchmarks/viewer.py [--sizes 1000000] [--shape square] [--detect] [--markdown]

Per size: the shape (``regrid.synthetic.make``) is written as a labelled PLY
(labels from its truth: a vertex within 0.35 spacings of a true node, in flat
coordinates, carries that node's label; grid 0 on the elements; descriptor
= height above the base surface), or with ``--detect`` as ``regrid detect``
labels it. Then ``regrid view`` runs as a process (wall, peak RSS), and the
page is opened in headless Chromium (``tests/filters/_chromium.py``: software
WebGL, network off): *page ready* is the page's own clock (``performance.now()``
from navigation start) when its script has parsed the mesh, uploaded it and
issued the draw; *load* is this process's clock from the navigation to the
load event, *first shot* to the first screenshot after it (the frame
rasterised by software WebGL); the browser opened one blank tab before. The page's size is set beside
what the full mesh would take (:func:`regrid.filters.display.page_bytes`).
"""

import argparse
import os
import sys
import tempfile
import time

import numpy as np

BENCH = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(BENCH)
sys.path[:0] = [BENCH, ROOT]
from _markdown import preamble, table  # noqa: E402  (sibling scripts, not a package)
from cli import run  # noqa: E402
from versus import cli_argv  # noqa: E402

# The labelled PLY is written in a child, so this process stays small.
WRITE_LABELLED = r"""
import sys
import numpy as np
from scipy.spatial import cKDTree
from regrid import synthetic
from regrid.filters import io
path, name, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
shape = synthetic.make(name, n_vertices=n)
spacing = float(np.linalg.norm(shape.generators, axis=1).min())
d, k = cKDTree(shape.nodes_flat).query(np.nan_to_num(shape.flat, nan=np.inf))
labels = np.where(d < 0.35 * spacing, k + 1, 0)
io.write_ply(path, shape.V, shape.F, labels=labels, grid=np.where(labels > 0, 0, -1),
             descriptor=np.linalg.norm(shape.V - shape.base, axis=1))
print(len(shape.V), len(shape.F))
"""


def _labelled(tmp, name, n, detect, timeout):
    ply = os.path.join(tmp, f"{name}_{n}.ply")
    if not detect:
        out = run([sys.executable, "-c", WRITE_LABELLED, ply, name, str(n)], timeout)["stdout"].split()
        return ply, int(out[-2]), int(out[-1])
    from regrid.filters import io

    raw = os.path.join(tmp, f"{name}_{n}_in.ply")
    run(cli_argv(ROOT, "synth", name, "-o", raw, "--n-vertices", n, "--quiet"), timeout)
    run(cli_argv(ROOT, "detect", raw, "-o", ply, "--quiet"), timeout)
    mesh = io.read_mesh(ply)
    return ply, len(mesh.V), len(mesh.F)


def _open(browser, page):
    """Seconds from navigation to the load event and to the first screenshot; the page's state and errors."""
    tab = browser.open("file://" + page, settle=0.0)
    t0 = time.perf_counter()
    tab.screenshot()
    shot = tab.load_seconds + time.perf_counter() - t0
    state = tab.evaluate("window.regridView") or {}
    return tab.load_seconds, shot, state, tab.errors()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000000", help="vertex counts (default: %(default)s)")
    parser.add_argument("--shape", default="square")
    parser.add_argument("--detect", action="store_true", help="label with `regrid detect` instead of the truth")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per child process")
    parser.add_argument("--markdown", action="store_true", help="the table as markdown, with command, date, "
                                                               "commit and machine")
    args = parser.parse_args()
    from regrid.filters import display
    from tests.filters import _chromium

    exe = _chromium.find()
    if exe is None:
        sys.exit("no Chromium found (chromium, chromium-browser, google-chrome or $REGRID_CHROMIUM)")
    header = ["vertices", "faces", "labels", "display vertices", "display faces", "page MB", "full-mesh page MB",
              "view wall s", "view RSS MiB", "page ready s", "Chromium load s", "first shot s", "errors"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp, _chromium.Browser(exe) as browser:
        for n in [int(s) for s in args.sizes.split(",") if s]:
            ply, nv, nf = _labelled(tmp, args.shape, n, args.detect, args.timeout)
            browser.open("about:blank", settle=0.0)      # untimed: the browser's first tab
            page = os.path.join(tmp, f"{args.shape}_{n}.html")
            view = run(cli_argv(ROOT, "view", ply, "-o", page, "--quiet"), args.timeout)
            load, shot, state, errors = _open(browser, page)
            full_mb = display.page_bytes(nv, nf, len(state.get("colorings", []))) / 1e6
            rows.append([f"{nv:,}", f"{nf:,}", "detect" if args.detect else "truth", state.get("vertices"),
                         state.get("faces"), os.path.getsize(page) / 1e6, full_mb, view["wall"], view["rss_mib"],
                         state.get("ready_ms", np.nan) / 1e3, load, shot, len(errors)])
            if not args.markdown:
                print(" ".join(f"{h}={c}" for h, c in zip(header, rows[-1])), flush=True)
    print(f"\n`regrid view` of a labelled {args.shape} scan, the page opened in headless Chromium "
          f"(bars: page <= 15 MB, load <= 10 s)")
    if args.markdown:
        print(preamble())
    print(table(rows, header))


if __name__ == "__main__":
    main()
