"""regrid: intrinsic regularity detection on bent 3D surfaces.

Implements and extends Mitra, Bronstein & Bronstein, "Intrinsic Regularity
Detection in 3D Geometry" (ECCV 2010). The package is pure numpy/scipy (plus a
numba fast-marching kernel); the pymeshlab filter layer is ``regrid.filters``.

Public names are imported lazily, so ``import regrid`` does no work.
"""

from . import _lazy

__version__ = "0.1.0"

_EXPORTS = {
    "RegridError": "errors",
    "InvalidMeshError": "errors",
    "InvalidParameterError": "errors",
    "RegridWarning": "errors",
    "GeodesicSolver": "geodesics",
    "geodesic_distances": "geodesics",
    "farthest_point_sampling": "geodesics",
    "flatten": "lmds",
    "MIN_LANDMARKS": "lmds",
    "compute_descriptor": "descriptor",
    "rasterize_descriptor": "descriptor_image",
    "accumulation_image": "accumulation",
    "find_generators": "autocorrelation",
    "select_phase": "phase",
    "refine_grid": "refinement",
    "validate_elements": "validation",
    "labels_per_vertex": "labels",
    "detect_regularity": "pipeline",
    "MAX_GRIDS": "pipeline",
    "MIN_ELEMENTS": "pipeline",
    "KINDS": "frieze",
    "FRIEZE_MIN_ELEMENTS": "frieze",
    "find_friezes": "frieze",
    "ROTATIONAL_MIN_ELEMENTS": "rotational",
    "find_rotational": "rotational",
}

__all__ = sorted(_EXPORTS) + ["synthetic", "__version__"]


__getattr__ = _lazy.lazy_exports(__name__, _EXPORTS, submodules=("synthetic",))


def __dir__():
    return __all__
