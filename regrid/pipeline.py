"""The detection pipeline: the only module that knows the stage order, and which path a surface takes.

flatten -> descriptor -> descriptor image -> accumulation -> generators ->
phase -> (2x image) refinement -> validation -> labels (paper sections 3-4).

A surface one flattening unrolls is searched for grids on it
(:class:`regrid.search.GridSearch`, then :func:`regrid.arbitration.arbitrate`
and the friezes); one split by creases is detected piece by piece; a
closed or distorted one on a chart cover (:mod:`regrid.charts`).
:mod:`regrid.assembly` turns what they found into one RegularityResult.
"""

import threading
import time

import numpy as np

from . import _checks
from ._progress import as_progress, shared_progress, subprogress
from ._parallel import map_in_threads, threadsafe_kernels
from .arbitration import arbitrate, reject_unsplit
from .assembly import (StageOutputs, no_grid_result, result_from_charts, result_from_grids, result_from_part_row,
                       result_from_pieces)
from .charts import MAX_GLOBAL_DISTORTION, detect_on_charts, split_at_creases, split_into_panels, surface_topology
from .descriptor import compute_descriptor, detail_band
from .descriptor_image import choose_pixel_size, dominant_period, rasterize_descriptor
from .frieze import KINDS, check_kinds
from .frieze_stacks import splits_into_rows
from .lmds import MIN_LANDMARKS, flatten, flatten_prefix, flattenable_vertices
from .mesh import face_areas, submesh
from .parts import find_part_rows
from .result import Flattening
from .rotational import with_rotational
from .search import EXTRA_GRID_FACTOR, GridSearch, reported_kinds, with_friezes
from .validation import MIN_ELEMENTS

__all__ = ["detect_regularity", "MIN_ELEMENTS", "MAX_GRIDS", "DETAIL_ELEMENT_FACTOR", "DETAIL_MIN_REPEATS",
           "DETAIL_OUTRANKS"]

#: A grid found on the descriptor's detail band (the second try) needs this many times `min_elements`
#: validated elements. The edges of irregular bricks line up by chance there (``bond_family`` seed 12 at
#: 50K: 8 elements); the flared walls it is for hold 112-444 (``flared_wall_family`` seeds 0-15, 30K).
DETAIL_ELEMENT_FACTOR = 4
#: The detail band is searched only where its dominant period repeats this many times across the
#: flattening: its elements are small (the band keeps scales under 2 % of sqrt(area)). Flared walls:
#: 27-60 repeats (``flared_wall_family`` seeds 1, 3-5; the bead bowl's wall); the 50K ``random_bumps``
#: sheet's detail band: 4.7, a spurious period (others: none), so it is not searched twice.
DETAIL_MIN_REPEATS = 8
#: Where the descriptor found only rings or friezes, a lattice on the detail band replaces them when
#: it holds this many times their elements: a ring of 6 about a bead of a tapered wall against the
#: wall's 222 (``tapered_wall_family`` seed 10, 20K); three parallel friezes of 29 elements against a
#: chance lattice of 25 across them on the detail band (``friezes_family`` seed 1006, 30K) stay.
DETAIL_OUTRANKS = 2


#: Most grids one search reports (each further grid costs one accumulation
#: image and one grid search on what is left of the surface).
MAX_GRIDS = 8

_CALLER = "detect_regularity"


class _SecondThreadCall:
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
        if threadsafe_kernels():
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
    kinds="lattice,frieze,rotational",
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
    kinds : str, default="lattice,frieze,rotational"
        Comma-separated kinds of grid to report, a subset of
        :data:`regrid.frieze.KINDS`: ``lattice`` (two generators),
        ``frieze`` (one row of at least 4 elements, one generator, see
        :mod:`regrid.frieze`) and ``rotational`` (rings of at least 5 equal
        elements at equal angles about a centre, see
        :mod:`regrid.rotational`). Friezes and rings are searched on the
        pixels the lattices leave (none when one covers the surface), on
        surfaces with one flattening or split into pieces, not on
        geodesic-disc charts. A lattice is never reported as friezes: its
        cells are left out of the frieze search whether or not lattices are
        reported.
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
    return _detect(V, F, part_rows=True, n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth, max_size=max_size,
                   patch=patch, sigma=sigma, min_elements=min_elements, max_grids=max_grids, kinds=kinds,
                   flattening=flattening, descriptor=descriptor, flatten_options=flatten_options, progress=progress)


