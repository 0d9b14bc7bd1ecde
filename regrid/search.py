"""The multi-grid search on one flattened surface: one lattice hypothesis after another, each tried as a grid.

:class:`GridSearch` runs the steps in turn: the next hypothesis (an
accumulation image and generator search on what the grids found so far
leave of the surface), a grid tried from it (phase, refinement,
validation, tracking), once more confined to its region when it fails
there, and the grid taken (merged into an earlier grid of the same lattice,
its cells left out of the next searches). The grids it finds are then
arbitrated (:mod:`regrid.arbitration`) and their one-row lattices replaced
by friezes (:func:`with_friezes`).

A grid of the search is a ``(grid, elements, support)`` triple (see
:mod:`regrid.arbitration`).
"""

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .accumulation import N_REFERENCES, accumulation_image
from .arbitration import drop_nodes, fit_validated, independent, owned_pixels
from .autocorrelation import find_generators
from .frieze import find_friezes, one_row, row_generators
from .frieze_stacks import as_friezes, rows_of_stack, same_line, stacks_of
from .grid_geometry import lattice_index, local_lattice, node_generators, unit_edges
from .lattice import phase_offset, reduce_basis, same_lattice, sublattice
from .phase import select_phase
from .refinement import refine_grid
from .result import GridGenerators
from .validation import validate_elements

__all__ = ["GridSearch", "GridAttempt", "Support", "EXTRA_GRID_FACTOR", "grid_from", "track_beyond",
           "largest_piece", "merge_into", "continues", "indices_in", "offset_labels", "with_friezes", "reported_kinds",
           "masked", "resample_mask"]

#: A grid after the first needs this many times `min_elements` validated
#: elements (4 -> 8: more than a 2 x 3 block).
EXTRA_GRID_FACTOR = 2

#: Regional lattice hypotheses whose grid fails validation, after a first grid
#: was found, before the search for further grids stops (each failure leaves
#: its region out of the next search).
_MAX_FAILED = 2

#: A regional grid grows this many (longest) generators beyond its region.
_REACH = 1.0

#: A new grid continues an earlier one's lattice where its nodes within this
#: many (longest) generators of the earlier grid's nodes are read off it.
_CONTINUE_REACH = 2.5


@dataclass(frozen=True)
class GridAttempt:
    """A grid tried from one lattice hypothesis (:meth:`GridSearch.try_grid`).

    grid, elements : the grid and its validated elements; None when the
        refined generators are collinear.
    n_valid : int, validated nodes.
    failed : bool, fewer than the `need`ed nodes validated (or none at all).
    tracked : bool, the grid was followed node by node beyond its affine
        fit (:func:`track_beyond`).
    outside_2x : bool mask of the 2x pixels the attempt was confined away
        from; None when not confined.
    """

    grid: object
    elements: object
    n_valid: int
    failed: bool
    tracked: bool
    outside_2x: np.ndarray | None


