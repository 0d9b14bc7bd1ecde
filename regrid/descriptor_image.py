"""The descriptor image ``c o psi^-1`` on a regular grid over the uv domain (paper section 3.2).

The mesh's own triangles are rasterised in uv (barycentric interpolation of the
per-vertex descriptor), so holes and bites of the surface stay uncovered; a
Delaunay triangulation of the uv points would bridge them.
"""

import numba
import numpy as np
import scipy.fft as sfft
import scipy.sparse as sp
from scipy import ndimage

from ._checks import check_float, check_int, raise_parameter_error
from ._progress import as_progress
from .errors import InvalidParameterError
from .image_sampling import local_maxima
from .result import DescriptorImage

__all__ = ["rasterize_descriptor", "choose_pixel_size", "dominant_period", "estimate_period", "prefilter_steps"]

_MARGIN = 1  # uncovered pixels around the uv bounding box: the exterior is connected
#: Shortest repetition sought, in mean uv edge lengths: an element must span
#: several vertices to be described; shorter "periods" are the triangulation's
#: own sampling pattern (moire with the pixel grid).
_MIN_PERIOD_EDGES = 4.0


@numba.njit(cache=True, nogil=True)
def _raster_kernel(F, uv, origin, pixel_size, H, W, face_img, bary_img):
    eps = 1e-9
    for f in range(F.shape[0]):
        a = F[f, 0]
        b = F[f, 1]
        c = F[f, 2]
        ax = (uv[a, 0] - origin[0]) / pixel_size
        ay = (uv[a, 1] - origin[1]) / pixel_size
        bx = (uv[b, 0] - origin[0]) / pixel_size
        by = (uv[b, 1] - origin[1]) / pixel_size
        cx = (uv[c, 0] - origin[0]) / pixel_size
        cy = (uv[c, 1] - origin[1]) / pixel_size
        if not (np.isfinite(ax) and np.isfinite(ay) and np.isfinite(bx)
                and np.isfinite(by) and np.isfinite(cx) and np.isfinite(cy)):
            continue
        det = (bx - ax) * (cy - ay) - (cx - ax) * (by - ay)
        if det == 0.0:
            continue
        c0 = max(int(np.ceil(min(ax, bx, cx) - eps)), 0)
        c1 = min(int(np.floor(max(ax, bx, cx) + eps)), W - 1)
        r0 = max(int(np.ceil(min(ay, by, cy) - eps)), 0)
        r1 = min(int(np.floor(max(ay, by, cy) + eps)), H - 1)
        inv = 1.0 / det
        for r in range(r0, r1 + 1):
            for col in range(c0, c1 + 1):
                px = col - ax
                py = r - ay
                l1 = (px * (cy - ay) - (cx - ax) * py) * inv
                l2 = ((bx - ax) * py - px * (by - ay)) * inv
                l0 = 1.0 - l1 - l2
                if l0 >= -eps and l1 >= -eps and l2 >= -eps:
                    face_img[r, col] = f
                    bary_img[r, col, 0] = l0
                    bary_img[r, col, 1] = l1
                    bary_img[r, col, 2] = l2


def _prepare(F, uv, descriptor, caller):
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise_parameter_error("uv", caller, "an (n, 2) float array", f"array of shape {uv.shape}")
    F = np.asarray(F)
    if F.ndim != 2 or F.shape[1] != 3 or F.shape[0] == 0 or not np.issubdtype(F.dtype, np.integer):
        raise_parameter_error("F", caller, "a non-empty (m, 3) int array", f"array of shape {F.shape}, dtype {F.dtype}")
    if F.min() < 0 or F.max() >= len(uv):
        raise_parameter_error("F", caller, f"indices in [0, {len(uv) - 1}]", f"range [{F.min()}, {F.max()}]")
    F = np.ascontiguousarray(F, dtype=np.int64)
    descriptor = np.asarray(descriptor, dtype=np.float64)
    if descriptor.shape != (len(uv),):
        raise_parameter_error("descriptor", caller, f"an ({len(uv)},) float array",
                              f"array of shape {descriptor.shape}")
    good, used, edge = _flattened_faces(F, uv)
    if not good.any():
        raise_parameter_error("uv", caller, "finite on at least one face", "NaN on every face")
    used = np.flatnonzero(used)
    if not np.all(np.isfinite(descriptor[used])):
        raise_parameter_error("descriptor", caller, "finite on the flattened vertices", "NaN or inf values")
    lo = uv[used].min(axis=0)
    hi = uv[used].max(axis=0)
    if not np.all(hi - lo > 0):
        raise_parameter_error("uv", caller, "spanning a 2D region", f"extent {hi - lo}")
    return F, uv, descriptor, lo, hi, edge


