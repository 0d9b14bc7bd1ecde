"""The consensus element: the detail sampled in cell coordinates, robustly averaged over the nodes."""

import numpy as np
from scipy.ndimage import binary_dilation, map_coordinates
from scipy.spatial import cKDTree

from ..errors import InvalidElementError
from .elements import Element, cell_sample_offsets, evaluate_element
from .frames import lattice_to_uv


def consensus_element(detail, node, use, frame, resolution, caller, interpolator=None):
    """Median over validated nodes of their detail resampled on the cell grid.

    Each node's detail is sampled at the R x R cell points by piecewise
    linear interpolation over the flattened vertices (untrusted vertices
    count as missing); nodes covering under 60 % of the best-covered node's
    samples (cut away, filled) are left out so they cannot bias the median.
    """
    R = resolution
    sel = use & np.isfinite(detail) & np.all(np.isfinite(frame.uv), axis=1)
    rows = np.flatnonzero(frame.validated)
    if not np.any(sel & (node >= 0)) or len(rows) == 0:
        raise InvalidElementError(f"{caller}: no vertex lies in a validated cell, so no consensus element exists.")
    if interpolator is None:
        from scipy.interpolate import LinearNDInterpolator  # here, not at every `regrid` start (~0.2 s)

        values = np.where(sel, detail, np.nan)
        ok = np.all(np.isfinite(frame.uv), axis=1)
        interpolator = LinearNDInterpolator(frame.uv[ok], values[ok])
    s = cell_sample_offsets(R)
    alpha = (frame.node_ij[rows][:, None, :] + s[None, :, :]).reshape(-1, 2)
    per_node = interpolator(lattice_to_uv(frame, alpha)).reshape(len(rows), R, R)
    coverage = np.isfinite(per_node).reshape(len(rows), -1).sum(axis=1)
    keep = coverage >= 0.6 * max(coverage.max(), 1)
    per_node = per_node[keep]
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        heights = np.nanmedian(per_node, axis=0)
        spread = np.nanmedian(np.abs(per_node - heights), axis=0)
    heights = _fill_nan_periodic(heights)
    spread = _fill_nan_periodic(spread)
    return Element(heights, np.array(frame.generators, dtype=float), int(keep.sum()), spread)


