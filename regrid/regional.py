"""The regional generator search: each lattice hypothesis searched again on the references that support it.

The whole-image search (:func:`regrid.autocorrelation.find_generators`,
Notes 1-5) sees one lattice; a surface holding two patterns side by side,
or a pattern over part of it, gives it a blend or a weak lattice. Here
each hypothesis (the whole-image search's best bases, then those the
references' own repeats agree on) keeps the reference patches that its
translates repeat (:func:`regrid.repeats.reference_support`) and is
searched again on the accumulation of those references alone, within
their region (Note 6). The search itself is passed in (``search(accumulation)
-> GridGenerators``), so this module knows only the hypotheses.
"""

from dataclasses import replace

import numpy as np

from .accumulation import accumulate_references
from .lattice import same_lattice, sublattice
from .repeats import (MIN_SUPPORTERS, SUPPORT_CONTRAST, ReferenceCells, reference_bases, reference_support,
                      split_supporters)

__all__ = ["regional_search"]

#: Candidate bases (best first) whose supporting references are searched again.
_REGIONAL_BASES = 3
#: Confidence above which the references' own hypotheses are not needed.
_CONFIDENT = 0.6
#: A confidently detected lattice that this fraction of the decided references
#: supports covers the surface: no regional search, and no further grid is searched.
_FULL_SUPPORT = 0.9


def regional_search(accumulation, best, image_shape, search, *, min_length):
    """The whole-image result `best` searched again per hypothesis on its supporting references (Note 6).

    For each candidate basis, the reference patches whose own lattice
    translates repeat them are kept, and the search runs again on the
    accumulation image of those references alone (the pattern's region).
    A confident lattice that nearly every reference supports covers the
    surface (``full_support``); the winner is marked ``crowded`` when
    another pattern stands beside it.
    """
    refs = accumulation.references
    shape = tuple(image_shape) if image_shape is not None else tuple(refs.max(axis=0) + 1)
    search = _RegionSearches(accumulation, search)
    if best.detected and best.confidence >= _CONFIDENT:
        # a confident lattice over (nearly) the whole surface: no region to search apart
        support = reference_support(accumulation.similarity, best.vectors_px, adaptive=True)
        decided = np.isfinite(support)
        keep = support >= SUPPORT_CONTRAST
        if decided.any() and keep[decided].mean() >= _FULL_SUPPORT:
            return replace(best, support=support, supporters=keep, region=None, full_support=True)
    cells = ReferenceCells(accumulation, shape)  # each hypothesis' region: the pixels of its references
    best, lattices = _best_hypothesis(accumulation, best, cells, search, min_length)
    if not best.detected:
        best = _local_search(accumulation, cells, best, search)
    if best.detected and best.local:
        # a lattice that holds only locally: searched for within its tile
        # first (and tracked beyond it by the refinement)
        best = replace(best, crowded=True)
    elif best.detected and best.supporters is not None:
        best, more = _check_split(accumulation, best, cells, search)
        # another lattice (not a sub- or superlattice of this one) found beside
        # it in this search: its neighbourhood is crowded
        crowded = any(not _nested(v, best.vectors) for v in lattices + more)
        best = replace(best, crowded=crowded)
    return best


def _best_hypothesis(accumulation, best, cells, search, min_length):
    """The most confident regional result over the hypotheses, and every detected candidate's generators.

    Hypotheses: the best bases of the whole-image search, then (unless a
    confident lattice is already in hand) those the references' own
    repeats agree on. A hypothesis that is not confident also has its
    supporters' groups searched (:func:`regrid.repeats.split_supporters`).
    """
    sim = accumulation.similarity
    tried = []
    lattices = []  # every detected candidate's generators
    queue = list(best.bases)[:_REGIONAL_BASES]
    own_done = False
    while True:
        if not queue:
            # then hypotheses from the references' own repeats, unless a
            # confident lattice is already in hand
            if own_done or (best.detected and best.confidence >= _CONFIDENT):
                break
            queue, own_done = reference_bases(sim, min_length, max_bases=_REGIONAL_BASES), True
            if not queue:
                break
        basis = queue.pop(0)
        support = reference_support(sim, basis)
        keep = support >= SUPPORT_CONTRAST
        if keep.sum() < MIN_SUPPORTERS or any(np.array_equal(keep, t) for t in tried):
            continue
        tried.append(keep)
        undecided = ~np.isfinite(support)
        cand = _regional(keep, undecided, cells, best, search, support)
        lattices += [cand.vectors] if cand.detected else []
        if _better(cand, best):
            best = cand
        if cand.confidence < _CONFIDENT:
            # one hypothesis may stand for two neighbouring lattices of similar
            # spacing: search the groups of supporters that fit different ones
            for sub in split_supporters(sim, basis, keep):
                if any(np.array_equal(sub, t) for t in tried):
                    continue
                tried.append(sub)
                cand = _regional(sub, undecided & ~keep, cells, best, search, support, split=True)
                lattices += [cand.vectors] if cand.detected else []
                if _better(cand, best):
                    best = cand
    return best, lattices