@numba.njit(cache=True, nogil=True)
def _flattened_faces(F, uv):
    """Faces with finite uv, the vertices they use, and their mean uv edge length (one pass)."""
    good = np.zeros(F.shape[0], np.bool_)
    used = np.zeros(uv.shape[0], np.bool_)
    total = 0.0
    count = 0
    for f in range(F.shape[0]):
        ok = True
        for k in range(3):
            v = F[f, k]
            if not (np.isfinite(uv[v, 0]) and np.isfinite(uv[v, 1])):
                ok = False
        if not ok:
            continue
        good[f] = True
        for k in range(3):
            a = F[f, k]
            b = F[f, (k + 1) % 3]
            used[a] = True
            total += np.sqrt((uv[b, 0] - uv[a, 0]) ** 2 + (uv[b, 1] - uv[a, 1]) ** 2)
        count += 3
    return good, used, total / max(count, 1)


def prefilter_steps(pixel_size, edge_length):
    """Face-averaging steps of the anti-aliasing prefilter for a pixel size and mean uv edge length.

    ``round(3 (r / h)^2)`` with ``r = pixel_size / 2``, capped at 64: one
    step (vertex -> mean over its incident faces of their corner means)
    spreads a vertex value with per-axis variance ``~ h^2 / 3``, so ``s``
    steps act as a Gaussian of std ``h sqrt(s / 3)``. 0 when pixels are
    finer than about 1.2 edges.
    """
    if not (edge_length > 0):
        return 0
    return int(min(64, np.round(3.0 * (0.5 * pixel_size / edge_length) ** 2)))


#: Above this many face-averaging steps (pixels wider than ~3.3 uv edges) the
#: prefilter runs on a grid (:func:`_grid_prefiltered`): the step count grows
#: with ``(pixel / h)**2``, so on the mesh its cost would grow as ``n**2``.
_MESH_PREFILTER_MAX_STEPS = 8


def _prefiltered(F, uv, descriptor, pixel_size, edge):
    """The descriptor averaged over the pixel footprint (face averaging on the flattened faces)."""
    steps = prefilter_steps(pixel_size, edge)
    if steps == 0:
        return descriptor
    if steps > _MESH_PREFILTER_MAX_STEPS:
        return _grid_prefiltered(F, uv, descriptor, 0.5 * pixel_size)
    Fg = F[np.all(np.isfinite(uv[F]), axis=(1, 2))]
    n, m = len(descriptor), len(Fg)
    inc = sp.csr_matrix((np.full(3 * m, 1.0 / 3.0), (np.repeat(np.arange(m), 3), Fg.ravel())), shape=(m, n))
    count = np.bincount(Fg.ravel(), minlength=n).astype(np.float64)
    has = count > 0
    back = sp.diags(np.where(has, 3.0 / np.maximum(count, 1.0), 0.0)) @ inc.T.tocsr()
    x = descriptor.copy()
    for _ in range(steps):
        y = back @ (inc @ x)
        x[has] = y[has]
    return x