def _detect(V, F, *, part_rows, n_landmarks, seed, n_smooth, max_size, patch, sigma, min_elements, max_grids, kinds,
            flattening=None, descriptor=None, flatten_options=None, progress=None):
    """:func:`detect_regularity`; `part_rows` False skips the row of parts (a piece of a surface has none of its own)."""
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
        _checks.raise_parameter_error("flattening", _CALLER, "a Flattening or None", type(flattening).__name__)
    if descriptor is not None:
        descriptor = np.asarray(descriptor, dtype=float)
        if descriptor.shape != (len(V),):
            _checks.raise_parameter_error("descriptor", _CALLER, f"an array of shape ({len(V)},)", descriptor.shape)
    kinds = check_kinds(kinds, _CALLER)
    progress = as_progress(progress)
    parameters = dict(n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth, max_size=max_size,
                      patch=patch, sigma=sigma, min_elements=min_elements, max_grids=max_grids,
                      kinds=",".join(kinds))
    clock = _Clock()
    result = _search(V, F, clock, progress, parameters, kinds, n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth,
                     max_size=max_size, patch=patch, sigma=sigma, min_elements=min_elements, max_grids=max_grids,
                     flattening=flattening, descriptor=descriptor, flatten_options=flatten_options)
    part_kinds = tuple(k for k in ("lattice", "frieze", "rotational") if k in kinds)  # racks, rows, rings of parts
    if result.detected or not part_kinds or not part_rows:
        return result
    rows = find_part_rows(V, F, min_elements=min_elements, max_rows=max_grids, kinds=part_kinds)
    clock.lap("parts")
    return result_from_part_row(V, result, rows, clock=clock, progress=progress)


def _search(V, F, clock, progress, parameters, kinds, *, n_landmarks, seed, n_smooth, max_size, patch, sigma,
            min_elements, max_grids, flattening, descriptor, flatten_options):
    """The relief search of :func:`detect_regularity` after its checks (flattening, pieces or charts)."""
    own_descriptor = descriptor is None
    topology = surface_topology(V, F)
    beside = _descriptor_beside(V, F, topology, flattening, n_smooth) if own_descriptor else None
    try:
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
        pieces, split_by = split_at_creases(V, F), "creases"
        if not _pieces_cover(V, F, pieces):
            # flat panels are split off only when large: the pieces' cover is no test of them
            pieces, split_by = split_into_panels(V, F), "flat panels"
            clock.lap("panels")
        if len(pieces) >= 2 and (split_by == "flat panels" or _pieces_cover(V, F, pieces)):
            return _detect_pieces(V, F, pieces, topology, f"{charts_why}; its {split_by}", clock, parameters,
                                  progress, dict(n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth,
                                                 flatten_options=flatten_options, **grid_options))

        return _detect_charted(V, F, descriptor, topology, charts_why, clock, parameters, progress, grid_options,
                               n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth)
    result = _detect_flat(V, F, flattening, descriptor, clock, progress, parameters, topology=topology,
                          **grid_options)
    # rings and friezes alone do not end the search: about a node of a lattice the descriptor shows
    # faintly (a tapered wall's beads, seen whole on the detail band) every ring is rotationally
    # symmetric, so a lattice on the detail band outranks them when it holds DETAIL_OUTRANKS times
    # their elements
    if not own_descriptor or (result.detected and (_has_lattice(result) or "lattice" not in kinds)):
        return result
    detail = detail_band(V, F, descriptor)
    uv = flattening.uv[np.isfinite(flattening.uv).all(axis=1)]
    period = dominant_period(F, flattening.uv, detail)
    clock.lap("detail_band")
    if not np.isfinite(period) or float(np.ptp(uv, axis=0).max()) < DETAIL_MIN_REPEATS * period:
        clock.total()  # result.timings is the clock's: its total now holds the test above
        return result  # the detail band holds no small repeated element: no second search
    # a second try on the descriptor's detail band (faint elements on a curved wall): a second look at
    # the same surface, so its grids need DETAIL_ELEMENT_FACTOR times the elements
    second = _detect_flat(V, F, flattening, detail, clock, as_progress(None),
                          {**parameters, "descriptor_band": "detail"}, topology=topology, period=period,
                          row_min_elements=min_elements,
                          **{**grid_options, "min_elements": DETAIL_ELEMENT_FACTOR * min_elements})
    if not second.detected:
        return result
    if result.detected and _elements(second, "lattice") < DETAIL_OUTRANKS * _elements(result):
        return result  # the rings and friezes stand
    progress(1.0, "done")
    return second


def _descriptor_beside(V, F, topology, flattening, n_smooth):
    """The descriptor, which needs only the mesh, computed on a second thread beside the flattening.

    None for a closed surface without a flattening: none is flattened (it is split or charted), and
    only a charted one needs the descriptor of the whole (the pieces compute their own).
    """
    if topology.closed and flattening is None:
        return None
    return _SecondThreadCall(compute_descriptor, V, F, n_smooth=n_smooth)


