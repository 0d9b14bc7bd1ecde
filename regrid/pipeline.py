"""The detection pipeline: the only module that knows the stage order.

flatten -> descriptor -> descriptor image -> accumulation -> generators ->
phase -> (2x image) refinement -> validation -> labels (paper sections 3-4).
"""

import threading
import time
import warnings
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from . import _checks
from ._progress import as_progress, subprogress
from .accumulation import N_REFERENCES, accumulation_image
from .autocorrelation import find_generators
from .charts import MAX_GLOBAL_DISTORTION, detect_on_charts, split_at_creases, surface_topology
from .mesh import face_areas, submesh
from .descriptor import compute_descriptor
from .descriptor_image import choose_pixel_size, rasterize_descriptor
from .frieze import KINDS, check_kinds, find_friezes, one_row, row_generators
from .grid_geometry import lattice_drift, lattice_index, local_lattice, node_generators, unit_edges
from .labels import grid_per_vertex as _grid_per_vertex
from .labels import labels_per_vertex, node_positions
from .lattice import nearest_node_mask, phase_offset, reduce_basis, same_lattice, sublattice
from .lmds import MIN_LANDMARKS, flatten, flattenable_vertices
from .phase import select_phase
from .refinement import refine_grid
from .result import Flattening, Grid, RegularityResult, ValidatedElements
from .validation import MIN_ELEMENTS, MIN_LATTICE_SHARE, element_matches, masked_correlation, validate_elements

__all__ = ["detect_regularity", "MIN_ELEMENTS", "MAX_GRIDS"]


#: A grid after the first needs this many times `min_elements` validated
#: elements (4 -> 8: more than a 2 x 3 block).
_EXTRA_GRID_FACTOR = 2

#: Regional lattice hypotheses whose grid fails validation, after a first grid
#: was found, before the search for further grids stops (each failure leaves
#: its region out of the next search).
_MAX_FAILED = 2

#: Most grids one search reports (each further grid costs one accumulation
#: image and one grid search on what is left of the surface).
MAX_GRIDS = 8

_CALLER = "detect_regularity"


class _Beside:
    """``fn(*args, **kwargs)`` run on a second thread while the caller goes on; ``result()`` joins.

    Used for the descriptor, which needs only the mesh, beside the
    flattening: both spend their time in numba kernels and numpy calls that
    release the GIL. Runs inline (at ``result()``) when numba's threading
    layer is not thread-safe (``workqueue``: two threads launching parallel
    kernels at once would abort). ``seconds`` is the call's own wall time.
    """

    def __init__(self, fn, *args, **kwargs):
        self._call = lambda: fn(*args, **kwargs)
        self._value = self._error = None
        self.seconds = 0.0
        self._thread = None
        if _threadsafe_kernels():
            self._thread = threading.Thread(target=self._run, name="regrid-descriptor", daemon=True)
            self._thread.start()

    def _run(self):
        t = time.perf_counter()
        try:
            self._value = self._call()
        except BaseException as error:  # re-raised by result() in the caller's thread
            self._error = error
        self.seconds = time.perf_counter() - t

    def join(self):
        if self._thread is not None:
            self._thread.join()

    def result(self):
        if self._thread is None:
            self._run()
        else:
            self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


def _threadsafe_kernels():
    """Whether numba's threading layer lets two threads run parallel kernels at once."""
    import numba

    try:
        layer = numba.threading_layer()
    except ValueError:  # chosen at the first parallel launch: make one
        face_areas(np.zeros((3, 3)), np.array([[0, 1, 2]]))
        layer = numba.threading_layer()
    return layer != "workqueue"


class _Clock:
    def __init__(self):
        self.timings = {}
        self._start = time.perf_counter()
        self._last = self._start

    def lap(self, name):
        now = time.perf_counter()
        self.timings[name] = self.timings.get(name, 0.0) + now - self._last
        self._last = now

    def total(self):
        self.timings["total"] = time.perf_counter() - self._start
        return self.timings


