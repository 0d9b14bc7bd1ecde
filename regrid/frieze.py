"""Friezes: rows of repeated elements with one generator.

A frieze is a one-parameter grid: elements at ``origin + i t`` along one row
and no second generator (the dividers of a file sorter, a row of windows).
The lattice search (sections 3.2-3.3 of the paper) needs two generators; a
row gives it none or a spurious one. :func:`find_friezes` searches the
descriptor image for rows instead, from the candidate row generators the
accumulation image offers (:func:`row_generators`):

0. candidate generators: the accumulation's peaks, a half and a third of
   each; when they give no frieze, displacements between pairs of alike
   elements (:func:`~regrid.frieze_rows.pair_generators`);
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
   beside the row (:func:`~regrid.frieze_rows._alone`: random bumps that line up have others
   around them); and its elements stand out of the surface
   (:func:`~regrid.frieze_rows._prominent`);
6. rows: two parallel rows whose generators are equal or one a multiple
   (2, 3) of the other, side by side (at least 0.3 of the shorter pitch
   apart across, within 2.5 of the longer pitch) are a lattice, not
   friezes, and are dropped, unless they belong to a stack of three or
   more rows of one generator staggered unevenly
   (:func:`~regrid.frieze_stacks.staggered`: a keyboard's rows, each a
   frieze); a row along a lattice vector of a lattice grid within two of
   its cells is dropped too, unless it is staggered unevenly from that
   lattice's rows along its generator (then the lattice is a stack of
   friezes, ``FriezeSearch.stacked``: two rows of a keyboard read as a
   lattice, the third beside them); rows found from several candidate
   generators that share elements keep the one with more (then the
   shorter generator).

:func:`one_row` tells whether a lattice grid's validated nodes are a single
row (no second row of two neighbouring elements): such a "lattice" has a
spurious second generator and is a frieze; lattices over rows staggered
unevenly are searched again as friezes (:mod:`regrid.frieze_stacks`).
"""

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from ._checks import raise_parameter_error
from .frieze_rows import (
    FRIEZE_MIN_ELEMENTS,
    N_CANDIDATES,
    SAME_T,
    domain_depth,
    pair_generators,
    pooled_signal,
    same_generator,
    validated_rows,
)
from .frieze_stacks import rows_along, staggered
from .image_sampling import local_maxima
from .lattice import lattice_coordinates
from .result import Grid, ValidatedElements

__all__ = ["FRIEZE_MIN_ELEMENTS", "KINDS", "check_kinds", "find_friezes", "one_row", "row_generators",
           "FriezeSearch"]

#: Kinds of grid a detection reports (``Grid.kind``); ``kinds`` of :func:`regrid.detect_regularity`.
KINDS = ("lattice", "frieze", "rotational")


_PEAK_Z = 2.0  # least robust z-score of log A at a candidate generator
#: Searches again after taking the rows found off the surface (a faint row beside strong ones).
_PEELS = 2


@dataclass(frozen=True)
class FriezeSearch:
    """Output of :func:`find_friezes`.

    grids : tuple of (Grid, ValidatedElements), one per frieze (``Grid.kind
        == "frieze"``, ``generators`` (1, 2), ``ij`` ``[i, 0]``).
    longest : int, the most validated elements of any row seen, reported
        or not (for the "no grid" reason).
    reason : str, why no frieze was reported ("" when one was).
    stacked : tuple of int, the indices (into ``lattices``) of the lattice
        grids a row lies beside, along one of their generators, staggered
        unevenly from their rows (:func:`~regrid.frieze_stacks.staggered`):
        they are rows of a stack of friezes, to be searched again as such.
    """

    grids: tuple
    longest: int
    reason: str
    stacked: tuple = ()


def check_kinds(kinds, caller):
    """The tuple of kinds named in the comma-separated `kinds` (a subset of :data:`KINDS`, not empty)."""
    names = tuple(k.strip() for k in kinds.split(",")) if isinstance(kinds, str) else None
    if not names or any(k not in KINDS for k in names):
        raise_parameter_error("kinds", caller,
                              "a comma-separated, non-empty subset of " + ", ".join(repr(k) for k in KINDS), kinds)
    return tuple(k for k in KINDS if k in names)