def _detect_charted(V, F, descriptor, topology, why, clock, parameters, progress, grid_options, *, n_landmarks,
                    seed, n_smooth):
    """Detection on a chart cover of the whole surface (:func:`regrid.charts.detect_on_charts`).

    `descriptor`: the whole surface's; None computes it here.
    """
    if descriptor is None:
        descriptor = compute_descriptor(V, F, n_smooth=n_smooth)
        clock.lap("descriptor")

    def on_chart(Vc, Fc, *, flattening, descriptor, generators=None):
        return _detect_flat(Vc, Fc, flattening, descriptor, _Clock(), as_progress(None), parameters,
                            topology=None, chart=True, generators=generators, **grid_options)

    out = detect_on_charts(V, F, detect=on_chart, descriptor=descriptor, topology=topology, why=why,
                           n_landmarks=n_landmarks, seed=seed,
                           min_nodes=EXTRA_GRID_FACTOR * grid_options["min_elements"],
                           progress=subprogress(progress, 0.1, 0.95))
    clock.lap("charts")
    return result_from_charts(V, F, out, descriptor, clock=clock, parameters=parameters, progress=progress)


def _has_lattice(result):
    return any(g.kind == "lattice" for g in result.grids)


def _elements(result, kind=None):
    """Validated elements of `result`'s grids (of `kind` only, when given)."""
    return sum(int(np.count_nonzero(e.validated)) for g, e in zip(result.grids, result.elements)
               if kind is None or g.kind == kind)


def _choose_flattening(V, F, flattening, topology, clock, progress, *, n_landmarks, seed, flatten_options):
    """``(flattening, charts_why)``: the global flattening, or None and why charts are needed."""
    if flattening is not None:
        return flattening, None
    if topology.closed:
        return None, f"the surface is closed ({topology.kind}): no single flattening unrolls it"
    # a mesh with fewer vertices than landmarks flattens with all of them
    options = dict(n_landmarks=min(n_landmarks, max(flattenable_vertices(V, F), MIN_LANDMARKS)), seed=seed,
                   **(flatten_options or {}))
    if topology.kind == "disc":
        flattening = flatten(V, F, progress=subprogress(progress, 0.0, 0.6), **options)
    else:
        # a surface with several boundaries may be a tube: its first landmarks
        # embedded tell before the others are paid, and the flattening goes on from them
        prefix = flatten_prefix(V, F, n_first=min(_QUICK_LANDMARKS, options["n_landmarks"]),
                                progress=subprogress(progress, 0.0, 0.1), **options)
        clock.lap("flatten.quick")
        if prefix.distortion > MAX_GLOBAL_DISTORTION:
            return None, _distorts(topology, prefix.distortion)
        flattening = prefix.flatten(progress=subprogress(progress, 0.1, 0.6))
    clock.timings.update({f"flatten.{k}": v for k, v in flattening.timings.items()})
    clock.lap("flatten")
    if flattening.distortion > MAX_GLOBAL_DISTORTION:
        return None, _distorts(topology, flattening.distortion)
    return flattening, None


def _distorts(topology, distortion):
    """Why a surface whose global flattening distorts its geodesics by `distortion` is charted."""
    return (f"the global flattening of this {topology.kind} distorts its geodesics by "
            f"{distortion:.1%} (at most {MAX_GLOBAL_DISTORTION:.0%} trusted)")


#: Landmarks of the first look at a surface with several boundaries.
_QUICK_LANDMARKS = 100


