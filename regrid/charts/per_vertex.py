"""Per-vertex outputs of the stitched grids: each vertex's global node label, grid and lattice-frame uv."""

import numpy as np

from ..lattice import lattice_coordinates
from .stitch import canonical_indices


def per_vertex(n, charts, grids):
    """Labels (global node numbers), grid index and lattice-frame uv per vertex: ``(labels, grid_of, uv)``.

    Each vertex takes its value from the chart nearest (geodesically, to the
    centre) among those that label it; uv from the nearest chart that found
    the lattice, as ``real lattice indices @ generators`` in the global
    frame (the lattice coordinates: on a periodic surface they jump by the
    wrap at one seam).
    """
    labels = np.zeros(n, np.int32)
    grid_of = np.full(n, -1, np.int32)
    uv = np.full((n, 2), np.nan)
    best_label = np.full(n, np.inf)
    best_uv = np.full(n, np.inf)
    best_cell = np.full(n, np.inf)
    offset = 0
    owner = {}
    for gi, g in enumerate(grids):
        for key in g.members:
            owner[key] = (gi, offset)
        offset += len(g.ij)
    for c, ch in enumerate(charts):
        r = ch.result
        if not r.detected:
            continue
        for gk in range(len(r.grids)):
            key = (c, gk)
            if key not in owner:
                continue
            gi, off = owner[key]
            g = grids[gi]
            mine = np.asarray(r.grid_per_vertex) == gk
            glabel = _global_labels(r, g, key, mine, off)
            d = ch.distance
            take = (glabel > 0) & (d < best_label[ch.vertices])
            labels[ch.vertices[take]] = glabel[take]
            best_label[ch.vertices[take]] = d[take]
            xy = _lattice_frame_uv(r, g, key)
            take = np.isfinite(xy).all(axis=1) & (d < best_uv[ch.vertices])
            uv[ch.vertices[take]] = xy[take]
            best_uv[ch.vertices[take]] = d[take]
            # the grid's cells: as the chart's own disc pipeline marks them
            take = mine & (d < best_cell[ch.vertices])
            grid_of[ch.vertices[take]] = gi
            best_cell[ch.vertices[take]] = d[take]
    return labels, grid_of, uv


def _global_labels(r, g, key, mine, offset):
    """Per chart vertex: the global node number (1-based, unique over grids) of its label, or 0 outside `mine`.

    `r` is the chart's result, `g` the stitched grid, `key` the (chart, grid)
    and `mine` the chart's vertices in that grid's cells.
    """
    member = g.member_grids[key]
    M, t = g.maps[key]
    lut = np.zeros(int(max(np.max(r.labels), member.label.max())) + 1, np.int32)
    gij = canonical_indices(member.ij @ M + t, g.wrap_unreduced)
    for lab, key_ij in zip(member.label, map(tuple, gij.tolist())):
        node = g.node_of.get(key_ij)
        if node is not None:
            lut[lab] = offset + node + 1
    lab_local = np.where(mine, np.asarray(r.labels), 0)
    return lut[np.clip(lab_local, 0, len(lut) - 1)]


def _lattice_frame_uv(r, g, key):
    """Per chart vertex: lattice coordinates through the chart grid's map, in the stitched grid's frame."""
    member = g.member_grids[key]
    M, t = g.maps[key]
    cuv = np.asarray(r.flattening.uv, float)
    real = lattice_coordinates(cuv, member.generators, member.origin) @ M + t
    if g.wrap_unreduced is not None:
        w = np.asarray(g.wrap_unreduced, float)
        real = real - np.floor(real @ w / (w @ w) + 1e-9)[:, None] * w[None]
    return real @ g.generators_unreduced