def detect_regularity(
    V,
    F,
    *,
    n_landmarks=500,
    seed=0,
    n_smooth=None,
    max_size=128,
    patch=21,
    sigma=0.075,
    min_elements=MIN_ELEMENTS,
    max_grids=None,
    kinds="lattice",
    flattening=None,
    descriptor=None,
    flatten_options=None,
    progress=None,
):
    """Detect an intrinsic grid of repeated elements and label every vertex.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    n_landmarks : int, default=500
        Farthest-point landmarks of the landmark MDS flattening.
    seed : int, default=0
        Seed of the first landmark; results are deterministic for a seed.
    n_smooth : int, default=None
        Umbrella smoothing steps of the descriptor; None derives them from the
        mesh (see :func:`regrid.compute_descriptor`).
    max_size : int, default=128
        Largest dimension of the descriptor image in pixels (doubled for
        refinement), raised when the pattern's period needs it.
    patch : int, default=21
        Side of the square patches of the accumulation image, in pixels.
    sigma : float, default=0.075
        Width of the patch-similarity kernel of the accumulation image.
    min_elements : int, default=4
        Fewest validated elements for a grid to be reported.
    max_grids : int, default=None
        Most grids to report; None searches until no further grid is found
        (at most :data:`MAX_GRIDS`). After each grid its lattice cells are
        taken out of the images and the search runs again on the rest; 1 is
        the single-grid search. Counts grids of every kind.
    kinds : str, default="lattice"
        Comma-separated kinds of grid to report, a subset of
        :data:`regrid.frieze.KINDS`: ``lattice`` (two generators) and
        ``frieze`` (one row of at least 4 elements, one generator, see
        :mod:`regrid.frieze`; searched on surfaces with a global
        flattening). Friezes are asked for (``"lattice,frieze"``), not
        searched by default: they still report a row of a brick bond's
        course and of the rim of a near-regular lattice as friezes. A
        lattice is never reported as friezes: its cells are left out of the
        frieze search whether or not lattices are reported.
    flattening : Flattening, default=None
        A precomputed flattening of the same mesh (skips that stage).
    descriptor : (n,) float ndarray, default=None
        A precomputed per-vertex descriptor (skips that stage).
    flatten_options : dict, default=None
        Extra keyword options of :func:`regrid.flatten`.
    progress : callable, default=None
        ``progress(fraction, message)`` called as the stages complete.

    Returns
    -------
    RegularityResult
        ``bool(result)`` is ``result.detected``; when False, ``reason`` says
        why and every vertex is labelled 0 (unstructured).

    Raises
    ------
    InvalidMeshError
        For empty, faceless or non-finite meshes.
    InvalidParameterError
        For out-of-range options.

    Notes
    -----
    Mitra, Bronstein & Bronstein (2010), sections 3.1-3.3. "No grid" is an
    answer: the result is negative when the autocorrelation shows no lattice
    (see :func:`regrid.find_generators`) or fewer than `min_elements`
    elements validate.

    Examples
    --------
    >>> from regrid import synthetic, detect_regularity
    >>> shape = synthetic.make("square", n_vertices=12_000)
    >>> result = detect_regularity(shape.V, shape.F, n_landmarks=200)
    >>> bool(result), result.labels.shape == (len(shape.V),)
    (True, True)
    """
    V, F = _checks.check_mesh(V, F, _CALLER)
    n_landmarks = _checks.check_int(n_landmarks, "n_landmarks", _CALLER, min=MIN_LANDMARKS)
    seed = _checks.check_int(seed, "seed", _CALLER, min=0)
    max_size = _checks.check_int(max_size, "max_size", _CALLER, min=32, max=4096)
    patch = _checks.check_int(patch, "patch", _CALLER, min=3, max=255)
    sigma = _checks.check_float(sigma, "sigma", _CALLER, min=0.0, min_exclusive=True)
    min_elements = _checks.check_int(min_elements, "min_elements", _CALLER, min=1)
    if n_smooth is not None:
        n_smooth = _checks.check_int(n_smooth, "n_smooth", _CALLER, min=1)
    max_grids = MAX_GRIDS if max_grids is None else _checks.check_int(max_grids, "max_grids", _CALLER,
                                                                        min=1, max=MAX_GRIDS)
    if flattening is not None and not isinstance(flattening, Flattening):
        _checks._fail("flattening", _CALLER, "a Flattening or None", type(flattening).__name__)
    if descriptor is not None:
        descriptor = np.asarray(descriptor, dtype=float)
        if descriptor.shape != (len(V),):
            _checks._fail("descriptor", _CALLER, f"an array of shape ({len(V)},)", descriptor.shape)
    kinds = check_kinds(kinds, _CALLER)
    progress = as_progress(progress)
    parameters = dict(n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth, max_size=max_size,
                      patch=patch, sigma=sigma, min_elements=min_elements, max_grids=max_grids,
                      kinds=",".join(kinds))
    clock = _Clock()
    # the descriptor needs only the mesh: it runs beside the flattening
    beside = None if descriptor is not None else _Beside(compute_descriptor, V, F, n_smooth=n_smooth)
    try:
        topology = surface_topology(V, F)
        flattening, charts_why = _choose_flattening(V, F, flattening, topology, clock, progress,
                                                    n_landmarks=n_landmarks, seed=seed,
                                                    flatten_options=flatten_options)
    except BaseException:
        if beside is not None:
            beside.join()  # no work left running behind an error
        raise
    if beside is not None:
        descriptor = beside.result()
        clock.lap("descriptor.wait")  # what the flattening left of it
        clock.timings["descriptor"] = beside.seconds
    progress(0.65 if charts_why is None else 0.1, "descriptor")
    grid_options = dict(max_size=max_size, patch=patch, sigma=sigma, min_elements=min_elements, max_grids=max_grids,
                        kinds=",".join(kinds))
    if charts_why is not None:
        pieces = split_at_creases(V, F)
        if len(pieces) >= 2 and _area(V, F[np.concatenate(pieces)]) >= _PIECES_COVER * _area(V, F):
            return _detect_pieces(V, F, pieces, topology, charts_why, clock, parameters, progress,
                                  dict(n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth,
                                       flatten_options=flatten_options, **grid_options))

        def on_chart(Vc, Fc, *, flattening, descriptor, generators=None):
            return _detect_flat(Vc, Fc, flattening, descriptor, _Clock(), as_progress(None), parameters,
                                topology=None, chart=True, generators=generators, **grid_options)

        out = detect_on_charts(V, F, detect=on_chart, descriptor=descriptor, topology=topology, why=charts_why,
                               n_landmarks=n_landmarks, seed=seed, min_nodes=_EXTRA_GRID_FACTOR * min_elements,
                               progress=subprogress(progress, 0.1, 0.95))
        clock.lap("charts")
        return _result_from_charts(V, F, out, descriptor, clock, parameters, progress)
    return _detect_flat(V, F, flattening, descriptor, clock, progress, parameters, topology=topology,
                        **grid_options)


def _choose_flattening(V, F, flattening, topology, clock, progress, *, n_landmarks, seed, flatten_options):
    """``(flattening, charts_why)``: the global flattening, or None and why charts are needed."""
    charts_why = None
    if flattening is None:
        # a mesh with fewer vertices than landmarks flattens with all of them
        n_landmarks = min(n_landmarks, max(flattenable_vertices(V, F), MIN_LANDMARKS))
        if topology.closed:
            charts_why = f"the surface is closed ({topology.kind}): no single flattening unrolls it"
        elif topology.kind != "disc" and (quick := _quick_distortion(V, F, n_landmarks, seed)) > MAX_GLOBAL_DISTORTION:
            # a surface with several boundaries may be a tube: a coarse
            # flattening (100 landmarks) tells before the full one is paid
            clock.lap("flatten.quick")
            charts_why = (f"the global flattening of this {topology.kind} distorts its geodesics by "
                          f"{quick:.1%} (at most {MAX_GLOBAL_DISTORTION:.0%} trusted)")
        else:
            flattening = flatten(V, F, n_landmarks=n_landmarks, seed=seed,
                                 progress=subprogress(progress, 0.0, 0.6), **(flatten_options or {}))
            clock.timings.update({f"flatten.{k}": v for k, v in flattening.timings.items()})
            clock.lap("flatten")
            if flattening.distortion > MAX_GLOBAL_DISTORTION:
                charts_why = (f"the global flattening of this {topology.kind} distorts its geodesics by "
                              f"{flattening.distortion:.1%} (at most {MAX_GLOBAL_DISTORTION:.0%} trusted)")
    return flattening, charts_why


