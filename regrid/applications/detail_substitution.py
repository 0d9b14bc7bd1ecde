"""Detail substitution and regularisation (paper section 4, "Geometry substitution", fig. 7).

The surface is decomposed into a smooth base and a normal detail over its
detected lattice (:mod:`regrid.applications.decomposition`, the shared base of
the applications); the detail of every validated cell is then replaced by
another element, mapped onto the base by normal displacement. Regularising
replaces every element by the shape's own consensus element, which removes
manufacturing or acquisition irregularities.

Elements come from :func:`~regrid.applications.decomposition.decompose` of
another labelled shape (``.element``),
:func:`~regrid.applications.decomposition.image_element` (a height image of
known physical size) or
:func:`~regrid.applications.decomposition.stamp_element` (``"bump"``,
``"dimple"``, ``"cross"``, ``"ring"``).
"""

from dataclasses import dataclass, field

import numpy as np

from .. import _checks
from .._progress import as_progress, subprogress
from .decomposition import decompose, Decomposition
from .elements import check_element, evaluate_element

__all__ = ["DetailSubstitution", "substitute_detail", "regularize_detail"]


@dataclass(frozen=True)
class DetailSubstitution:
    """Output of :func:`substitute_detail` and :func:`regularize_detail`.

    Attributes
    ----------
    V : (n, 3) float64 ndarray
        New vertex positions; connectivity is the input ``F``.
    changed_per_vertex : (n,) bool ndarray
        Vertices in a validated cell, whose detail was replaced; the others
        keep their input position.
    decomposition : Decomposition
        Base, detail and consensus element of the input.
    element : Element
        The element that was applied.
    """

    V: np.ndarray
    changed_per_vertex: np.ndarray
    decomposition: Decomposition
    element: object
    info: dict = field(default_factory=dict)


def substitute_detail(V, F, structure, element, *, method="bilaplace", band=None, progress=None):
    """Replace the detail of every validated cell by another element.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    structure : LatticeFrame or RegularityResult
        The detected lattice of this mesh.
    element : Element
        The new element (heights in mesh units over a lattice cell).
    method : str, default="bilaplace"
        Base interpolation, ``"laplace"`` or ``"bilaplace"`` (see
        :func:`~regrid.applications.decomposition.decompose`).
    band : float, default=None
        Half-width (uv units) of the fixed strip around the grid lines; None
        is one mean edge length.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    DetailSubstitution

    Raises
    ------
    NoGridError
        When the structure holds no grid.
    InvalidElementError
        When the element is unusable.
    InvalidParameterError
        For a wrong option.

    Notes
    -----
    Paper section 4, "Geometry substitution": the new detail is mapped onto
    the low-frequency base by a normal displacement map. An element sampled
    on another lattice is stretched to this lattice's cell (heights kept).
    """
    caller = "substitute_detail"
    V, F = _checks.check_mesh(V, F, caller)
    element = check_element(element, caller)
    progress = as_progress(progress)
    dec = decompose(V, F, structure, method=method, band=band, progress=subprogress(progress, 0.0, 0.9))
    return _apply(V, dec, element, progress)


def regularize_detail(V, F, structure, *, method="bilaplace", band=None, progress=None):
    """Replace every element by the consensus element (median over validated nodes).

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    structure : LatticeFrame or RegularityResult
        The detected lattice of this mesh.
    method : str, default="bilaplace"
        Base interpolation, ``"laplace"`` or ``"bilaplace"``.
    band : float, default=None
        Half-width (uv units) of the fixed strip around the grid lines; None
        is one mean edge length.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    DetailSubstitution

    Raises
    ------
    NoGridError
        When the structure holds no grid.
    InvalidParameterError
        For a wrong option.

    Notes
    -----
    Paper section 4: detail substitution "can be used to conceal
    irregularities of a regular shape due to manufacturing or acquisition
    imperfections".
    """
    caller = "regularize_detail"
    V, F = _checks.check_mesh(V, F, caller)
    progress = as_progress(progress)
    dec = decompose(V, F, structure, method=method, band=band, progress=subprogress(progress, 0.0, 0.9))
    return _apply(V, dec, dec.element, progress)


def _apply(V, dec, element, progress):
    # In a validated cell the vertex's own normal detail is replaced by the
    # element's: ``V + normals * (E(offset) - detail)``. This is
    # ``base + normals * E`` up to the tangential part of ``V - base``, which
    # is kept, so a vertex where both the old and the new detail are zero
    # (the grid lines, a fixed border) does not move.
    changed = (dec.node_per_vertex >= 0) & np.all(np.isfinite(dec.offset), axis=1)
    E = np.zeros(len(V))
    E[changed] = evaluate_element(element, dec.offset[changed])
    V_new = np.where(changed[:, None], V + dec.normals * (E - dec.detail)[:, None], V)
    progress(1.0, "done")
    return DetailSubstitution(V_new, changed, dec, element)
