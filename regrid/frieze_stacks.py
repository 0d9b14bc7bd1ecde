"""Stacks of rows: parallel rows of one generator that form a lattice, or that are staggered unevenly.

Rows of one element and one pitch side by side form a lattice when each is
shifted along from the one before as that one is from its own; a
keyboard's rows are shifted by a half, a quarter, a half pitch, and are a
frieze each (issue 23). :func:`staggered` tells the two apart, for the rows
the frieze search finds (:func:`regrid.frieze.find_friezes` keeps such rows)
and for the rows of lattice grids (:func:`rows_along`): the node-by-node
lattice tracking follows a keyboard's rows across their steps, so the
lattices over staggered rows (:func:`stacks_of`) are searched again as
friezes, which replace them when they hold half their elements
(:func:`as_friezes`). Where that search finds no row (elements packed so
densely that none stands out from its surround, as a keyboard's keys), a
lattice whose own rows are staggered unevenly is split into its rows
(:func:`rows_of_stack`): its validated elements are the friezes' elements.
"""

import numpy as np
from scipy.spatial import cKDTree

from .frieze_rows import FRIEZE_MIN_ELEMENTS, same_generator
from .result import Grid, ValidatedElements

__all__ = ["STAGGER_TOL", "SPLIT_COHERENCE", "staggered", "rows_along", "stacks_of", "as_friezes", "rows_of_stack",
           "splits_into_rows", "same_line"]


#: Rows stacked side by side form one lattice when each is shifted along from the one before as
#: that one is from its own: fewer than half of the changes of shift (of the pitch, modulo one) from
#: one neighbouring pair of rows to the next exceed this. Calibrated on the lattices that validation
#: passes to arbitration (20K vertices, the defaults): the largest single change is 0.21 on a
#: flared wall (``flared_wall_family`` seeds 0-5, one change among many), 0.04 on the other sheet
#: families (seeds 0-5) and 0.27 on a torus's charts (``torus_family`` seeds 0-2, where friezes are
#: not searched); the rows of ``staggered_family`` change by 0.3 or more, a keyboard's by a quarter.
STAGGER_TOL = 0.15


#: A lattice is split into its rows (:func:`rows_of_stack`) only when each pair of neighbouring rows'
#: nodes agree on their shift at least this well (``min_coherence`` of :func:`staggered`; 0.5 is a
#: spread of about 0.19 of the pitch). The keyboard scan's pairs reach 0.8, a flared wall's lattice
#: (``flared_wall_family`` seed 7, 30K, the defaults: its rows' pitches drift, so the shifts sweep
#: along each row) has its least coherent pair under 0.5 while :func:`staggered` alone calls it uneven.
SPLIT_COHERENCE = 0.5


def staggered(rows, min_coherence=0.0):
    """Whether rows of one generator, side by side, are staggered unevenly: not one lattice.

    Parameters
    ----------
    rows : sequence of dict
        Each with ``t`` (the generator, the first row's is used), ``uv``
        (node positions) and ``validated`` (which nodes are elements).

    Returns
    -------
    bool
        True when three or more rows are shifted along unevenly: sorted
        across (rows less than 0.3 of the pitch apart across are one row),
        each neighbouring pair gives the shift of the second row's
        nodes from the first's (of the pitch, modulo one; from each node to
        the nearest of the row before, so a pitch that drifts does not
        smear it), per step across (``m`` steps shift a lattice's row ``m``
        times one step's shift), and at least half of its changes from pair
        to pair exceed :data:`STAGGER_TOL`. With `min_coherence`, each
        pair's nodes must also agree on their shift: the length of the mean
        of ``exp(2 pi i shift)`` over the pair's nodes at least that (1 when
        every node of the second row sits at one shift from the first's; a
        row whose pitch differs from the one before, as on a flared wall,
        sweeps its shift along and falls towards 0). A lattice's rows repeat one
        shift (or drift slowly, or a distorted flattening bends one row);
        two rows always form a lattice.
    """
    if len(rows) < 3:
        return False
    t = np.asarray(rows[0]["t"], float)
    L = float(np.linalg.norm(t))
    along, normal = t / L, np.array([-t[1], t[0]]) / L
    nodes = [np.asarray(r["uv"], float)[np.asarray(r["validated"], bool)] for r in rows]
    across = np.array([float(np.median(p @ normal)) for p in nodes])
    order = np.argsort(across)
    # a row and its continuation on the same line are one row
    line = np.r_[0, np.cumsum(np.diff(across[order]) >= 0.3 * L)]
    nodes = [np.concatenate([nodes[k] for k in order[line == c]]) for c in range(int(line[-1]) + 1)]
    if len(nodes) < 3:
        return False
    order = range(len(nodes))
    spacing, shift, coherence = [], [], []
    for a, b in zip(order[:-1], order[1:]):
        d = nodes[b] - nodes[a][cKDTree(nodes[a]).query(nodes[b])[1]]
        spacing.append(float(np.median(d @ normal)) / L)
        mean = np.mean(np.exp(2j * np.pi * (d @ along) / L))
        shift.append(float(np.angle(mean)) / (2 * np.pi))
        coherence.append(float(np.abs(mean)))
    if min(coherence) < min_coherence:
        return False
    spacing, shift = np.array(spacing), np.array(shift)
    steps = np.maximum(np.rint(spacing / max(float(spacing.min()), 1e-300)), 1.0)  # rows missing between
    m, n = steps[:-1], steps[1:]
    # of two neighbouring pairs m and n steps apart, n times the first's shift is m times the second's
    change = np.abs((n * shift[:-1] - m * shift[1:] + 0.5) % 1.0 - 0.5) / np.maximum(m, n)
    return bool(np.mean(change > STAGGER_TOL) >= 0.5)