def _detect_flat(V, F, flattening, descriptor, clock, progress, parameters, *, topology, max_size, patch,
                 sigma, min_elements, max_grids, kinds=",".join(KINDS), chart=False, generators=None):
    """The disc pipeline after the flattening and descriptor: images, grid search, labels.

    `chart`: the surface is one chart of a cover (see :mod:`regrid.charts`),
    often a narrow strip of a tread band: lattice points beyond the image's
    extent are not counted against a lattice hypothesis
    (``find_generators(clip_to_overlap=True)``). `generators`: a lattice
    already found in the same uv frame (another window of one flattening):
    no accumulation image or generator search, one grid from these, judged
    by its lattice share (:func:`_explained`) as every grid is.
    """
    known = generators
    uv = flattening.uv
    pixel_size = choose_pixel_size(F, uv, descriptor, max_size=max_size)
    image = rasterize_descriptor(F, uv, descriptor, pixel_size=pixel_size)
    image_2x = rasterize_descriptor(F, uv, descriptor, pixel_size=pixel_size / 2)
    clock.lap("descriptor_image")

    found = []  # per grid: (grid, elements, support or None)
    first = None  # (accumulation, generators) of the first search, kept for figures
    reason = ""
    taken = np.zeros(image_2x.values.shape, bool)  # 2x pixels owned by a grid found so far
    skipped = np.zeros(image_2x.values.shape, bool)  # regions whose lattice hypothesis failed
    n_failed = 0
    while len(found) < max_grids:
        frac = len(found) / max_grids
        taken_1x = _resample_mask(taken, image_2x, image) if taken.any() else None
        if skipped.any():
            region = _resample_mask(taken | skipped, image_2x, image)
        else:
            region = taken_1x
        if region is not None and not np.any(image.domain & ~region):
            break
        left = None if region is None else image.domain & ~region
        # a residual gets references in proportion to the surface left (at
        # least a third of the default), at the same reference density
        n_refs = N_REFERENCES if left is None else int(max(
            N_REFERENCES // 3, round(N_REFERENCES * left.sum() / max(image.domain.sum(), 1))))
        # the residual surface alone: patches near a found grid do not see its elements
        if known is not None:
            accumulation, generators = None, replace(known, info={"full_support": True})
        else:
            accumulation = accumulation_image(_masked(image, region), patch=patch, sigma=sigma,
                                              n_references=n_refs, region=None if region is None else ~region)
            clock.lap("accumulation")
            generators = find_generators(accumulation, image_shape=image.values.shape, clip_to_overlap=chart)
            clock.lap("generators")
        if first is None:
            first = (accumulation, generators)
        progress(0.75 + 0.2 * frac, f"grid {len(found) + 1}: generators")
        if not generators.detected:
            reason = reason or generators.reason or "no lattice in the autocorrelation"
            break
        # a further search runs on what is left (a multiple comparison over
        # fragments of the surface): its grid must show twice the elements
        need = min_elements if not found else _EXTRA_GRID_FACTOR * min_elements
        # a regional lattice with another one beside it is looked for only
        # where its references support it (and a cell beyond): elsewhere a
        # neighbour of similar spacing would pass validation node by node
        confine = bool(generators.info.get("crowded"))
        while True:
            outside = _beyond(generators, image) if confine else None
            outside_2x = None if outside is None else _resample_mask(outside, image, image_2x)
            work_1x = _masked(image, _union(taken_1x, outside))
            work_2x = _masked(image_2x, _union(taken if taken.any() else None, outside_2x))
            grid, elements = _grid_from(work_1x, work_2x, generators, clock)
            n_valid = 0 if grid is None else int(np.count_nonzero(elements.validated))
            # a regional lattice that fails over the whole surface is tried once
            # more where its references support it: another pattern's elements
            # elsewhere can mislead its phase and refinement (two small lattices
            # of one stamp kind side by side)
            failed = grid is None or not elements.detected or n_valid < need
            tracked = False
            if not failed:
                # a near-regular lattice drifts away from the affine lattice
                # of its refinement and out of the region whose references
                # support its median lattice: track it from its elements
                grid, elements, tracked = _track_beyond(_masked(image_2x, taken if taken.any() else None), grid,
                                                        elements, clock)
                n_valid = int(np.count_nonzero(elements.validated))
            region = generators.info.get("region")
            if not failed or confine or region is None or not region.any():
                break
            confine = True
        if failed:
            if grid is None:
                why = "the refined generators are collinear"
            else:
                why = elements.reason or f"only {n_valid} structural elements validated (at least {need} needed)"
            reason = reason or why
            # after a grid was found, a regional hypothesis that fails leaves
            # its region out of the next search (another lattice may stand
            # beside it); a failure before any grid, on the whole surface, or
            # a third one, ends the search
            n_failed += 1
            if not found or generators.info.get("region") is None or n_failed > _MAX_FAILED:
                break
            skipped |= _resample_mask(generators.info["region"], image, image_2x)
            continue
        support = _Support.of(generators, accumulation, image, image_2x)
        owned = _owned_pixels(image_2x, grid, elements)
        merged = _merge_into(found, grid, elements, support)
        if merged is None:
            found.append((grid, elements, support))
        # the grid's cells are taken out of the next searches: all of them
        # when it grew within reach of its region, else those in the region
        # its references support (nodes validated by coincidence on another
        # pattern leave that pattern to the next search); nodes taken on
        # another pattern lose the arbitrations below
        # (a grid tracked node by node beyond its region owns the cells it reached)
        taken |= owned if outside_2x is not None or support is None or tracked else owned & support.mask
        if generators.info.get("full_support"):
            break  # the lattice covers the surface: nothing is left to search
        progress(0.75 + 0.2 * len(found) / max_grids, f"grid {len(found)}: {n_valid} elements")

    accumulation, generators = first
    found = _arbitrate(found, image_2x)
    found = _arbitrate_by_element(found, image_2x)
    found = _arbitrate_by_lattice(found)
    # a window searched with a lattice already found is judged too: on random
    # bumps a lattice found by chance on one window validates chance clusters on
    # others (docs/heldout.md); a tread window it rejects is searched on its own
    found, rejected = _explained(found, image_2x, chart=chart)
    if rejected and not found:
        reason = rejected[0].reason
    if known is None and not chart:
        clock.lap("arbitration")
        found, reason = _friezes(found, image_2x, first, kinds, reason, min_elements, max_grids)
        clock.lap("friezes")
    if not found:
        progress(1.0, "no grid")
        zeros = np.zeros(len(V), dtype=np.int32)
        return RegularityResult(
            detected=False, reason=reason, flattening=flattening, descriptor=descriptor,
            image=image_2x, accumulation=accumulation, generators=generators,
            grids=(), labels=zeros, grid_per_vertex=np.full(len(V), -1, dtype=np.int32),
            rejected=tuple(rejected), timings=clock.total(), parameters=parameters, topology=topology,
        )

    grids, all_elements, per_grid, node_xyz, node_vertex = [], [], [], [], []
    offset = 0
    for grid, elements, _ in found:
        elements = _offset_labels(elements, offset)
        offset += int(np.count_nonzero(elements.validated))
        grids.append(grid if grid.kind == "frieze" else _with_drift(grid, elements.validated))
        all_elements.append(elements)
        per_grid.append(labels_per_vertex(uv, image_2x, elements, flattened=flattening.flattened))
        xyz, vid = node_positions(V, F, uv, grid.uv, image=image_2x)
        node_xyz.append(xyz)
        node_vertex.append(vid)
    labels = np.max(np.stack(per_grid), axis=0).astype(np.int32)
    grids_of_vertex = _grid_per_vertex(per_grid)
    clock.lap("labels")
    progress(1.0, "done")
    return RegularityResult(
        detected=True, reason="", flattening=flattening, descriptor=descriptor, image=image_2x,
        accumulation=accumulation, generators=generators, grids=tuple(grids), labels=labels,
        grid_per_vertex=grids_of_vertex, elements=tuple(all_elements), node_xyz=tuple(node_xyz),
        node_vertex=tuple(node_vertex), rejected=tuple(rejected), timings=clock.total(), parameters=parameters,
        topology=topology, wraps=(None,) * len(grids),
    )


def _friezes(found, image_2x, first, kinds, reason, min_elements, max_grids):
    """`found` with its one-row "lattices" replaced by the friezes found beside the lattices; and the reason.

    A lattice grid whose validated nodes hold no two parallel rows of two
    neighbours (:func:`regrid.frieze.one_row`) is a row with a spurious
    second generator: it is dropped, and its generators join the candidates
    of the frieze search (:func:`regrid.frieze.find_friezes`) on the
    pixels no lattice kept owns; a lattice over the whole surface
    (``full_support``) leaves no search. Only the kinds in `kinds` are
    kept, at most `max_grids` grids in all.
    """
    kinds = kinds.split(",")
    rows = [f for f in found if one_row(f[0], f[1].validated)]
    found = [f for f in found if not any(f is r for r in rows)]
    accumulation, generators = first
    covered = bool(found) and generators is not None and bool(generators.info.get("full_support"))
    if "frieze" in kinds and not covered:
        candidates = [np.asarray(g.generators, float) for g, _, _ in rows]
        if generators is not None and np.all(np.isfinite(generators.vectors)):
            candidates.append(np.asarray(generators.vectors, float))
        candidates.append(row_generators(accumulation))
        owned = [_owned_pixels(image_2x, g, e) for g, e, _ in found]
        search = find_friezes(image_2x, np.concatenate(candidates), exclude=np.any(owned, axis=0) if owned else None,
                              lattices=[g for g, _, _ in found], min_elements=min_elements)
        found = found + [(g, e, None) for g, e in search.grids]
        if not found:
            reason = f"{reason}; {search.reason}" if reason else search.reason
    elif rows and not found:
        reason = "the only lattice found is one row of elements (a frieze; friezes are not searched)"
    if "lattice" not in kinds:
        found = [f for f in found if f[0].kind != "lattice"]
        reason = reason if found else "; ".join(x for x in (reason, "lattices are not reported (kinds)") if x)
    return found[:max_grids], reason


#: Creases split a surface only when the pieces kept cover this share of it
#: (a noisy scan has sharp edges everywhere and would fall apart).
_PIECES_COVER = 0.9


def _quick_distortion(V, F, n_landmarks, seed):
    """Distortion of a coarse global flattening (at most 100 landmarks)."""
    return float(flatten(V, F, n_landmarks=min(100, n_landmarks), seed=seed).distortion)


#: Fewest landmarks of a piece between creases (a chart's most, see regrid.charts).
_PIECE_LANDMARKS = 150


def _area(V, F):
    return float(face_areas(V, F).sum())


def _detect_pieces(V, F, pieces, topology, why, clock, parameters, progress, options):
    """Detection on each piece between creases, combined into one result over the whole mesh."""
    results, maps = [], []
    area = _area(V, F)
    for k, faces in enumerate(pieces):
        mask = np.zeros(len(V), bool)
        mask[np.asarray(F)[faces].ravel()] = True
        Vp, Fp, old = submesh(V, F, mask)
        sub = subprogress(progress, 0.1 + 0.85 * k / len(pieces), 0.1 + 0.85 * (k + 1) / len(pieces))
        # the surface's landmark density on each piece, not all the landmarks
        # on each (benchmarks/closed.py: plain_capped)
        share = _area(Vp, Fp) / max(area, np.finfo(float).tiny)
        landmarks = int(min(options["n_landmarks"], max(_PIECE_LANDMARKS, round(options["n_landmarks"] * share))))
        results.append(detect_regularity(Vp, Fp, progress=sub, **{**options, "n_landmarks": landmarks}))
        maps.append(old)
    n = len(V)
    labels = np.zeros(n, np.int32)
    grid_of = np.full(n, -1, np.int32)
    uv = np.full((n, 2), np.nan)
    grids, elements, node_xyz, node_vertex, wraps, rejected, charts = [], [], [], [], [], [], []
    descriptor = np.full(n, np.nan)
    offset = 0
    for r, old in zip(results, maps):
        charts.extend(r.charts)
        if r.descriptor is not None:
            descriptor[old] = r.descriptor
        rejected.extend(r.rejected)
        if r.flattening is not None:
            ok = np.isfinite(r.flattening.uv).all(axis=1)
            uv[old[ok]] = r.flattening.uv[ok]
        if not r.detected:
            continue
        lab = np.asarray(r.labels)
        labels[old[lab > 0]] = lab[lab > 0] + offset
        gpv = np.asarray(r.grid_per_vertex)
        grid_of[old[gpv >= 0]] = gpv[gpv >= 0] + len(grids)
        for g, e in enumerate(r.elements):
            elements.append(_offset_labels(e, offset))
            offset += int(np.count_nonzero(e.validated))
            grids.append(r.grids[g])
            node_xyz.append(r.node_xyz[g])
            node_vertex.append(old[np.asarray(r.node_vertex[g])])
            wraps.append(r.wraps[g] if g < len(r.wraps) else None)
    detected = bool(grids)
    shown = next((r for r in results if r.detected), results[0])
    reasons = "; ".join(f"piece {k + 1}: {r.reason}" for k, r in enumerate(results) if not r.detected)
    E = np.asarray(F)[:, [0, 1]]
    flattening = Flattening(uv=uv, landmarks=np.zeros(0, np.int64), landmark_uv=np.zeros((0, 2)),
                            stress=np.zeros(0), distortion=float(max(
                                (r.flattening.distortion for r in results if r.flattening is not None),
                                default=np.nan)),
                            flattened=np.isfinite(uv).all(axis=1),
                            edge_length=float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean()),
                            info={"method": "pieces", "n_pieces": len(pieces)})
    clock.lap("pieces")
    progress(1.0, "done" if detected else "no grid")
    return RegularityResult(
        detected=detected, reason="" if detected else reasons, flattening=flattening,
        descriptor=descriptor, image=shown.image, accumulation=shown.accumulation, generators=shown.generators,
        grids=tuple(grids), labels=labels, grid_per_vertex=grid_of, elements=tuple(elements),
        node_xyz=tuple(node_xyz), node_vertex=tuple(node_vertex), rejected=tuple(rejected),
        timings=clock.total(), parameters=parameters, topology=topology, wraps=tuple(wraps),
        charts=tuple(charts),
        charts_why=f"{why}; its creases split it into {len(pieces)} pieces, each flattened or charted on its own "
                   f"({', '.join(r.topology.kind for r in results)})")


def _result_from_charts(V, F, out, descriptor, clock, parameters, progress):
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
        grids.append(_with_drift(grid, np.ones(k, bool), points=np.asarray(g.xyz, float)))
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
    E = np.asarray(F)[:, [0, 1]]
    flattening = Flattening(uv=uv, landmarks=np.array([ch.centre for ch in charts], np.int64),
                            landmark_uv=np.zeros((0, 2)), stress=np.zeros(0), distortion=float(distortion),
                            flattened=np.isfinite(uv).all(axis=1),
                            edge_length=float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean()),
                            info={"method": "charts", "n_charts": len(charts), "chart_radius": out.radius})
    detected = bool(grids)
    # the stage images of a chart that searched its own generators (a band's
    # windows searched with the band's lattice have no accumulation image)
    shown = (next((charts[c].result for c, _ in out.grids[0].members if charts[c].result.accumulation is not None),
                  charts[out.grids[0].members[0][0]].result) if detected
             else next((ch.result for ch in charts if ch.result.image is not None),
                       charts[0].result if charts else None))
    reason = "" if detected else "no chart found a lattice" + (f" ({shown.reason})" if shown is not None else "")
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


