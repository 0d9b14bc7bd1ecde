"""Each reference patch's own evidence of a lattice (the regional generator search).

The accumulation image keeps every reference patch's similarity over
displacements (:attr:`regrid.result.Accumulation.similarity`, ``(K, S, S)``,
centre = no displacement). A lattice shows in one map as repeats at the
lattice vectors. This module reads those maps one reference at a time:
whether a reference supports a basis (:func:`reference_support`), which
bases references agree on (:func:`reference_bases`), each reference's own
basis near a hypothesis (:func:`fit_reference_bases`), supporters grouped by
the lattice they fit (:func:`split_supporters`) and the pixels nearest to a
set of references (:func:`supported_region`). :mod:`regrid.autocorrelation`
searches the accumulation of the references these select.
"""

import numpy as np
from scipy.spatial import cKDTree

from .image_sampling import local_maxima
from .lattice import integer_change_of_basis, lattice_points, reduce_basis, same_lattice

__all__ = ["MIN_SUPPORTERS", "SUPPORT_CONTRAST", "fit_reference_bases", "reference_bases", "reference_support",
           "split_supporters", "subpixel_peak", "supported_region", "ReferenceCells"]

#: A reference patch supports a lattice when the fraction of its lattice
#: translates that repeat it exceeds that of its half-lattice translates by
#: this much (chance level is 0: a reference on another pattern meets both
#: kinds of translate equally often).
SUPPORT_CONTRAST = 0.3
#: Fewest supporting references for a regional search (a 2 x 2 block of
#: elements at the default reference stride).
MIN_SUPPORTERS = 4


def subpixel_peak(Z, r, c):
    """Sub-pixel (row, col) of the peak of Z at integer (r, c): a separable parabola through its neighbours."""
    out = [float(r), float(c)]
    for ax in range(2):
        if ax == 0:
            if r <= 0 or r >= Z.shape[0] - 1:
                continue
            a, b, d = Z[r - 1, c], Z[r, c], Z[r + 1, c]
        else:
            if c <= 0 or c >= Z.shape[1] - 1:
                continue
            a, b, d = Z[r, c - 1], Z[r, c], Z[r, c + 1]
        den = a - 2 * b + d
        if den < 0:
            out[ax] += float(np.clip(0.5 * (a - d) / den, -0.5, 0.5))
    return out



