"""Input checks shared by the grid stages: a usable descriptor image, generator vectors and grid."""

import numpy as np

from ._checks import raise_parameter_error
from .result import DescriptorImage, Grid

__all__ = ["check_descriptor_image", "check_vectors", "check_grid"]


def check_descriptor_image(image, name, caller):
    """`image` if it is a usable :class:`~regrid.result.DescriptorImage`; raises InvalidParameterError otherwise."""
    if not isinstance(image, DescriptorImage):
        raise_parameter_error(name, caller, "a DescriptorImage", type(image).__name__)
    values = np.asarray(image.values)
    if values.ndim != 2 or values.shape[0] < 2 or values.shape[1] < 2:
        raise_parameter_error(name, caller, "a DescriptorImage with a 2-D image of at least 2 x 2 pixels", values.shape)
    for attr in ("covered", "domain", "hole"):
        if np.shape(getattr(image, attr)) != values.shape:
            raise_parameter_error(name, caller, f"a DescriptorImage whose '{attr}' has the shape of 'values'",
                                  np.shape(getattr(image, attr)))
    if not (np.isfinite(image.pixel_size) and image.pixel_size > 0):
        raise_parameter_error(name, caller, "a DescriptorImage with a positive pixel_size", image.pixel_size)
    if not np.any(image.domain):
        raise_parameter_error(name, caller, "a DescriptorImage with a non-empty domain", "an empty domain")
    return image


def check_vectors(vectors, name, caller):
    """(2, 2) float64 array of two finite, linearly independent generators; raises InvalidParameterError otherwise."""
    G = np.asarray(vectors, dtype=float)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)):
        raise_parameter_error(name, caller, "finite (2, 2) generator vectors", G.tolist() if G.size <= 4 else G.shape)
    det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    if abs(det) <= 1e-12 * max(np.sum(G * G), 1e-300):
        raise_parameter_error(name, caller, "two linearly independent generator vectors", G.tolist())
    return G


def check_grid(grid, name, caller):
    """``(G, ij, uv)`` of a usable :class:`~regrid.result.Grid`; raises InvalidParameterError otherwise."""
    if not isinstance(grid, Grid):
        raise_parameter_error(name, caller, "a Grid", type(grid).__name__)
    G = check_vectors(grid.generators, name, caller)
    ij = np.asarray(grid.ij)
    uv = np.asarray(grid.uv, dtype=float)
    if ij.ndim != 2 or ij.shape[1] != 2 or uv.shape != ij.shape:
        raise_parameter_error(name, caller, "a Grid with (k, 2) 'ij' and 'uv' of equal shape", (ij.shape, uv.shape))
    if not np.all(np.isfinite(uv)):
        raise_parameter_error(name, caller, "a Grid with finite node positions", "non-finite uv")
    return G, ij.astype(np.int64), uv