def rows_along(grid, validated, t):
    """The rows of a lattice grid's `validated` nodes along its generator `t` (one of its two), as the
    row dicts of :func:`staggered`: the nodes of one index across, at least
    :data:`~regrid.frieze_rows.FRIEZE_MIN_ELEMENTS` of them."""
    G = np.asarray(grid.generators, float)
    axis = int(np.argmin(np.linalg.norm(G - np.asarray(t, float), axis=1)))
    ij, uv = np.asarray(grid.ij), np.asarray(grid.uv, float)
    ok = np.asarray(validated, bool)
    rows = []
    for j in np.unique(ij[ok, 1 - axis]):
        on = ok & (ij[:, 1 - axis] == j)
        if on.sum() >= FRIEZE_MIN_ELEMENTS:
            rows.append({"t": G[axis], "uv": uv[on], "validated": np.ones(int(on.sum()), bool)})
    return rows


def stacks_of(found):
    """The lattices of `found` over rows staggered unevenly: each lattice with those beside it (validated
    elements within 2.5 generators) that share one of its generators, when the rows of them all along
    that generator are staggered unevenly (:func:`staggered`; two rows each of two
    lattices side by side are a keyboard's four)."""
    lattices = [f for f in found if f[0].kind == "lattice" and np.any(f[1].validated)]
    stacks = []
    for a in lattices:
        for t in np.asarray(a[0].generators, float):
            group = [(a, t)]
            for b in lattices:
                if b is a:
                    continue
                match = [u for u in np.asarray(b[0].generators, float) if same_generator(t, u)]
                reach = 2.5 * float(np.linalg.norm(t))
                if match and cKDTree(_validated_uv(a)).query(_validated_uv(b))[0].min() <= reach:
                    group.append((b, match[0]))
            rows = [row for f, u in group for row in rows_along(f[0], f[1].validated, u)]
            if staggered(rows):
                stacks += [f for f, _ in group if not any(f is s for s in stacks)]
    return stacks


def _validated_uv(f):
    return np.asarray(f[0].uv, float)[np.asarray(f[1].validated, bool)]


def as_friezes(stacks, friezes):
    """``(lattices kept, friezes kept)`` once the lattices of staggered rows, `stacks`, are searched as friezes.

    When the friezes hold at least half of the stacks' validated elements
    (within 0.3 of their shortest generator) they replace the stacks;
    otherwise the stacks stay lattices (their rows did not validate as
    friezes) and the friezes on their elements are dropped.
    """
    if not stacks:
        return [], friezes
    nodes = np.concatenate([_validated_uv(f) for f in stacks])
    reach = 0.3 * min(float(np.linalg.norm(np.asarray(g.generators, float), axis=1).min()) for g, _, _ in stacks)
    tree = cKDTree(nodes)
    on = [f for f in friezes if np.any(tree.query(_validated_uv(f))[0] <= reach)]
    held = np.zeros(len(nodes), bool)
    for f in on:
        held |= cKDTree(_validated_uv(f)).query(nodes)[0] <= reach
    if held.mean() >= 0.5:
        return [], friezes
    return stacks, [f for f in friezes if not any(f is o for o in on)]


