"""Applications of detected regularity (paper section 4).

- shared by the applications: :mod:`.decomposition` (base/detail
  decomposition over a detected lattice), :mod:`.frames` (the input
  type, lattice coordinates), :mod:`.elements` (built-in and image elements),
  :mod:`.consensus` (the consensus element), :mod:`.base_surface` (the
  Laplace-type solves), :mod:`.subdivision` and :mod:`.sampling`;
- :mod:`.detail_substitution`: substitute every element, or regularize to the
  consensus element (fig. 7);
- :mod:`.scan_completion`: heal the filled holes of a scan by consensus
  transfer along the grid (fig. 8);
- :mod:`.super_resolution`: apply a high-resolution element to a coarse scan
  (fig. 7);
- :mod:`.correspondence`: structural correspondence between two shapes with
  equivalent lattices (fig. 9).

Every function takes the mesh arrays and a detection
(:class:`regrid.result.RegularityResult`, or a :class:`LatticeFrame`) and
returns new arrays; files and pymeshlab are the filter layer's business
(:mod:`regrid.filters.applications`).
"""

from .. import _lazy
from ..errors import IncompatibleLatticesError, InvalidElementError, NoGridError

# Public names -> their module, imported on first use (the command line builds its
# parser from the filter declarations without loading scipy.interpolate and friends).
_EXPORTS = {
    **dict.fromkeys(("Correspondence", "LatticeMatch", "correspondence_figure", "lattice_symmetries",
                     "match_lattices", "structural_correspondence"), "correspondence"),
    **dict.fromkeys(("ELEMENT_STAMPS", "Decomposition", "Element", "LatticeFrame", "decompose", "evaluate_element",
                     "image_element", "lattice_coordinates", "lattice_frame", "lattice_to_uv",
                     "point_to_surface_distance", "sample_surface", "stamp_element"), "decomposition"),
    **dict.fromkeys(("DetailSubstitution", "regularize_detail", "substitute_detail"), "detail_substitution"),
    **dict.fromkeys(("ScanCompletion", "complete_scan", "refine_filled"), "scan_completion"),
    **dict.fromkeys(("SuperResolution", "super_resolve"), "super_resolution"),
}

__all__ = [
    "NoGridError",
    "IncompatibleLatticesError",
    "InvalidElementError",
    "LatticeFrame",
    "Element",
    "Decomposition",
    "ELEMENT_STAMPS",
    "lattice_frame",
    "lattice_coordinates",
    "lattice_to_uv",
    "decompose",
    "evaluate_element",
    "stamp_element",
    "image_element",
    "point_to_surface_distance",
    "sample_surface",
    "DetailSubstitution",
    "substitute_detail",
    "regularize_detail",
    "ScanCompletion",
    "complete_scan",
    "refine_filled",
    "SuperResolution",
    "super_resolve",
    "LatticeMatch",
    "Correspondence",
    "match_lattices",
    "structural_correspondence",
    "lattice_symmetries",
    "correspondence_figure",
]

__getattr__ = _lazy.lazy_exports(__name__, _EXPORTS)


def __dir__():
    return __all__