def _bilinear(uv, origin, cell, shape):
    """Bilinear stencil of points on a grid: (4, k) flat cell indices and weights."""
    g = (uv - origin) / cell
    i0 = np.floor(g).astype(np.int64)
    f = g - i0
    H, W = shape
    idx, wts = [], []
    for dy in (0, 1):
        for dx in (0, 1):
            idx.append((i0[:, 1] + dy) * W + (i0[:, 0] + dx))
            wts.append((f[:, 0] if dx else 1 - f[:, 0]) * (f[:, 1] if dy else 1 - f[:, 1]))
    return np.array(idx), np.array(wts)


@numba.njit(cache=True, nogil=True)
def _vertex_uv_areas(F, uv):
    """A third of the uv area of every face with finite uv, summed at its corners."""
    a = np.zeros(uv.shape[0])
    for f in range(F.shape[0]):
        i, j, k = F[f, 0], F[f, 1], F[f, 2]
        s = 0.5 * abs((uv[j, 0] - uv[i, 0]) * (uv[k, 1] - uv[i, 1]) - (uv[k, 0] - uv[i, 0]) * (uv[j, 1] - uv[i, 1]))
        if np.isfinite(s):
            a[i] += s / 3.0
            a[j] += s / 3.0
            a[k] += s / 3.0
    return a


def _grid_prefiltered(F, uv, descriptor, radius):
    """The descriptor smoothed by a Gaussian of std `radius` in uv, by normalised convolution on a grid.

    Every vertex is splatted (bilinearly, with its uv area) onto a grid of
    cell ``radius / 2``; the value and weight grids are blurred so that
    splat, blur and the bilinear read-back at the vertex add up to the
    variance ``radius**2``, and each vertex reads back their ratio. The
    face-averaging steps act as the same Gaussian on the mesh (a random walk
    of variance ``h**2 / 3`` a step); here the cost is ``O(n + cells)``
    whatever ``radius / h``. Vertices off the flattened faces keep their value.
    """
    a = _vertex_uv_areas(np.ascontiguousarray(F, dtype=np.int64), uv)
    used = a > 0
    cell = 0.5 * radius
    pad = 4.0 * radius
    origin = uv[used].min(axis=0) - pad
    W, H = (np.ceil((uv[used].max(axis=0) + pad - origin) / cell).astype(np.int64) + 2).tolist()
    idx, wts = _bilinear(uv[used], origin, cell, (H, W))
    weight = (wts * a[used]).ravel()
    mass = np.bincount(idx.ravel(), weights=weight, minlength=H * W).reshape(H, W)
    value = np.bincount(idx.ravel(), weights=weight * np.tile(descriptor[used], 4), minlength=H * W).reshape(H, W)
    # a bilinear splat and a bilinear read-back each add a per-axis variance cell**2 / 6
    sigma = np.sqrt(max(radius**2 - cell**2 / 3.0, 0.0)) / cell
    mass = ndimage.gaussian_filter(mass, sigma, mode="constant", truncate=4.0)
    value = ndimage.gaussian_filter(value, sigma, mode="constant", truncate=4.0)
    m = (wts * mass.ravel()[idx]).sum(axis=0)
    v = (wts * value.ravel()[idx]).sum(axis=0)
    out = np.array(descriptor, dtype=np.float64)
    out[np.flatnonzero(used)] = v / np.maximum(m, 1e-300)
    return out


def _default_pixel_size(lo, hi, max_size):
    return float((hi - lo).max()) / (max_size - 1 - 2 * _MARGIN)


def _rasterize(F, uv, descriptor, lo, hi, pixel_size, closing_px):
    origin = lo - _MARGIN * pixel_size
    W = int(np.floor((hi[0] - origin[0]) / pixel_size + 1e-9)) + 1 + _MARGIN
    H = int(np.floor((hi[1] - origin[1]) / pixel_size + 1e-9)) + 1 + _MARGIN
    face = np.full((H, W), -1, dtype=np.int64)
    bary = np.zeros((H, W, 3), dtype=np.float64)
    _raster_kernel(F, uv, origin, float(pixel_size), H, W, face, bary)
    covered = face >= 0
    values = np.zeros((H, W), dtype=np.float64)
    fc = face[covered]
    values[covered] = np.einsum("ij,ij->i", bary[covered], descriptor[F[fc]])
    domain = _domain(covered, closing_px)
    hole = (domain & ~covered).astype(np.float64)
    return DescriptorImage(values=values, covered=covered, domain=domain, hole=hole, face=face,
                           bary=bary, origin=origin, pixel_size=float(pixel_size))


