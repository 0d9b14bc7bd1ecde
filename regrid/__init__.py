"""regrid: intrinsic regularity detection on bent 3D surfaces.

Implements and extends Mitra, Bronstein & Bronstein, "Intrinsic Regularity
Detection in 3D Geometry" (ECCV 2010). The package is pure numpy/scipy (plus a
numba fast-marching kernel); the pymeshlab filter layer is ``regrid.filters``.

Public names are imported lazily, so ``import regrid`` does no work.
"""

import importlib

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


def _lazy_exports(package, exports, *, submodules=()):
    """A package's ``__getattr__``: ``exports`` (name -> module) imported on first use (PEP 562)."""

    def __getattr__(name):
        if name in submodules:
            return importlib.import_module(f".{name}", package)
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f".{module}", package), name)

    return __getattr__


__getattr__ = _lazy_exports(__name__, _EXPORTS, submodules=("synthetic",))


def __dir__():
    return __all__
