"""Arbitration between the grids of one search: who keeps a node two grids claim, and which grids are chance.

Every arbitrator computes, per grid, the validated nodes it loses, and ends
in the same step (:func:`_drop_and_refit`): those nodes are dropped, the
grid's lattice is refitted to the nodes it keeps, and a grid left with
fewer than two validated nodes is removed. :func:`arbitrate` runs them in
the pipeline's order: by the references' support, by the element's look,
by the lattice's prediction, then :func:`reject_chance_alignments`.

A grid of the search is a ``(grid, elements, support)`` triple: a
:class:`regrid.result.Grid`, its :class:`regrid.result.ValidatedElements`
and where its regional search found it (a :class:`regrid.search.Support`,
None for a lattice over the whole surface; read here through its ``mask``
and ``at``).
"""

import warnings
from dataclasses import replace

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from .lattice import nearest_node_mask
from .validation import MIN_LATTICE_SHARE, element_matches, masked_correlation

__all__ = ["arbitrate", "arbitrate_by_support", "arbitrate_by_element", "arbitrate_by_lattice",
           "reject_chance_alignments", "reject_unsplit", "drop_nodes", "fit_validated", "independent", "owned_pixels"]

#: Where two regional searches claim a node, the one whose nearest reference
#: supports its lattice more (hit fraction) by this much keeps it.
_SUPPORT_MARGIN = 0.2
#: ... or, where the first grid's references do not reach, supports it this much.
_SUPPORT_CLAIM = 0.5

#: A node leaves its grid when its patch correlates with another grid's
#: consensus element better than with its own by this much.
_ELEMENT_MARGIN = 0.1

#: A node is an outlier of its grid's lattice when its residual's robust
#: z-score (median, 1.4826 x MAD, the MAD at least `_RESIDUAL_FLOOR` cells)
#: exceeds this. Validated nodes of one lattice sit within 0.001-0.08 cells
#: of it (50K-vertex named shapes, normal noise the largest).
_RESIDUAL_Z = 4.0
_RESIDUAL_FLOOR = 0.01


def arbitrate(found, image, *, chart=False, stays=None):
    """All arbitrations of `found` over the 2x `image`, in order; ``(kept, rejected ValidatedElements)``.

    `stays`: see :func:`reject_chance_alignments`."""
    found = arbitrate_by_support(found, image)
    found = arbitrate_by_element(found, image)
    found = arbitrate_by_lattice(found)
    return reject_chance_alignments(found, image, chart=chart, stays=stays)


def independent(G, min_sin=0.25):
    """Whether two generator rows span a lattice (the angle between them is at least ~15 degrees)."""
    G = np.asarray(G, dtype=float)
    n = np.linalg.norm(G, axis=1)
    return bool(np.all(np.isfinite(G)) and n.min() > 0 and abs(np.linalg.det(G)) >= min_sin * n[0] * n[1])


def fit_validated(grid, elements, min_nodes=6):
    """`grid` with generators and origin fitted by least squares to its validated nodes.

    ``uv = origin + ij G`` over the validated (refined) node positions: on a
    small region the refinement's generators can be off by a few percent,
    while tens of validated nodes pin the lattice to a small fraction of a
    pixel. Kept as is with fewer than `min_nodes` nodes or a rank-deficient
    index set.
    """
    ok = np.asarray(elements.validated, dtype=bool)
    if ok.sum() < min_nodes:
        return grid
    X = np.c_[np.ones(int(ok.sum())), np.asarray(grid.ij, float)[ok]]
    if np.linalg.matrix_rank(X) < 3:
        return grid
    sol, *_ = np.linalg.lstsq(X, np.asarray(grid.uv, float)[ok], rcond=None)
    G = sol[1:]
    if not independent(G):
        return grid
    return replace(grid, generators=G, origin=sol[0])