def _detect_flat(V, F, flattening, descriptor, clock, progress, parameters, *, topology, max_size, patch,
                 sigma, min_elements, max_grids, kinds=",".join(KINDS), chart=False, generators=None, period=None,
                 row_min_elements=None):
    """The disc pipeline after the flattening and descriptor: images, grid search, labels.

    `chart`: the surface is one chart of a cover (see :mod:`regrid.charts`),
    often a narrow strip of a tread band: lattice points beyond the image's
    extent are not counted against a lattice hypothesis
    (``find_generators(clip_to_overlap=True)``). `generators`: a lattice
    already found in the same uv frame (another window of one flattening):
    no accumulation image or generator search, one grid from these, judged
    by its lattice share (:func:`regrid.arbitration.reject_chance_alignments`)
    as every grid is. `period`: the descriptor's dominant period on this
    flattening when measured already (:func:`regrid.dominant_period`).
    `row_min_elements`: the fewest elements of each row when a lattice over
    rows staggered unevenly is split into its rows (default `min_elements`;
    :func:`regrid.search.with_friezes`).
    """
    known = generators
    uv = flattening.uv
    pixel_size = choose_pixel_size(F, uv, descriptor, max_size=max_size, period=period)
    image = rasterize_descriptor(F, uv, descriptor, pixel_size=pixel_size)
    image_2x = rasterize_descriptor(F, uv, descriptor, pixel_size=pixel_size / 2)
    clock.lap("descriptor_image")

    search = GridSearch(image, image_2x, patch=patch, sigma=sigma, min_elements=min_elements, max_grids=max_grids,
                        clock=clock, progress=progress, chart=chart, known=known)
    found = search.run()
    reason = search.reason
    accumulation, generators = search.first
    # a window searched with a lattice already found is judged too: on random
    # bumps a lattice found by chance on one window validates chance clusters on
    # others (docs/heldout.md); a tread window it rejects is searched on its own
    splits = None if known is not None or chart else splits_into_rows(
        kinds, min_elements if row_min_elements is None else row_min_elements)
    held = []  # the grids kept for the frieze search whatever their lattice share

    def stays(grid, elements):
        if splits(grid, elements):
            held.append(grid)
            return True
        return False

    found, rejected = arbitrate(found, image_2x, chart=chart, stays=stays if splits else None)
    if rejected and not found:
        reason = rejected[0].reason
    if known is None and not chart:
        clock.lap("arbitration")
        found, reason = with_friezes(found, image_2x, search.first, kinds, reason, min_elements, max_grids,
                                     row_min_elements=row_min_elements)
        found, late = reject_unsplit(found, held)  # a lattice `stays` kept that the frieze search left one
        if late:
            rejected = [*rejected, *late]
            reason = reason if found else "; ".join(x for x in (late[0].reason, reason) if x)
        clock.lap("friezes")
        if "rotational" in kinds.split(","):
            found, reason = with_rotational(found, image_2x, search.first, kinds, reason, max_grids)
            clock.lap("rotational")
        found, reason = reported_kinds(found, kinds, reason)
    stages = StageOutputs(flattening=flattening, descriptor=descriptor, image_2x=image_2x,
                          accumulation=accumulation, generators=generators)
    if not found:
        progress(1.0, "no grid")
        return no_grid_result(V, stages, reason=reason, rejected=rejected, clock=clock, parameters=parameters,
                              topology=topology)
    return result_from_grids(V, F, stages, found, rejected=rejected, clock=clock, parameters=parameters,
                             topology=topology, progress=progress)


#: Creases (or flat panels) split a surface only when the pieces kept cover this share of it
#: (a noisy scan has sharp edges everywhere and would fall apart).
_PIECES_COVER = 0.9


def _pieces_cover(V, F, pieces):
    """Whether `pieces` (face index arrays) are two or more and cover :data:`_PIECES_COVER` of the area."""
    return len(pieces) >= 2 and _area(V, F[np.concatenate(pieces)]) >= _PIECES_COVER * _area(V, F)


#: Fewest landmarks of a piece between creases (a chart's most, see regrid.charts).
_PIECE_LANDMARKS = 150


def _area(V, F):
    return float(face_areas(V, F).sum())



def _detect_pieces(V, F, pieces, topology, why, clock, parameters, progress, options):
    """Detection on each piece between creases, combined into one result over the whole mesh."""
    jobs, maps = [], []
    area = _area(V, F)
    for faces in pieces:
        mask = np.zeros(len(V), bool)
        mask[np.asarray(F)[faces].ravel()] = True
        Vp, Fp, old = submesh(V, F, mask)
        # the surface's landmark density on each piece, not all the landmarks
        # on each (benchmarks/closed.py: plain_capped)
        share = _area(Vp, Fp) / max(area, np.finfo(float).tiny)
        landmarks = int(min(options["n_landmarks"], max(_PIECE_LANDMARKS, round(options["n_landmarks"] * share))))
        jobs.append((Vp, Fp, landmarks))
        maps.append(old)
    # the pieces are independent: searched at once on the cores, their results in piece order
    units = shared_progress(progress, 0.1, 0.95, [len(Vp) for Vp, _, _ in jobs])

    def one(k):
        Vp, Fp, landmarks = jobs[k]
        return _detect(Vp, Fp, part_rows=False, progress=units[k], **{**options, "n_landmarks": landmarks})

    results = map_in_threads(one, range(len(jobs)))
    return result_from_pieces(V, F, results, maps, why=why, clock=clock, parameters=parameters,
                              progress=progress, topology=topology)