def row_generators(accumulation, *, n_candidates=N_CANDIDATES, min_length=2.5):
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
    peak = local_maxima(Z, size=5) & (Z >= _PEAK_Z)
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
    lattices : sequence of (Grid, ValidatedElements), default=()
        Lattice grids found on the same surface: a row along one of their
        lattice vectors within two cells of their nodes continues them and
        is not a frieze, unless it is staggered unevenly from their rows
        (``FriezeSearch.stacked``).
    min_elements : int, default=4
        Fewest validated elements of a frieze (at least 4).

    Returns
    -------
    FriezeSearch
    """
    min_elements = max(int(min_elements), FRIEZE_MIN_ELEMENTS)
    domain = np.asarray(image_2x.domain, bool)
    free = domain if exclude is None else domain & ~np.asarray(exclude, bool)
    signals = {}
    candidates = np.asarray(candidates, float).reshape(-1, 2)
    # a peak of the accumulation may be a multiple of a row's generator (the row's ``2 t``)
    candidates = np.concatenate([candidates, candidates / 2.0, candidates / 3.0])
    depth = domain_depth(image_2x)
    search = dict(min_elements=min_elements, signals=signals, depth=depth)
    rows, longest = _rows_on(image_2x, free, candidates, pairs=True, **search)
    taken = np.zeros_like(free)
    found = rows
    for _ in range(_PEELS):
        # the rows found are taken off the surface and the rest searched again: candidate elements must
        # be a share of the strongest signal left, so a faint row beside a strong one shows only then
        taken |= _cells(image_2x, found, free & ~taken)
        left = free & ~taken
        # candidates whose patch lies off the rows taken (their flanks repeat along them)
        peeled = np.minimum(depth, ndimage.distance_transform_edt(np.pad(~taken, 1))[1:-1, 1:-1])
        found, more = _rows_on(image_2x, left, candidates, pairs=False, **{**search, "depth": peeled})
        longest = max(longest, more)
        if not found:
            break
        rows += found
    rows = _distinct(rows, same_line=True)
    rows, why, stacked = _not_lattice(rows, lattices)
    rows = _distinct(rows)
    out = tuple(_as_grid(image_2x, row, free) for row in rows)
    if out:
        return FriezeSearch(out, longest, "", stacked)
    if why:
        reason = why
    elif longest >= min_elements:
        reason = "every row of repeated elements continues a lattice"
    elif longest >= 2:
        reason = f"the longest row of repeated elements has {longest} (a frieze needs {min_elements})"
    else:
        reason = "no row of repeated elements"
    return FriezeSearch((), longest, reason, stacked)


def _rows_on(image_2x, free, candidates, *, pairs, min_elements, signals, depth):
    """(rows, longest): the validated rows of `min_elements` or more along the `candidates` on `free`,
    and the most validated elements of any row; with `pairs`, the generators of pairs of alike elements
    are tried when the candidates give no row."""
    px = float(image_2x.pixel_size)
    rows, longest, tried = [], 0, []
    for attempt in range(2 if pairs else 1):
        if attempt:  # no frieze from the accumulation's peaks: those of pairs of alike elements
            if rows:
                break
            candidates = pair_generators(image_2x, free, depth=depth)
        for t in candidates:
            if any(same_generator(t, u) for u in tried):
                continue
            tried.append(t)
            L = float(np.linalg.norm(t))
            if not np.isfinite(L) or L < 3.0 * px:
                continue
            if free.sum() * px * px < 0.5 * min_elements * L * L:
                continue  # too little surface left for a row of `min_elements` elements this far apart
            key = round(4 * np.log2(L))  # one element signal per quarter octave of pitch
            if key not in signals:
                signals[key] = pooled_signal(image_2x, 2.0 ** (key / 4))
            z, observed, v = signals[key]
            for row in validated_rows(image_2x, z, observed, v, free, t, depth=depth):
                longest = max(longest, int(row["validated"].sum()))
                if row["validated"].sum() >= min_elements:
                    rows.append(row)
    return rows, longest


def _cells(image, rows, where):
    """(H, W) bool: the pixels of `where` within half its pitch (a square about each node, in uv) of a
    validated node of `rows`."""
    out = np.zeros(where.shape, bool)
    nodes = [np.asarray(r["uv"], float)[np.asarray(r["validated"], bool)] for r in rows]
    pitch = np.concatenate([np.full(len(n), np.linalg.norm(r["t"])) for n, r in zip(nodes, rows)]) if rows else []
    if not len(pitch):
        return out
    rc = np.argwhere(where)
    d, k = cKDTree(np.concatenate(nodes)).query(image.pixel_to_uv(rc.astype(float)), p=np.inf)
    near = d <= 0.5 * pitch[k]
    out[rc[near, 0], rc[near, 1]] = True
    return out


def _parallel(a, b, degrees=SAME_T[1]):
    cos = abs(float(a @ b)) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-300)
    return np.degrees(np.arccos(min(cos, 1.0))) <= degrees


def _distinct(rows, same_line=False):
    """Rows that share no element: of two sharing one, the one with more elements (then shorter t).

    With `same_line`, only rows along one line (parallel, less than 0.3 of the
    shorter pitch apart across) compete: one row read with a multiple of its
    generator, a chain of its elements read with a longer one, or the gaps
    between its elements read as a row of the same generator half a pitch
    on (the troughs between bumps are alike too): such rows clash when their
    elements lie within 0.55 of the pitch.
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
            reach = 0.55 if same_line and same_generator(row["t"], k["t"]) else 0.35
            if not len(theirs) or cKDTree(theirs).query(mine)[0].min() > reach * min(L, Lk):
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
    """Drop rows that are a lattice: rows of one generator side by side, or a row continuing a lattice grid.

    Rows of one generator side by side form a lattice unless they are three
    or more staggered unevenly (:func:`~regrid.frieze_stacks.staggered`: a keyboard's rows).
    A row along a generator of a lattice grid, staggered unevenly from that
    grid's rows along it (with the other rows of that generator), does not
    continue it: it is kept with those rows, and the grid's index is among
    the ``stacked`` returned with the rows kept and the reason.
    """
    multiple = set()  # rows of a generator and its multiple side by side
    stack = []  # pairs of rows of the same generator side by side
    for a in range(len(rows)):
        for b in range(a + 1, len(rows)):
            ta, tb = rows[a]["t"], rows[b]["t"]
            if not any(same_generator(k * ta, tb) or same_generator(ta, k * tb) for k in (1, 2, 3)):
                continue  # rows of one lattice have one generator, or a multiple of it
            L = float(min(np.linalg.norm(ta), np.linalg.norm(tb)))
            normal = np.array([-ta[1], ta[0]]) / float(np.linalg.norm(ta))
            across = abs(float((rows[b]["origin"] - rows[a]["origin"]) @ normal))
            gap = cKDTree(rows[a]["uv"][rows[a]["validated"]]).query(rows[b]["uv"][rows[b]["validated"]])[0].min()
            if 0.3 * L <= across and gap <= 2.5 * float(max(np.linalg.norm(ta), np.linalg.norm(tb))):
                # (closer across: one row, found twice)
                if same_generator(ta, tb):
                    stack.append((a, b))
                else:
                    multiple |= {a, b}
    side_by_side = set()
    for group in _groups(stack, len(rows)):
        if not staggered([rows[a] for a in group]):
            side_by_side |= set(group)
    continues, beside, stacked = set(), set(), set()
    for a, row in enumerate(rows):
        mine = row["uv"][row["validated"]]
        for k, (g, elements) in enumerate(lattices):
            G = np.asarray(g.generators, float)
            reach = 2.0 * float(np.linalg.norm(G, axis=1).max())
            nodes = np.asarray(g.uv, float)
            near = cKDTree(nodes).query(mine)[0] <= reach if len(nodes) else np.zeros(len(mine), bool)
            if not (near.any() and any(_on_lattice(row["t"], B) for B in (G, _local_basis(g, mine[near], reach)))):
                continue
            along = [u for u in G if same_generator(row["t"], u)]
            kin = {b for b, r in enumerate(rows) if b == a or same_generator(r["t"], row["t"])} - multiple
            if along and staggered(rows_along(g, elements.validated, along[0]) + [rows[b] for b in sorted(kin)]):
                stacked.add(k)
                beside |= kin
            else:
                continues.add(a)
    lattice = (side_by_side - beside) | multiple
    why = "rows of one generator side by side form a lattice, not friezes" if lattice else ""
    drop = lattice | continues
    return [r for a, r in enumerate(rows) if a not in drop], why, tuple(sorted(stacked))