def _with_drift(grid, validated, points=None):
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


def _independent(G, min_sin=0.25):
    """Whether two generator rows span a lattice (the angle between them is at least ~15 degrees)."""
    G = np.asarray(G, dtype=float)
    n = np.linalg.norm(G, axis=1)
    return bool(np.all(np.isfinite(G)) and n.min() > 0 and abs(np.linalg.det(G)) >= min_sin * n[0] * n[1])


def _grid_from(image, image_2x, generators, clock):
    """Phase, refinement and validation for `generators`; (grid, elements), or (None, None).

    When the generators fitted to the validated nodes differ from the
    autocorrelation's by more than 0.5 % (a small or partial region gives
    a coarse estimate, and refinement then drifts over the cells far from
    the phase origin), the three steps run once more from the fitted ones.
    """
    for attempt in range(2):
        grid = select_phase(image, generators)
        clock.lap("phase")
        # (the lattice is tracked beyond the affine fit from the validated
        # nodes only, see _track_beyond: a node the affine stages lost is
        # not tracked from unvalidated neighbours)
        grid = refine_grid(image_2x, grid, track=False)
        clock.lap("refinement")
        if not _independent(grid.generators):
            return None, None
        elements = validate_elements(image_2x, grid)
        grid = _fit_validated(grid, elements)
        clock.lap("validation")
        G0 = np.asarray(generators.vectors, dtype=float)
        change = np.abs(np.asarray(grid.generators) - G0).max() / np.linalg.norm(G0, axis=1).min()
        if attempt or not elements.detected or change <= 0.005:
            break
        generators = replace(generators, vectors=reduce_basis(grid.generators))
    return grid, elements


