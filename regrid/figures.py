"""Stage figures, rendered at the edge from the arrays a result carries.

matplotlib is imported inside the functions (Agg backend), so importing
regrid never loads it. Functions return a Figure; saving is the caller's job.
"""

import textwrap
from dataclasses import replace

import numpy as np

from .result import grid_uv

__all__ = ["stages_figure"]


def pyplot():
    """matplotlib.pyplot on the Agg backend, imported on first use (a clear ImportError if missing)."""
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - matplotlib is a dependency
        raise ImportError("regrid figures need matplotlib: pip install matplotlib") from exc
    return plt


def _show_image(ax, image, values, title, cmap="coolwarm", symmetric=True):
    extent = _extent(image)
    data = np.where(image.covered, values, np.nan)
    if symmetric:
        lim = np.nanpercentile(np.abs(data), 99) if np.any(image.covered) else 1.0
        ax.imshow(data, origin="lower", extent=extent, cmap=cmap, vmin=-lim, vmax=lim)
    else:
        ax.imshow(data, origin="lower", extent=extent, cmap=cmap)
    if np.any(image.hole > 0):
        ax.contour(image.hole, levels=[0.5], colors="k", linewidths=0.5, origin="lower", extent=extent)
    ax.set_title(title, fontsize=9)
    ax.set_aspect("equal")


def _extent(image):
    H, W = image.values.shape
    x0, y0 = image.origin - image.pixel_size / 2
    return (x0, x0 + W * image.pixel_size, y0, y0 + H * image.pixel_size)


def _label_rgb(labels, grid=None):
    from .labels import label_colors

    return label_colors(labels, grid)[:, :3] / 255.0