def drop_nodes(elements, drop):
    """`elements` with the nodes in `drop` no longer validated (labels renumbered 1, 2, ...)."""
    validated = elements.validated & ~drop
    if np.array_equal(validated, elements.validated):
        return elements
    new = np.zeros(len(validated), np.int32)
    new[validated] = np.arange(1, int(validated.sum()) + 1, dtype=np.int32)
    lut = np.zeros(int(elements.node_label.max()) + 1, np.int32)
    lut[elements.node_label[elements.validated]] = new[elements.validated]
    return replace(elements, validated=validated, node_label=new, label_image=lut[elements.label_image])


def owned_pixels(image, grid, elements):
    """Pixels of `image` in the lattice cells of the validated nodes (and their elements).

    The nearest node is looked up for the pixels outside the elements only;
    the ideal nodes that compete are those over the whole image.
    """
    H, W = image.values.shape
    rr, cc = np.mgrid[0:H, 0:W]
    uv = image.pixel_to_uv(np.c_[rr.ravel(), cc.ravel()])
    own = np.asarray(elements.label_image).ravel() > 0
    free = ~own
    if np.any(free):
        own[free] = nearest_node_mask(uv[free], grid.uv, elements.validated, grid.generators, grid.origin,
                                      bounds=(uv.min(axis=0), uv.max(axis=0)))
    return own.reshape(H, W)


def _drop_and_refit(found, drops):
    """The step every arbitrator ends in: each grid without its dropped nodes, refitted.

    `drops` holds, per grid of `found`, a bool mask over its nodes (None:
    it loses none). A grid left with fewer than two validated nodes is
    removed; the others keep the search order.
    """
    out = []
    for (grid, elements, support), drop in zip(found, drops):
        if drop is not None:
            elements = drop_nodes(elements, drop)
        if int(np.count_nonzero(elements.validated)) >= 2:
            out.append((fit_validated(grid, elements), elements, support))
    return out


def _on_all_nodes(elements, drop_validated):
    """A mask over all of `elements`' nodes from `drop_validated`, a mask over its validated ones."""
    drop = np.zeros(len(elements.validated), bool)
    drop[np.flatnonzero(elements.validated)] = drop_validated
    return drop


def arbitrate_by_support(found, image):
    """Settle nodes claimed by two grids: a node goes to the grid whose references support it.

    A validated node of grid g is dropped from g when another grid h claims
    it with stronger evidence: h's regional search supported its pixel and
    h's nearest reference supports h's lattice more than g's nearest one
    supports g's by `_SUPPORT_MARGIN` (or by `_SUPPORT_CLAIM` where g's
    region does not reach); a lattice over the whole surface claims the
    nodes in its cells outside g's region. Grids left
    with fewer than two validated nodes are removed; the result keeps the
    search order.
    """
    if len(found) < 2:
        return found
    owned = [owned_pixels(image, g, e) for g, e, _ in found]
    drops = []
    for a, (grid, _, support) in enumerate(found):
        if support is None:
            drops.append(None)
            continue
        rc = np.rint(image.uv_to_pixel(grid.uv)).astype(int)
        rc = np.clip(rc, 0, np.array(image.values.shape) - 1)
        mine = support.mask[rc[:, 0], rc[:, 1]]
        strength = support.at(grid.uv)
        drop = np.zeros(len(rc), bool)
        for b, (_, _, other) in enumerate(found):
            if b == a:
                continue
            if other is None:  # a lattice over the whole surface claims its cells
                drop |= owned[b][rc[:, 0], rc[:, 1]] & ~mine
                continue
            with np.errstate(invalid="ignore"):
                theirs = other.at(grid.uv)
                stronger = (theirs > strength + _SUPPORT_MARGIN) | (~mine & (theirs >= _SUPPORT_CLAIM))
            drop |= other.mask[rc[:, 0], rc[:, 1]] & stronger
        drops.append(drop)
    return _drop_and_refit(found, drops)


