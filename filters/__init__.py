"""regrid's pymeshlab filter layer (installed as ``regrid.filters``).

Every filter is declared once (:mod:`._declare`) and available as

- a Python function with a real signature:
  ``regrid.filters.compute_regularity_labels_per_vertex(ms, n_landmarks=800)``;
- ``regrid.filters.apply(ms, "compute_intrinsic_grid", n_landmarks=500)``
  (snake_case name or display label);
- a step of a MeshLab ``.mlx`` script (:mod:`.mlx`), mixed with MeshLab's own filters;
- a ``regrid`` command-line subcommand (:mod:`.cli`).

This is the only package of regrid that imports pymeshlab.
"""

from ._declare import REGISTRY, Absolute, Category, get_filter
from .applications import (
    compute_structural_correspondence,
    meshing_complete_scan,
    meshing_regularize_elements,
    meshing_substitute_elements,
    meshing_super_resolution,
)
from .errors import FilterError, InputFileError, ScriptError
from .regularity import (
    compute_intrinsic_flattening,
    compute_intrinsic_grid,
    compute_regularity_descriptor,
    compute_regularity_labels_per_vertex,
    compute_structure_labels,
    meshing_prepare_scan,
)

__all__ = [
    "REGISTRY",
    "Absolute",
    "Category",
    "FilterError",
    "InputFileError",
    "ScriptError",
    "apply",
    "filter_list",
    "get_filter",
    "compute_intrinsic_flattening",
    "compute_regularity_descriptor",
    "compute_intrinsic_grid",
    "compute_structure_labels",
    "compute_regularity_labels_per_vertex",
    "meshing_prepare_scan",
    "meshing_regularize_elements",
    "meshing_substitute_elements",
    "meshing_complete_scan",
    "meshing_super_resolution",
    "compute_structural_correspondence",
]


def apply(ms, name, *, progress=None, **params):
    """Apply the regrid filter ``name`` (snake_case name or display label) to ``ms``'s current mesh.

    Parameters are checked against the declaration (unknown names, types,
    ranges) before anything runs; Percentage params take % of the bounding-box
    diagonal (or :class:`Absolute` mesh units). Returns the filter's dict.

    Examples
    --------
    >>> import pymeshlab, regrid.filters as rf                # doctest: +SKIP
    >>> ms = pymeshlab.MeshSet(); ms.load_new_mesh("scan.ply")  # doctest: +SKIP
    >>> rf.apply(ms, "compute_regularity_labels_per_vertex", n_landmarks=300)  # doctest: +SKIP
    """
    from . import meshset

    return meshset.run_filter(ms, get_filter(name), params, progress=progress)


def filter_list():
    """Names of every regrid filter, in declaration order (like ``pymeshlab.filter_list()``)."""
    return list(REGISTRY)
