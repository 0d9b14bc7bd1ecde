"""Rows of a frieze: candidate elements, links one generator apart, chains fitted and validated as rows.

Steps 0-5 of :func:`regrid.frieze.find_friezes` for one candidate generator
(see :mod:`regrid.frieze`): the candidate generators from pairs of alike
elements (:func:`pair_generators`), the element signal and its pooled magnitude (:func:`pooled_signal`), and
the validated rows along a generator (:func:`validated_rows`), each node snapped to
the consensus element, the row fitted and tested against its nulls.
"""

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .element_signal import element_evidence, element_signal, normalized_blur
from .image_sampling import local_maxima, nanmedian_first_axis
from .validation import MIN_LATTICE_SHARE, masked_correlation, null_threshold

__all__ = ["FRIEZE_MIN_ELEMENTS", "N_CANDIDATES", "SAME_T", "domain_depth", "pair_generators", "pooled_signal",
           "same_generator", "validated_rows"]


#: Fewest elements in a row for a frieze (fewer is "no grid").
FRIEZE_MIN_ELEMENTS = 4


_PEAK_FLOOR = 0.25  # candidate elements: pooled signal at least this share of the strongest


_LINK_TOL = 0.25  # of |t|: a link's end lies this close to the predicted position


_LINK_NCC = 0.5  # least patch correlation of a link


_PATCH = 0.45  # patch radius, of |t|


_PATCH_SAMPLES = 6  # patch samples along a radius (a sparser grid of pixels on large patches)


# The null test (with validation.null_threshold), shared with the rings of regrid.rotational:
MIN_SCORE = 0.4  # absolute floor of a node's correlation with the consensus
TYPICAL = 0.6  # ... and at least this share of the median correlation of the typical elements
MIN_SEEN = 0.8  # least observed share of an element's patch
CONTRAST = 0.3  # least (median element score) - (median null score) of a row (a ring)


_PROMINENCE = 3.0  # pooled element signal at a frieze's elements over its median on the free surface


#: Chains are built from the candidate elements whose pooled signal is at least this share of
#: ``_PROMINENCE`` times the free surface's median (every candidate still counts against a row in
#: :func:`_alone`). Measured at 50K: the validated elements of ``frieze_family`` seed 3 and
#: ``friezes_family`` seed 2 stand at 45-95 times the median; on ``missing`` all 4600 candidates
#: left beside its lattice are under 1.5 times it.
_CHAIN_FLOOR = 0.5


#: A validated element's pooled signal is at least this share of the row's median. Calibrated on:
#: ``frieze_family`` and ``friezes_family`` seeds 0-4 at 30K (elements 0.50-1.9, the 132 of them);
#: row ends extended onto the plain ~0.01 (``frieze_family`` seeds 20-59 at 20K: 6 such rows, each exact
#: without its plain end; held out: ``docs/benchmarks.md``, section ``friezes_heldout``).
_NODE_RELIEF = 0.25
#: The element signal midway between a row's elements over that at them, from which the row runs
#: along a ridge (:func:`_not_along_a_ridge`).
_ALONG_RIDGE = 0.5


_MAX_RMS = 0.1  # of |t|: RMS residual of a chain's nodes about the fitted row


# of |t|: RMS and largest residual of a frieze's elements about its row. The RMS
# bar of a row of n elements is _ROW_RMS (n - 2) / 4 up to n = 6 (see _row_rms).
_ROW_RMS = 0.04


_ROW_MAX = 0.1


SAME_T = (0.03, 3.0)  # relative length and degrees: two rows have the same generator


N_CANDIDATES = 8


def domain_depth(image):
    """Each pixel's distance (pixels) to the nearest pixel off the image's domain (or past its border)."""
    return ndimage.distance_transform_edt(np.pad(np.asarray(image.domain, bool), 1))[1:-1, 1:-1]