def stages_figure(result, V, F):
    """One figure of the pipeline stages, like fig. 3 of the paper.

    Panels: flattening (uv mesh coloured by descriptor), descriptor image,
    accumulation image, autocorrelation with the chosen generators, refined
    grid on the descriptor image (a frieze: its row, squares at its nodes and
    an arrow for its generator), labelled surface (unstructured in blue).

    Parameters
    ----------
    result : RegularityResult
        Output of :func:`regrid.detect_regularity`.
    V : (n, 3) float ndarray
        Vertex positions of the mesh the result labels.
    F : (m, 3) int ndarray
        Its triangles.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = pyplot()
    V = np.asarray(V, float)
    F = np.asarray(F)
    fig = plt.figure(figsize=(15, 9.5))
    axes = [fig.add_subplot(2, 3, k + 1) for k in range(5)]
    ax3d = fig.add_subplot(2, 3, 6, projection="3d")

    if _parts_row(result):
        # found from the solid's thickness: the lattice search's flattening is not the row's
        uv, ok = None, None
        first = result.grids[0]
        rings = len(first.radii) if first.kind == "rotational" else 0
        names = {"rotational": "a ring of parts" if rings <= 1 else f"{rings} concentric rings of parts",
                 "lattice": "a lattice of parts"}
        one = names.get(first.kind, "a row of parts")
        rows = one if len(result.grids) == 1 else f"{len(result.grids)} rows, rings or lattices of parts"
        axes[0].text(0.5, 0.5, textwrap.fill(f"{rows} standing on the body, found from the solid's "
                                             "thickness with no flattening (no relief lattice)", 50),
                     ha="center", va="center", fontsize=9, transform=axes[0].transAxes)
        axes[0].set_axis_off()
    else:
        uv, ok = _flattening_panel(axes[0], result, V, F)
    image = result.image
    if image is not None:
        _show_image(axes[1], image, image.values, "descriptor image")
    _generator_panels(axes[2], axes[3], result)
    _grid_panel(axes[4], result, V, F, uv, ok)
    for ax in axes:  # the stages this result has no picture of
        if not (ax.images or ax.collections or ax.lines or ax.texts):
            ax.set_axis_off()
    _surface_panel(ax3d, result, V, F)
    fig.tight_layout()
    return fig


def _flattening_panel(ax, result, V, F):
    """The flattened surface coloured by the descriptor, with its landmarks; returns the uv drawn and the faces kept."""
    uv = None
    if result.flattening is not None:  # a piece-by-piece result: the piece of the grid shown
        uv = grid_uv(result, 0) if result.detected and result.grids else result.flattening.uv
    ok = np.all(np.isfinite(uv[F]), axis=(1, 2)) if uv is not None else None
    if uv is not None and not ok.any():
        # a charted "no grid": no chart kept its flattening
        ax.set_title("no flattening kept (no chart found a lattice)", fontsize=9)
        ax.set_axis_off()
    elif uv is not None:
        # vertices without uv (no chart found the lattice there) are in no drawn triangle
        uv = np.where(np.isfinite(uv), uv, np.nanmean(uv[np.isfinite(uv).all(axis=1)], axis=0)) if ok.any() else uv
        c = result.descriptor if result.descriptor is not None else np.zeros(len(V))
        lim = np.percentile(np.abs(c), 99) or 1.0
        ax.tripcolor(uv[:, 0], uv[:, 1], F[ok], c, shading="gouraud", cmap="coolwarm", vmin=-lim, vmax=lim)
        lm = result.flattening.landmark_uv
        ax.plot(lm[:, 0], lm[:, 1], ".", ms=2, color="k")
        if result.charts:
            ax.set_title(f"{len(result.charts)} local charts stitched: lattice-frame uv "
                         f"(chart distortion <= {result.flattening.distortion:.2%})", fontsize=9)
        else:
            ax.set_title(f"flattening (distortion {result.flattening.distortion:.2%})", fontsize=9)
        ax.set_aspect("equal")
    return uv, ok


def _generator_panels(ax_acc, ax_gen, result):
    """The accumulation image with the generators, and the polar autocorrelation (or the generators alone)."""
    acc = result.accumulation
    gens = result.generators
    if acc is not None:
        S = acc.image.shape[0]
        half = S // 2 * acc.pixel_size
        shown = np.log1p(acc.image / max(np.median(acc.image[acc.image > 0]) if np.any(acc.image > 0) else 1, 1e-12))
        ax_acc.imshow(shown, origin="lower", cmap="magma", extent=(-half, half, -half, half))
        if gens is not None and gens.detected:
            zoom = min(half, 4 * np.linalg.norm(gens.vectors, axis=1).max())
            ax_acc.set_xlim(-zoom, zoom)
            ax_acc.set_ylim(-zoom, zoom)
        ax_acc.set_title("accumulation image (log, displacement w)", fontsize=9)
    ax = ax_gen
    if gens is not None and gens.autocorrelation is not None:
        ac = np.asarray(gens.autocorrelation)
        ax.imshow(ac, origin="lower", cmap="viridis", aspect="auto")
        ax.set_title(f"polar autocorrelation (confidence {gens.confidence:.2f})", fontsize=9)
        ax.set_xlabel("angle bin")
        ax.set_ylabel("radius bin")
        if gens.detected and "polar_peaks" in gens.info:
            for r, c in gens.info["polar_peaks"]:
                ax.plot(c, r, "r+", ms=10)
    elif acc is not None and gens is not None and gens.detected:
        ax.imshow(acc.image, origin="lower", cmap="viridis", extent=ax_acc.images[0].get_extent())
        ax.set_title("generators", fontsize=9)
    if gens is not None and gens.detected and acc is not None:
        for t, col in zip(gens.vectors, ("r", "y")):
            ax_acc.annotate("", xy=t, xytext=(0, 0), arrowprops=dict(color=col, width=1.5, headwidth=6))


def _grid_panel(ax, result, V, F, uv, ok):
    """The refined grids over the descriptor image (or the stitched lattice over the unrolled surface)."""
    image = result.image
    if image is not None:
        title = "refined grid" if result.detected else textwrap.fill(f"no grid: {result.reason}", 60)
        if result.charts and uv is not None and result.detected and ok.any():
            # the stitched lattice in its own frame, over the unrolled surface
            ax.tripcolor(uv[:, 0], uv[:, 1], F[ok], np.zeros(len(V)), shading="flat", cmap="Greys", vmin=0, vmax=4)
            wraps = ", ".join(str(w) for w in result.wraps if w is not None)
            ax.set_title("stitched lattice" + (f" (wrap {wraps})" if wraps else ""), fontsize=9)
            ax.set_aspect("equal")
        else:
            _show_image(ax, image, image.values, title)
        if result.detected:
            from .labels import GRID_HUES, hsv_to_rgb

            for g, grid in enumerate(result.grids):
                colour = hsv_to_rgb(np.array([GRID_HUES[g % len(GRID_HUES)]]), np.array([0.9]),
                                     np.array([0.95]))[0]
                P = grid.uv
                for a, b in grid.edges:
                    ax.plot(P[[a, b], 0], P[[a, b], 1], "-", color="0.2", lw=0.6)
                ok = result.elements[g].validated
                if grid.kind == "frieze":  # the row through its nodes, and its generator from the first
                    ax.plot(P[ok, 0], P[ok, 1], "-", color=colour, lw=1.2)
                    first = P[np.flatnonzero(ok)[0]] if ok.any() else grid.origin
                    ax.annotate("", xy=first + grid.generators[0], xytext=first,
                                arrowprops=dict(color=colour, width=1.0, headwidth=5))
                if grid.kind == "rotational":  # its rings about the centre, and the centre
                    _rings(ax, grid, colour)
                marker = {"lattice": "o", "frieze": "s"}.get(grid.kind, "D")
                label = f"{grid.kind} {g}: {int(ok.sum())} elements" + (
                    f", order {grid.order}" if grid.kind == "rotational" else "")
                ax.plot(P[ok, 0], P[ok, 1], marker, ms=3.5, color=colour, mec="k", mew=0.4, label=label)
                ax.plot(P[~ok, 0], P[~ok, 1], "x", ms=3, color="0.3")
            kinds = sorted({grid.kind for grid in result.grids})
            if len(result.grids) > 1:
                ax.legend(fontsize=7, loc="upper right")
                ax.set_title(f"{len(result.grids)} refined grids ({', '.join(kinds)})", fontsize=9)
            elif kinds == ["frieze"]:
                ax.set_title("frieze: one row, one generator", fontsize=9)
            elif kinds == ["rotational"]:
                grid = result.grids[0]
                ax.set_title(f"rotational: order {grid.order}, {len(grid.radii)} ring(s)", fontsize=9)
    if image is None and _parts_row(result):
        _parts_panel(ax, result)
    elif image is None:
        ax.text(0.5, 0.5, textwrap.fill(f"no grid: {result.reason}", 50), ha="center", va="center",
                fontsize=9, transform=ax.transAxes)
        ax.set_axis_off()


def _parts_row(result):
    """Whether every grid of `result` is a row of parts (:func:`regrid.parts.find_part_rows`)."""
    return bool(result.detected and result.grids and all(g.info.get("parts") for g in result.grids))


def _parts_panel(ax, result):
    """Rows, rings and racks of parts (found from the solid's thickness, on no image): each one's feet and gaps."""
    colours = ("tab:red", "tab:green", "tab:blue", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive")
    span = max([float(np.ptp(np.asarray(g.uv, float)[:, 0])) for g in result.grids if g.kind != "rotational"]
               + [2.0 * float(np.max(g.radii)) for g in result.grids if g.kind == "rotational"] + [1e-12])
    top, what, kinds = 0.0, [], {g.kind for g in result.grids}
    for k, grid in enumerate(result.grids):  # one below the other, the largest on top
        uv, colour = np.asarray(grid.uv, float), colours[k % len(colours)]
        if grid.kind == "rotational":  # the rings about their centre, in their plane
            R = float(np.max(grid.radii))
            centre = np.array([R, top - R])
            _rings(ax, replace(grid, centre=centre), "0.4")
            ax.plot(uv[:, 0] + centre[0], uv[:, 1] + centre[1], "o", ms=7, color=colour, mec="k", mew=0.5)
            top -= 2.0 * R + 0.2 * span
            what.append(f"ring of {grid.order} (radius {R:.4g})" if len(grid.radii) == 1 else
                        f"{len(grid.radii)} rings of {grid.order} (radii {_radii(grid)})")
            continue
        if grid.kind == "lattice":  # a rack: the feet on their lattice, its unit steps drawn
            xy = uv - [uv[:, 0].min(), uv[:, 1].max() - top]
            for a, b in np.asarray(grid.edges, np.int64).reshape(-1, 2):
                ax.plot(xy[[a, b], 0], xy[[a, b], 1], "-", color="0.4", lw=1.0)
            ax.plot(xy[:, 0], xy[:, 1], "s", ms=7, color=colour, mec="k", mew=0.5)
            top = float(xy[:, 1].min()) - 0.2 * span
            lengths = np.linalg.norm(np.asarray(grid.generators, float), axis=1)
            what.append(f"lattice of {len(uv)} at {lengths[0]:.4g} x {lengths[1]:.4g}")
            continue
        s, y = uv[:, 0], np.full(len(uv), top)
        ax.plot(s, y, "-", color="0.4", lw=1.0)
        ax.plot(s, y, "s", ms=7, color=colour, mec="k", mew=0.5)
        for a, b, gap in zip(s[:-1], s[1:], grid.info.get("gaps", [])):
            ax.text(0.5 * (a + b), top + 0.02 * span, f"{gap:.4g}", ha="center", fontsize=7)
        top -= 0.2 * span
        what.append(f"{len(uv)} at {float(grid.generators[0, 0]):.4g}")
    if kinds & {"rotational", "lattice"}:
        ax.set_aspect("equal", adjustable="datalim")
    else:
        ax.set_ylim(top - 0.05 * span, 0.25 * span)
    ax.set_yticks([])
    ax.set_xlabel("the ring's feet in its plane" if kinds == {"rotational"}
                  else "the feet on their lattice, by geodesic distances" if kinds == {"lattice"}
                  else "geodesic distance along the row, between the parts' feet")
    first = result.grids[0]
    if len(what) == 1 and first.kind == "rotational" and len(first.radii) > 1:
        title = f"rings of parts: order {first.order}, {len(first.radii)} rings, radii {_radii(first)}"
    elif len(what) == 1 and first.kind == "rotational":
        title = f"ring of parts: {first.order} alike thin parts, radius {float(first.radii[0]):.4g}"
    elif len(what) == 1 and first.kind == "lattice":
        lengths = np.linalg.norm(np.asarray(first.generators, float), axis=1)
        title = f"lattice of parts: {len(first.uv)} at {lengths[0]:.4g} x {lengths[1]:.4g} (generator lengths)"
    elif len(what) == 1:
        title = f"frieze of parts: {len(first.uv)} alike thin parts, pitch {float(first.generators[0, 0]):.4g}"
    else:
        title = f"{len(what)} {'friezes' if kinds == {'frieze'} else 'grids'} of parts: " + ", ".join(what)
    ax.set_title(textwrap.fill(title, 60), fontsize=9)


def _radii(grid):
    """A rotational grid's ring radii, as text."""
    return ", ".join(f"{float(R):.4g}" for R in grid.radii)


def _rings(ax, grid, colour):
    """A rotational grid's circles of nodes and its centre."""
    t = np.linspace(0.0, 2.0 * np.pi, 181)
    c = np.asarray(grid.centre, float)
    for R in grid.radii:
        ax.plot(c[0] + R * np.cos(t), c[1] + R * np.sin(t), "-", color=colour, lw=1.0)
    ax.plot([c[0]], [c[1]], "+", ms=8, color=colour, mew=1.5)


def _surface_panel(ax3d, result, V, F):
    """The labelled surface in 3D (at most about 40,000 faces drawn)."""
    rgb = _label_rgb(result.labels, result.grid_per_vertex if result.detected else None)
    face_rgb = rgb[F].mean(axis=1)
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    step = max(1, len(F) // 40000)
    poly = Poly3DCollection(V[F[::step]], facecolors=face_rgb[::step], edgecolor="none")
    ax3d.add_collection3d(poly)
    lo, hi = V.min(axis=0), V.max(axis=0)
    mid, span = (lo + hi) / 2, (hi - lo).max() / 2
    ax3d.set_xlim(mid[0] - span, mid[0] + span)
    ax3d.set_ylim(mid[1] - span, mid[1] + span)
    ax3d.set_zlim(mid[2] - span, mid[2] + span)
    n_el = int(result.labels.max()) if result.detected else 0
    ax3d.set_title(f"labelled surface ({n_el} elements)", fontsize=9)
    ax3d.set_axis_off()
