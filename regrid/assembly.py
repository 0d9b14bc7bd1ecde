"""One RegularityResult over the whole mesh: from the grids of one search, of the pieces between creases,
or of a chart cover.

The conductor (:mod:`regrid.pipeline`) runs the stages; this module only
assembles what they found: per-vertex labels of every grid (labels unique
across grids), the grids' drift (:func:`with_drift`), and the combined
flattening of pieces or charts.
"""

from dataclasses import dataclass, replace

import numpy as np

from .grid_geometry import lattice_drift
from .labels import grid_per_vertex, labels_per_vertex, node_positions
from .result import Flattening, Grid, RegularityResult, ValidatedElements
from .search import offset_labels

__all__ = ["StageOutputs", "result_from_grids", "no_grid_result", "result_from_pieces", "result_from_charts",
           "result_from_part_row", "with_drift"]


@dataclass(frozen=True)
class StageOutputs:
    """What the stages before the grid search made of one flattened surface (kept in its result).

    accumulation, generators : those of the search's first hypothesis (for
    figures); None for a search with a lattice already found.
    """

    flattening: Flattening
    descriptor: np.ndarray
    image_2x: object
    accumulation: object
    generators: object


def _face_edge_length(V, F):
    """Mean length of the first edge of every face (the combined flattening's ``edge_length``)."""
    E = np.asarray(F)[:, [0, 1]]
    return float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())


def no_grid_result(V, stages, *, reason, rejected, clock, parameters, topology):
    """The negative RegularityResult of a search on one flattening (`stages`: a :class:`StageOutputs`)."""
    zeros = np.zeros(len(V), dtype=np.int32)
    return RegularityResult(
        detected=False, reason=reason, flattening=stages.flattening, descriptor=stages.descriptor,
        image=stages.image_2x, accumulation=stages.accumulation, generators=stages.generators,
        grids=(), labels=zeros, grid_per_vertex=np.full(len(V), -1, dtype=np.int32),
        rejected=tuple(rejected), timings=clock.total(), parameters=parameters, topology=topology,
    )


def result_from_grids(V, F, stages, found, *, rejected, clock, parameters, topology, progress):
    """The RegularityResult of the grids `found` on one flattening: labels, node positions and drift.

    `stages`: the :class:`StageOutputs` of that flattening.
    """
    flattening, image_2x = stages.flattening, stages.image_2x
    uv = flattening.uv
    grids, all_elements, per_grid, node_xyz, node_vertex = [], [], [], [], []
    offset = 0
    for grid, elements, _ in found:
        elements = offset_labels(elements, offset)
        offset += int(np.count_nonzero(elements.validated))
        if grid.kind == "rotational":
            c_xyz, c_vid = node_positions(V, F, uv, np.asarray(grid.centre, float)[None], image=image_2x)
            grid = replace(grid, centre_xyz=np.asarray(c_xyz[0], float), centre_vertex=int(c_vid[0]))
        grids.append(grid if grid.kind != "lattice" else with_drift(grid, elements.validated))
        all_elements.append(elements)
        per_grid.append(labels_per_vertex(uv, image_2x, elements, flattened=flattening.flattened))
        xyz, vid = node_positions(V, F, uv, grid.uv, image=image_2x)
        node_xyz.append(xyz)
        node_vertex.append(vid)
    labels = np.max(np.stack(per_grid), axis=0).astype(np.int32)
    grids_of_vertex = grid_per_vertex(per_grid)
    clock.lap("labels")
    progress(1.0, "done")
    return RegularityResult(
        detected=True, reason="", flattening=flattening, descriptor=stages.descriptor, image=image_2x,
        accumulation=stages.accumulation, generators=stages.generators, grids=tuple(grids), labels=labels,
        grid_per_vertex=grids_of_vertex, elements=tuple(all_elements), node_xyz=tuple(node_xyz),
        node_vertex=tuple(node_vertex), rejected=tuple(rejected), timings=clock.total(), parameters=parameters,
        topology=topology, wraps=(None,) * len(grids),
    )