def pair_generators(image, free, n_max=N_CANDIDATES, depth=None):
    """Candidate generators from pairs of alike elements: the shortest distinct displacements.

    The accumulation image of a short row in a large plain surround shows
    its repeat too weakly (a row of three: no peak of z >= 2); here
    candidate elements (the maxima of the pooled element signal at a scale
    of a tenth of the image's shorter side) whose patches correlate by at
    least :data:`_LINK_NCC` give their displacements directly. `depth`:
    :func:`domain_depth` of `image`, when known.
    """
    px = float(image.pixel_size)
    L = 0.1 * min(np.shape(image.values)) * px
    z, observed, v = pooled_signal(image, L)
    r = max(2, int(round(_PATCH * L / px)))
    inner = free & ((domain_depth(image) if depth is None else depth) > r)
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
        if not any(same_generator(t, u) for u in out):
            out.append(t)
        if len(out) >= n_max:
            break
    return np.array(out).reshape(-1, 2)


def pooled_signal(image, L):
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
    """(k, m) patch values and masks at pixel centres `rc` (k, 2, rounded), offsets `off` (m, 2).

    :func:`regrid.image_sampling.patch_pixels` with one flat index per pixel
    instead of clamped rows and columns: the rows' snapping and scoring
    gather millions of pixels on a brick bond.
    """
    H, W = z.shape
    c = np.rint(rc).astype(np.int64)
    rows = c[:, 0, None] + off[None, :, 0]
    cols = c[:, 1, None] + off[None, :, 1]
    inside = (rows >= 0) & (rows < H) & (cols >= 0) & (cols < W)
    flat = np.where(inside, rows * W + cols, 0)
    M = inside & observed.ravel()[flat]
    return np.where(M, z.ravel()[flat], 0.0), M