def reference_bases(sim, min_length, max_bases=3):
    """Lattice hypotheses from the references' own repeats, most supported first.

    Each reference's similarity over displacements peaks where its patch
    repeats; its two shortest non-collinear repeats (local maxima above the
    midpoint between its median similarity and 1) give that reference's
    basis. References of one patterned region agree on it: bases are grouped
    when they span the same lattice (:func:`regrid.lattice.same_lattice`),
    and each group of at least `MIN_SUPPORTERS` references gives its median
    basis. So a lattice on a small part of the surface, or one of several
    lattices, is a hypothesis even when the whole-image autocorrelation is
    dominated by the rest.
    """
    K, S, _ = sim.shape
    # only displacements up to S / 3 (the generator search range) matter
    half = min(S // 2, int(np.ceil(S / 3.0)) + 3)
    c0 = S // 2
    wmax = np.where(np.isfinite(sim[:, c0 - half: c0 + half + 1, c0 - half: c0 + half + 1]),
                    sim[:, c0 - half: c0 + half + 1, c0 - half: c0 + half + 1], -np.inf)
    S = wmax.shape[1]
    c = S // 2
    rr, cc = np.mgrid[0:S, 0:S]
    d = np.hypot(rr - c, cc - c)
    upper = (rr > c) | ((rr == c) & (cc > c))
    zone = upper & (d >= min_length) & (d <= (2 * c0 + 1) / 3.0)
    peak = local_maxima(wmax, size=(1, 5, 5))
    own = []
    for k in range(K):
        w = wmax[k]
        finite = np.isfinite(w)
        if finite.sum() < 16:
            continue
        level = 0.5 * (float(np.median(w[finite])) + 1.0)
        sel = peak[k] & zone & finite & (w >= level)
        if sel.sum() < 2:
            continue
        pr, pc = np.nonzero(sel)
        vec = np.c_[pr - c, pc - c].astype(float)
        vec = vec[np.argsort(np.hypot(vec[:, 0], vec[:, 1]), kind="stable")]
        u = vec[0]
        for v in vec[1:]:
            if abs(u[0] * v[1] - u[1] * v[0]) >= np.sin(np.radians(25)) * np.hypot(*u) * np.hypot(*v):
                own.append(reduce_basis([u, v]))
                break
    groups = []  # [representative basis, members]
    for b in own:
        for g in groups:
            if same_lattice(g[0], b, length_tol=0.06, angle_tol=3.0):
                g[1].append(b)
                break
        else:
            groups.append([b, [b]])
    groups = [g for g in groups if len(g[1]) >= MIN_SUPPORTERS]
    groups.sort(key=lambda g: -len(g[1]))
    out = []
    for rep, members in groups[:max_bases]:
        # align every member to the representative (same lattice, maybe another reduced pair)
        aligned = [_align(m, rep) for m in members]
        out.append(np.median(np.array(aligned), axis=0))
    return out


#: Per-reference basis fits, (rings, window) per pass: the first pass looks
#: for the reference's repeats over its nearest cells, within 0.3 of a
#: generator of the hypothesis; the second, from the first fit, twice as far
#: and within 0.15 (a neighbouring lattice a few per cent apart drifts out of
#: that window after two or three cells).
_FIT_PASSES = ((1.6, 0.3), (3.2, 0.15))
#: Fitted bases of one lattice agree to about 1 % (sub-pixel peaks two or
#: three cells out); two lattices whose generators differ by more than this
#: fraction of their length are told apart.
_SPLIT_TOL = 0.04


def fit_reference_bases(sim, basis, rows):
    """Each reference's own basis near `basis`: a least-squares fit to its similarity peaks.

    For reference ``k`` the lattice points of the current basis within a few
    cells are looked up in ``sim[k]``: where the window around a point holds
    an interior local maximum above the reference's repeat level (midpoint of
    its median similarity and 1), its sub-pixel position is a repeat with
    known integer coordinates; ``B_k`` is the least-squares basis through
    them (passes in `_FIT_PASSES`). References of one region agree on
    ``B_k``; references of a neighbouring, slightly different lattice that
    the hypothesis also covers fit their own. NaN rows where fewer than four
    repeats, or collinear ones, were found.
    """
    K, S, _ = sim.shape
    c = S // 2
    out = np.full((len(rows), 2, 2), np.nan)
    for n, k in enumerate(rows):
        w = sim[k]
        finite = np.isfinite(w)
        if finite.sum() < 16:
            continue
        level = 0.5 * (float(np.median(w[finite])) + 1.0)
        z = np.where(finite, w, -1.0)
        Bk = np.asarray(basis, dtype=float)
        for rings, tol in _FIT_PASSES:
            lengths = np.linalg.norm(Bk, axis=1)
            ij, P = lattice_points(Bk, min(rings * lengths.max(), c - 2.0))
            fit = _fit_repeats(z, level, ij, c + P, max(1, int(round(tol * lengths.min()))))
            if fit is None:
                break
            Bk = fit
            out[n] = fit
    return out


def _fit_repeats(z, level, ij, pts, win):
    """Least-squares basis through the interior window maxima of `z` above `level` near `pts`."""
    S = z.shape[0]
    rc = np.rint(pts).astype(int)
    inside = np.all((rc - win >= 1) & (rc + win <= S - 2), axis=1)
    ij, rc = ij[inside], rc[inside]
    if len(rc) < 4:
        return None
    off = np.arange(-win, win + 1)
    n = len(off)
    vals = z[rc[:, 0, None, None] + off[None, :, None], rc[:, 1, None, None] + off[None, None, :]]
    flat = vals.reshape(len(rc), -1)
    a = np.argmax(flat, axis=1)
    ar, ac = np.divmod(a, n)
    hit = (flat[np.arange(len(rc)), a] >= level) & (ar > 0) & (ar < n - 1) & (ac > 0) & (ac < n - 1)
    if hit.sum() < 4:
        return None
    r = rc[hit, 0] + off[ar[hit]]
    q = rc[hit, 1] + off[ac[hit]]
    peaks = np.array([subpixel_peak(z, int(a), int(b)) for a, b in zip(r, q)]) - S // 2
    IJ = ij[hit].astype(float)
    if np.linalg.matrix_rank(IJ) < 2:
        return None
    return np.linalg.lstsq(IJ, peaks, rcond=None)[0]


def split_supporters(sim, basis, keep):
    """Supporters of `basis` grouped by the lattice they fit: boolean masks over the references, largest first.

    The supporters' own fits (:func:`fit_reference_bases`) are grouped by
    average linkage (generators compared row by row, relative to their
    length), groups being more than `_SPLIT_TOL` apart; supporters whose fit
    fails (fewer than four repeats near the hypothesis' lattice points: a
    lattice of another orientation, or a border) form one more group. Empty
    unless at least two groups of
    `MIN_SUPPORTERS` references result: one hypothesis then may stand for
    two neighbouring lattices of similar spacing, and each group is searched
    on its own.
    """
    from scipy.cluster.hierarchy import fcluster, linkage

    rows = np.flatnonzero(keep)
    if len(rows) < 2 * MIN_SUPPORTERS:
        return []
    fits = fit_reference_bases(sim, basis, rows)
    ok = np.isfinite(fits).all(axis=(1, 2))
    groups = []
    if ok.sum() >= 2:
        scale = np.linalg.norm(basis, axis=1)
        f = fits[ok]
        # the distance between two fits: their worst generator's relative difference
        diff = (np.linalg.norm(f[:, None] - f[None], axis=3) / scale).max(axis=2)
        labels = fcluster(linkage(diff[np.triu_indices(len(f), 1)], method="average"), _SPLIT_TOL,
                          criterion="distance")
        groups = [rows[ok][labels == g] for g in np.unique(labels) if np.sum(labels == g) >= MIN_SUPPORTERS]
    if np.sum(~ok) >= MIN_SUPPORTERS:
        groups.append(rows[~ok])
    if len(groups) < 2:
        return []
    masks = []
    for members in sorted(groups, key=len, reverse=True):
        mask = np.zeros(len(keep), dtype=bool)
        mask[members] = True
        masks.append(mask)
    return masks


def _align(basis, reference):
    """`basis` rewritten with the integer combinations (and signs) closest to `reference`'s rows."""
    M = integer_change_of_basis(reference, basis)
    if abs(round(float(np.linalg.det(M)))) != 1:
        return np.asarray(reference, dtype=float)
    return M @ basis


def supported_region(accumulation, keep, shape):
    """Pixels whose nearest reference patch is one of `keep` (and lies within 1.5 reference spacings)."""
    return ReferenceCells(accumulation, shape).region(keep)


class ReferenceCells:
    """The nearest reference patch of every pixel of an image of `shape`, for the regions of many reference sets.

    The pixels are looked up once, on the first :meth:`region`; each set of
    references then costs one gather (:func:`supported_region` of each).
    """

    def __init__(self, accumulation, shape):
        self.accumulation, self.shape = accumulation, tuple(shape)
        self._nearest = None

    def region(self, keep):
        """Pixels whose nearest reference patch is one of `keep` (and lies within 1.5 reference spacings)."""
        if self._nearest is None:
            refs = np.asarray(self.accumulation.references, dtype=float)
            tree = cKDTree(refs)
            stride = float(np.median(tree.query(refs, k=2)[0][:, 1]))  # the references' spacing
            rr, cc = np.mgrid[0: self.shape[0], 0: self.shape[1]]
            d, idx = tree.query(np.c_[rr.ravel(), cc.ravel()].astype(float))
            self._nearest = idx, d <= 1.5 * stride
        idx, near = self._nearest
        return (np.asarray(keep, bool)[idx] & near).reshape(self.shape)


def reference_support(sim, basis, rings=2.5, adaptive=False):
    """Per reference: how much more often its lattice translates repeat it than its half-lattice ones.

    A translate repeats the reference when its similarity is above the
    midpoint between the reference's median half-lattice similarity and 1
    (its similarity with itself), a level that follows how much a patch
    resembles its off-lattice surroundings (patches wider than a cell
    resemble them more); `adaptive` puts the midpoint below the reference's
    best lattice translate instead, which follows noise (it lowers every
    repeat) but also lets a similar neighbouring pattern count, so it only
    decides whether a lattice covers the whole surface. The support is the
    fraction of lattice translates that do minus the fraction of
    half-lattice translates that do. Only translates within `rings`
    generator lengths count (the reference's neighbourhood): a reference in
    a patterned region supports its lattice wherever else the sheet is
    plain, one at a region's border keeps the support of the translates on
    its side, and one on another pattern meets the lattice's translates only
    by chance (as often as the half-lattice ones). NaN when fewer than three
    translates of either kind have a target patch.
    """
    K, S, _ = sim.shape
    c = S // 2
    radius = min(rings * float(np.hypot(*basis[1])), c - 1.0)
    ij, P = lattice_points(basis, radius)
    half = np.array([[0.5, 0.5], [0.5, 0.0], [0.0, 0.5], [0.5, -0.5]])
    Q = ((ij[:, None, :] + half[None]).reshape(-1, 2)) @ basis
    Q = Q[np.hypot(Q[:, 0], Q[:, 1]) <= radius]
    out = np.full(K, np.nan)
    if len(P) < 3 or len(Q) < 3:
        return out

    def at(pts):
        """3 x 3 windowed maxima of every reference's similarity at the displacements `pts`."""
        rc = np.rint(c + pts).astype(int)
        rc = rc[np.all((rc >= 1) & (rc < S - 1), axis=1)]
        v = np.full((K, len(rc)), -np.inf, dtype=np.float32)
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                v = np.fmax(v, sim[:, rc[:, 0] + dr, rc[:, 1] + dc])
        v = v.astype(float)
        return np.where(np.isfinite(v), v, np.nan)

    on, off = at(P), at(Q)
    n_on = np.isfinite(on).sum(axis=1)
    n_off = np.isfinite(off).sum(axis=1)
    ok = (n_on >= 3) & (n_off >= 3)
    if ok.any():
        top = np.nanmax(on[ok], axis=1) if adaptive else 1.0
        level = 0.5 * (np.nanmedian(off[ok], axis=1) + top)[:, None]
        hit_on = np.sum(on[ok] >= level, axis=1) / n_on[ok]
        hit_off = np.sum(off[ok] >= level, axis=1) / n_off[ok]
        out[ok] = hit_on - hit_off
    return out