def _pieces_labels(n, results, maps):
    """Per-vertex labels, grid and uv over the whole mesh, and the grids' records, from the pieces' results."""
    out = dict(labels=np.zeros(n, np.int32), grid_of=np.full(n, -1, np.int32), uv=np.full((n, 2), np.nan),
               descriptor=np.full(n, np.nan), grids=[], elements=[], node_xyz=[], node_vertex=[], wraps=[],
               rejected=[], charts=[], piece=np.full(n, -1, np.int32))
    labels, grid_of, uv, descriptor = out["labels"], out["grid_of"], out["uv"], out["descriptor"]
    offset = 0
    for k, (r, old) in enumerate(zip(results, maps)):
        out["piece"][old] = k
        out["charts"].extend(r.charts)
        if r.descriptor is not None:
            descriptor[old] = r.descriptor
        out["rejected"].extend(r.rejected)
        if r.flattening is not None:
            ok = np.isfinite(r.flattening.uv).all(axis=1)
            uv[old[ok]] = r.flattening.uv[ok]
        if not r.detected:
            continue
        lab = np.asarray(r.labels)
        labels[old[lab > 0]] = lab[lab > 0] + offset
        gpv = np.asarray(r.grid_per_vertex)
        grid_of[old[gpv >= 0]] = gpv[gpv >= 0] + len(out["grids"])
        for g, e in enumerate(r.elements):
            out["elements"].append(offset_labels(e, offset))
            offset += int(np.count_nonzero(e.validated))
            grid = r.grids[g]
            if grid.kind == "rotational" and grid.centre_vertex >= 0:  # the piece's vertex, in the whole mesh
                grid = replace(grid, centre_vertex=int(old[grid.centre_vertex]))
            out["grids"].append(grid)
            out["node_xyz"].append(r.node_xyz[g])
            out["node_vertex"].append(old[np.asarray(r.node_vertex[g])])
            out["wraps"].append(r.wraps[g] if g < len(r.wraps) else None)
    return out


def result_from_pieces(V, F, results, maps, *, why, clock, parameters, progress, topology):
    """One RegularityResult from the results of the pieces between creases (`maps`: their vertices in `V`)."""
    p = _pieces_labels(len(V), results, maps)
    grids, uv = p["grids"], p["uv"]
    detected = bool(grids)
    shown = next((r for r in results if r.detected), results[0])
    reasons = "; ".join(f"piece {k + 1}: {r.reason}" for k, r in enumerate(results) if not r.detected)
    flattening = Flattening(uv=uv, landmarks=np.zeros(0, np.int64), landmark_uv=np.zeros((0, 2)),
                            stress=np.zeros(0), distortion=float(max(
                                (r.flattening.distortion for r in results if r.flattening is not None),
                                default=np.nan)),
                            flattened=np.isfinite(uv).all(axis=1), edge_length=_face_edge_length(V, F),
                            info={"method": "pieces", "n_pieces": len(results), "piece": p["piece"]})
    clock.lap("pieces")
    progress(1.0, "done" if detected else "no grid")
    return RegularityResult(
        detected=detected, reason="" if detected else reasons, flattening=flattening,
        descriptor=p["descriptor"], image=shown.image, accumulation=shown.accumulation, generators=shown.generators,
        grids=tuple(grids), labels=p["labels"], grid_per_vertex=p["grid_of"], elements=tuple(p["elements"]),
        node_xyz=tuple(p["node_xyz"]), node_vertex=tuple(p["node_vertex"]), rejected=tuple(p["rejected"]),
        timings=clock.total(), parameters=parameters, topology=topology, wraps=tuple(p["wraps"]),
        charts=tuple(p["charts"]),
        charts_why=f"{why} split it into {len(results)} pieces, each flattened or charted on its own "
                   f"({', '.join(r.topology.kind for r in results)})")