def validated_rows(image, z, observed, v, free, t, depth=None):
    """The validated rows along generator `t` (dicts: ij, uv, score, validated, t, origin).

    `depth`: :func:`domain_depth` of `image`, when known. Candidate elements
    link to those one or two generators on (within :data:`_LINK_TOL`) whose
    patches correlate by :data:`_LINK_NCC`; only chains that can hold three
    elements are correlated at all.
    """
    px = float(image.pixel_size)
    L = float(np.linalg.norm(t))
    r = max(2, int(round(_PATCH * L / px)))
    off = _disc(r, max(1, r // _PATCH_SAMPLES))  # about (2 _PATCH_SAMPLES)^2 pi / 4 samples per patch
    # candidates whose patch lies on the surface: the rim of the domain repeats its pixel staircase
    inner = free & ((domain_depth(image) if depth is None else depth) > r)
    rc = _candidates(v, inner, max(1, int(0.4 * L / px)))
    if len(rc) < FRIEZE_MIN_ELEMENTS:
        return []
    background = float(np.median(v[free]))
    uv = image.pixel_to_uv(rc)
    strong = np.flatnonzero(v[rc[:, 0].astype(int), rc[:, 1].astype(int)] >= _CHAIN_FLOOR * _PROMINENCE * background)
    if len(strong) < FRIEZE_MIN_ELEMENTS - 1:
        return []
    tree = cKDTree(uv[strong])
    pairs = []
    for k in (1, 2):  # one element missing in a row still links its neighbours
        d, j = tree.query(uv[strong] + k * t, distance_upper_bound=_LINK_TOL * L)
        a = np.flatnonzero(np.isfinite(d))
        pairs.append(np.c_[strong[a], strong[j[a]]])
    pairs = np.concatenate(pairs)
    # a link's correlation only removes it: chains too short without it are dropped before correlating
    pairs = pairs[_in_chains(pairs, len(uv))]
    if not len(pairs):
        return []
    need, at = np.unique(pairs, return_inverse=True)  # patches of the linked candidates only
    at = at.reshape(pairs.shape)
    P, M = _patches(z, observed, rc[need], off)
    ncc = _pair_ncc(P[at[:, 0]], M[at[:, 0]], P[at[:, 1]], M[at[:, 1]])
    E = pairs[ncc >= _LINK_NCC]
    if not len(E):
        return []
    n_comp, comp = _components(E, len(uv))
    size = np.bincount(comp, minlength=n_comp)
    # a row of four with one element unlinked has three
    chains = [np.flatnonzero(comp == c) for c in range(n_comp) if size[c] >= FRIEZE_MIN_ELEMENTS - 1]
    chained = np.flatnonzero(size[comp] >= FRIEZE_MIN_ELEMENTS - 1)
    fitted = []
    for members in chains:
        # alike candidates on chains of their own (parallel rows of one generator: a staggered keyboard's)
        # are those rows' elements, not a chance chain's crowd; whether the rows form a lattice is
        # regrid.frieze's test of them together
        siblings = np.setdiff1d(chained, members)
        if _crowded(members, np.setdiff1d(strong, siblings), uv, t, z, observed, rc, off):
            continue
        row = _fit_row(image, z, observed, free, uv[members], t, off, siblings=uv[siblings])
        if row is not None:
            fitted.append(row)
    out = []
    for k, row in enumerate(fitted):
        beside = [r["uv"][r["validated"]] for m, r in enumerate(fitted) if m != k and r["validated"].any()]
        row = _prominent(image, _alone(row, z, observed, rc, uv, off, beside), v, background)
        out.append(_on_relief(image, _not_along_a_ridge(image, row, z), v))
    return out


def _crowded(members, strong, uv, t, z, observed, rc, off):
    """Whether more strong candidates beside a chain (off its line, within 1.2 pitches) look like its
    elements than the chain holds: a brick bond's or random bumps' chance chain, which
    :func:`_alone` would reject after the fit (it asks :data:`MIN_LATTICE_SHARE` of them on the row).

    Alike is a patch correlation of :data:`_LINK_NCC` with the nearest element of the chain.
    """
    L = float(np.linalg.norm(t))
    others = np.setdiff1d(strong, members)
    if len(others) <= len(members):
        return False
    d, k = cKDTree(uv[members]).query(uv[others], distance_upper_bound=1.2 * L)
    direction = t / L
    rel = uv[others] - uv[members].mean(axis=0)
    beside = np.isfinite(d) & (np.abs(rel[:, 0] * direction[1] - rel[:, 1] * direction[0]) > 0.3 * L)
    if np.count_nonzero(beside) <= len(members):
        return False
    P, M = _patches(z, observed, rc[others[beside]], off)
    Q, N = _patches(z, observed, rc[members[k[beside]]], off)
    return int(np.count_nonzero(_pair_ncc(P, M, Q, N) >= _LINK_NCC)) > len(members)


def _components(E, n):
    """Connected components of the `n` nodes linked by the rows of `E` (k, 2): count and labels."""
    A = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    return connected_components(A, directed=False)


def _in_chains(E, n):
    """Which links `E` (k, 2) lie in a component of at least ``FRIEZE_MIN_ELEMENTS - 1`` nodes."""
    if not len(E):
        return np.zeros(0, bool)
    _, comp = _components(E, n)
    size = np.bincount(comp)
    return size[comp[E[:, 0]]] >= FRIEZE_MIN_ELEMENTS - 1


def _on_relief(image, row, v):
    """`row` without the elements on plain surface, then its longest run of validated elements.

    A node is on plain surface when the pooled element signal `v` there is
    under :data:`_NODE_RELIEF` of its median over the row's elements: a row
    extended past its last element, onto the plain, correlates with its
    consensus at 0.55 there (the consensus of smooth relief is smooth too).
    """
    ok = np.asarray(row["validated"], bool)
    if not ok.any():
        return row
    rc = _nearest_pixels(image, row["uv"], v.shape)
    at = v[rc[:, 0], rc[:, 1]]
    keep = ok & (at >= _NODE_RELIEF * float(np.median(at[ok])))
    if np.array_equal(keep, ok):
        return row
    i = np.asarray(row["i"])
    keep = _longest_run(i, keep)
    i0 = int(i[keep].min()) if keep.any() else 0  # the first element stays node [0, 0]
    return {**row, "validated": keep, "i": i - i0, "origin": np.asarray(row["origin"]) + i0 * np.asarray(row["t"])}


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
    rc = _nearest_pixels(image, row["uv"][ok], v.shape)
    if float(np.median(v[rc[:, 0], rc[:, 1]])) >= _PROMINENCE * background:
        return row
    return {**row, "validated": np.zeros_like(ok)}


def _not_along_a_ridge(image, row, z):
    """`row`, no longer validated where its element signal `z` midway between its elements is as high as at them.

    Elements of a row stand apart: midway between two the signal falls to
    the surface's or below it (the medians' ratio, midway over at the
    elements, -0.35 to -0.03 on ``frieze_family`` seeds 0-2 and
    ``friezes_family`` seeds 0, 2, 3 at 20K). Along a ridge (a panel's rim
    whose sampling ripples it) it stays: 1.11 on the bottom panel of
    ``slab_family`` seed 13 (20K), a row of 8 "elements" on a rim. A row whose
    ratio is at least :data:`_ALONG_RIDGE` runs along one. Held out: the 112
    rows of section ``friezes_heldout`` (seeds 1000-1019, 30K) unchanged.
    """
    ok = np.asarray(row["validated"], bool)
    if not ok.any():
        return row
    at = _nearest_pixels(image, row["uv"][ok], z.shape)
    mid = _nearest_pixels(image, row["uv"][ok] + 0.5 * np.asarray(row["t"], float), z.shape)
    on = float(np.median(z[at[:, 0], at[:, 1]]))
    if on == 0 or float(np.median(z[mid[:, 0], mid[:, 1]])) / on < _ALONG_RIDGE:
        return row
    return {**row, "validated": np.zeros_like(ok)}


def _nearest_pixels(image, uv, shape):
    """(k, 2) int: the pixel of `image` nearest each uv point, clipped to an array of `shape`."""
    return np.clip(np.rint(image.uv_to_pixel(uv)).astype(int), 0, np.array(shape) - 1)


def _row_rms(n):
    """The largest RMS residual (of the pitch) of a row of `n` elements about its fitted row.

    Past the origin and the pitch a row of `n` has ``n - 2`` residuals, so
    few elements fall on a row by chance more easily: four need half the
    fit of six or more. Measured (30K vertices, 300 landmarks): the rows
    of ``frieze_family`` and ``friezes_family`` seeds 0-4, 0.0002-0.0116
    for four or five elements and up to 0.0183 for eleven; two chance rows
    of four brick joints (``bond_family`` seeds 2 and 3), 0.026 and 0.030.
    Held out (``bond_family`` seeds 10-29): two still give a chance row,
    of 4 and of 5 elements.
    """
    return _ROW_RMS * min(1.0, (n - 2) / 4.0)


def _alone(row, z, observed, rc, uv, off, beside=()):
    """`row`, no longer validated when its element recurs beside it, off the row.

    A frieze's element is found on its row: of the candidate elements within
    1.2 pitches of its elements that look like them (the node threshold),
    at least :data:`MIN_LATTICE_SHARE` lie on the row (within 0.3 pitch of
    a node). Random bumps have others around any four that line up. The
    elements of the rows `beside` it (validated elements of other rows of
    the same generator, (k, 2) uv arrays) do not count: they are rows of
    their own.
    """
    ok = row["validated"]
    if not ok.any():
        return row
    L = float(np.linalg.norm(row["t"]))
    d_el = cKDTree(row["uv"][ok]).query(uv)[0]
    d_row = cKDTree(np.concatenate([row["uv"], *beside])).query(uv)[0]
    near = (d_el <= 1.2 * L) & (d_row > 0.3 * L)
    if not near.any():
        return row
    alike = int(np.count_nonzero(_scores(z, observed, rc[near], off, row["template"])[0] >= row["threshold"]))
    if ok.sum() / (ok.sum() + alike) >= MIN_LATTICE_SHARE:
        return row
    return {**row, "validated": np.zeros_like(ok)}


def _candidates(v, free, r):
    """(k, 2) pixels of the local maxima of `v` (square window of side 2 r + 1) over `free`, at least
    :data:`_PEAK_FLOOR` of the strongest: one per plateau (:func:`_plateau_centres`)."""
    vv = np.where(free, v, 0.0)
    if not np.any(vv > 0):
        return np.zeros((0, 2))
    peak = local_maxima(vv, size=2 * r + 1, cval=0.0) & (vv >= _PEAK_FLOOR * vv.max())
    return _plateau_centres(peak & free, (2 * r + 1) ** 2)


def _plateau_centres(peak, largest):
    """(k, 2) pixels: one per 8-connected run of equal maxima in the mask `peak` (the pixel nearest its
    centroid), in raster order of their first pixels; a run of more than `largest` pixels is none.

    Adjacent maxima are equal, so a run is a plateau of the signal: the
    clipped signal over a hole of the domain wider than the window, tens of
    thousands of pixels on the flattened panels of a scanned box, is no
    element, and a few tied pixels are one.
    """
    rc = np.argwhere(peak)
    if not _touching(peak):
        return rc.astype(float)
    lab, n = ndimage.label(peak, structure=np.ones((3, 3), bool))
    which = lab[rc[:, 0], rc[:, 1]] - 1
    size = np.bincount(which, minlength=n)
    small = size[which] <= largest
    rc, which = rc[small], which[small]
    if not len(rc):
        return np.zeros((0, 2))
    centroid = np.stack([np.bincount(which, rc[:, a], n) for a in (0, 1)], axis=1) / np.maximum(size, 1)[:, None]
    d = np.sum((rc - centroid[which]) ** 2, axis=1)
    order = np.lexsort((d, which))  # by run, nearest its centroid first
    first = order[np.r_[True, which[order][1:] != which[order][:-1]]]
    return rc[np.sort(first)].astype(float)


def _touching(mask):
    """Whether two pixels of `mask` are 8-neighbours."""
    return bool(np.any(mask[1:] & mask[:-1]) or np.any(mask[:, 1:] & mask[:, :-1])
                or np.any(mask[1:, 1:] & mask[:-1, :-1]) or np.any(mask[1:, :-1] & mask[:-1, 1:]))


def _pair_ncc(P, M, Q, N):
    """Row-wise normalised correlation of patches P[k] and Q[k] over their common mask."""
    W = (M & N).astype(float)
    n = np.maximum(W.sum(axis=1), 1.0)
    mp, mq = (W * P).sum(axis=1) / n, (W * Q).sum(axis=1) / n
    a, b = W * (P - mp[:, None]), W * (Q - mq[:, None])
    den = np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    ok = (den > 1e-12) & (W.sum(axis=1) >= 4)
    return np.where(ok, (a * b).sum(axis=1) / np.where(ok, den, 1.0), 0.0)


def _fit_row(image, z, observed, free, uv, t, off, siblings=None):
    """Consensus, sub-pixel nodes, least-squares row, extension and validation of one chain.

    `siblings`: (k, 2) uv of the candidate elements on other chains of the
    same generator; a null position within 0.3 pitch of one (a parallel
    row's element across) is no null.
    """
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
    nulls = np.concatenate(nulls)
    null, null_seen = _scores(z, observed, image.uv_to_pixel(nulls), off, T)
    along = np.zeros(len(null_seen), bool)
    along[:len(uv)] = True  # the first block: half a pitch along the row
    ok = null_seen >= 0.5
    if siblings is not None and len(siblings):
        ok &= cKDTree(siblings).query(nulls)[0] > 0.3 * L
    null_median = float(np.median(null[ok])) if ok.any() else 0.0
    # an element is localised along its row: between two elements the patch is not one
    along_median = float(np.median(null[ok & along])) if (ok & along).any() else 0.0
    null = null[ok]
    thr = null_threshold(null, MIN_SCORE)
    # an element looks like the row's elements as much as a typical one does, not merely more than noise
    thr = max(thr, TYPICAL * float(np.median(score[linked])))
    relief = np.count_nonzero(np.abs(np.nan_to_num(T)) >= 0.2)
    validated = (score >= thr) & (seen >= MIN_SEEN) & (relief >= 4)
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
        if np.sqrt(np.mean(res ** 2)) > _row_rms(int(validated.sum())) or res.max() > _ROW_MAX:
            validated = np.zeros_like(validated)  # elements at roughly even gaps, not a row of one generator
        uv = np.where(validated[:, None], uv, origin + i[:, None] * t)
    i0 = int(i[validated].min()) if validated.any() else 0  # the first element is node [0, 0]
    typical = float(np.median(score[validated])) if validated.any() else 0.0
    contrast = typical - max(null_median, along_median) if validated.any() else 0.0
    if contrast < CONTRAST:  # the element is everywhere around the row too: a lattice, or texture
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


def same_generator(a, b):
    la, lb = np.linalg.norm(a), np.linalg.norm(b)
    cos = abs(float(a @ b)) / max(la * lb, 1e-300)
    return abs(la - lb) <= SAME_T[0] * max(la, lb) and np.degrees(np.arccos(min(cos, 1.0))) <= SAME_T[1]
