"""Elements: height fields over a lattice cell (the consensus element, built-in stamps, height images).

See :mod:`regrid.applications.frames` ("Cell coordinates") for the
cell coordinates an :class:`Element` is sampled in.
"""

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import map_coordinates

from .. import _checks
from ..errors import InvalidElementError

__all__ = ["Element", "evaluate_element", "stamp_element", "image_element", "ELEMENT_STAMPS"]

#: Built-in stamps of :func:`stamp_element` (``stamp:NAME`` in detail
#: substitution); the synthetic shapes' element profiles are
#: :data:`regrid.synthetic.STAMPS`.
ELEMENT_STAMPS = ("bump", "dimple", "cross", "ring")


@dataclass(frozen=True)
class Element:
    """A structural element: a height field (mesh units) over one lattice cell.

    Attributes
    ----------
    heights : (R, R) float64 ndarray
        ``heights[r, c]`` at cell coordinates ``((c + 0.5)/R - 0.5, (r + 0.5)/R - 0.5)``.
    generators : (2, 2) float64 ndarray
        Lattice the element was sampled in (uv units); applying it to another
        lattice stretches it to that lattice's cell, heights unchanged.
    n_nodes : int
        Number of elements averaged into it (0 for a stamp or image).
    spread : (R, R) float64 ndarray
        Median absolute deviation across the averaged elements, lower is
        better (zeros for a stamp or image).
    """

    heights: np.ndarray
    generators: np.ndarray
    n_nodes: int = 0
    spread: np.ndarray | None = None

    @property
    def resolution(self):
        """int: samples per cell side."""
        return int(self.heights.shape[0])

    @property
    def amplitude(self):
        """float: the height of largest magnitude, signed."""
        k = int(np.argmax(np.abs(self.heights)))
        return float(self.heights.flat[k])


def check_element(element, caller, name="element"):
    if not isinstance(element, Element):
        _checks.raise_parameter_error(name, caller, "an Element (see stamp_element, image_element, decompose)",
                                      type(element).__name__)
    H = np.asarray(element.heights)
    if H.ndim != 2 or H.shape[0] != H.shape[1] or H.shape[0] < 2:
        raise InvalidElementError(f"{caller}: element heights must be an (R, R) array with R >= 2; got shape {H.shape}.")
    if not np.all(np.isfinite(H)):
        raise InvalidElementError(f"{caller}: element heights contain NaN or infinite values.")
    return element


def evaluate_element(element, offset):
    """Heights of ``element`` at (k, 2) cell coordinates (periodic, bilinear)."""
    H = np.asarray(element.heights, dtype=float)
    R = H.shape[0]
    offset = np.asarray(offset, dtype=float).reshape(-1, 2)
    col = (offset[:, 0] + 0.5) * R - 0.5
    row = (offset[:, 1] + 0.5) * R - 0.5
    return map_coordinates(H, [row, col], order=1, mode="grid-wrap")


def cell_sample_offsets(R):
    c = (np.arange(R) + 0.5) / R - 0.5
    s1, s2 = np.meshgrid(c, c)  # s1 varies along columns, s2 along rows
    return np.stack([s1.ravel(), s2.ravel()], axis=1)


def _cos2_profile(t):
    t = np.clip(t, 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * t))