def _domain(covered, closing_px):
    """Covered pixels plus everything they enclose; never what touches the exterior."""
    mask = covered
    if closing_px > 0:
        yy, xx = np.mgrid[-closing_px:closing_px + 1, -closing_px:closing_px + 1]
        disk = (yy ** 2 + xx ** 2) <= closing_px ** 2 + 0.5
        pad = closing_px + 1
        padded = np.pad(mask, pad)
        closed = ndimage.binary_closing(padded, structure=disk)[pad:-pad, pad:-pad]
        mask = closed | covered
    # Interior holes: components of the complement not connected to the border.
    return ndimage.binary_fill_holes(mask)


def estimate_period(image, *, min_repeats=4.0, min_correlation=0.15, min_period=2.5):
    """Shortest repetition length (pixels) of the descriptor and hole channels of a descriptor image.

    Parameters
    ----------
    image : DescriptorImage
        A first raster.
    min_repeats : float, default=4.0
        Repetitions longer than ``max(H, W) / min_repeats`` are ignored.
    min_correlation : float, default=0.15
        A translate counts when the normalised autocorrelation there is at
        least this high and at least ``min_correlation / 2`` above its
        minimum on the way from the centre (it is separated from the
        central lobe). White noise over ``n`` pixels correlates at
        ``~ n^-1/2`` (< 0.01 for a 128-pixel image), lattices of bumps at
        0.3-0.9 (noisy to clean).
    min_period : float, default=2.5
        Shortest repetition in pixels considered (Nyquist; the caller raises
        it to a few mesh edges).

    Returns
    -------
    period : float
        Length in pixels of the shortest significant repetition over the
        channels (for a lattice, its shortest generator); NaN if none.
    info : dict
        Per channel ``(period_px, correlation)``.

    Notes
    -----
    Each channel is standardised over its mask (descriptor over ``covered``,
    hole indicator over ``domain``), zero elsewhere, and tapered by a smooth
    version of the domain (suppresses the mask edge). Its autocorrelation is
    computed by one zero-padded FFT and normalised by the autocorrelation of
    the taper, so ``r(0) = 1`` and ``r(w)`` is the correlation of the
    channel with its translate by ``w`` over the overlap. Peaks of ``r``
    sit at the lattice vectors; unlike spectral peaks, the harmonics of
    sharp-edged elements (windows, holes) add to the same peaks instead of
    competing with the fundamental, and noise adds only to ``r(0)``. A 1D
    pattern (ridge of ``r``) has no prominence along its ridge. Cost: one
    FFT of twice the image per channel.
    """
    info = {}
    periods = []
    H, W = image.values.shape
    # Taper: 0 at the domain boundary rising to 1 over 6 % of the image size;
    # removes the mask edge and the smoothing artefacts along the surface
    # boundary (they extend over the smoothing radius, 4 % of the size).
    ramp = max(3.0, 0.06 * max(H, W))
    dist = ndimage.distance_transform_edt(image.domain)
    t = np.clip(dist / ramp, 0.0, 1.0)
    taper = t * t * (3 - 2 * t)
    R = int(min(max(H, W) / min_repeats, min(H, W) - 2))
    if R < max(min_period, 2.0) + 1:
        return float("nan"), info
    Hf, Wf = sfft.next_fast_len(H + R + 1, real=True), sfft.next_fast_len(W + R + 1, real=True)
    idx_r = np.arange(-R, R + 1) % Hf
    idx_c = np.arange(-R, R + 1) % Wf

    def autocorr(y):
        Fy = sfft.rfft2(y.astype(np.float32), s=(Hf, Wf), workers=2)
        ac = sfft.irfft2(Fy * np.conj(Fy), s=(Hf, Wf), workers=2)
        return ac[np.ix_(idx_r, idx_c)].astype(np.float64)

    rr, cc = np.mgrid[-R:R + 1, -R:R + 1]
    dd = np.hypot(rr, cc)
    half = ((rr > 0) | ((rr == 0) & (cc > 0))) & (dd >= min_period) & (dd <= R)
    for name, x, m in (("descriptor", image.values, image.covered), ("hole", image.hole, image.domain)):
        if m.sum() < 16:
            continue
        v = x[m]
        s = v.std()
        if not s > 1e-12 * (1.0 + np.abs(v).mean()):
            continue
        w = np.where(m, taper, 0.0)
        y = np.where(m, (x - v.mean()) / s, 0.0) * w
        num = autocorr(y)
        den = autocorr(w)
        r = np.where(den > 0.25 * den[R, R], num / np.maximum(den, 1e-12), 0.0)
        if r[R, R] > 0:
            r = r / r[R, R]
        loc = half & (r >= min_correlation) & local_maxima(r, size=3, mode="nearest")
        cand = np.argwhere(loc)
        best = (float("nan"), 0.0)
        if len(cand):
            u = cand - R
            order = np.argsort(np.hypot(u[:, 0], u[:, 1]), kind="stable")
            ts = np.linspace(0.1, 0.9, 33)
            for k in order:
                pts = R + ts[:, None] * u[k][None, :]
                low = ndimage.map_coordinates(r, pts.T, order=1).min()
                h = float(r[cand[k, 0], cand[k, 1]])
                if h - low >= 0.5 * min_correlation:
                    best = (float(np.hypot(*u[k])), h)
                    break
        info[name] = best
        if np.isfinite(best[0]):
            periods.append(best[0])
    return (float(min(periods)) if periods else float("nan")), info


