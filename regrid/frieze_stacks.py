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
(:func:`as_friezes`).
"""

import numpy as np
from scipy.spatial import cKDTree

from .frieze_rows import FRIEZE_MIN_ELEMENTS, same_generator

__all__ = ["STAGGER_TOL", "staggered", "rows_along", "stacks_of", "as_friezes"]


#: Rows stacked side by side form one lattice when each is shifted along from the one before as
#: that one is from its own: fewer than half of the changes of shift (of the pitch, modulo one) from
#: one neighbouring pair of rows to the next exceed this. Calibrated on the lattices that validation
#: passes to arbitration (20K vertices, the defaults): the largest single change is 0.21 on a
#: flared wall (``flared_wall_family`` seeds 0-5, one change among many), 0.04 on the other sheet
#: families (seeds 0-5) and 0.27 on a torus's charts (``torus_family`` seeds 0-2, where friezes are
#: not searched); the rows of ``staggered_family`` change by 0.3 or more, a keyboard's by a quarter.
STAGGER_TOL = 0.15


def staggered(rows):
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
        to pair exceed :data:`STAGGER_TOL`. A lattice's rows repeat one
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
    spacing, shift = [], []
    for a, b in zip(order[:-1], order[1:]):
        d = nodes[b] - nodes[a][cKDTree(nodes[a]).query(nodes[b])[1]]
        spacing.append(float(np.median(d @ normal)) / L)
        shift.append(float(np.angle(np.mean(np.exp(2j * np.pi * (d @ along) / L)))) / (2 * np.pi))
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