def _nested(a, b):
    """Whether the lattices of bases `a` and `b` are the same, or one contains the other."""
    return same_lattice(a, b) or sublattice(a, b) or sublattice(b, a)


def _check_split(accumulation, best, cells, search):
    """`best`, or the best lattice of its supporters' groups when they hold two different lattices.

    Returns the chosen result and the generators every group detected.

    A confident lattice's supporters may still stand for two neighbouring
    lattices of similar spacing (each supports the other within a few
    cells). Its supporters are grouped by their own fitted bases; when the
    groups' searches find lattices that differ from `best`'s, its region
    mixes two patterns, and the most confident group result (with its own
    region) replaces it.
    """
    support = best.support
    keep = best.supporters
    groups = split_supporters(accumulation.similarity, best.vectors_px, keep)
    if not groups:
        return best, []
    undecided = ~np.isfinite(support) & ~keep
    cands = [_regional(sub, undecided, cells, best, search, support, split=True)
             for sub in groups]
    cands = [c for c in cands if c.detected]
    found = [c.vectors for c in cands]
    if not any(not same_lattice(c.vectors, best.vectors) for c in cands):
        return best, found  # one lattice (its groups differ by distortion only)
    return max(cands, key=lambda c: c.confidence), found


def _regional(keep, undecided, cells, whole, search, support, split=False):
    """The generator search on the accumulation of the references `keep` alone, within their region.

    The region: pixels nearest to a kept reference, or to an undecided one
    (whose translates mostly fall off the surface, e.g. at a hole). When
    every reference is kept, the whole-image result `whole` stands. `split`
    marks a group of a split hypothesis (``split``): another lattice
    of similar spacing stands beside its region. `cells`: the image's
    pixels by nearest reference (:class:`regrid.repeats.ReferenceCells`);
    `search`: a :class:`_RegionSearches`.
    """
    region = None if keep.all() else cells.region(keep | undecided)
    cand = whole if region is None else search(keep, region)
    return replace(cand, support=support, supporters=keep, region=region, split=split)


class _RegionSearches:
    """``search(keep, region)``: the generator search on the accumulation of the references `keep` within
    `region`, each pair searched once.

    The hypotheses of one regional search meet the same references and
    region again (a group of a split hypothesis that equals another's
    supporters, or hypotheses whose undecided references differ only
    outside the region): tyre_family seed 0 (50K), 5 of its charts' 50
    searches were repeats. A repeat returns the same (frozen) result.
    """

    def __init__(self, accumulation, search):
        self.accumulation, self.search = accumulation, search
        self.done = {}

    def __call__(self, keep, region):
        key = (np.asarray(keep, bool).tobytes(), np.asarray(region, bool).tobytes())
        if key not in self.done:
            self.done[key] = self.search(accumulate_references(self.accumulation, keep, region=region))
        return self.done[key]


#: Tiles of the local search: this many along the longer side of the image,
#: at half-tile steps.
_LOCAL_TILES = 3
#: The local search tries the tiles holding the most references, at most this many.
_LOCAL_TRIES = 6


def _local_search(accumulation, cells, best, search):
    """The generator search on square tiles of the image when no lattice holds over all of it.

    A near-regular pattern whose lattice turns or stretches across the
    surface (the rows of a tapered wall, developed, are arcs) smears every
    peak of the whole-image accumulation but the central one; within a
    tile of a third of the image the lattice changes little. The
    references within each tile (tiles of a third of the longer side, at
    half-tile steps, the :data:`_LOCAL_TRIES` holding most references) are
    searched on their own (:func:`_regional`); the most confident result
    is marked ``local``, its tile's references its supporters.
    """
    refs = np.asarray(accumulation.references, float)
    shape = cells.shape
    side = max(shape) / _LOCAL_TILES
    if len(refs) < MIN_SUPPORTERS or side <= 0:
        return best
    starts = [np.arange(0.0, max(n - side, 0.0) + 0.5 * side, 0.5 * side) for n in shape]
    tiles = []
    for r0 in starts[0]:
        for c0 in starts[1]:
            keep = ((refs[:, 0] >= r0) & (refs[:, 0] < r0 + side) & (refs[:, 1] >= c0) & (refs[:, 1] < c0 + side))
            if keep.sum() >= MIN_SUPPORTERS and not keep.all():
                tiles.append(keep)
    tiles.sort(key=lambda k: -int(k.sum()))
    none = np.zeros(len(refs), bool)
    for keep in tiles[:_LOCAL_TRIES]:
        cand = _regional(keep, none, cells, best, search, keep.astype(float))
        if _better(cand, best):
            best = replace(cand, local=True)
    return best


def _better(a, b):
    """Whether generator result `a` beats `b`: detected first, then coherent over the whole accumulation
    (not near-regular), then confidence."""
    return (bool(a.detected), not a.near_regular, a.confidence) > (bool(b.detected), not b.near_regular, b.confidence)