def choose_pixel_size(F, uv, descriptor, *, max_size=128, min_period_px=12.0, max_pixels=1024,
                      probe_size=512, period=None):
    """Pixel size: ``max_size`` pixels over the largest uv extent, finer if the pattern needs it.

    Parameters
    ----------
    F : (m, 3) int ndarray
        Triangles.
    uv : (n, 2) float ndarray
        Flattened coordinates (NaN rows allowed; their faces are skipped).
    descriptor : (n,) float ndarray
        Per-vertex descriptor.
    max_size : int, default=128
        Largest image dimension when the pattern is coarse enough (paper: 128).
    min_period_px : float, default=12.0
        The dominant period must span at least this many pixels.
    max_pixels : int, default=1024
        Cap on the largest image dimension.
    probe_size : int, default=512
        Largest dimension of the first raster used to measure the period.
    period : float, default=None
        The dominant period of these inputs as :func:`dominant_period` (same
        `probe_size`) measured it, NaN for none: the probe of Notes 2 is then
        not rastered again, unless it is capped at ``p0`` (a raster
        :func:`dominant_period` does not make).

    Returns
    -------
    float
        Pixel size in uv units.

    Raises
    ------
    InvalidParameterError
        For malformed inputs or out-of-range options.

    Notes
    -----
    1. ``p0 = extent / (max_size - 3)`` (the paper's 128-pixel image).
    2. A probe raster at ``max(extent / (probe_size - 3), h_uv / 2)``
       (``h_uv`` the mean uv edge length) measures the dominant period with
       :func:`estimate_period` on the descriptor and the hole channels.
    3. The pixel size is ``min(p0, period / min_period_px)``, but never finer
       than ``h_uv / 2`` (finer pixels only interpolate inside triangles) nor
       than ``extent / (max_pixels - 3)``. Without a significant period, ``p0``.

    A 6.25 mm pitch over 160 mm (25.6 periods) gets 0.52 mm pixels: a
    310-pixel image with 12 pixels per period, instead of 5 at 128.
    """
    caller = "choose_pixel_size"
    max_size = check_int(max_size, "max_size", caller, min=16)
    max_pixels = check_int(max_pixels, "max_pixels", caller, min=max_size)
    probe_size = check_int(probe_size, "probe_size", caller, min=16)
    min_period_px = check_float(min_period_px, "min_period_px", caller, min=2.0)
    F, uv, descriptor, lo, hi, edge = _prepare(F, uv, descriptor, caller)
    extent = float((hi - lo).max())
    p0 = _default_pixel_size(lo, hi, max_size)
    floor = max(0.5 * edge, extent / (max_pixels - 1 - 2 * _MARGIN))
    probe = _probe_pixel_size(extent, edge, probe_size)
    if period is None or probe > p0:
        period = _probe_period(F, uv, descriptor, lo, hi, edge, min(p0, probe))
    if not np.isfinite(period):
        return float(p0)
    want = period / min_period_px
    return float(min(p0, max(want, floor)))