def _element_patches(image, radius):
    """``patches(grid, elements)``: the descriptor on a disc of `radius` pixels around each validated node.

    Returns ``(values, ok)``, each (k, d): NaN and False off the image or
    where no face covers the pixel.
    """
    o = np.arange(-radius, radius + 1)
    off = np.stack(np.meshgrid(o, o, indexing="ij"), axis=-1).reshape(-1, 2)
    off = off[np.hypot(off[:, 0], off[:, 1]) <= radius]
    H, W = image.values.shape

    def patches(grid, elements):
        rc = np.rint(image.uv_to_pixel(grid.uv[elements.validated])).astype(int)
        pix = rc[:, None, :] + off[None]
        inside = (pix[..., 0] >= 0) & (pix[..., 0] < H) & (pix[..., 1] >= 0) & (pix[..., 1] < W)
        pr, pc = np.clip(pix[..., 0], 0, H - 1), np.clip(pix[..., 1], 0, W - 1)
        ok = inside & image.covered[pr, pc]
        return np.where(ok, image.values[pr, pc], np.nan), ok

    return patches


def arbitrate_by_element(found, image):
    """Drop validated nodes whose element looks like another grid's element rather than their own.

    Every grid's consensus element is the per-pixel median of the descriptor
    over its validated nodes, on a disc of 0.45 x the shortest generator of
    all grids (so all compare on the same support); each node's patch is
    correlated (masked NCC over covered pixels) with every consensus. A node
    matching another grid's element better by `_ELEMENT_MARGIN` sits on that
    grid's pattern by coincidence of position (two lattices of similar
    spacing side by side) and is dropped; equally shaped elements of two
    lattices are left to the support arbitration.
    """
    if len(found) < 2:
        return found
    px = float(image.pixel_size)
    short = min(float(np.linalg.norm(g.generators, axis=1).min()) for g, _, _ in found)
    patches = _element_patches(image, max(2, int(np.ceil(0.45 * short / px))))
    data = [patches(g, e) for g, e, _ in found]
    with warnings.catch_warnings():  # offsets never covered are all-NaN columns: 0 below
        warnings.simplefilter("ignore", RuntimeWarning)
        templates = [np.nan_to_num(np.nanmedian(P, axis=0)) if len(P) else None for P, _ in data]
    drops = []
    for g, (_, elements, _) in enumerate(found):
        P, M = data[g]
        if not (len(P) and templates[g] is not None):
            drops.append(None)
            continue
        own = masked_correlation(P, M, templates[g])
        others = [masked_correlation(P, M, T) for h, T in enumerate(templates) if h != g and T is not None]
        other = np.max(others, axis=0)
        drops.append(_on_all_nodes(elements, other > own + _ELEMENT_MARGIN))
    return _drop_and_refit(found, drops)


def _lattice_residual(grid, uv):
    """Distance from each point to the nearest node of `grid`'s lattice, in shortest generators."""
    G = np.asarray(grid.generators, dtype=float)
    d = np.asarray(uv, dtype=float) - grid.origin
    ij = np.rint(np.linalg.solve(G.T, d.T).T)
    return np.linalg.norm(d - ij @ G, axis=1) / float(np.linalg.norm(G, axis=1).min())


def arbitrate_by_lattice(found):
    """Drop validated nodes, next to another grid, that its lattice places better than their own.

    Where two lattices of similar spacing meet, a grid may validate an
    element of its neighbour that lies near one of its own lattice points.
    For the nodes of grid g within 1.5 cells of a validated node of grid h:
    the node leaves g when h's lattice predicts its position better than
    g's does, or when its residual in g's lattice is an outlier among g's
    nodes (robust z-score above `_RESIDUAL_Z`). Grids left with fewer than
    two validated nodes are removed.
    """
    if len(found) < 2:
        return found
    nodes = [np.asarray(g.uv, float)[e.validated] for g, e, _ in found]
    drops = []
    for a, (grid, elements, _) in enumerate(found):
        uv = nodes[a]
        if len(uv) == 0:
            drops.append(None)  # no validated node: removed by the step below
            continue
        own = _lattice_residual(grid, uv)
        mad = 1.4826 * float(np.median(np.abs(own - np.median(own))))
        outlier = own > np.median(own) + _RESIDUAL_Z * max(mad, _RESIDUAL_FLOOR)
        drop = np.zeros(len(uv), bool)
        for b, (other, _, _) in enumerate(found):
            if b == a or len(nodes[b]) == 0:
                continue
            reach = 1.5 * float(np.linalg.norm(other.generators, axis=1).max())
            near = cKDTree(nodes[b]).query(uv)[0] <= reach
            drop |= near & ((_lattice_residual(other, uv) < own) | outlier)
        drops.append(_on_all_nodes(elements, drop))
    return _drop_and_refit(found, drops)


