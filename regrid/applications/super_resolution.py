"""Super-resolution: apply a higher-resolution element to a coarse scan (paper fig. 7).

"Substituting the detail with its higher resolution version (obtained, for
example, from a close-up scan or a CAD model) produces super-resolution of
the original shape" (paper section 4). The coarse mesh is subdivided to the
element's resolution, its smooth base is computed on the grid lines, and the
high-resolution element is mapped onto the base in every validated cell.

Imports only the shared decomposition module of the applications.
"""

from dataclasses import dataclass, field

import numpy as np

from .. import _checks
from .._progress import as_progress, subprogress
from .base_surface import extend_uv
from .consensus import node_shifts
from .decomposition import decompose, Decomposition, uv_edge_length
from .elements import cell_sample_offsets, check_element, evaluate_element
from .frames import as_lattice_frame, replace_frame
from .subdivision import subdivide_midpoint

__all__ = ["SuperResolution", "super_resolve"]


@dataclass(frozen=True)
class SuperResolution:
    """Output of :func:`super_resolve`.

    Attributes
    ----------
    V : (n', 3) float64 ndarray
        Vertex positions of the refined, re-detailed mesh.
    F : (m', 3) int64 ndarray
        Its triangles (``4**n_subdivisions`` per input triangle).
    uv : (n', 2) float64 ndarray
        Flattened coordinates of the refined mesh.
    n_subdivisions : int
        1-to-4 subdivisions applied.
    decomposition : Decomposition
        Decomposition of the refined (still coarse-shaped) mesh.
    """

    V: np.ndarray
    F: np.ndarray
    uv: np.ndarray
    n_subdivisions: int
    decomposition: Decomposition
    info: dict = field(default_factory=dict)


def super_resolve(V, F, structure, element, *, n_subdivisions=None, method="bilaplace", band=None, register=True,
                  progress=None):
    """Refine a coarse scan and apply a high-resolution element in every validated cell.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Coarse vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    structure : LatticeFrame or RegularityResult
        The detected lattice of the coarse mesh.
    element : Element
        The high-resolution element (e.g. ``decompose(...).element`` of a
        fine scan, :func:`~regrid.applications.decomposition.image_element`
        of a CAD height map, or a built-in stamp).
    n_subdivisions : int, default=None
        1-to-4 midpoint subdivisions, in [0, 4]; None subdivides until the
        edge length is at most the element's sample spacing (at most 3).
    method : str, default="bilaplace"
        Base interpolation, see :func:`~regrid.applications.decomposition.decompose`.
    band : float, default=None
        Half-width (uv units) of the fixed strip around the grid lines; None
        is one mean edge length of the refined mesh.
    register : bool, default=True
        Align the element to the scan before applying it: a global shift in
        the cell (periodic cross-correlation of the element with the scan's
        own consensus element, sub-sample peak), then per cell a local
        registration (Gauss-Newton least squares of the cell's detail against
        the shifted element, at most a quarter cell). False applies the
        element at the cell coordinates as they are.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    SuperResolution

    Raises
    ------
    NoGridError
        When the structure holds no grid.
    InvalidElementError
        When the element is unusable.
    InvalidParameterError
        For a wrong option.
    """
    caller = "super_resolve"
    V, F = _checks.check_mesh(V, F, caller)
    element = check_element(element, caller)
    frame = as_lattice_frame(structure, caller)
    if len(frame.uv) != len(V):
        _checks.raise_parameter_error("structure", caller, f"a detection of this mesh ({len(V)} vertices)",
                                      f"one of {len(frame.uv)} vertices")
    register = _checks.check_bool(register, "register", caller)
    progress = as_progress(progress)
    uv = extend_uv(V, F, frame.uv)
    if n_subdivisions is None:
        h_uv = uv_edge_length(uv, F)
        cell = float(np.linalg.norm(frame.generators, axis=1).max())
        sample = cell / element.resolution
        n_subdivisions = int(np.clip(np.ceil(np.log2(max(h_uv / sample, 1.0))), 0, 3))
    n_subdivisions = _checks.check_int(n_subdivisions, "n_subdivisions", caller, min=0, max=4)
    V1, F1 = V, F
    for k in range(n_subdivisions):
        progress(0.3 * k / max(n_subdivisions, 1), "subdividing")
        V1, F1, (uv,), _ = subdivide_midpoint(V1, F1, (uv,))
    frame1 = replace_frame(frame, caller, uv=uv)
    dec = decompose(V1, F1, frame1, method=method, band=band, progress=subprogress(progress, 0.3, 0.95))
    changed = (dec.node_per_vertex >= 0) & np.all(np.isfinite(dec.offset), axis=1)
    s = dec.offset
    info = {}
    if register:
        progress(0.96, "registering the element")
        # shifts are applied at evaluation (no resampling of the element, which would blur it)
        delta = _global_shift(element, dec.element)
        s = dec.offset + delta
        local = node_shifts(dec.detail, s, dec.node_per_vertex, changed, element, len(dec.frame.node_ij))
        s = s + np.where(changed[:, None], local[np.maximum(dec.node_per_vertex, 0)], 0.0)
        info = {"global_shift": delta, "local_shift_max": float(np.abs(local).max(initial=0.0))}
    E = np.zeros(len(V1))
    E[changed] = evaluate_element(element, s[changed])
    # replace the scan's own (coarse) detail by the element's, keeping the base
    V_out = np.where(changed[:, None], V1 + dec.normals * (E - dec.detail)[:, None], V1)
    progress(1.0, "done")
    return SuperResolution(V=V_out, F=F1, uv=uv, n_subdivisions=n_subdivisions, decomposition=dec, info=info)


def _global_shift(element, reference):
    """Cell-coordinate shift ``delta`` with ``element(s + delta) ~ reference(s)`` (periodic, sub-sample).

    Both are sampled on the element's grid; the peak of their circular
    cross-correlation is refined by a parabola through its neighbours.
    """
    R = element.resolution
    A = np.asarray(element.heights, dtype=float)
    B = evaluate_element(reference, cell_sample_offsets(R)).reshape(R, R)
    return periodic_shift(A, B) / R


# Not skimage.registration.phase_cross_correlation: its sub-sample shift
# comes from an upsampled DFT around the peak (and, by default, from the
# phase correlation, which whitens the spectrum), not from this parabola, so
# it gives other shifts, farther from the truth on smooth periodic elements
# and slower: benchmarks/peaks.py compares the two, error and time.
def periodic_shift(A, B):
    """Shift ``(columns, rows)`` in samples, within half the period, of the peak of the circular
    cross-correlation of two same-shape periodic samplings (``A(s + shift) ~ B(s)``), refined by a parabola
    through its neighbours along each axis."""
    R = A.shape[0]
    A = A - A.mean()
    B = B - B.mean()
    C = np.real(np.fft.ifft2(np.fft.fft2(A) * np.conj(np.fft.fft2(B))))
    r, c = np.unravel_index(int(np.argmax(C)), C.shape)

    def sub(m, p, q):
        den = m - 2 * p + q
        return 0.0 if abs(den) < 1e-300 else float(np.clip(0.5 * (m - q) / den, -0.5, 0.5))
    dr = sub(C[(r - 1) % R, c], C[r, c], C[(r + 1) % R, c])
    dc = sub(C[r, (c - 1) % R], C[r, c], C[r, (c + 1) % R])
    shift = np.array([c + dc, r + dr], dtype=float)  # samples along s1 (columns), s2 (rows)
    return (shift + R / 2) % R - R / 2