def _track_beyond(image_2x, grid, elements, clock):
    """`grid` followed node by node over `image_2x` from its validated nodes; (grid, elements, tracked).

    The refinement tracks the lattice outwards (:func:`regrid.refine_grid`)
    from the largest piece of validated nodes joined by lattice steps
    (:func:`_largest_piece`); the tracked grid replaces the input
    (``tracked`` True) when more of its nodes validate.
    """
    ok = np.asarray(elements.validated, bool)
    seed = _largest_piece(grid, ok)
    start = replace(grid, ij=np.asarray(grid.ij)[seed], uv=np.asarray(grid.uv)[seed],
                    score=np.asarray(elements.score, float)[seed], edges=np.zeros((0, 2), np.int64))
    tracked = refine_grid(image_2x, start, reliable=True)
    clock.lap("refinement")
    if not _independent(tracked.generators):
        return grid, elements, False
    tracked_elements = validate_elements(image_2x, tracked)
    clock.lap("validation")
    if not tracked_elements.detected or np.count_nonzero(tracked_elements.validated) <= ok.sum():
        return grid, elements, False
    return _fit_validated(tracked, tracked_elements), tracked_elements, True


def _largest_piece(grid, validated):
    """Mask of the largest set of validated nodes joined by unit lattice steps of about one generator.

    An affine lattice laid over a pattern that drifts matches it again
    where it has slipped by a whole row: those nodes validate, but with
    indices one row off. Tracking starts from the largest joined piece and
    reaches the others node by node, with their right indices.
    """
    validated = np.asarray(validated, bool)
    rows = np.flatnonzero(validated)
    if len(rows) < 3:
        return validated
    ij = np.asarray(grid.ij, np.int64)[rows]
    uv = np.asarray(grid.uv, float)[rows]
    G = np.asarray(grid.generators, float)
    E = unit_edges(ij)
    if len(E) == 0:
        return validated
    step = ij[E[:, 1]] - ij[E[:, 0]]
    d = (uv[E[:, 1]] - uv[E[:, 0]]) - step @ G
    E = E[np.linalg.norm(d, axis=1) <= 0.3 * float(np.linalg.norm(G, axis=1).min())]
    A = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(len(rows), len(rows)))
    _, comp = connected_components(A, directed=False)
    big = np.bincount(comp).argmax()
    out = np.zeros_like(validated)
    out[rows[comp == big]] = True
    return out if out.sum() >= 3 else validated


#: A node leaves its grid when its patch correlates with another grid's
#: consensus element better than with its own by this much.
_ELEMENT_MARGIN = 0.1


