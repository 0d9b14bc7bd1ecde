"""The detection pipeline: the only module that knows the stage order.

flatten -> descriptor -> descriptor image -> accumulation -> generators ->
phase -> (2x image) refinement -> validation -> labels (paper sections 3-4).
"""

import time
from dataclasses import replace

import numpy as np

from . import _checks
from ._progress import as_progress, subprogress
from .accumulation import accumulation_image
from .autocorrelation import find_generators
from .descriptor import compute_descriptor
from .descriptor_image import choose_pixel_size, rasterize_descriptor
from .labels import grid_per_vertex as _grid_per_vertex
from .labels import labels_per_vertex, node_positions
from .lattice import nearest_node_mask, phase_offset, same_lattice
from .lmds import flatten
from .phase import select_phase
from .refinement import refine_grid
from .result import Flattening, RegularityResult
from .validation import validate_elements

__all__ = ["detect_regularity", "MIN_ELEMENTS", "MAX_GRIDS"]

#: Fewest validated structural elements for a grid to count as detected. A
#: 2 x 2 block is the smallest arrangement that shows two independent
#: repetitions; fewer is indistinguishable from chance coincidences.
MIN_ELEMENTS = 4

#: Most grids one search reports (each further grid costs one accumulation
#: image and one grid search on what is left of the surface).
MAX_GRIDS = 8

_CALLER = "detect_regularity"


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
        the single-grid search.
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
    n_landmarks = _checks.check_int(n_landmarks, "n_landmarks", _CALLER, min=3)
    seed = _checks.check_int(seed, "seed", _CALLER, min=0)
    max_size = _checks.check_int(max_size, "max_size", _CALLER, min=32, max=4096)
    patch = _checks.check_int(patch, "patch", _CALLER, min=3, max=255)
    sigma = _checks.check_float(sigma, "sigma", _CALLER, min=0.0, min_exclusive=True)
    min_elements = _checks.check_int(min_elements, "min_elements", _CALLER, min=1)
    max_grids = MAX_GRIDS if max_grids is None else _checks.check_int(max_grids, "max_grids", _CALLER,
                                                                        min=1, max=MAX_GRIDS)
    if flattening is not None and not isinstance(flattening, Flattening):
        _checks._fail("flattening", _CALLER, "a Flattening or None", type(flattening).__name__)
    if descriptor is not None:
        descriptor = np.asarray(descriptor, dtype=float)
        if descriptor.shape != (len(V),):
            _checks._fail("descriptor", _CALLER, f"an array of shape ({len(V)},)", descriptor.shape)
    progress = as_progress(progress)
    parameters = dict(n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth, max_size=max_size,
                      patch=patch, sigma=sigma, min_elements=min_elements, max_grids=max_grids)
    clock = _Clock()

    if flattening is None:
        flattening = flatten(V, F, n_landmarks=n_landmarks, seed=seed,
                             progress=subprogress(progress, 0.0, 0.6), **(flatten_options or {}))
        clock.timings.update({f"flatten.{k}": v for k, v in flattening.timings.items()})
        clock.lap("flatten")
    if descriptor is None:
        descriptor = compute_descriptor(V, F, n_smooth=n_smooth)
        clock.lap("descriptor")
    progress(0.65, "descriptor")

    uv = flattening.uv
    pixel_size = choose_pixel_size(F, uv, descriptor, max_size=max_size)
    image = rasterize_descriptor(F, uv, descriptor, pixel_size=pixel_size)
    image_2x = rasterize_descriptor(F, uv, descriptor, pixel_size=pixel_size / 2)
    clock.lap("descriptor_image")

    found = []  # per grid: (grid, elements)
    first = None  # (accumulation, generators) of the first search, kept for figures
    reason = ""
    taken = np.zeros(image_2x.values.shape, bool)  # 2x pixels owned by a grid found so far
    for search in range(max_grids):
        frac = search / max_grids
        region = _downsample_mask(taken, image.values.shape) if search else None
        if region is not None and not np.any(image.domain & ~region):
            break
        accumulation = accumulation_image(image, patch=patch, sigma=sigma,
                                          region=None if region is None else ~region)
        clock.lap("accumulation")
        generators = find_generators(accumulation, image_shape=image.values.shape)
        clock.lap("generators")
        if first is None:
            first = (accumulation, generators)
        progress(0.75 + 0.2 * frac, f"grid {search + 1}: generators")
        if not generators.detected:
            reason = generators.reason or "no lattice in the autocorrelation"
            break
        grid = select_phase(_masked(image, region), generators)
        clock.lap("phase")
        work_2x = _masked(image_2x, taken if search else None)
        grid = refine_grid(work_2x, grid)
        clock.lap("refinement")
        if not _independent(grid.generators):
            reason = "the refined generators are collinear"
            break
        elements = validate_elements(work_2x, grid)
        clock.lap("validation")
        n_valid = int(np.count_nonzero(elements.validated))
        if not elements.detected or n_valid < min_elements:
            reason = elements.reason or (f"only {n_valid} structural elements validated "
                                         f"(at least {min_elements} needed)")
            break
        owned = _owned_pixels(image_2x, grid, elements)
        merged = _merge_into(found, grid, elements)
        if merged is None:
            found.append((grid, elements))
        taken |= owned
        progress(0.75 + 0.2 * (search + 1) / max_grids, f"grid {search + 1}: {n_valid} elements")

    accumulation, generators = first
    if not found:
        progress(1.0, "no grid")
        zeros = np.zeros(len(V), dtype=np.int32)
        return RegularityResult(
            detected=False, reason=reason, flattening=flattening, descriptor=descriptor,
            image=image_2x, accumulation=accumulation, generators=generators,
            grids=(), labels=zeros, grid_per_vertex=np.full(len(V), -1, dtype=np.int32),
            timings=clock.total(), parameters=parameters,
        )

    grids, all_elements, per_grid, node_xyz, node_vertex = [], [], [], [], []
    offset = 0
    for grid, elements in found:
        elements = _offset_labels(elements, offset)
        offset += int(np.count_nonzero(elements.validated))
        grids.append(grid)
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
        node_vertex=tuple(node_vertex), timings=clock.total(), parameters=parameters,
    )