def result_from_charts(V, F, out, descriptor, *, clock, parameters, progress):
    """The RegularityResult of a chart cover: one grid per stitched lattice (see :mod:`regrid.charts`)."""
    charts = out.charts
    grids, elements, node_xyz, node_vertex, wraps = [], [], [], [], []
    offset = 0
    for g in out.grids:
        G = np.asarray(g.generators, float)
        ij = np.asarray(g.ij, np.int64)
        k = len(ij)
        key = {tuple(x): r for r, x in enumerate(ij.tolist())}
        edges = [(r, key[(a + di, b + dj)]) for r, (a, b) in enumerate(ij.tolist())
                 for di, dj in ((1, 0), (0, 1)) if (a + di, b + dj) in key]
        confidence = float(np.median([charts[c].result.grids[gk].confidence for c, gk in g.members]))
        grid = Grid(generators=G, origin=np.zeros(2), ij=ij, uv=ij @ G, score=np.asarray(g.score),
                    edges=np.asarray(edges, np.int64).reshape(-1, 2), confidence=confidence,
                    info={"charts": len(g.members), "metric_spread": g.metric_spread})
        # a stitched grid's uv is its lattice itself: the drift is measured on the surface
        grids.append(with_drift(grid, np.ones(k, bool), points=np.asarray(g.xyz, float)))
        c0, g0 = g.members[0]
        root = charts[c0].result.elements[g0]
        # the median lattice share of its windows
        shares = [x for c, gk in g.members
                  if np.isfinite(x := charts[c].result.elements[gk].info.get("lattice_share", np.nan))]
        elements.append(ValidatedElements(label_image=np.zeros((1, 1), np.int32), validated=np.ones(k, bool),
                                 node_label=np.arange(offset + 1, offset + k + 1, dtype=np.int32),
                                 score=np.asarray(g.score), template=root.template,
                                 info={"lattice_share": float(np.median(shares)) if shares else float("nan"),
                                       "charts": len(g.members)}))
        offset += k
        node_xyz.append(np.asarray(g.xyz))
        node_vertex.append(np.asarray(g.vertex))
        wraps.append(g.wrap)
    uv = out.uv
    distortion = max((ch.result.flattening.distortion for ch in charts), default=np.nan)
    flattening = Flattening(uv=uv, landmarks=np.array([ch.centre for ch in charts], np.int64),
                            landmark_uv=np.zeros((0, 2)), stress=np.zeros(0), distortion=float(distortion),
                            flattened=np.isfinite(uv).all(axis=1), edge_length=_face_edge_length(V, F),
                            info={"method": "charts", "n_charts": len(charts), "chart_radius": out.radius})
    detected = bool(grids)
    # the stage images of a chart that searched its own generators (a band's
    # windows searched with the band's lattice have no accumulation image)
    shown = (next((charts[c].result for c, _ in out.grids[0].members if charts[c].result.accumulation is not None),
                  charts[out.grids[0].members[0][0]].result) if detected
             else next((ch.result for ch in charts if ch.result.image is not None),
                       charts[0].result if charts else None))
    if detected:
        reason = ""
    elif not charts and out.region_share == 0:
        reason = "no element to chart: the only strong relief is on ridges (rims, creases, fillets)"
    else:
        reason = "no chart found a lattice" + (f" ({shown.reason})" if shown is not None else "")
    if not detected and out.skipped_reason:
        reason += f"; {out.skipped_reason}"
    summary = tuple({"centre": ch.centre, "n_vertices": int(len(ch.vertices)), "detected": bool(ch.result.detected),
                     "distortion": float(ch.result.flattening.distortion)} for ch in charts)
    progress(1.0, "done" if detected else "no grid")
    return RegularityResult(
        detected=detected, reason=reason, flattening=flattening, descriptor=descriptor,
        image=None if shown is None else shown.image,
        accumulation=None if shown is None else shown.accumulation,
        generators=None if shown is None else shown.generators, grids=tuple(grids),
        labels=out.labels if detected else np.zeros(len(V), np.int32),
        grid_per_vertex=out.grid_per_vertex if detected else np.full(len(V), -1, np.int32),
        elements=tuple(elements), node_xyz=tuple(node_xyz), node_vertex=tuple(node_vertex),
        timings=clock.total(), parameters=parameters, topology=out.topology, wraps=tuple(wraps),
        charts=summary, charts_why=out.why)


def with_drift(grid, validated, points=None):
    """`grid` with ``info`` ``drift``, ``median_generators`` and per-node ``local_generators``.

    Measured over the validated nodes' positions: `points` (the nodes on the
    surface, for a stitched grid), else their uv (see
    :func:`regrid.grid_geometry.lattice_drift`); the rows of the other nodes
    are NaN.
    """
    validated = np.asarray(validated, bool)
    at = np.asarray(grid.uv if points is None else points, float)
    local, median, drift = lattice_drift(np.asarray(grid.ij)[validated], at[validated])
    full = np.full((len(validated),) + local.shape[1:], np.nan)
    full[validated] = local
    drift["space"] = "uv" if points is None else "xyz"
    return replace(grid, info={**grid.info, "drift": drift, "median_generators": median, "local_generators": full})


def result_from_part_row(V, result, rows, *, clock, progress):
    """`result`, a relief search that found no grid, with the rows of parts `rows` (a :class:`regrid.parts.PartRow`).

    No row: the same answer, the row's reason added to the result's (not on
    an open surface, where parts have no thickness to tell them by). Rows
    and rings: one grid each (a frieze per row, a rotational grid per ring;
    the largest first, then ``rows.more``), their parts
    labelled on the surface; the flattening and the descriptor stay, the
    images go (the rows were not found on them).
    """
    if not rows:
        reason = result.reason if rows.open_surface else f"{result.reason}; {rows.reason}"
        return replace(result, reason=reason, timings=clock.total())
    progress(1.0, "done")
    every = (rows, *rows.more)
    labels = np.zeros(len(V), np.int32)
    grid_per_vertex = np.full(len(V), -1, np.int32)
    elements, offset = [], 0
    for g, row in enumerate(every):  # one grid per row or ring, its parts' labels after those before
        mine = row.labels > 0
        labels[mine] = row.labels[mine] + offset
        grid_per_vertex[mine] = g
        elements.append(offset_labels(row.elements, offset))
        offset += int(np.count_nonzero(row.elements.validated))
    return replace(result, detected=True, reason="", image=None, accumulation=None, generators=None,
                   grids=tuple(r.grid for r in every), labels=labels, grid_per_vertex=grid_per_vertex,
                   elements=tuple(elements), node_xyz=tuple(r.node_xyz for r in every),
                   node_vertex=tuple(r.node_vertex for r in every), wraps=(None,) * len(every),
                   timings=clock.total())