def _arbitrate_by_element(found, image):
    """Drop validated nodes whose element looks like another grid's element rather than their own.

    Every grid's consensus element is the per-pixel median of the descriptor
    over its validated nodes, on a disc of 0.45 x the shortest generator of
    all grids (so all compare on the same support); each node's patch is
    correlated (masked NCC over covered pixels) with every consensus. A node
    matching another grid's element better by `_ELEMENT_MARGIN` sits on that
    grid's pattern by coincidence of position (two lattices of similar
    spacing side by side) and is dropped; equally shaped elements of two
    lattices are left to the support arbitration.
    """
    if len(found) < 2:
        return found
    px = float(image.pixel_size)
    short = min(float(np.linalg.norm(g.generators, axis=1).min()) for g, _, _ in found)
    r = max(2, int(np.ceil(0.45 * short / px)))
    o = np.arange(-r, r + 1)
    off = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).reshape(-1, 2)
    off = off[np.hypot(off[:, 0], off[:, 1]) <= r]
    H, W = image.values.shape

    def patches(grid, elements):
        rc = np.rint(image.uv_to_pixel(grid.uv[elements.validated])).astype(int)
        pix = rc[:, None, :] + off[None]
        inside = (pix[..., 0] >= 0) & (pix[..., 0] < H) & (pix[..., 1] >= 0) & (pix[..., 1] < W)
        pr, pc = np.clip(pix[..., 0], 0, H - 1), np.clip(pix[..., 1], 0, W - 1)
        ok = inside & image.covered[pr, pc]
        return np.where(ok, image.values[pr, pc], np.nan), ok

    data = [patches(g, e) for g, e, _ in found]
    with warnings.catch_warnings():  # offsets never covered are all-NaN columns: 0 below
        warnings.simplefilter("ignore", RuntimeWarning)
        templates = [np.nan_to_num(np.nanmedian(P, axis=0)) if len(P) else None for P, _ in data]

    out = []
    for g, (grid, elements, support) in enumerate(found):
        P, M = data[g]
        if len(P) and templates[g] is not None:
            own = masked_correlation(P, M, templates[g])
            others = [masked_correlation(P, M, T) for h, T in enumerate(templates) if h != g and T is not None]
            other = np.max(others, axis=0)
            drop = np.zeros(len(elements.validated), bool)
            drop[np.flatnonzero(elements.validated)] = other > own + _ELEMENT_MARGIN
            elements = _drop_nodes(elements, drop)
        if int(np.count_nonzero(elements.validated)) >= 2:
            out.append((_fit_validated(grid, elements), elements, support))
    return out


#: A node is an outlier of its grid's lattice when its residual's robust
#: z-score (median, 1.4826 x MAD, the MAD at least `_RESIDUAL_FLOOR` cells)
#: exceeds this. Validated nodes of one lattice sit within 0.001-0.08 cells
#: of it (50K-vertex named shapes, normal noise the largest).
_RESIDUAL_Z = 4.0
_RESIDUAL_FLOOR = 0.01


def _lattice_residual(grid, uv):
    """Distance from each point to the nearest node of `grid`'s lattice, in shortest generators."""
    G = np.asarray(grid.generators, dtype=float)
    d = np.asarray(uv, dtype=float) - grid.origin
    ij = np.rint(np.linalg.solve(G.T, d.T).T)
    return np.linalg.norm(d - ij @ G, axis=1) / float(np.linalg.norm(G, axis=1).min())


def _arbitrate_by_lattice(found):
    """Drop validated nodes, next to another grid, that its lattice places better than their own.

    Where two lattices of similar spacing meet, a grid may validate an
    element of its neighbour that lies near one of its own lattice points.
    For the nodes of grid g within 1.5 cells of a validated node of grid h:
    the node leaves g when h's lattice predicts its position better than
    g's does, or when its residual in g's lattice is an outlier among g's
    nodes (robust z-score above `_RESIDUAL_Z`). Grids left with fewer than
    two validated nodes are removed.
    """
    if len(found) < 2:
        return found
    nodes = [np.asarray(g.uv, float)[e.validated] for g, e, _ in found]
    out = []
    for a, (grid, elements, support) in enumerate(found):
        uv = nodes[a]
        if len(uv) == 0:
            continue
        own = _lattice_residual(grid, uv)
        mad = 1.4826 * float(np.median(np.abs(own - np.median(own))))
        outlier = own > np.median(own) + _RESIDUAL_Z * max(mad, _RESIDUAL_FLOOR)
        drop = np.zeros(len(uv), bool)
        for b, (other, _, _) in enumerate(found):
            if b == a or len(nodes[b]) == 0:
                continue
            reach = 1.5 * float(np.linalg.norm(other.generators, axis=1).max())
            near = cKDTree(nodes[b]).query(uv)[0] <= reach
            drop |= near & ((_lattice_residual(other, uv) < own) | outlier)
        full = np.zeros(len(elements.validated), bool)
        full[np.flatnonzero(elements.validated)] = drop
        elements = _drop_nodes(elements, full)
        if int(np.count_nonzero(elements.validated)) >= 2:
            out.append((_fit_validated(grid, elements), elements, support))
    return out


def _explained(found, image, chart=False):
    """Keep the grids whose lattice explains the elements around them; (kept, rejected ValidatedElements).

    Validation judges each node on its own cell; a cluster of elements that
    lines up by chance within an irregular pattern (the courses of a random
    bond) passes it. Such a cluster has the pattern's other elements next to
    it, off its lattice, while a lattice has its element at its lattice
    points only: a grid stays when at least :data:`MIN_LATTICE_SHARE` of its
    element's matches within a cell of its nodes lie on its lattice
    (:func:`regrid.validation.element_matches`; matches on another grid's
    elements do not count). Each element's ``info["lattice_share"]`` records
    the share; a rejected grid's ``reason`` says it. Rejecting a grid frees
    its elements, so the others are judged again until none is rejected.
    On a `chart` (a window of a band, a geodesic disc) the chart's border cuts
    elements in part: matches within half the shortest generator of the
    image's domain border do not count either.
    """
    shares = {}
    rejected = []
    inside = ndimage.distance_transform_edt(np.asarray(image.domain, bool)) * float(image.pixel_size) if chart else None
    while True:
        drop = None
        for g, (grid, elements, _) in enumerate(found):
            others = [e.label_image > 0 for h, (_, e, _) in enumerate(found) if h != g]
            if inside is not None:
                others.append(inside <= 0.5 * float(np.linalg.norm(grid.generators, axis=1).min()))
            exclude = np.any(others, axis=0) if others else None
            _, on = element_matches(image, grid, elements, exclude=exclude)
            shares[g] = float(np.mean(on)) if len(on) else 1.0
            if shares[g] < MIN_LATTICE_SHARE and (drop is None or shares[g] < shares[drop]):
                drop = g
        if drop is None:
            break
        grid, elements, _ = found.pop(drop)
        n = int(np.count_nonzero(elements.validated))
        why = (f"the {n} validated elements line up by chance: only {shares[drop]:.0%} of the places "
               f"around them that look like their element lie on their lattice ({MIN_LATTICE_SHARE:.1%} needed)")
        rejected.append(replace(elements, detected=False, reason=why,
                                info={**elements.info, "lattice_share": shares[drop]}))
        shares = {}
    kept = [(grid, replace(elements, info={**elements.info, "lattice_share": shares[g]}), support)
            for g, (grid, elements, support) in enumerate(found)]
    return kept, rejected