def pooled_consensus(detail, offset, node, use, reference, frame, resolution, *, k=16):
    """Consensus element from the trusted in-cell samples of all cells pooled in cell coordinates.

    Cells are kept when their RMS residual against ``reference`` (the
    median element) is at most three times the median cell's; the height
    at each of the R x R cell points is the Gaussian-weighted mean of its
    ``k`` nearest pooled samples (periodic), with the mean pooled spacing as
    the width. R defaults to two samples per pooled spacing, in [8, 256].
    """
    sel = use & (node >= 0) & np.isfinite(detail) & np.all(np.isfinite(offset), axis=1)
    s, y, c = offset[sel], detail[sel], node[sel]
    r2 = (y - evaluate_element(reference, s)) ** 2
    n_nodes = len(frame.node_ij)
    count = np.bincount(c, minlength=n_nodes)
    rms = np.sqrt(np.bincount(c, weights=r2, minlength=n_nodes) / np.maximum(count, 1))
    counted = count >= max(10, 0.6 * count.max())
    if not np.any(counted):
        return reference
    good = counted & (rms <= 3.0 * np.median(rms[counted]) + 1e-12 * max(abs(reference.amplitude), 1e-300))
    keep = good[c]
    s, y = s[keep], y[keep]
    G = np.asarray(frame.generators, dtype=float)
    area = abs(np.linalg.det(G))
    spacing = np.sqrt(area / max(len(y), 1)) # pooled spacing, uv units
    cell = float(np.linalg.norm(G, axis=1).max())
    if resolution is None:
        resolution = int(np.clip(np.ceil(2.0 * cell / spacing), 8, 256))
    # periodic copies, then neighbours in uv-shaped cell coordinates (s @ G)
    shifts = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)], dtype=float)
    S = (s[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
    Y = np.tile(y, len(shifts))
    near = np.all(np.abs(S) <= 0.5 + 4.0 * spacing / max(cell, 1e-300) + 0.1, axis=1)
    S, Y = S[near], Y[near]
    q = cell_sample_offsets(resolution)
    d, j = cKDTree(S @ G).query(q @ G, k=int(min(k, len(Y))))
    w = np.exp(-0.5 * (d / spacing) ** 2) + 1e-300
    heights = (np.sum(w * Y[j], axis=1) / np.sum(w, axis=1)).reshape(resolution, resolution)
    spread = evaluate_element(Element(reference.spread, G), q).reshape(resolution, resolution)
    return Element(heights, np.array(G), int(np.count_nonzero(good)), spread)


def _element_gradient(element):
    """(2, R, R) periodic derivatives of the heights along s1 (columns) and s2 (rows)."""
    H = np.asarray(element.heights, dtype=float)
    R = H.shape[0]
    d1 = (np.roll(H, -1, axis=1) - np.roll(H, 1, axis=1)) * (R / 2.0)
    d2 = (np.roll(H, -1, axis=0) - np.roll(H, 1, axis=0)) * (R / 2.0)
    return d1, d2


def node_shifts(detail, offset, node, use, element, n_nodes, max_shift=0.25):
    """Per node, the cell-coordinate shift ``delta`` with ``detail ~ a E(s + delta)``.

    Gauss-Newton step of a least-squares registration of each validated
    node's detail against the consensus element (unknowns: amplitude ``a``
    and ``delta``); nodes with too few samples or an ill-posed fit get 0.
    """
    sel = use & (node >= 0) & np.isfinite(detail)
    s = offset[sel]
    E = evaluate_element(element, s)
    d1, d2 = _element_gradient(element)
    g1 = evaluate_element(Element(d1, element.generators), s)
    g2 = evaluate_element(Element(d2, element.generators), s)
    X = np.stack([E, g1, g2], axis=1)
    y = detail[sel]
    k = node[sel]
    A = np.zeros((n_nodes, 3, 3))
    b = np.zeros((n_nodes, 3))
    for p in range(3):
        b[:, p] = np.bincount(k, weights=X[:, p] * y, minlength=n_nodes)
        for q in range(3):
            A[:, p, q] = np.bincount(k, weights=X[:, p] * X[:, q], minlength=n_nodes)
    shift = np.zeros((n_nodes, 2))
    count = np.bincount(k, minlength=n_nodes)
    ok = (count >= 10) & (np.linalg.det(A) > 1e-12 * np.maximum(np.einsum("kii->k", A), 1e-300) ** 3)
    if np.any(ok):
        coef = np.linalg.solve(A[ok], b[ok][..., None])[..., 0]
        amp = coef[:, 0]
        good = amp > 0.2
        delta = np.where(good[:, None], coef[:, 1:] / np.where(good, amp, 1.0)[:, None], 0.0)
        rows = np.flatnonzero(ok)
        norm = np.linalg.norm(delta, axis=1, keepdims=True)
        shift[rows] = delta * np.minimum(1.0, max_shift / np.maximum(norm, 1e-300))
    return shift


def off_support(element, offset, edge_length_uv, *, rel=0.01):
    """(n,) bool: cell coordinates where the element is zero, one edge length from its support.

    The support is where ``|heights| > rel * max|heights|``, dilated
    (periodically) by one edge length of the mesh in cell samples.
    """
    H = np.abs(np.asarray(element.heights, dtype=float))
    R = H.shape[0]
    peak = H.max()
    if peak <= 0:
        return np.ones(len(offset), dtype=bool)
    support = H > rel * peak
    cell = float(np.linalg.norm(element.generators, axis=1).max())
    k = int(np.ceil(edge_length_uv / (cell / R)))
    if k > 0:
        support = binary_dilation(np.pad(support, k, mode="wrap"), iterations=k)[k:-k, k:-k]
    ok = np.all(np.isfinite(offset), axis=1)
    out = np.zeros(len(offset), dtype=bool)
    col = (offset[ok, 0] + 0.5) * R - 0.5
    row = (offset[ok, 1] + 0.5) * R - 0.5
    out[ok] = map_coordinates(support.astype(float), [row, col], order=0, mode="grid-wrap") < 0.5
    return out


def _fill_nan_periodic(H):
    H = np.array(H, dtype=float)
    bad = ~np.isfinite(H)
    if not np.any(bad):
        return H
    if np.all(bad):
        return np.zeros_like(H)
    # Repeated averaging of the known 4-neighbours (periodic) until all known.
    for _ in range(H.shape[0]):
        bad = ~np.isfinite(H)
        if not np.any(bad):
            break
        vals = np.where(bad, 0.0, H)
        known = (~bad).astype(float)
        s = sum(np.roll(vals, sh, axis=ax) for ax in (0, 1) for sh in (-1, 1))
        c = sum(np.roll(known, sh, axis=ax) for ax in (0, 1) for sh in (-1, 1))
        grow = bad & (c > 0)
        H[grow] = s[grow] / c[grow]
    return H
