"""The detection pipeline: the only module that knows the stage order.

flatten -> descriptor -> descriptor image -> accumulation -> generators ->
phase -> (2x image) refinement -> validation -> labels (paper sections 3-4).
"""

import time

import numpy as np

from . import _checks
from ._progress import as_progress, subprogress
from .accumulation import accumulation_image
from .autocorrelation import find_generators
from .descriptor import compute_descriptor
from .descriptor_image import choose_pixel_size, rasterize_descriptor
from .labels import grid_per_vertex as _grid_per_vertex
from .labels import labels_per_vertex, node_positions
from .lmds import flatten
from .phase import select_phase
from .refinement import refine_grid
from .result import Flattening, RegularityResult
from .validation import validate_elements

__all__ = ["detect_regularity", "MIN_ELEMENTS"]

#: Fewest validated structural elements for a grid to count as detected. A
#: 2 x 2 block is the smallest arrangement that shows two independent
#: repetitions; fewer is indistinguishable from chance coincidences.
MIN_ELEMENTS = 4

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
    if flattening is not None and not isinstance(flattening, Flattening):
        _checks._fail("flattening", _CALLER, "a Flattening or None", type(flattening).__name__)
    if descriptor is not None:
        descriptor = np.asarray(descriptor, dtype=float)
        if descriptor.shape != (len(V),):
            _checks._fail("descriptor", _CALLER, f"an array of shape ({len(V)},)", descriptor.shape)
    progress = as_progress(progress)
    parameters = dict(n_landmarks=n_landmarks, seed=seed, n_smooth=n_smooth, max_size=max_size,
                      patch=patch, sigma=sigma, min_elements=min_elements)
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
    clock.lap("descriptor_image")
    accumulation = accumulation_image(image, patch=patch, sigma=sigma)
    clock.lap("accumulation")
    progress(0.75, "accumulation")
    generators = find_generators(accumulation)
    clock.lap("generators")
    progress(0.8, "generators")

    def negative(reason, **stages):
        zeros = np.zeros(len(V), dtype=np.int32)
        return RegularityResult(
            detected=False, reason=reason, flattening=flattening, descriptor=descriptor,
            image=stages.get("image", image), accumulation=accumulation, generators=generators,
            grids=(), labels=zeros, grid_per_vertex=np.full(len(V), -1, dtype=np.int32),
            timings=clock.total(), parameters=parameters,
        )

    if not generators.detected:
        progress(1.0, "no grid")
        return negative(generators.reason or "no lattice in the autocorrelation")

    grid = select_phase(image, generators)
    clock.lap("phase")
    image_2x = rasterize_descriptor(F, uv, descriptor, pixel_size=pixel_size / 2)
    clock.lap("descriptor_image")
    grid = refine_grid(image_2x, grid)
    clock.lap("refinement")
    progress(0.9, "refinement")
    elements = validate_elements(image_2x, grid)
    clock.lap("validation")
    n_valid = int(np.count_nonzero(elements.validated))
    if not elements.detected or n_valid < min_elements:
        progress(1.0, "no grid")
        reason = elements.reason or f"only {n_valid} structural elements validated (at least {min_elements} needed)"
        return negative(reason, image=image_2x)

    labels = labels_per_vertex(uv, image_2x, elements, flattened=flattening.flattened)
    grids_of_vertex = _grid_per_vertex(labels)
    node_xyz, node_vertex = node_positions(V, F, uv, grid.uv, image=image_2x)
    clock.lap("labels")
    progress(1.0, "done")
    return RegularityResult(
        detected=True, reason="", flattening=flattening, descriptor=descriptor, image=image_2x,
        accumulation=accumulation, generators=generators, grids=(grid,), labels=labels,
        grid_per_vertex=grids_of_vertex, elements=(elements,), node_xyz=(node_xyz,),
        node_vertex=(node_vertex,), timings=clock.total(), parameters=parameters,
    )