def _drop_nodes(elements, drop):
    """`elements` with the nodes in `drop` no longer validated (labels renumbered 1, 2, ...)."""
    validated = elements.validated & ~drop
    if np.array_equal(validated, elements.validated):
        return elements
    new = np.zeros(len(validated), np.int32)
    new[validated] = np.arange(1, int(validated.sum()) + 1, dtype=np.int32)
    lut = np.zeros(int(elements.node_label.max()) + 1, np.int32)
    lut[elements.node_label[elements.validated]] = new[elements.validated]
    return replace(elements, validated=validated, node_label=new, label_image=lut[elements.label_image])


@dataclass(frozen=True)
class _Support:
    """Where a regional generator search found its lattice: a pixel mask and per-reference support."""

    mask: np.ndarray  # (H, W) bool over the 2x image
    refs_uv: np.ndarray  # (k, 2) reference patch centres
    values: np.ndarray  # (k,) their support (hit fraction on - off the lattice)
    spacing: float  # the references' spacing (uv units)

    @classmethod
    def of(cls, generators, accumulation, image, image_2x):
        """The support of a regional search, or None when the whole surface supports the lattice."""
        region = generators.info.get("region")
        if region is None:
            return None
        refs_uv = image.pixel_to_uv(np.asarray(accumulation.references, dtype=float))
        spacing = float(np.median(cKDTree(refs_uv).query(refs_uv, k=2)[0][:, 1])) if len(refs_uv) > 1 else 0.0
        return cls(_resample_mask(region, image, image_2x), refs_uv,
                   np.asarray(generators.info["support"], dtype=float), spacing)

    def at(self, uv):
        """Support of the nearest reference to each point (NaN beyond 1.5 reference spacings)."""
        d, k = cKDTree(self.refs_uv).query(np.asarray(uv, dtype=float))
        return np.where(d <= 1.5 * self.spacing, self.values[np.minimum(k, len(self.values) - 1)], np.nan)

    def union(self, other):
        return _Support(self.mask | other.mask, np.r_[self.refs_uv, other.refs_uv],
                        np.r_[self.values, other.values], max(self.spacing, other.spacing))


#: Where two regional searches claim a node, the one whose nearest reference
#: supports its lattice more (hit fraction) by this much keeps it.
_SUPPORT_MARGIN = 0.2
#: ... or, where the first grid's references do not reach, supports it this much.
_SUPPORT_CLAIM = 0.5


def _arbitrate(found, image):
    """Settle nodes claimed by two grids: a node goes to the grid whose references support it.

    A validated node of grid g is dropped from g when another grid h claims
    it with stronger evidence: h's regional search supported its pixel and
    h's nearest reference supports h's lattice more than g's nearest one
    supports g's by `_SUPPORT_MARGIN` (or by `_SUPPORT_CLAIM` where g's
    region does not reach); a lattice over the whole surface claims the
    nodes in its cells outside g's region. Grids left
    with fewer than two validated nodes are removed; the result keeps the
    search order.
    """
    if len(found) < 2:
        return found
    owned = [_owned_pixels(image, g, e) for g, e, _ in found]
    out = []
    for a, (grid, elements, support) in enumerate(found):
        if support is not None:
            rc = np.rint(image.uv_to_pixel(grid.uv)).astype(int)
            rc = np.clip(rc, 0, np.array(image.values.shape) - 1)
            mine = support.mask[rc[:, 0], rc[:, 1]]
            strength = support.at(grid.uv)
            drop = np.zeros(len(rc), bool)
            for b, (_, _, other) in enumerate(found):
                if b == a:
                    continue
                if other is None:  # a lattice over the whole surface claims its cells
                    drop |= owned[b][rc[:, 0], rc[:, 1]] & ~mine
                    continue
                with np.errstate(invalid="ignore"):
                    theirs = other.at(grid.uv)
                    stronger = (theirs > strength + _SUPPORT_MARGIN) | (~mine & (theirs >= _SUPPORT_CLAIM))
                drop |= other.mask[rc[:, 0], rc[:, 1]] & stronger
            elements = _drop_nodes(elements, drop)
        if int(np.count_nonzero(elements.validated)) >= 2:
            out.append((_fit_validated(grid, elements), elements, support))
    return out


def _fit_validated(grid, elements, min_nodes=6):
    """`grid` with generators and origin fitted by least squares to its validated nodes.

    ``uv = origin + ij G`` over the validated (refined) node positions: on a
    small region the refinement's generators can be off by a few percent,
    while tens of validated nodes pin the lattice to a small fraction of a
    pixel. Kept as is with fewer than `min_nodes` nodes or a rank-deficient
    index set.
    """
    ok = np.asarray(elements.validated, dtype=bool)
    if ok.sum() < min_nodes:
        return grid
    X = np.c_[np.ones(int(ok.sum())), np.asarray(grid.ij, float)[ok]]
    if np.linalg.matrix_rank(X) < 3:
        return grid
    sol, *_ = np.linalg.lstsq(X, np.asarray(grid.uv, float)[ok], rcond=None)
    G = sol[1:]
    if not _independent(G):
        return grid
    return replace(grid, generators=G, origin=sol[0])


#: A regional grid grows this many (longest) generators beyond its region.
_REACH = 1.0


def _beyond(generators, image):
    """Pixels of `image` farther than `_REACH` cells from the region of a regional search; None without one."""
    region = generators.info.get("region")
    if region is None or not region.any():
        return None
    reach = _REACH * float(np.linalg.norm(generators.vectors, axis=1).max()) / image.pixel_size
    return ndimage.distance_transform_edt(~region) > reach


def _union(a, b):
    """The union of two optional masks (None: empty)."""
    if a is None or b is None:
        return b if a is None else a
    return a | b


def _masked(image, taken):
    """`image` with the pixels in `taken` removed from the surface (outside the domain)."""
    if taken is None or not taken.any():
        return image
    covered = image.covered & ~taken
    domain = image.domain & ~taken
    return replace(image, values=np.where(covered, image.values, 0.0), covered=covered, domain=domain,
                   hole=(domain & ~covered).astype(np.float64), face=np.where(covered, image.face, -1))


def _resample_mask(mask, source, target):
    """A pixel mask of the image `source` on the pixels of `target` (nearest pixel centre in uv)."""
    H, W = target.values.shape
    rr, cc = np.mgrid[0:H, 0:W]
    rc = np.rint(source.uv_to_pixel(target.pixel_to_uv(np.c_[rr.ravel(), cc.ravel()]))).astype(int)
    inside = np.all((rc >= 0) & (rc < np.array(mask.shape)), axis=1)
    out = np.zeros(H * W, bool)
    out[inside] = mask[rc[inside, 0], rc[inside, 1]]
    return out.reshape(H, W)