def rows_of_stack(grid, elements, min_elements=FRIEZE_MIN_ELEMENTS):
    """The friezes of a lattice grid whose own rows are staggered unevenly: one per row, or None.

    The rows are those along the generator whose rows (:func:`rows_along`)
    are staggered unevenly, each pair at one shift (:func:`staggered` with
    :data:`SPLIT_COHERENCE`); None when neither
    generator's are (the lattice is a stack only with the lattices beside
    it, and stays a lattice). A row is cut where two or more nodes in a
    row are not validated (one missing element still continues it, as in
    the frieze search) and each piece with `min_elements` validated
    elements (at least :data:`~regrid.frieze_rows.FRIEZE_MIN_ELEMENTS`) is
    a frieze: its generator and origin are the least-squares fit of its
    validated nodes ``uv = origin + i t``, its nodes ``ij = [i, 0]`` the
    lattice's nodes of that piece, its elements the lattice's (label image
    pixels, scores and template).

    Returns
    -------
    list of (Grid, ValidatedElements) or None
    """
    if grid.kind != "lattice":
        return None
    min_elements = max(int(min_elements), FRIEZE_MIN_ELEMENTS)
    G = np.asarray(grid.generators, float)
    ok = np.asarray(elements.validated, bool)
    axes = [a for a in range(len(G)) if staggered(rows_along(grid, ok, G[a]), SPLIT_COHERENCE)]
    if not axes:
        return None
    axis = axes[0]
    ij, uv = np.asarray(grid.ij, np.int64), np.asarray(grid.uv, float)
    out = []
    for j in np.unique(ij[:, 1 - axis]):
        on = np.flatnonzero(ij[:, 1 - axis] == j)
        on = on[np.argsort(ij[on, axis], kind="stable")]
        i = ij[on, axis]
        good = i[ok[on]]
        if len(good) < min_elements:
            continue
        cuts = np.flatnonzero(np.diff(good) > 2)  # two or more missing in a row: another frieze
        for piece in np.split(good, cuts + 1):
            if len(piece) >= min_elements:
                out.append(_frieze_of(grid, elements, on[(i >= piece[0]) & (i <= piece[-1])], axis))
    return out


def splits_into_rows(kinds, min_elements):
    """``stays(grid, elements)`` for :func:`regrid.arbitration.arbitrate`, or None when friezes are not
    searched (`kinds`): whether a grid is a lattice whose own rows are staggered unevenly into rows of
    `min_elements` or more (:func:`rows_of_stack`). Its lattice share is no test of it (its rows'
    elements sit off its lattice, each row at its own phase): the frieze search replaces it by its rows
    or by the friezes found on its cells (:func:`regrid.search.with_friezes`), and one left a lattice
    is rejected after all (:func:`regrid.arbitration.reject_unsplit`)."""
    if "frieze" not in kinds.split(","):
        return None
    return lambda grid, elements: bool(rows_of_stack(grid, elements, min_elements))


def same_line(a, b):
    """Whether friezes `a` and `b` ((Grid, ValidatedElements)) run along one line: one generator, and a
    validated node of one within a pitch of the other's, less than 0.3 of the pitch across its line."""
    ta, tb = np.asarray(a[0].generators, float)[0], np.asarray(b[0].generators, float)[0]
    if not same_generator(ta, tb):
        return False
    L = float(np.linalg.norm(ta))
    pa, pb = _validated_uv(a), _validated_uv(b)
    if not len(pa) or not len(pb):
        return False
    d, k = cKDTree(pb).query(pa)
    normal = np.array([-ta[1], ta[0]]) / L
    across = np.abs((pa - pb[k]) @ normal)
    return bool(np.any((d <= L) & (across < 0.3 * L)))


def _frieze_of(grid, elements, rows, axis):
    """(Grid, ValidatedElements) of the lattice nodes `rows` (indices, sorted along `axis`) as one frieze."""
    ok = np.asarray(elements.validated, bool)[rows]
    uv = np.asarray(grid.uv, float)[rows]
    i = np.asarray(grid.ij, np.int64)[rows, axis]
    i = i - i[0]
    A = np.c_[np.ones(int(ok.sum())), i[ok]]
    (origin, t), *_ = np.linalg.lstsq(A, uv[ok], rcond=None)
    old = np.asarray(elements.node_label, np.int32)[rows]
    node_label = np.zeros(len(rows), np.int32)
    node_label[ok] = np.arange(1, int(ok.sum()) + 1, dtype=np.int32)
    relabel = np.zeros(int(np.max(elements.label_image, initial=0)) + 1, np.int32)
    relabel[old[ok]] = node_label[ok]
    score = np.asarray(grid.score, float)[rows]
    edges = np.array([(a, a + 1) for a in range(len(i) - 1) if i[a + 1] - i[a] == 1], np.int64).reshape(-1, 2)
    info = {"from": "the rows of a lattice staggered unevenly", "score_threshold": float(elements.score_threshold)}
    frieze = Grid(generators=np.asarray(t, float)[None, :], origin=np.asarray(origin, float),
                  ij=np.c_[i, np.zeros_like(i)], uv=uv, score=score, edges=edges,
                  confidence=float(np.clip(np.median(score[ok]), 0.0, 1.0)), info=info, kind="frieze")
    mine = ValidatedElements(label_image=relabel[np.asarray(elements.label_image)], validated=ok, node_label=node_label,
                             score=np.asarray(elements.score, float)[rows], template=elements.template,
                             info={**info, "n_nodes": int(len(rows))}, score_threshold=float(elements.score_threshold))
    return frieze, mine