def _groups(pairs, n):
    """The connected groups (sorted index lists) of at least two of the `n` rows linked by `pairs`."""
    if not pairs:
        return []
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    E = np.asarray(pairs)
    _, comp = connected_components(coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n)), directed=False)
    linked = np.unique(E)
    return [sorted(int(a) for a in linked[comp[linked] == c]) for c in np.unique(comp[linked])]


def _on_lattice(t, G):
    """Whether `t` is a nonzero integer combination of the rows of `G` (within 0.05 of each coefficient)."""
    if G is None:
        return False
    coef = lattice_coordinates(t, G)
    return bool(np.all(np.abs(coef - np.rint(coef)) <= 0.05) and np.any(np.rint(coef) != 0))


def _local_basis(grid, points, reach):
    """The lattice generators of `grid` fitted to its nodes within 1.5 `reach` of `points` (None if too few).

    A drifting (near-regular) lattice differs from its median generators at
    its rim; a row of its unvalidated nodes there continues it all the same.
    """
    uv, ij = np.asarray(grid.uv, float), np.asarray(grid.ij, float)
    close = cKDTree(points).query(uv)[0] <= 1.5 * reach
    if close.sum() < 4 or np.linalg.matrix_rank(ij[close] - ij[close].mean(0)) < 2:
        return None
    A = np.c_[np.ones(int(close.sum())), ij[close]]
    fit = np.linalg.lstsq(A, uv[close], rcond=None)[0]
    return fit[1:]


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
                                 info={"score_threshold": float(row["threshold"]), "n_nodes": int(len(i))},
                                 score_threshold=float(row["threshold"]))
    return grid, elements
