"""Per-vertex detail descriptor: offset from a Laplacian-smoothed surface (paper section 3.2).

The descriptor ``c = <x - x_p, n_p>`` is the signed height of every vertex above
the smoothed ("base") surface ``x_p``, measured along the normal ``n_p`` of the
smoothed mesh. It keeps the high-frequency coating of the surface (stamps,
bumps, grooves) and discards low-frequency bending.
"""

import numba
import numpy as np

from ._checks import raise_parameter_error, check_float, check_int, check_mesh
from ._progress import as_progress
from .mesh import SMOOTHING_FRACTION, base_offset, smoothing_radius, smoothing_steps, umbrella_power, vertex_adjacency

__all__ = ["compute_descriptor", "default_n_smooth", "despike", "detail_band", "SMOOTHING_FRACTION",
           "DETAIL_FRACTION"]

#: Radius of the low-pass :func:`detail_band` removes from the descriptor, in sqrt(area).
DETAIL_FRACTION = 0.02


def default_n_smooth(V, F, *, fraction=SMOOTHING_FRACTION):
    """Number of umbrella steps whose smoothing radius is ``fraction * sqrt(area)``.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles.
    fraction : float, default=SMOOTHING_FRACTION
        Smoothing radius (standard deviation of the equivalent Gaussian kernel)
        relative to the square root of the surface area.

    Returns
    -------
    int
        ``round(2 * (fraction * sqrt(area) / h) ** 2)`` with ``h`` the mean
        edge length, clipped to ``[4, 2000]``; see
        :func:`regrid.mesh.smoothing_steps` for why.
    """
    return smoothing_steps(V, F, fraction=fraction)


@numba.njit(cache=True, nogil=True)
def _neighbour_median(indptr, indices, c):
    out = c.copy()
    for i in range(len(c)):
        a, b = indptr[i], indptr[i + 1]
        if b > a:
            out[i] = np.median(c[indices[a:b]])
    return out


def despike(F, c, *, k=5.0, n_vertices=None):
    """Replace isolated outliers of a per-vertex field by the median of their neighbours.

    Parameters
    ----------
    F : (m, 3) int ndarray
        Triangles.
    c : (n,) float ndarray
        Per-vertex field (the descriptor).
    k : float, default=5.0
        A vertex is a spike when ``|c_i - median_j c_j|`` (j its one-ring)
        exceeds both ``k`` robust standard deviations (1.4826 MAD) of that
        residual over all vertices and the 98th percentile of
        ``|c - median(c)|`` (the amplitude of the genuine detail).
    n_vertices : int, default=None
        ``len(c)`` if None.

    Returns
    -------
    (n,) float64 ndarray
        A copy of `c` with spikes replaced (two passes, so that pairs of
        adjacent spikes are caught too).

    Notes
    -----
    A scanner outlier moves one vertex far off the surface; its descriptor
    is then the spike height, while a stamp spans many vertices and varies
    little across one edge. The one-ring median ignores a single spiked
    neighbour. The second bound (a vertex must stick out of its ring by
    more than the genuine detail is high) keeps stamps untouched where the
    residual MAD is tiny (clean, mostly plain surfaces), even stamps that
    span only an edge or two; the 98th percentile is that height as long as
    under 2 % of the vertices are spikes and over 2 % lie on stamps.
    """
    c = np.array(c, dtype=np.float64)
    n = len(c) if n_vertices is None else int(n_vertices)
    A = vertex_adjacency(F, n)
    indptr, indices = A.indptr.astype(np.int64), A.indices.astype(np.int64)
    amplitude = float(np.percentile(np.abs(c - np.median(c)), 98))
    for _ in range(2):
        med = _neighbour_median(indptr, indices, c)
        r = c - med
        mad = 1.4826 * float(np.median(np.abs(r - np.median(r))))
        spike = np.abs(r) > max(k * mad, amplitude, 1e-300)
        if not spike.any():
            break
        c[spike] = med[spike]
    return c