def _lattice_shares(found, image, inside):
    """``{g: share}``: the share of grid g's element matches near its nodes that lie on its lattice.

    Matches on another grid's elements, and within half the shortest
    generator of the domain border where `inside` (distance to it) is given,
    do not count.
    """
    shares = {}
    for g, (grid, elements, _) in enumerate(found):
        others = [e.label_image > 0 for h, (_, e, _) in enumerate(found) if h != g]
        if inside is not None:
            others.append(inside <= 0.5 * float(np.linalg.norm(grid.generators, axis=1).min()))
        exclude = np.any(others, axis=0) if others else None
        _, on = element_matches(image, grid, elements, exclude=exclude)
        shares[g] = float(np.mean(on)) if len(on) else 1.0
    return shares


def reject_chance_alignments(found, image, chart=False, stays=None):
    """Keep the grids whose lattice explains the elements around them; (kept, rejected ValidatedElements).

    Validation judges each node on its own cell; a cluster of elements that
    lines up by chance within an irregular pattern (the courses of a random
    bond) passes it. Such a cluster has the pattern's other elements next to
    it, off its lattice, while a lattice has its element at its lattice
    points only: a grid stays when at least :data:`MIN_LATTICE_SHARE` of its
    element's matches within a cell of its nodes lie on its lattice
    (:func:`regrid.validation.element_matches`; matches on another grid's
    elements do not count). Each element's ``info["lattice_share"]`` records
    the share; a rejected grid's ``reason`` says it. Rejecting a grid frees
    its elements, so the others are judged again until none is rejected.
    On a `chart` (a window of a band, a geodesic disc) the chart's border cuts
    elements in part: matches within half the shortest generator of the
    image's domain border do not count either. `stays`, a callable
    ``stays(grid, elements) -> bool``: the grids it holds for are kept
    whatever their share (a lattice over rows staggered unevenly, whose
    off-lattice matches are its rows' elements at their own phases, and
    which the frieze search then splits into those rows).
    """
    rejected = []
    inside = ndimage.distance_transform_edt(np.asarray(image.domain, bool)) * float(image.pixel_size) if chart else None
    while True:
        shares = _lattice_shares(found, image, inside)
        low = [g for g in shares if shares[g] < MIN_LATTICE_SHARE and not (stays and stays(*found[g][:2]))]
        if not low:
            break
        drop = min(low, key=lambda g: (shares[g], g))
        _, elements, _ = found.pop(drop)
        rejected.append(_by_chance(elements, shares[drop]))
    kept = [(grid, replace(elements, info={**elements.info, "lattice_share": shares[g]}), support)
            for g, (grid, elements, support) in enumerate(found)]
    return kept, rejected


def reject_unsplit(found, held):
    """``(kept, rejected ValidatedElements)``: the lattices of `found` whose grid is one of `held` (kept
    by :func:`reject_chance_alignments`' `stays` for the frieze search, under :data:`MIN_LATTICE_SHARE`)
    and that are lattices still after it are rejected as chance alignments after all."""
    low = [f for f in found if f[0].kind == "lattice" and any(f[0] is g for g in held)]
    why = (f"line up by chance: under {MIN_LATTICE_SHARE:.1%} of the places around them that look like "
           "their element lie on their lattice, and their rows are no friezes")
    return ([f for f in found if not any(f is g for g in low)],
            [replace(e, detected=False, reason=f"the {int(np.count_nonzero(e.validated))} validated elements {why}")
             for _, e, _ in low])


def _by_chance(elements, share):
    n = int(np.count_nonzero(elements.validated))
    why = (f"the {n} validated elements line up by chance: only {share:.0%} of the places "
           f"around them that look like their element lie on their lattice ({MIN_LATTICE_SHARE:.1%} needed)")
    return replace(elements, detected=False, reason=why, info={**elements.info, "lattice_share": share})