def dominant_period(F, uv, descriptor, *, probe_size=512):
    """Length (uv units) of the shortest significant repetition of the descriptor; NaN if none.

    The probe of :func:`choose_pixel_size` (Notes 2): a raster of at most
    `probe_size` pixels, :func:`estimate_period` on it. A cheap test of
    whether a descriptor repeats at all before a grid is searched on it.
    """
    caller = "dominant_period"
    probe_size = check_int(probe_size, "probe_size", caller, min=16)
    F, uv, descriptor, lo, hi, edge = _prepare(F, uv, descriptor, caller)
    extent = float((hi - lo).max())
    return _probe_period(F, uv, descriptor, lo, hi, edge, _probe_pixel_size(extent, edge, probe_size))


def _probe_pixel_size(extent, edge, probe_size):
    """Pixel size of the probe raster: `probe_size` pixels over the largest uv extent, never under ``h_uv / 2``."""
    return max(extent / (probe_size - 1 - 2 * _MARGIN), 0.5 * edge)


def _probe_period(F, uv, descriptor, lo, hi, edge, probe):
    """The dominant period (uv units) on a raster of pixel size `probe`; NaN if none."""
    # one face-averaging step (a Gaussian of std ~0.6 edges): divides vertex
    # noise by ~2 and keeps patterns of >= 4 edges
    smooth = _prefiltered(F, uv, descriptor, max(2.0 * probe, edge), edge)
    img = _rasterize(F, uv, smooth, lo, hi, probe, 1)
    period_px, _ = estimate_period(img, min_period=max(2.5, _MIN_PERIOD_EDGES * edge / probe))
    return float(period_px * probe) if np.isfinite(period_px) else float("nan")