def compute_descriptor(V, F, *, n_smooth=None, despike_k=5.0, progress=None):
    """Signed offset of every vertex from the Laplacian-smoothed surface.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`. Their orientation defines the
        normal, hence the sign of the descriptor.
    n_smooth : int, default=None
        Number of umbrella-Laplacian smoothing steps (paper eq. 4), i.e. a
        smoothing radius of ``h sqrt(n_smooth / 2)``. None: a radius of 4 % of
        ``sqrt(area)`` (:func:`default_n_smooth` steps on meshes where that
        is at most 16 edges, see Notes).
    despike_k : float, default=5.0
        Outlier threshold of :func:`despike` (robust standard deviations of
        the one-ring median residual); 0 disables despiking.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    (n,) float64 ndarray
        ``c_i = <x_i - x_p,i, n_p,i>`` in mesh units, isolated spikes
        replaced by their one-ring median; 0 for unreferenced vertices.

    Raises
    ------
    InvalidMeshError
        For unusable ``V, F``.
    InvalidParameterError
        If `n_smooth` is not an int >= 1.

    Notes
    -----
    Paper section 3.2 ("Descriptor"). ``x_p`` is ``n_smooth`` umbrella steps
    applied to ``x`` and ``n_p`` are the area-weighted vertex normals of the
    smoothed mesh, computed with the faces as given: with counter-clockwise
    faces seen from outside, bumps on the outward side are positive and dents
    negative. Flipping every face flips the sign. The steps run as one
    Chebyshev series (``~9 sqrt(n_smooth)`` sweeps). A fixed radius spans
    more edges as the resolution grows (``n_smooth ~ n``, a cost ``~ n^2``):
    when it spans more than 16 edges the diffusion runs on a clustered copy
    with 8 edges per radius and every vertex takes its height over the
    blended tangent planes of that base surface
    (:func:`regrid.mesh.base_offset`), at a cost linear in ``n``. Measured
    (``benchmarks/scaling.py``): the descriptor images of the stamped
    synthetic sheets at 250K and 1M vertices correlate with those of the
    steps on the mesh itself at NCC 0.98-0.999; on the hole-only wall and
    perforated plate, whose descriptor is only the bend's leakage and
    border artefacts, at 0.70-0.95, with the same elements detected.

    Why the default: the descriptor is a high-pass filter ``x - G_r * x``.
    A periodic coating of period ``p`` is kept with gain ``1 - exp(-2 pi^2
    r^2 / p^2)`` (> 0.7 for ``r >= p / 4``), while a bend of radius ``R``
    leaks in only ``~ r^2 / (2 R)`` that varies slowly. A lattice must repeat
    a few times to be detected (``p <= L / 4``), and ``r = 0.04 L`` keeps
    every period up to ``L / 6`` at gain >= 0.4 and ``p <= L / 10`` at
    >= 0.85, whereas rolling a sheet to radius ``R`` adds a nearly uniform
    ``r^2 / (2 R)`` (0.53 for ``L = 200, R = 60``; spread 0.016). Measured:
    on 10 mm lattices of 1 mm bumps on 160-250 mm sheets of 6-40K vertices
    and a 6.25 mm lattice of 0.1 mm bumps, stamp vertices separate from
    plain ones with AUC 1.0 (> 0.98 asserted in the tests) for the default
    and for any ``n_smooth`` in 10..160.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial import Delaunay
    >>> xy = np.random.default_rng(0).random((400, 2))
    >>> F = Delaunay(xy).simplices
    >>> V = np.c_[xy, np.zeros(400)]
    >>> np.allclose(compute_descriptor(V, F), 0)
    True
    """
    caller = "compute_descriptor"
    V, F = check_mesh(V, F, caller)
    if n_smooth is not None:
        n_smooth = check_int(n_smooth, "n_smooth", caller, min=1)
    despike_k = check_float(despike_k, "despike_k", caller, min=0.0)
    progress = as_progress(progress)
    progress(0.0, "smoothing")
    if n_smooth is None:
        c, _ = base_offset(V, F, radius=smoothing_radius(V, F))
    else:
        c, _ = base_offset(V, F, n_steps=n_smooth)
    progress(0.8, "base surface done")
    referenced = np.zeros(len(V), bool)
    referenced[F.ravel()] = True
    c[~referenced] = 0.0
    if despike_k > 0:
        progress(0.9, "despiking")
        c = despike(F, c, k=despike_k, n_vertices=len(V))
        c[~referenced] = 0.0
    progress(1.0, "descriptor done")
    return c


def detail_band(V, F, descriptor, *, fraction=DETAIL_FRACTION):
    """The descriptor less its own smooth part: a band-pass that keeps small elements on curved walls.

    On a strongly curved surface (a flared bowl, a fillet at a foot) the
    descriptor's offset from the smoothed surface carries the curvature
    (``~ H r^2``), which varies smoothly over the wall and dominates small,
    faint elements: the accumulation image of such a wall shows no repeat.
    Removing the descriptor's own low-pass at ``fraction * sqrt(area)``
    (umbrella steps as :func:`regrid.mesh.smoothing_steps`) leaves the
    elements. Used as a second try where the descriptor finds no lattice
    (:func:`regrid.detect_regularity`), not in place of it: elements wider
    than the radius would lose their body.

    Parameters
    ----------
    V, F : (n, 3) float and (m, 3) int ndarrays
        The mesh.
    descriptor : (n,) float ndarray
        Per-vertex descriptor (:func:`compute_descriptor`).
    fraction : float, default=0.02
        Radius of the removed low-pass, in ``sqrt(area)``.

    Returns
    -------
    (n,) float64 ndarray
    """
    V, F = check_mesh(V, F, "detail_band")
    fraction = check_float(fraction, "fraction", "detail_band", min=0.0, min_exclusive=True)
    c = np.asarray(descriptor, dtype=np.float64)
    if c.shape != (len(V),):
        raise_parameter_error("descriptor", "detail_band", f"an array of shape ({len(V)},)", c.shape)
    steps = smoothing_steps(V, F, fraction=fraction)
    return c - umbrella_power(c[:, None], F, steps)[:, 0]