def _owned_pixels(image, grid, elements):
    """Pixels of `image` in the lattice cells of the validated nodes (and their elements)."""
    H, W = image.values.shape
    rr, cc = np.mgrid[0:H, 0:W]
    uv = image.pixel_to_uv(np.c_[rr.ravel(), cc.ravel()])
    own = nearest_node_mask(uv, grid.uv, elements.validated, grid.generators, grid.origin)
    return own.reshape(H, W) | (elements.label_image > 0)


#: A new grid continues an earlier one's lattice where its nodes within this
#: many (longest) generators of the earlier grid's nodes are read off it.
_CONTINUE_REACH = 2.5


def _continues(old, mine, grid, elements):
    """Whether `grid` is the same lattice and phase as `old` (its validated nodes `mine`).

    Same generators (within 3 % and 2 degrees), or a sublattice, and an
    origin offset within a quarter cell of a lattice vector. A near-regular
    lattice drifts by more than that across the surface, so where the new
    grid's validated nodes come within :data:`_CONTINUE_REACH` cells of the
    old grid's, they are compared with the old grid's local lattice there
    instead (the median of the nearest old nodes' own generators, and each
    new node's offset from the lattice point the old nodes predict).
    """
    G_old = np.asarray(old.generators, float)
    same = lambda A: same_lattice(A, grid.generators) or sublattice(grid.generators, A)  # noqa: E731
    new = np.asarray(grid.uv, float)[np.asarray(elements.validated, bool)]
    ij_o, uv_o = np.asarray(old.ij)[mine], np.asarray(old.uv, float)[mine]
    if len(new) and len(uv_o) >= 3:
        d, k = cKDTree(uv_o).query(new)
        near = d <= _CONTINUE_REACH * float(np.linalg.norm(G_old, axis=1).max())
        if near.any():
            B = node_generators(ij_o, uv_o, G_old)[k[near]]
            if not same(np.median(B, axis=0)):
                return False
            at, _ = local_lattice(lattice_index(new[near], ij_o, uv_o, G_old), ij_o, uv_o)
            frac = np.linalg.solve(np.transpose(B, (0, 2, 1)), (new[near] - at)[..., None])[..., 0]
            return bool(np.median(np.abs(np.nan_to_num(frac, nan=1.0)).max(axis=1)) <= 0.25)
    if not same(G_old):
        return False
    return bool(np.max(np.abs(phase_offset(G_old, old.origin, grid.origin))) <= 0.25)


def _indices_in(old, mine, grid, elements):
    """The lattice indices of `grid`'s nodes in `old`'s lattice (its validated nodes `mine`).

    Where the two grids meet, each new node is read off the old grid's
    local lattice (:func:`regrid.grid_geometry.lattice_index`); the integer
    change of basis and shift those readings fit then carries the new
    grid's own indices over, so a node far from the old grid keeps its place
    in its own grid (one affine lattice, or a local one extrapolated over
    several cells, slips by rows on a lattice that drifts). Without three
    such readings off one line, or when they fit no unimodular change, each
    node is read off the old grid's local lattice.
    """
    ij_o, uv_o = np.asarray(old.ij)[mine], np.asarray(old.uv, float)[mine]
    read = lattice_index(grid.uv, ij_o, uv_o, old.generators)
    new_ij = np.asarray(grid.ij, np.int64)
    ok = np.asarray(elements.validated, bool)
    if len(uv_o) < 3 or ok.sum() < 3:
        return read
    d, _ = cKDTree(uv_o).query(np.asarray(grid.uv, float))
    near = ok & (d <= _CONTINUE_REACH * float(np.linalg.norm(old.generators, axis=1).max()))
    X = np.c_[new_ij[near], np.ones(int(near.sum()))].astype(float)
    if near.sum() < 3 or np.linalg.matrix_rank(X) < 3:
        return read
    M, *_ = np.linalg.lstsq(X, read[near].astype(float), rcond=None)
    U = np.rint(M[:2]).astype(np.int64)  # ij_old = ij_new @ U + t
    if abs(round(float(np.linalg.det(U)))) != 1:
        return read
    t = np.rint(np.median(read[near] - new_ij[near] @ U, axis=0)).astype(np.int64)
    if np.mean(np.all(new_ij[near] @ U + t == read[near], axis=1)) < 0.5:
        return read
    return new_ij @ U + t


def _merge_into(found, grid, elements, support):
    """Merge a new grid into an earlier one of the same lattice and phase; its index or None.

    One lattice split by a gap is one grid (see :func:`_continues`). A new
    grid whose lattice lies in an earlier one's (a sparser reading of the
    same pattern, e.g. its remnant at a region's border read with a
    generator five cells long) merges into it the same way.
    """
    for g, (old, old_el, old_support) in enumerate(found):
        mine = np.asarray(old_el.validated, bool)
        if not _continues(old, mine, grid, elements):
            continue
        ij_new = _indices_in(old, mine, grid, elements)
        # a node the earlier grid already validated is not added twice
        have = {tuple(x) for x in old.ij[old_el.validated].tolist()}
        elements = _drop_nodes(elements, np.array([tuple(x) in have for x in ij_new.tolist()], bool))
        ij = np.r_[old.ij, ij_new]
        n_old = len(old.ij)
        merged_grid = replace(
            old, ij=ij, uv=np.r_[old.uv, grid.uv], score=np.r_[old.score, grid.score],
            edges=np.r_[old.edges, np.asarray(grid.edges, np.int64).reshape(-1, 2) + n_old],
            confidence=max(old.confidence, grid.confidence))
        n_lab = int(np.count_nonzero(old_el.validated))
        new_el = _offset_labels(elements, n_lab)
        merged_el = replace(
            old_el, label_image=np.where(new_el.label_image > 0, new_el.label_image, old_el.label_image),
            validated=np.r_[old_el.validated, new_el.validated],
            node_label=np.r_[old_el.node_label, new_el.node_label],
            score=np.r_[old_el.score, new_el.score])
        union = None if old_support is None or support is None else old_support.union(support)
        found[g] = (_fit_validated(merged_grid, merged_el), merged_el, union)
        return g
    return None


def _offset_labels(elements, offset):
    """`elements` with every element label shifted by `offset` (labels unique across grids)."""
    if offset == 0:
        return elements
    return replace(elements, label_image=np.where(elements.label_image > 0, elements.label_image + offset, 0),
                   node_label=np.where(elements.node_label > 0, elements.node_label + offset, 0).astype(np.int32))