def _independent(G, min_sin=0.25):
    """Whether two generator rows span a lattice (the angle between them is at least ~15 degrees)."""
    G = np.asarray(G, dtype=float)
    n = np.linalg.norm(G, axis=1)
    return bool(np.all(np.isfinite(G)) and n.min() > 0 and abs(np.linalg.det(G)) >= min_sin * n[0] * n[1])


def _masked(image, taken):
    """`image` with the pixels in `taken` removed from the surface (outside the domain)."""
    if taken is None or not taken.any():
        return image
    covered = image.covered & ~taken
    domain = image.domain & ~taken
    return replace(image, values=np.where(covered, image.values, 0.0), covered=covered, domain=domain,
                   hole=(domain & ~covered).astype(np.float64), face=np.where(covered, image.face, -1))


def _downsample_mask(mask_2x, shape):
    """A 2x-image pixel mask on the 1x image: a pixel is in it when its 2x pixel centre is."""
    H, W = shape
    rows = np.minimum(2 * np.arange(H), mask_2x.shape[0] - 1)
    cols = np.minimum(2 * np.arange(W), mask_2x.shape[1] - 1)
    return mask_2x[np.ix_(rows, cols)]


def _owned_pixels(image, grid, elements):
    """Pixels of `image` in the lattice cells of the validated nodes (and their elements)."""
    H, W = image.values.shape
    rr, cc = np.mgrid[0:H, 0:W]
    uv = image.pixel_to_uv(np.c_[rr.ravel(), cc.ravel()])
    own = nearest_node_mask(uv, grid.uv, elements.validated, grid.generators, grid.origin)
    return own.reshape(H, W) | (elements.label_image > 0)


def _merge_into(found, grid, elements):
    """Merge a new grid into an earlier one of the same lattice and phase; its index or None.

    One lattice split by a gap is one grid: same generators (within 3 % and
    2 degrees) and an origin offset within a quarter cell of a lattice vector.
    """
    for g, (old, old_el) in enumerate(found):
        if not same_lattice(old.generators, grid.generators):
            continue
        f = phase_offset(old.generators, old.origin, grid.origin)
        if np.max(np.abs(f)) > 0.25:
            continue
        G = np.asarray(old.generators, dtype=float)
        ij_new = np.rint(np.linalg.solve(G.T, (np.asarray(grid.uv, float) - old.origin).T).T)
        ij = np.r_[old.ij, ij_new.astype(np.int64)]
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
        found[g] = (merged_grid, merged_el)
        return g
    return None


def _offset_labels(elements, offset):
    """`elements` with every element label shifted by `offset` (labels unique across grids)."""
    if offset == 0:
        return elements
    return replace(elements, label_image=np.where(elements.label_image > 0, elements.label_image + offset, 0),
                   node_label=np.where(elements.node_label > 0, elements.node_label + offset, 0).astype(np.int32))