class GridSearch:
    """The search for grids on one flattened surface's descriptor images (`image` and its 2x `image_2x`).

    `known`: a lattice already found in the same uv frame (another window
    of one flattening): no accumulation image or generator search, one grid
    from these. `chart`: the surface is one chart of a cover (lattice
    points beyond the image's extent do not count against a hypothesis).
    After :meth:`run`, ``found`` holds the grids in search order, ``first``
    the ``(accumulation, generators)`` of the first search (for figures)
    and ``reason`` why the search found nothing more.
    """

    def __init__(self, image, image_2x, *, patch, sigma, min_elements, max_grids, clock, progress,
                 chart=False, known=None):
        self.image, self.image_2x = image, image_2x
        self.patch, self.sigma = patch, sigma
        self.min_elements, self.max_grids = min_elements, max_grids
        self.clock, self.progress = clock, progress
        self.chart, self.known = chart, known
        self.found = []  # per grid: (grid, elements, support or None)
        self.first = None
        self.reason = ""
        self.taken = np.zeros(image_2x.values.shape, bool)  # 2x pixels owned by a grid found so far
        self.skipped = np.zeros(image_2x.values.shape, bool)  # regions whose lattice hypothesis failed
        self.n_failed = 0

    def run(self):
        """Search until `max_grids` grids, nothing left, or a stop; returns ``found``."""
        while len(self.found) < self.max_grids:
            hypothesis = self.next_hypothesis()
            if hypothesis is None:
                break
            accumulation, generators, taken_1x = hypothesis
            if not generators.detected:
                self.reason = self.reason or generators.reason or "no lattice in the autocorrelation"
                break
            # a further search runs on what is left (a multiple comparison over
            # fragments of the surface): its grid must show twice the elements
            need = self.min_elements if not self.found else EXTRA_GRID_FACTOR * self.min_elements
            # a regional lattice with another one beside it is looked for only
            # where its references support it (and a cell beyond): elsewhere a
            # neighbour of similar spacing would pass validation node by node
            confine = generators.crowded
            attempt = self.try_grid(generators, taken_1x, need, confine=confine)
            region = generators.region
            if attempt.failed and not confine and region is not None and region.any():
                attempt = self.retry_confined(generators, taken_1x, need)
            if attempt.failed:
                if not self.record_failure(generators, attempt, need):
                    break
                continue
            if not self.take(accumulation, generators, attempt):
                break
        return self.found

    def next_hypothesis(self):
        """``(accumulation, generators, taken_1x)`` on the surface left; None when nothing is left.

        `taken_1x`: the pixels of `image` taken by the grids so far (None
        before the first). The regions of failed hypotheses are left out of
        the search too.
        """
        image, image_2x, taken, skipped = self.image, self.image_2x, self.taken, self.skipped
        frac = len(self.found) / self.max_grids
        taken_1x = resample_mask(taken, image_2x, image) if taken.any() else None
        if skipped.any():
            region = resample_mask(taken | skipped, image_2x, image)
        else:
            region = taken_1x
        if region is not None and not np.any(image.domain & ~region):
            return None
        left = None if region is None else image.domain & ~region
        # a residual gets references in proportion to the surface left (at
        # least a third of the default), at the same reference density
        n_refs = N_REFERENCES if left is None else int(max(
            N_REFERENCES // 3, round(N_REFERENCES * left.sum() / max(image.domain.sum(), 1))))
        # the residual surface alone: patches near a found grid do not see its elements
        if self.known is not None:
            accumulation, generators = None, _given_lattice(self.known)
        else:
            accumulation = accumulation_image(masked(image, region), patch=self.patch, sigma=self.sigma,
                                              n_references=n_refs, region=None if region is None else ~region)
            self.clock.lap("accumulation")
            generators = find_generators(accumulation, image_shape=image.values.shape, clip_to_overlap=self.chart)
            self.clock.lap("generators")
        if self.first is None:
            self.first = (accumulation, generators)
        self.progress(0.75 + 0.2 * frac, f"grid {len(self.found) + 1}: generators")
        return accumulation, generators, taken_1x

    def try_grid(self, generators, taken_1x, need, *, confine):
        """A :class:`GridAttempt` from `generators` on the surface not taken (and, when `confine`, within
        a cell of the hypothesis' region); a grid that validates is then tracked beyond its affine fit."""
        image, image_2x, taken = self.image, self.image_2x, self.taken
        outside = _beyond_reach_of_region(generators, image) if confine else None
        outside_2x = None if outside is None else resample_mask(outside, image, image_2x)
        work_1x = masked(image, _union(taken_1x, outside))
        work_2x = masked(image_2x, _union(taken if taken.any() else None, outside_2x))
        grid, elements = grid_from(work_1x, work_2x, generators, self.clock)
        n_valid = 0 if grid is None else int(np.count_nonzero(elements.validated))
        failed = grid is None or not elements.detected or n_valid < need
        tracked = False
        if not failed:
            # a near-regular lattice drifts away from the affine lattice
            # of its refinement and out of the region whose references
            # support its median lattice: track it from its elements
            grid, elements, tracked = track_beyond(masked(image_2x, taken if taken.any() else None), grid,
                                                   elements, self.clock)
            n_valid = int(np.count_nonzero(elements.validated))
        return GridAttempt(grid, elements, n_valid, failed, tracked, outside_2x)

    def retry_confined(self, generators, taken_1x, need):
        """The attempt once more within a cell of the hypothesis' region.

        A regional lattice that fails over the whole surface is tried once
        more where its references support it: another pattern's elements
        elsewhere can mislead its phase and refinement (two small lattices
        of one stamp kind side by side).
        """
        return self.try_grid(generators, taken_1x, need, confine=True)

    def record_failure(self, generators, attempt, need):
        """Note why `attempt` failed; whether the search goes on (its region left out of the next one).

        After a grid was found, a regional hypothesis that fails leaves its
        region out of the next search (another lattice may stand beside
        it); a failure before any grid, on the whole surface, or a third
        one, ends the search.
        """
        if attempt.grid is None:
            why = "the refined generators are collinear"
        else:
            why = (attempt.elements.reason
                   or f"only {attempt.n_valid} structural elements validated (at least {need} needed)")
        self.reason = self.reason or why
        self.n_failed += 1
        if not self.found or generators.region is None or self.n_failed > _MAX_FAILED:
            return False
        self.skipped |= resample_mask(generators.region, self.image, self.image_2x)
        return True

    def take(self, accumulation, generators, attempt):
        """Add the attempt's grid to ``found`` (or merge it into an earlier one); whether the search goes on.

        The grid's cells are taken out of the next searches: all of them
        when it grew within reach of its region, else those in the region
        its references support (nodes validated by coincidence on another
        pattern leave that pattern to the next search); nodes taken on
        another pattern lose the arbitrations. A grid tracked node by node
        beyond its region owns the cells it reached. A lattice over the
        whole surface ends the search.
        """
        grid, elements = attempt.grid, attempt.elements
        support = Support.of(generators, accumulation, self.image, self.image_2x)
        if merge_into(self.found, grid, elements, support) is None:
            self.found.append((grid, elements, support))
        if generators.full_support:
            # the lattice covers the surface: nothing is left to search, and no pixel
            # to take (every window searched with a band's lattice ends here)
            return False
        owned = owned_pixels(self.image_2x, grid, elements)
        whole = attempt.outside_2x is not None or support is None or attempt.tracked
        self.taken |= owned if whole else owned & support.mask
        self.progress(0.75 + 0.2 * len(self.found) / self.max_grids,
                      f"grid {len(self.found)}: {attempt.n_valid} elements")
        return True


def _given_lattice(known):
    """The hypothesis of a lattice already found in the same uv frame: its generators over the whole surface.

    Only the vectors, confidence and autocorrelation of `known` are kept:
    no region, support or crowding of the search that found it.
    """
    return GridGenerators(vectors=known.vectors, confidence=known.confidence, detected=known.detected,
                          reason=known.reason, autocorrelation=known.autocorrelation, full_support=True)


def grid_from(image, image_2x, generators, clock):
    """Phase, refinement and validation for `generators`; (grid, elements), or (None, None).

    When the generators fitted to the validated nodes differ from the
    autocorrelation's by more than 0.5 % (a small or partial region gives
    a coarse estimate, and refinement then drifts over the cells far from
    the phase origin), the three steps run once more from the fitted ones.
    """
    for attempt in range(2):
        grid = select_phase(image, generators)
        clock.lap("phase")
        # (the lattice is tracked beyond the affine fit from the validated
        # nodes only, see track_beyond: a node the affine stages lost is
        # not tracked from unvalidated neighbours)
        grid = refine_grid(image_2x, grid, track=False)
        clock.lap("refinement")
        if not independent(grid.generators):
            return None, None
        elements = validate_elements(image_2x, grid)
        grid = fit_validated(grid, elements)
        clock.lap("validation")
        G0 = np.asarray(generators.vectors, dtype=float)
        change = np.abs(np.asarray(grid.generators) - G0).max() / np.linalg.norm(G0, axis=1).min()
        if attempt or not elements.detected or change <= 0.005:
            break
        generators = replace(generators, vectors=reduce_basis(grid.generators))
    return grid, elements


def track_beyond(image_2x, grid, elements, clock):
    """`grid` followed node by node over `image_2x` from its validated nodes; (grid, elements, tracked).

    The refinement tracks the lattice outwards (:func:`regrid.refine_grid`)
    from the largest piece of validated nodes joined by lattice steps
    (:func:`largest_piece`); the tracked grid replaces the input
    (``tracked`` True) when more of its nodes validate.
    """
    ok = np.asarray(elements.validated, bool)
    seed = largest_piece(grid, ok)
    start = replace(grid, ij=np.asarray(grid.ij)[seed], uv=np.asarray(grid.uv)[seed],
                    score=np.asarray(elements.score, float)[seed], edges=np.zeros((0, 2), np.int64))
    tracked = refine_grid(image_2x, start, reliable=True)
    clock.lap("refinement")
    if not independent(tracked.generators):
        return grid, elements, False
    tracked_elements = validate_elements(image_2x, tracked)
    clock.lap("validation")
    if not tracked_elements.detected or np.count_nonzero(tracked_elements.validated) <= ok.sum():
        return grid, elements, False
    return fit_validated(tracked, tracked_elements), tracked_elements, True


def largest_piece(grid, validated):
    """Mask of the largest set of validated nodes joined by unit lattice steps of about one generator.

    An affine lattice laid over a pattern that drifts matches it again
    where it has slipped by a whole row: those nodes validate, but with
    indices one row off. Tracking starts from the largest joined piece and
    reaches the others node by node, with their right indices.
    """
    validated = np.asarray(validated, bool)
    rows = np.flatnonzero(validated)
    if len(rows) < 3:
        return validated
    ij = np.asarray(grid.ij, np.int64)[rows]
    uv = np.asarray(grid.uv, float)[rows]
    G = np.asarray(grid.generators, float)
    E = unit_edges(ij)
    if len(E) == 0:
        return validated
    step = ij[E[:, 1]] - ij[E[:, 0]]
    d = (uv[E[:, 1]] - uv[E[:, 0]]) - step @ G
    E = E[np.linalg.norm(d, axis=1) <= 0.3 * float(np.linalg.norm(G, axis=1).min())]
    A = coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(len(rows), len(rows)))
    _, comp = connected_components(A, directed=False)
    big = np.bincount(comp).argmax()
    out = np.zeros_like(validated)
    out[rows[comp == big]] = True
    return out if out.sum() >= 3 else validated


@dataclass(frozen=True)
class Support:
    """Where a regional generator search found its lattice: a pixel mask and per-reference support."""

    mask: np.ndarray  # (H, W) bool over the 2x image
    refs_uv: np.ndarray  # (k, 2) reference patch centres
    values: np.ndarray  # (k,) their support (hit fraction on - off the lattice)
    spacing: float  # the references' spacing (uv units)

    @classmethod
    def of(cls, generators, accumulation, image, image_2x):
        """The support of a regional search, or None when the whole surface supports the lattice."""
        region = generators.region
        if region is None:
            return None
        refs_uv = image.pixel_to_uv(np.asarray(accumulation.references, dtype=float))
        spacing = float(np.median(cKDTree(refs_uv).query(refs_uv, k=2)[0][:, 1])) if len(refs_uv) > 1 else 0.0
        return cls(resample_mask(region, image, image_2x), refs_uv,
                   np.asarray(generators.support, dtype=float), spacing)

    def at(self, uv):
        """Support of the nearest reference to each point (NaN beyond 1.5 reference spacings)."""
        d, k = cKDTree(self.refs_uv).query(np.asarray(uv, dtype=float))
        return np.where(d <= 1.5 * self.spacing, self.values[np.minimum(k, len(self.values) - 1)], np.nan)

    def union(self, other):
        return Support(self.mask | other.mask, np.r_[self.refs_uv, other.refs_uv],
                        np.r_[self.values, other.values], max(self.spacing, other.spacing))


def _beyond_reach_of_region(generators, image):
    """Pixels of `image` farther than `_REACH` cells from the region of a regional search; None without one."""
    region = generators.region
    if region is None or not region.any():
        return None
    reach = _REACH * float(np.linalg.norm(generators.vectors, axis=1).max()) / image.pixel_size
    return ndimage.distance_transform_edt(~region) > reach


def _union(a, b):
    """The union of two optional masks (None: empty)."""
    if a is None or b is None:
        return b if a is None else a
    return a | b


def masked(image, taken):
    """`image` with the pixels in `taken` removed from the surface (outside the domain)."""
    if taken is None or not taken.any():
        return image
    covered = image.covered & ~taken
    domain = image.domain & ~taken
    return replace(image, values=np.where(covered, image.values, 0.0), covered=covered, domain=domain,
                   hole=(domain & ~covered).astype(np.float64), face=np.where(covered, image.face, -1))


def resample_mask(mask, source, target):
    """A pixel mask of the image `source` on the pixels of `target` (nearest pixel centre in uv)."""
    H, W = target.values.shape
    rr, cc = np.mgrid[0:H, 0:W]
    rc = np.rint(source.uv_to_pixel(target.pixel_to_uv(np.c_[rr.ravel(), cc.ravel()]))).astype(int)
    inside = np.all((rc >= 0) & (rc < np.array(mask.shape)), axis=1)
    out = np.zeros(H * W, bool)
    out[inside] = mask[rc[inside, 0], rc[inside, 1]]
    return out.reshape(H, W)


def continues(old, mine, grid, elements):
    """Whether `grid` is the same lattice and phase as `old` (its validated nodes `mine`).

    Same generators (within 3 % and 2 degrees), or a sublattice, and an
    origin offset within a quarter cell of a lattice vector. A near-regular
    lattice drifts by more than that across the surface, so where the new
    grid's validated nodes come within :data:`_CONTINUE_REACH` cells of the
    old grid's, they are compared with the old grid's local lattice there
    instead (the median of the nearest old nodes' own generators, and each
    new node's offset from the lattice point the old nodes predict).
    """
    G_old = np.asarray(old.generators, float)
    same = lambda A: same_lattice(A, grid.generators) or sublattice(grid.generators, A)  # noqa: E731
    new = np.asarray(grid.uv, float)[np.asarray(elements.validated, bool)]
    ij_o, uv_o = np.asarray(old.ij)[mine], np.asarray(old.uv, float)[mine]
    if len(new) and len(uv_o) >= 3:
        d, k = cKDTree(uv_o).query(new)
        near = d <= _CONTINUE_REACH * float(np.linalg.norm(G_old, axis=1).max())
        if near.any():
            B = node_generators(ij_o, uv_o, G_old)[k[near]]
            if not same(np.median(B, axis=0)):
                return False
            at, _ = local_lattice(lattice_index(new[near], ij_o, uv_o, G_old), ij_o, uv_o)
            frac = np.linalg.solve(np.transpose(B, (0, 2, 1)), (new[near] - at)[..., None])[..., 0]
            return bool(np.median(np.abs(np.nan_to_num(frac, nan=1.0)).max(axis=1)) <= 0.25)
    if not same(G_old):
        return False
    return bool(np.max(np.abs(phase_offset(G_old, old.origin, grid.origin))) <= 0.25)


def indices_in(old, mine, grid, elements):
    """The lattice indices of `grid`'s nodes in `old`'s lattice (its validated nodes `mine`).

    Where the two grids meet, each new node is read off the old grid's
    local lattice (:func:`regrid.grid_geometry.lattice_index`); the integer
    change of basis and shift those readings fit then carries the new
    grid's own indices over, so a node far from the old grid keeps its place
    in its own grid (one affine lattice, or a local one extrapolated over
    several cells, slips by rows on a lattice that drifts). Without three
    such readings off one line, or when they fit no unimodular change, each
    node is read off the old grid's local lattice.
    """
    ij_o, uv_o = np.asarray(old.ij)[mine], np.asarray(old.uv, float)[mine]
    read = lattice_index(grid.uv, ij_o, uv_o, old.generators)
    new_ij = np.asarray(grid.ij, np.int64)
    ok = np.asarray(elements.validated, bool)
    if len(uv_o) < 3 or ok.sum() < 3:
        return read
    d, _ = cKDTree(uv_o).query(np.asarray(grid.uv, float))
    near = ok & (d <= _CONTINUE_REACH * float(np.linalg.norm(old.generators, axis=1).max()))
    X = np.c_[new_ij[near], np.ones(int(near.sum()))].astype(float)
    if near.sum() < 3 or np.linalg.matrix_rank(X) < 3:
        return read
    M, *_ = np.linalg.lstsq(X, read[near].astype(float), rcond=None)
    U = np.rint(M[:2]).astype(np.int64)  # ij_old = ij_new @ U + t
    if abs(round(float(np.linalg.det(U)))) != 1:
        return read
    t = np.rint(np.median(read[near] - new_ij[near] @ U, axis=0)).astype(np.int64)
    if np.mean(np.all(new_ij[near] @ U + t == read[near], axis=1)) < 0.5:
        return read
    return new_ij @ U + t


def merge_into(found, grid, elements, support):
    """Merge a new grid into an earlier one of the same lattice and phase; its index or None.

    One lattice split by a gap is one grid (see :func:`continues`). A new
    grid whose lattice lies in an earlier one's (a sparser reading of the
    same pattern, e.g. its remnant at a region's border read with a
    generator five cells long) merges into it the same way.
    """
    for g, (old, old_el, old_support) in enumerate(found):
        mine = np.asarray(old_el.validated, bool)
        if not continues(old, mine, grid, elements):
            continue
        ij_new = indices_in(old, mine, grid, elements)
        # a node the earlier grid already validated is not added twice
        have = {tuple(x) for x in old.ij[old_el.validated].tolist()}
        elements = drop_nodes(elements, np.array([tuple(x) in have for x in ij_new.tolist()], bool))
        ij = np.r_[old.ij, ij_new]
        n_old = len(old.ij)
        merged_grid = replace(
            old, ij=ij, uv=np.r_[old.uv, grid.uv], score=np.r_[old.score, grid.score],
            edges=np.r_[old.edges, np.asarray(grid.edges, np.int64).reshape(-1, 2) + n_old],
            confidence=max(old.confidence, grid.confidence))
        n_lab = int(np.count_nonzero(old_el.validated))
        new_el = offset_labels(elements, n_lab)
        merged_el = replace(
            old_el, label_image=np.where(new_el.label_image > 0, new_el.label_image, old_el.label_image),
            validated=np.r_[old_el.validated, new_el.validated],
            node_label=np.r_[old_el.node_label, new_el.node_label],
            score=np.r_[old_el.score, new_el.score])
        union = None if old_support is None or support is None else old_support.union(support)
        found[g] = (fit_validated(merged_grid, merged_el), merged_el, union)
        return g
    return None


def offset_labels(elements, offset):
    """`elements` with every element label shifted by `offset` (labels unique across grids)."""
    if offset == 0:
        return elements
    return replace(elements, label_image=np.where(elements.label_image > 0, elements.label_image + offset, 0),
                   node_label=np.where(elements.node_label > 0, elements.node_label + offset, 0).astype(np.int32))


def with_friezes(found, image_2x, first, kinds, reason, min_elements, max_grids, *, row_min_elements=None):
    """`found` with its one-row "lattices" replaced by the friezes found beside the lattices; and the reason.

    A lattice grid whose validated nodes hold no two parallel rows of two
    neighbours (:func:`regrid.frieze.one_row`) is a row with a spurious
    second generator: it is dropped, and its generators join the candidates
    of the frieze search (:func:`regrid.frieze.find_friezes`) on the
    pixels no lattice kept owns. Lattices over rows staggered unevenly
    (:func:`regrid.frieze_stacks.stacks_of`: one lattice's rows, or those of
    lattices side by side along one generator; or a lattice beside a row
    staggered from its rows, ``FriezeSearch.stacked``) are searched as
    friezes too, on their cells; the friezes replace them when they hold half their
    elements (:func:`regrid.frieze_stacks.as_friezes`); a lattice over the whole surface
    (``full_support``) leaves no search. At most `max_grids` grids in all
    (:func:`reported_kinds` then keeps the kinds asked for). Where no row
    of a stack validates on its own, a stack whose own rows are staggered
    unevenly is split into its rows of `row_min_elements` (default
    `min_elements`) or more (:func:`_split_stacks`): the stack met
    `min_elements` as a whole.
    """
    row_min = min_elements if row_min_elements is None else row_min_elements
    kinds = kinds.split(",")
    rows = [f for f in found if one_row(f[0], f[1].validated)]
    found = [f for f in found if not any(f is r for r in rows)]
    # a lattice over rows staggered unevenly, with the lattices of its rows' generator beside it, is searched
    # again as friezes (its cells free, no row continues it)
    order = list(found)
    stacks = stacks_of(found) if "frieze" in kinds else []
    found = [f for f in found if not any(f is r for r in stacks)]
    accumulation, generators = first
    covered = bool(found) and generators is not None and generators.full_support
    if "frieze" in kinds and not covered:
        candidates = [np.asarray(g.generators, float) for g, _, _ in rows]
        if generators is not None and np.all(np.isfinite(generators.vectors)):
            candidates.append(np.asarray(generators.vectors, float))
        candidates.append(row_generators(accumulation))
        while True:
            owned = [owned_pixels(image_2x, g, e) for g, e, _ in found]
            search = find_friezes(image_2x, np.concatenate(candidates), exclude=np.any(owned, axis=0) if owned else None,
                                  lattices=[(g, e) for g, e, _ in found], min_elements=min_elements)
            if not search.stacked:
                break
            # a row staggered from the rows of a lattice beside it: that lattice is a stack too, searched again
            late = [found[k] for k in search.stacked]
            stacks += late
            found = [f for f in found if not any(f is r for r in late)]
        friezes = [(g, e, None) for g, e in search.grids]
        kept, friezes = as_friezes(stacks, friezes)
        kept, split = _split_stacks(kept, row_min, friezes)
        found = [f for f in order if any(f is k for k in found + kept)] + friezes + split
        if not found:
            reason = f"{reason}; {search.reason}" if reason else search.reason
    else:
        stacks, split = _split_stacks(stacks, row_min)
        found = [f for f in order if any(f is k for k in found + stacks)] + split
        if rows and not found:
            reason = "the only lattice found is one row of elements (a frieze; friezes are not searched)"
    return found[:max_grids], reason


def _split_stacks(stacks, min_elements, friezes=()):
    """``(lattices kept, friezes)``: the `stacks` whose own rows are staggered unevenly are their rows
    (:func:`regrid.frieze_stacks.rows_of_stack`), the rest stay lattices. This follows the frieze search
    of their cells, where no row of theirs validated on its own: elements packed so densely (a keyboard's
    keys) that none stands out from its surround. A row on the line of one of `friezes` (found by that
    search, perhaps at another phase: on keys packed edge to edge the gaps between them repeat as the
    keys do) is that frieze and is left out."""
    beside = [(g, e) for g, e, _ in friezes]
    split = [rows_of_stack(f[0], f[1], min_elements) for f in stacks]
    rows = [(g, e, None) for pieces in split for g, e in pieces or ()
            if not any(same_line((g, e), other) for other in beside)]
    return [f for f, pieces in zip(stacks, split) if not pieces], rows


def reported_kinds(found, kinds, reason):
    """`found` without its lattices unless `kinds` asks for them (they are searched all the same: a frieze
    or rotational grid never takes a lattice's cells); and the reason."""
    if "lattice" in kinds.split(","):
        return found, reason
    found = [f for f in found if f[0].kind != "lattice"]
    return found, reason if found else "; ".join(x for x in (reason, "lattices are not reported (kinds)") if x)


