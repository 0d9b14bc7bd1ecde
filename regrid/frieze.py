"""Friezes: rows of repeated elements with one generator (issue 23).

A frieze is a one-parameter grid: elements at ``origin + i t`` along one row
and no second generator (the dividers of a file sorter, a row of windows).
The lattice search (sections 3.2-3.3 of the paper) needs two generators; a
row gives it none or a spurious one. :func:`find_friezes` searches the
descriptor image for rows instead, from the candidate row generators the
accumulation image offers (:func:`row_generators`):

0. candidate generators: the accumulation's peaks, a half and a third of
   each; when they give no frieze, displacements between pairs of alike
   elements (:func:`_pair_generators`);
1. candidate elements: local maxima of the pooled magnitude of the element
   signal (as in phase selection), at least a quarter of the strongest;
2. links: two candidates one generator apart (within a quarter of it) whose
   patches (discs of 0.45 ``|t|``) correlate by at least 0.5; chains of
   linked candidates are rows;
3. per row: the consensus element (per-pixel median of the row's patches),
   each node moved to the best match of the consensus nearby (sub-pixel),
   ``origin`` and ``t`` fitted by least squares to ``uv_i = origin + i t``,
   the row extended while its predicted nodes lie on the surface;
4. validation, the null test of :func:`regrid.validate_elements` for one
   row: a node is an element when its patch (at least 80 % on the
   surface) correlates with the consensus more than 0.4, more than 0.6 of
   the median over the linked elements, and more than the 95th percentile
   of the same correlation half a pitch along the row (between elements)
   and half and one pitch across it (off the row);
5. a row needs `min_elements` validated elements in one run (gaps of one
   node at most), within 0.1 pitch of their fitted row (RMS 0.04: elements
   at merely even gaps are not a row); its elements' median score exceeds
   by 0.3 both the median null score and that of the nulls between its
   elements (a descriptor stripe along a bent plain sheet is translation
   invariant along itself: no element); its element does not recur
   beside the row (:func:`_alone`: random bumps that line up have others
   around them); and its elements stand out of the surface
   (:func:`_prominent`);
6. rows: two parallel rows whose generators are equal or one a multiple
   (2, 3) of the other, side by side (at least 0.3 of the shorter pitch
   apart across, within 2.5 of the longer pitch) are a lattice, not
   friezes, and are dropped, as is a row along a lattice vector of a
   lattice grid within two of its cells; rows found from several candidate
   generators that share elements keep the one with more (then the shorter
   generator).

:func:`one_row` tells whether a lattice grid's validated nodes are a single
row (no second row of two neighbouring elements): such a "lattice" has a
spurious second generator and is a frieze.
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ._checks import _fail
from .element_signal import element_evidence, element_signal, normalized_blur
from .image_sampling import nanmedian_first_axis, patch_pixels
from .lattice import lattice_coordinates
from .result import Grid, ValidatedElements
from .validation import MIN_LATTICE_SHARE, masked_correlation

__all__ = ["FRIEZE_MIN_ELEMENTS", "KINDS", "check_kinds", "find_friezes", "one_row", "row_generators",
           "FriezeSearch"]

#: Kinds of grid a detection reports (``Grid.kind``); ``kinds`` of :func:`regrid.detect_regularity`.
KINDS = ("lattice", "frieze")

#: Fewest elements in a row for a frieze (issue 23: fewer is "no grid").
FRIEZE_MIN_ELEMENTS = 4

_PEAK_FLOOR = 0.25  # candidate elements: pooled signal at least this share of the strongest
_LINK_TOL = 0.25  # of |t|: a link's end lies this close to the predicted position
_LINK_NCC = 0.5  # least patch correlation of a link
_PATCH = 0.45  # patch radius, of |t|
_PATCH_SAMPLES = 6  # patch samples along a radius (a sparser grid of pixels on large patches)
_MIN_SCORE = 0.4  # absolute floor of a node's correlation with the consensus
_TYPICAL = 0.6  # ... and at least this share of the median correlation of the linked elements
_NULL_QUANTILE = 0.95
_MIN_SEEN = 0.8  # least observed share of an element's patch
_PROMINENCE = 3.0  # pooled element signal at a frieze's elements over its median on the free surface
_CONTRAST = 0.3  # least (median element score) - (median null score) of a row
_MAX_RMS = 0.1  # of |t|: RMS residual of a chain's nodes about the fitted row
_ROW_RMS, _ROW_MAX = 0.04, 0.1  # of |t|: RMS and largest residual of a frieze's elements about its row
_SAME_T = (0.03, 3.0)  # relative length and degrees: two rows have the same generator
_N_CANDIDATES = 8
_PEAK_Z = 2.0  # least robust z-score of log A at a candidate generator


@dataclass(frozen=True)
class FriezeSearch:
    """Output of :func:`find_friezes`.

    grids : tuple of (Grid, ValidatedElements), one per frieze (``Grid.kind
        == "frieze"``, ``generators`` (1, 2), ``ij`` ``[i, 0]``).
    longest : int, the most validated elements of any row seen, reported
        or not (for the "no grid" reason).
    reason : str, why no frieze was reported ("" when one was).
    """

    grids: tuple
    longest: int
    reason: str


def check_kinds(kinds, caller):
    """The tuple of kinds named in the comma-separated `kinds` (a subset of :data:`KINDS`, not empty)."""
    names = tuple(k.strip() for k in kinds.split(",")) if isinstance(kinds, str) else None
    if not names or any(k not in KINDS for k in names):
        _fail("kinds", caller, "a comma-separated, non-empty subset of " + ", ".join(repr(k) for k in KINDS), kinds)
    return tuple(k for k in KINDS if k in names)


def row_generators(accumulation, *, n_candidates=_N_CANDIDATES, min_length=2.5):
    """Candidate row generators (uv vectors) from the peaks of the accumulation image.

    A row of ``n`` elements puts peaks of ``A`` at ``k t`` for ``|k| < n``.
    The candidates are the half-plane local maxima of ``log A`` (robust
    z-score against its median at least 2: most references of a row in a
    plain surround see no repeat, and the row's peaks reached z 2.3-2.5 on
    ``frieze_row(9)`` at 15K vertices) at least `min_length` pixels from the
    centre and within a third of the image, ranked by the z-score of the
    weaker of ``t`` and ``2 t`` (a row of four or more elements has both).
    They are hypotheses: :func:`find_friezes` tests each on the image.

    Parameters
    ----------
    accumulation : Accumulation
        :func:`regrid.accumulation_image` output.
    n_candidates : int, default=8
        Most candidates returned.
    min_length : float, default=2.5
        Shortest candidate in pixels.

    Returns
    -------
    (k, 2) float ndarray
        Candidate generators in uv units, best first.
    """
    if accumulation is None:
        return np.zeros((0, 2))
    A = np.asarray(accumulation.image, float)
    ok = A > 0 if accumulation.pairs is None else (np.asarray(accumulation.pairs) > 0) & (A > 0)
    if ok.sum() < 9:
        return np.zeros((0, 2))
    L = np.where(ok, np.log(np.where(ok, A, 1.0)), -np.inf)
    med = float(np.median(L[ok]))
    mad = max(1.4826 * float(np.median(np.abs(L[ok] - med))), 1e-9)
    Z = np.where(ok, (L - med) / mad, -np.inf)
    S = A.shape[0]
    c = S // 2
    peak = (Z >= ndimage.maximum_filter(Z, size=5, mode="constant", cval=-np.inf)) & (Z >= _PEAK_Z)
    rr, cc = np.nonzero(peak)
    d = np.c_[rr - c, cc - c].astype(float)
    n = np.hypot(d[:, 0], d[:, 1])
    half = (d[:, 0] > 0) | ((d[:, 0] == 0) & (d[:, 1] > 0))
    keep = half & (n >= min_length) & (n <= S / 3.0)
    d = d[keep]
    Zmax = ndimage.maximum_filter(Z, size=3, mode="constant", cval=-np.inf)
    twice = np.rint(c + 2 * d).astype(int)
    inside = np.all((twice >= 0) & (twice < S), axis=1)
    z1 = Z[rr[keep], cc[keep]]
    z2 = np.full(len(d), -np.inf)
    z2[inside] = Zmax[twice[inside, 0], twice[inside, 1]]
    order = np.argsort(-np.minimum(z1, z2), kind="stable")[:n_candidates]
    return float(accumulation.pixel_size) * d[order][:, ::-1]


def one_row(grid, validated):
    """Whether a lattice grid's validated nodes lack two parallel rows of two neighbouring nodes.

    A 2D lattice shows each generator twice: two rows (along either
    generator) each holding two nodes one step apart. A row of elements plus
    a node or two off it (a distractor that happened to fit a spurious
    second generator) does not.
    """
    ij = np.asarray(grid.ij, np.int64)[np.asarray(validated, bool)]
    for m in (0, 1):
        step = np.zeros(2, np.int64)
        step[m] = 1
        have = {tuple(x) for x in ij.tolist()}
        rows = {int(x[1 - m]) for x in ij.tolist() if tuple(x + step) in have}
        if len(rows) >= 2:
            return False
    return True


def find_friezes(image_2x, candidates, *, exclude=None, lattices=(), min_elements=FRIEZE_MIN_ELEMENTS):
    """Rows of repeated elements (friezes) on the descriptor image; see the module notes.

    Parameters
    ----------
    image_2x : DescriptorImage
        The descriptor image the elements are validated and labelled on.
    candidates : (k, 2) float ndarray
        Candidate row generators in uv units (:func:`row_generators`, the
        generators of a failed lattice hypothesis).
    exclude : (H, W) bool ndarray, default=None
        Pixels of `image_2x` already owned by a grid: no element there.
    lattices : sequence of Grid, default=()
        Lattice grids found on the same surface: a row along one of their
        lattice vectors within two cells of their nodes continues them and
        is not a frieze.
    min_elements : int, default=4
        Fewest validated elements of a frieze (at least 4).

    Returns
    -------
    FriezeSearch
    """
    min_elements = max(int(min_elements), FRIEZE_MIN_ELEMENTS)
    px = float(image_2x.pixel_size)
    domain = np.asarray(image_2x.domain, bool)
    free = domain if exclude is None else domain & ~np.asarray(exclude, bool)
    rows, longest = [], 0
    signals = {}
    candidates = np.asarray(candidates, float).reshape(-1, 2)
    # a peak of the accumulation may be a multiple of a row's generator (the row's ``2 t``)
    candidates = np.concatenate([candidates, candidates / 2.0, candidates / 3.0])
    tried = []
    for attempt in range(2):
        if attempt:  # no frieze from the accumulation's peaks: those of pairs of alike elements
            if rows:
                break
            candidates = _pair_generators(image_2x, free)
        for t in candidates:
            if any(_same_t(t, u) for u in tried):
                continue
            tried.append(t)
            L = float(np.linalg.norm(t))
            if not np.isfinite(L) or L < 3.0 * px:
                continue
            if free.sum() * px * px < 0.5 * min_elements * L * L:
                continue  # too little surface left for a row of `min_elements` elements this far apart
            key = round(4 * np.log2(L))  # one element signal per quarter octave of pitch
            if key not in signals:
                signals[key] = _signal(image_2x, 2.0 ** (key / 4))
            z, observed, v = signals[key]
            for row in _rows(image_2x, z, observed, v, free, t):
                longest = max(longest, int(row["validated"].sum()))
                if row["validated"].sum() >= min_elements:
                    rows.append(row)
    rows = _distinct(rows, same_line=True)
    rows, why = _not_lattice(rows, lattices)
    rows = _distinct(rows)
    out = tuple(_as_grid(image_2x, row, free) for row in rows)
    if out:
        return FriezeSearch(out, longest, "")
    if why:
        reason = why
    elif longest >= min_elements:
        reason = "every row of repeated elements continues a lattice"
    elif longest >= 2:
        reason = f"the longest row of repeated elements has {longest} (a frieze needs {min_elements})"
    else:
        reason = "no row of repeated elements"
    return FriezeSearch((), longest, reason)


def _pair_generators(image, free, n_max=_N_CANDIDATES):
    """Candidate generators from pairs of alike elements: the shortest distinct displacements.

    The accumulation image of a short row in a large plain surround shows
    its repeat too weakly (a row of three: no peak of z >= 2); here
    candidate elements (the maxima of the pooled element signal at a scale
    of a tenth of the image's shorter side) whose patches correlate by at
    least :data:`_LINK_NCC` give their displacements directly.
    """
    px = float(image.pixel_size)
    L = 0.1 * min(np.shape(image.values)) * px
    z, observed, v = _signal(image, L)
    r = max(2, int(round(_PATCH * L / px)))
    inner = free & (ndimage.distance_transform_edt(np.pad(np.asarray(image.domain, bool), 1))[1:-1, 1:-1] > r)
    rc = _candidates(v, inner, max(1, int(0.4 * L / px)))[:64]
    if len(rc) < 2:
        return np.zeros((0, 2))
    P, M = _patches(z, observed, rc, _disc(r, max(1, r // _PATCH_SAMPLES)))
    a, b = np.triu_indices(len(rc), 1)
    alike = _pair_ncc(P[a], M[a], P[b], M[b]) >= _LINK_NCC
    d = image.pixel_to_uv(rc[b[alike]]) - image.pixel_to_uv(rc[a[alike]])
    d = d[np.argsort(np.linalg.norm(d, axis=1))]
    out = []
    for t in d:
        if not any(_same_t(t, u) for u in out):
            out.append(t)
        if len(out) >= n_max:
            break
    return np.array(out).reshape(-1, 2)


def _signal(image, L):
    z = element_signal(image, L)
    observed, _ = element_evidence(image)
    v, _ = normalized_blur(np.abs(z), observed, max(0.15 * L / float(image.pixel_size), 0.75))
    return z, observed, np.where(observed, v, 0.0)


def _disc(r, step=1):
    """Integer offsets (k, 2) of the disc of radius `r` pixels, every `step`-th row and column."""
    o = np.arange(-(r // step) * step, r + 1, step)
    off = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).reshape(-1, 2)
    return off[np.hypot(off[:, 0], off[:, 1]) <= r + 1e-9]


def _patches(z, observed, rc, off):
    """(k, m) patch values and masks at integer pixel centres `rc` (k, 2)."""
    at = patch_pixels(rc, off, z.shape)
    M = at.inside & observed[at.rows, at.cols]
    return np.where(M, z[at.rows, at.cols], 0.0), M


def _rows(image, z, observed, v, free, t):
    """The validated rows along generator `t` (dicts: ij, uv, score, validated, t, origin)."""
    px = float(image.pixel_size)
    L = float(np.linalg.norm(t))
    r = max(2, int(round(_PATCH * L / px)))
    off = _disc(r, max(1, r // _PATCH_SAMPLES))  # about (2 _PATCH_SAMPLES)^2 pi / 4 samples per patch
    # candidates whose patch lies on the surface: the rim of the domain repeats its pixel staircase
    inner = free & (ndimage.distance_transform_edt(np.pad(np.asarray(image.domain, bool), 1))[1:-1, 1:-1] > r)
    rc = _candidates(v, inner, max(1, int(0.4 * L / px)))
    if len(rc) < FRIEZE_MIN_ELEMENTS:
        return []
    background = float(np.median(v[free]))
    uv = image.pixel_to_uv(rc)
    P, M = _patches(z, observed, rc, off)
    tree = cKDTree(uv)
    links = []
    for k in (1, 2):  # one element missing in a row still links its neighbours
        d, j = tree.query(uv + k * t, distance_upper_bound=_LINK_TOL * L)
        a = np.flatnonzero(np.isfinite(d))
        b = j[a]
        if len(a):
            ncc = _pair_ncc(P[a], M[a], P[b], M[b])
            links += [(x, y) for x, y, c in zip(a, b, ncc) if c >= _LINK_NCC]
    if not links:
        return []
    E = np.array(links)
    A = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(len(uv), len(uv)))
    n_comp, comp = connected_components(A, directed=False)
    out = []
    for c in range(n_comp):
        members = np.flatnonzero(comp == c)
        if len(members) < FRIEZE_MIN_ELEMENTS - 1:  # a row of four with one element unlinked has three
            continue
        row = _fit_row(image, z, observed, free, uv[members], t, off)
        if row is not None:
            out.append(_prominent(image, _alone(row, z, observed, rc, uv, off), v, background))
    return out


def _prominent(image, row, v, background):
    """`row`, no longer validated unless its elements stand out of the surface's background.

    The pooled element signal `v` at its elements (median) must be
    :data:`_PROMINENCE` times its median over the free surface,
    `background`: 6-230 on the friezes of the families and of
    ``frieze_row`` at 15K vertices, 1.3 on a 6K-vertex plain bent sheet
    whose triangulation ripples its descriptor along a stripe.
    """
    ok = row["validated"]
    if not ok.any():
        return row
    rc = np.rint(image.uv_to_pixel(row["uv"][ok])).astype(int)
    rc = np.clip(rc, 0, np.array(v.shape) - 1)
    if float(np.median(v[rc[:, 0], rc[:, 1]])) >= _PROMINENCE * background:
        return row
    return {**row, "validated": np.zeros_like(ok)}


def _alone(row, z, observed, rc, uv, off):
    """`row`, no longer validated when its element recurs beside it, off the row.

    A frieze's element is found on its row: of the candidate elements within
    1.2 pitches of its elements that look like them (the node threshold),
    at least :data:`MIN_LATTICE_SHARE` lie on the row (within 0.3 pitch of
    a node). Random bumps have others around any four that line up.
    """
    ok = row["validated"]
    if not ok.any():
        return row
    L = float(np.linalg.norm(row["t"]))
    d_el = cKDTree(row["uv"][ok]).query(uv)[0]
    d_row = cKDTree(row["uv"]).query(uv)[0]
    near = (d_el <= 1.2 * L) & (d_row > 0.3 * L)
    if not near.any():
        return row
    alike = int(np.count_nonzero(_scores(z, observed, rc[near], off, row["template"])[0] >= row["threshold"]))
    if ok.sum() / (ok.sum() + alike) >= MIN_LATTICE_SHARE:
        return row
    return {**row, "validated": np.zeros_like(ok)}


def _candidates(v, free, r):
    """(k, 2) pixels of the local maxima of `v` (square window of side 2 r + 1) over `free`, at least
    :data:`_PEAK_FLOOR` of the strongest."""
    vv = np.where(free, v, 0.0)
    if not np.any(vv > 0):
        return np.zeros((0, 2))
    peak = (vv == ndimage.maximum_filter(vv, size=2 * r + 1, mode="constant")) & (vv >= _PEAK_FLOOR * vv.max())
    return np.argwhere(peak & free).astype(float)


def _pair_ncc(P, M, Q, N):
    """Row-wise normalised correlation of patches P[k] and Q[k] over their common mask."""
    W = (M & N).astype(float)
    n = np.maximum(W.sum(axis=1), 1.0)
    mp, mq = (W * P).sum(axis=1) / n, (W * Q).sum(axis=1) / n
    a, b = W * (P - mp[:, None]), W * (Q - mq[:, None])
    den = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    ok = (den > 1e-12) & (W.sum(axis=1) >= 4)
    return np.where(ok, (a * b).sum(axis=1) / np.where(ok, den, 1.0), 0.0)


def _fit_row(image, z, observed, free, uv, t, off):
    """Consensus, sub-pixel nodes, least-squares row, extension and validation of one chain."""
    px = float(image.pixel_size)
    L = float(np.linalg.norm(t))
    reach = max(1, int(0.1 * L / px))
    i = np.rint((uv - uv[0]) @ t / (L * L)).astype(int)
    _, first = np.unique(i, return_index=True)  # one node per index
    uv, i = uv[first], i[first]
    for _ in range(2):  # the chain's nodes: consensus, snap, fit
        T = _consensus(z, observed, image.uv_to_pixel(uv), off)
        uv = _snap(image, z, observed, uv, T, off, reach)
        sol, *_ = np.linalg.lstsq(np.c_[np.ones(len(i)), i], uv, rcond=None)
        origin, t = sol[0], sol[1]
        L = float(np.linalg.norm(t))
        res = uv - (origin + i[:, None] * t)
        if not L > 0 or np.sqrt(np.mean(np.sum(res * res, axis=1))) > _MAX_RMS * L:
            return None
    # extend the row while its predicted nodes lie on the free surface
    lo, hi = int(i.min()), int(i.max())
    while _on(image, free, origin + (lo - 1) * t):
        lo -= 1
    while _on(image, free, origin + (hi + 1) * t):
        hi += 1
    have = dict(zip(i.tolist(), uv))
    linked = np.isin(np.arange(lo, hi + 1), i)
    i = np.arange(lo, hi + 1)
    uv = np.array([have.get(k, origin + k * t) for k in i.tolist()])
    uv[~linked] = _snap(image, z, observed, uv[~linked], T, off, reach) if (~linked).any() else uv[~linked]
    score, seen = _scores(z, observed, image.uv_to_pixel(uv), off, T)
    across = np.array([-t[1], t[0]])
    nulls = [uv + 0.5 * t] + [uv + s * across for s in (0.5, -0.5, 1.0, -1.0)]
    null, null_seen = _scores(z, observed, image.uv_to_pixel(np.concatenate(nulls)), off, T)
    along = np.zeros(len(null_seen), bool)
    along[:len(uv)] = True  # the first block: half a pitch along the row
    ok = null_seen >= 0.5
    null_median = float(np.median(null[ok])) if ok.any() else 0.0
    # an element is localised along its row: between two elements the patch is not one
    along_median = float(np.median(null[ok & along])) if (ok & along).any() else 0.0
    null = null[ok]
    thr = max(_MIN_SCORE, float(np.quantile(null, _NULL_QUANTILE))) if len(null) >= 8 else max(_MIN_SCORE, 0.5)
    # an element looks like the row's elements as much as a typical one does, not merely more than noise
    thr = max(thr, _TYPICAL * float(np.median(score[linked])))
    relief = np.count_nonzero(np.abs(np.nan_to_num(T)) >= 0.2)
    validated = (score >= thr) & (seen >= _MIN_SEEN) & (relief >= 4)
    validated = _longest_run(i, validated)
    step = int(np.gcd.reduce(np.diff(i[validated]))) if validated.sum() >= 2 else 1
    if step > 1:  # elements at every other (third) node: the row's generator is step * t
        keep = (i - i[validated][0]) % step == 0
        i, uv, score, validated = (i[keep] - i[validated][0]) // step, uv[keep], score[keep], validated[keep]
        t = step * t
    if validated.sum() >= 2:
        sol, *_ = np.linalg.lstsq(np.c_[np.ones(int(validated.sum())), i[validated]], uv[validated], rcond=None)
        origin, t = sol[0], sol[1]
        res = np.linalg.norm(uv[validated] - (origin + i[validated, None] * t), axis=1) / float(np.linalg.norm(t))
        if np.sqrt(np.mean(res ** 2)) > _ROW_RMS or res.max() > _ROW_MAX:
            validated = np.zeros_like(validated)  # elements at roughly even gaps, not a row of one generator
        uv = np.where(validated[:, None], uv, origin + i[:, None] * t)
    i0 = int(i[validated].min()) if validated.any() else 0  # the first element is node [0, 0]
    typical = float(np.median(score[validated])) if validated.any() else 0.0
    contrast = typical - max(null_median, along_median) if validated.any() else 0.0
    if contrast < _CONTRAST:  # the element is everywhere around the row too: a lattice, or texture
        validated = np.zeros_like(validated)
    return {"i": i - i0, "uv": uv, "score": score, "validated": validated, "t": t, "origin": origin + i0 * t,
            "threshold": thr, "contrast": contrast, "template": T}


def _longest_run(i, ok):
    """`ok` restricted to its longest run of indices with gaps of at most one unvalidated node."""
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return ok
    runs, start = [], 0
    for k in range(1, len(idx) + 1):
        if k == len(idx) or i[idx[k]] - i[idx[k - 1]] > 2:
            runs.append(idx[start:k])
            start = k
    best = max(runs, key=len)
    out = np.zeros_like(ok)
    out[best] = True
    return out


def _on(image, mask, uv):
    rc = np.rint(image.uv_to_pixel(np.asarray(uv, float)[None]))[0].astype(int)
    H, W = mask.shape
    return bool(0 <= rc[0] < H and 0 <= rc[1] < W and mask[rc[0], rc[1]])


def _consensus(z, observed, rc, off):
    P, M = _patches(z, observed, rc, off)
    return nanmedian_first_axis(np.where(M, P, np.nan))


def _scores(z, observed, rc, off, T):
    """Correlation of the patch at each position with the consensus `T`, and its observed share."""
    P, M = _patches(z, observed, rc, off)
    ok = np.isfinite(T)
    M = M & ok[None]
    return masked_correlation(P, M, np.nan_to_num(T)), M.sum(axis=1) / max(int(ok.sum()), 1)


def _snap(image, z, observed, uv, T, off, reach):
    """Each node moved to its best correlation with `T` within `reach` pixels (parabolic sub-pixel)."""
    rc0 = np.rint(image.uv_to_pixel(uv))
    o = np.arange(-reach, reach + 1)
    grid = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).reshape(-1, 2)
    C = _scores(z, observed, (rc0[:, None, :] + grid[None]).reshape(-1, 2), off, T)[0]
    C = C.reshape(len(uv), len(o), len(o))
    best = np.array([np.unravel_index(np.argmax(c), c.shape) for c in C])
    sub = np.zeros((len(uv), 2))
    for k, (a, b) in enumerate(best):
        for axis, (x, n) in enumerate(((a, len(o)), (b, len(o)))):
            if 0 < x < n - 1:
                f = C[k, x - 1:x + 2, b] if axis == 0 else C[k, a, x - 1:x + 2]
                den = f[0] - 2 * f[1] + f[2]
                sub[k, axis] = 0.5 * (f[0] - f[2]) / den if den < 0 else 0.0
    rc = rc0 + o[best] + np.clip(sub, -0.5, 0.5)
    return image.pixel_to_uv(rc)


def _same_t(a, b):
    la, lb = np.linalg.norm(a), np.linalg.norm(b)
    cos = abs(float(a @ b)) / max(la * lb, 1e-300)
    return abs(la - lb) <= _SAME_T[0] * max(la, lb) and np.degrees(np.arccos(min(cos, 1.0))) <= _SAME_T[1]


def _parallel(a, b, degrees=_SAME_T[1]):
    cos = abs(float(a @ b)) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-300)
    return np.degrees(np.arccos(min(cos, 1.0))) <= degrees


def _distinct(rows, same_line=False):
    """Rows that share no element: of two sharing one, the one with more elements (then shorter t).

    With `same_line`, only rows along one line (parallel, less than 0.3 of the
    shorter pitch apart across) compete: one row read with a multiple of its
    generator, or a chain of its elements read with a longer one.
    """
    rows = sorted(rows, key=lambda r: (-int(r["validated"].sum()), float(np.linalg.norm(r["t"]))))
    kept = []
    for row in rows:
        mine = row["uv"][row["validated"]]
        L = float(np.linalg.norm(row["t"]))
        clash = False
        for k in kept:
            theirs = k["uv"][k["validated"]]
            Lk = float(np.linalg.norm(k["t"]))
            if not len(theirs) or cKDTree(theirs).query(mine)[0].min() > 0.35 * min(L, Lk):
                continue
            if same_line:
                normal = np.array([-k["t"][1], k["t"][0]]) / Lk
                if not _parallel(row["t"], k["t"]) or abs(float((row["origin"] - k["origin"]) @ normal)) >= 0.3 * min(L, Lk):
                    continue
            clash = True
            break
        if not clash:
            kept.append(row)
    return kept


def _not_lattice(rows, lattices):
    """Drop rows that are a lattice: two of one generator side by side, or a row continuing a lattice grid."""
    drop = set()
    for a in range(len(rows)):
        for b in range(a + 1, len(rows)):
            ta, tb = rows[a]["t"], rows[b]["t"]
            if not any(_same_t(k * ta, tb) or _same_t(ta, k * tb) for k in (1, 2, 3)):
                continue  # rows of one lattice have one generator, or a multiple of it
            L = float(min(np.linalg.norm(ta), np.linalg.norm(tb)))
            normal = np.array([-ta[1], ta[0]]) / float(np.linalg.norm(ta))
            across = abs(float((rows[b]["origin"] - rows[a]["origin"]) @ normal))
            gap = cKDTree(rows[a]["uv"][rows[a]["validated"]]).query(rows[b]["uv"][rows[b]["validated"]])[0].min()
            if 0.3 * L <= across and gap <= 2.5 * float(max(np.linalg.norm(ta), np.linalg.norm(tb))):
                # (closer across: one row, found twice)
                drop |= {a, b}
    why = "rows of one generator side by side form a lattice, not friezes" if drop else ""
    for a, row in enumerate(rows):
        mine = row["uv"][row["validated"]]
        for g in lattices:
            G = np.asarray(g.generators, float)
            reach = 2.0 * float(np.linalg.norm(G, axis=1).max())
            near = len(g.uv) and cKDTree(np.asarray(g.uv, float)).query(mine)[0].min() <= reach
            coef = lattice_coordinates(row["t"], G)
            on = np.all(np.abs(coef - np.rint(coef)) <= 0.05) and np.any(np.rint(coef) != 0)
            if near and on:
                drop.add(a)
    return [r for a, r in enumerate(rows) if a not in drop], why


def _as_grid(image, row, free):
    """(Grid, ValidatedElements) of a validated row; labels on the square cells of side |t| about the nodes."""
    t, origin = np.asarray(row["t"], float), np.asarray(row["origin"], float)
    i = np.asarray(row["i"], np.int64)
    ok = np.asarray(row["validated"], bool)
    node_label = np.zeros(len(i), np.int32)
    node_label[ok] = np.arange(1, int(ok.sum()) + 1, dtype=np.int32)
    H, W = free.shape
    rr, cc = np.mgrid[0:H, 0:W]
    pix = np.c_[rr.ravel(), cc.ravel()]
    uv = image.pixel_to_uv(pix.astype(float))
    L = float(np.linalg.norm(t))
    along, across = t / L, np.array([-t[1], t[0]]) / L
    nodes = row["uv"][ok]
    label = np.zeros(H * W, np.int32)
    if len(nodes):
        _, k = cKDTree(nodes).query(uv)
        d = uv - nodes[k]
        inside = (np.abs(d @ along) <= 0.5 * L) & (np.abs(d @ across) <= 0.5 * L) & free.ravel()
        label[inside] = node_label[ok][k[inside]]
    order = np.argsort(i)
    ij = np.c_[i, np.zeros(len(i), np.int64)][order]
    edges = np.array([(a, a + 1) for a in range(len(i) - 1) if ij[a + 1, 0] - ij[a, 0] == 1], np.int64).reshape(-1, 2)
    score = np.asarray(row["score"], float)[order]
    grid = Grid(generators=t[None, :], origin=origin, ij=ij, uv=np.asarray(row["uv"], float)[order],
                score=np.clip(score, 0.0, 1.0), edges=edges,
                confidence=float(np.clip(np.median(score[ok[order]]) if ok.any() else 0.0, 0.0, 1.0)),
                info={"score_threshold": float(row["threshold"])}, kind="frieze")
    elements = ValidatedElements(label_image=label.reshape(H, W), validated=ok[order], node_label=node_label[order],
                                 score=score, template=np.zeros((1, 1)),
                                 info={"score_threshold": float(row["threshold"]), "n_nodes": int(len(i))})
    return grid, elements