def stamp_element(kind, generators, *, height, radius=0.3, resolution=64):
    """A built-in element: a bump, dimple, cross or ring centred on the node.

    Parameters
    ----------
    kind : str
        One of :data:`ELEMENT_STAMPS`: ``"bump"`` (raised cos^2 cap), ``"dimple"``
        (the sunken cap), ``"cross"`` (two ridges along ``t1`` and ``t2``),
        ``"ring"`` (an annular ridge).
    generators : (2, 2) float array_like
        The lattice the element is for (uv units).
    height : float
        Peak height in mesh units (> 0; a dimple goes down by it).
    radius : float, default=0.3
        Support radius as a fraction of the shortest generator, in (0, 0.5].
    resolution : int, default=64
        Samples per cell side, in [8, 1024].

    Returns
    -------
    Element

    Raises
    ------
    InvalidParameterError
        For an unknown `kind` or an out-of-range value.
    """
    caller = "stamp_element"
    kind = _checks.check_choice(kind, "kind", caller, ELEMENT_STAMPS)
    height = _checks.check_float(height, "height", caller, min=0.0, min_exclusive=True)
    radius = _checks.check_float(radius, "radius", caller, min=0.0, max=0.5, min_exclusive=True)
    R = _checks.check_int(resolution, "resolution", caller, min=8, max=1024)
    G = _check_generators(generators, caller)
    r = radius * float(np.linalg.norm(G, axis=1).min())
    s = cell_sample_offsets(R)
    p = s @ G
    d = np.linalg.norm(p, axis=1)
    if kind in ("bump", "dimple"):
        h = _cos2_profile(d / r)
        if kind == "dimple":
            h = -h
    elif kind == "ring":
        r0, w = 0.65 * r, 0.35 * r
        h = _cos2_profile(np.abs(d - r0) / w)
    else:  # cross: ridges along the generator directions, width 0.3 r, length r
        h = np.zeros(len(p))
        for k in range(2):
            e = G[k] / np.linalg.norm(G[k])
            along = p @ e
            across = np.linalg.norm(p - along[:, None] * e, axis=1)
            h = np.maximum(h, _cos2_profile(across / (0.3 * r)) * _cos2_profile(np.maximum(np.abs(along) - 0.7 * r, 0) / (0.3 * r)))
    return Element(height * h.reshape(R, R), G, 0, np.zeros((R, R)))


def image_element(heights, size, generators, *, resolution=None):
    """An element from a height image of known physical size (e.g. a CAD model).

    Parameters
    ----------
    heights : (h, w) float array_like
        Heights in mesh units; ``heights[row, col]``, centred on the node, columns
        along ``t1``, rows along the in-plane perpendicular towards ``t2``.
    size : (2,) float tuple
        Physical ``(width, height)`` of the image in mesh units (> 0); zero
        height is used outside it.
    generators : (2, 2) float array_like
        The lattice the element is for (uv units).
    resolution : int, default=None
        Samples per cell side, in [8, 1024]; None takes about two samples per
        image pixel.

    Returns
    -------
    Element

    Raises
    ------
    InvalidParameterError
        For a wrongly shaped image or size.
    InvalidElementError
        For non-finite heights.
    """
    caller = "image_element"
    img = np.asarray(heights, dtype=float)
    if img.ndim != 2 or min(img.shape) < 2:
        _checks.raise_parameter_error("heights", caller, "an (h, w) float array with h, w >= 2",
                                      f"array of shape {img.shape}")
    if not np.all(np.isfinite(img)):
        raise InvalidElementError(f"{caller}: the height image contains NaN or infinite values.")
    try:
        width, tall = (float(x) for x in size)
    except (TypeError, ValueError):
        _checks.raise_parameter_error("size", caller, "a pair of positive floats", size)
    if not (width > 0 and tall > 0 and np.isfinite(width) and np.isfinite(tall)):
        _checks.raise_parameter_error("size", caller, "a pair of positive floats", size)
    G = _check_generators(generators, caller)
    if resolution is None:
        cell = float(np.linalg.norm(G, axis=1).max())
        pixel = min(width / img.shape[1], tall / img.shape[0])
        resolution = int(np.clip(np.ceil(2 * cell / pixel), 8, 1024))
    R = _checks.check_int(resolution, "resolution", caller, min=8, max=1024)
    p = cell_sample_offsets(R) @ G
    e1 = G[0] / np.linalg.norm(G[0])
    e2 = np.array([-e1[1], e1[0]])
    if np.dot(e2, G[1]) < 0:
        e2 = -e2
    x, y = p @ e1, p @ e2
    col = (x / width + 0.5) * img.shape[1] - 0.5
    row = (y / tall + 0.5) * img.shape[0] - 0.5
    h = map_coordinates(img, [row, col], order=1, mode="constant", cval=0.0)
    return Element(h.reshape(R, R), G, 0, np.zeros((R, R)))


def _check_generators(generators, caller):
    try:
        G = np.asarray(generators, dtype=float)
    except (TypeError, ValueError):
        _checks.raise_parameter_error("generators", caller, "a finite (2, 2) array of independent rows", generators)
    if G.shape != (2, 2) or not np.all(np.isfinite(G)) or abs(np.linalg.det(G)) <= 1e-12 * max(np.abs(G).max(), 1e-300) ** 2:
        _checks.raise_parameter_error("generators", caller, "a finite (2, 2) array of independent rows",
                                      np.asarray(generators).tolist())
    return G