def rasterize_descriptor(F, uv, descriptor, *, pixel_size=None, max_size=128, scale=1.0,
                         min_period_px=12.0, max_pixels=1024, closing_px=1, prefilter=True,
                         progress=None):
    """Sample the descriptor on a regular Cartesian grid over the uv domain.

    Parameters
    ----------
    F : (m, 3) int ndarray
        Triangles; faces with a NaN uv corner are skipped.
    uv : (n, 2) float ndarray
        Flattened coordinates in mesh units.
    descriptor : (n,) float ndarray
        Per-vertex descriptor (:func:`regrid.compute_descriptor`).
    pixel_size : float, default=None
        uv units per pixel; None uses :func:`choose_pixel_size` (with
        `max_size`, `min_period_px`, `max_pixels`) divided by `scale`.
    max_size : int, default=128
        Largest image dimension for a coarse pattern (paper: 128; 256 for
        refinement, or keep 128 and pass ``scale=2``).
    scale : float, default=1.0
        Divides the automatic pixel size (``2`` for the refinement image);
        ignored when `pixel_size` is given.
    min_period_px : float, default=12.0
        Pixels per dominant period at least (see :func:`choose_pixel_size`).
    max_pixels : int, default=1024
        Cap on the automatic largest image dimension (before `scale`).
    closing_px : int, default=1
        Radius (pixels) of the morphological closing of the covered pixels
        before interior holes are filled; seals one-pixel cracks between
        triangles and narrow notches. 0 disables it.
    prefilter : bool, default=True
        Average the descriptor over the pixel footprint before sampling
        (anti-aliasing, see Notes); False samples it as given.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    DescriptorImage
        ``values`` interpolated barycentrically (0 where not covered),
        ``covered``, ``domain``, ``hole``, ``face``, ``bary``, ``origin``,
        ``pixel_size``. Pixel ``(row, col)`` is centred at
        ``origin + pixel_size * (col, row)``; ``origin`` is one pixel below
        and left of the uv bounding box, so the border pixels are uncovered.

    Raises
    ------
    InvalidParameterError
        For malformed inputs or out-of-range options.

    Notes
    -----
    Paper section 3.2: the descriptor image ``c o psi^-1``, largest dimension
    128 by default. ``domain`` is the covered set closed by `closing_px` and
    with every enclosed component of its complement filled: interior holes
    (e.g. perforations, missing scan data) belong to it, whereas a bite out
    of the outer boundary is connected to the exterior and stays outside.
    Folded uv triangles are rasterised in face order (the last one wins).

    Anti-aliasing: a pixel centre samples the barycentric interpolant, which
    for pixels larger than the edges keeps every vertex's own noise (scanner
    noise, per-vertex descriptor jitter) at full strength and aliases it.
    With ``prefilter`` the descriptor is first smoothed on the flattened
    mesh by ``round(3 (r / h)^2)`` face-averaging steps (see
    :func:`prefilter_steps`), ``r = pixel_size / 2``
    and ``h`` the mean uv edge length (a Gaussian of std ``r``, which damps
    content above the image's Nyquist frequency ``1 / (2 pixel_size)`` to
    0.29): nothing for pixels finer than ~1.2 edges, 3-4 steps for the
    128-pixel image of a 50K-vertex sheet, whose vertex noise it divides by
    ~2.5 while a stamp spanning a few pixels keeps ~90 % of its height.
    Beyond 8 steps (the count grows as ``(pixel / h)**2``, the cost as
    ``n**2``) the same Gaussian runs as a normalised convolution on a grid
    of cell ``r / 2`` (``_grid_prefiltered``), linear in ``n``; on the
    250K-vertex "square" sheet its 128-pixel image has NCC 0.9999 with the
    face-averaged one.
    """
    caller = "rasterize_descriptor"
    max_size = check_int(max_size, "max_size", caller, min=16)
    closing_px = check_int(closing_px, "closing_px", caller, min=0)
    scale = check_float(scale, "scale", caller, min=0.0, min_exclusive=True)
    progress = as_progress(progress)
    F_, uv_, d_, lo, hi, edge = _prepare(F, uv, descriptor, caller)
    if pixel_size is None:
        pixel_size = choose_pixel_size(F_, uv_, d_, max_size=max_size, min_period_px=min_period_px,
                                       max_pixels=max_pixels) / scale
    pixel_size = check_float(pixel_size, "pixel_size", caller, min=0.0, min_exclusive=True)
    extent = float((hi - lo).max())
    if extent / pixel_size > 8192:
        raise InvalidParameterError(
            f"The 'pixel_size' parameter of {caller} must be a float >= {extent / 8192!r} "
            f"(at most 8192 pixels over the uv extent). Got {pixel_size!r} instead."
        )
    if prefilter:
        progress(0.1, "prefilter")
        d_ = _prefiltered(F_, uv_, d_, pixel_size, edge)
    progress(0.2, "rasterising")
    image = _rasterize(F_, uv_, d_, lo, hi, pixel_size, closing_px)
    progress(1.0, "descriptor image done")
    return image
