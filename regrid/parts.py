"""Rows of repeated parts: alike thin members standing on a body (a file sorter's dividers, a fence's posts).

The descriptor of the paper is relief: the height of the surface over its
smoothed self. A part that stands far off the surface (a divider, a post, a
fin, a handle) is no relief but a piece of the object of its own, and the
flattening of a surface carrying several such parts is a poor one (each is a
handle or a tall bump). :func:`find_part_rows` finds a row of them from
the solid's thickness instead, with no flattening:

1. thickness: each vertex's distance to the opposite side of the solid,
   along its inward normal (:func:`thickness`; a ray marched in steps of a
   fifth, hit where the nearest vertex to the ray's tip lies within a mean
   edge and faces the other way, the thickness where the ray crosses that
   vertex's tangent plane); a vertex of an open sheet has none
   (``inf``); on a mesh of over :data:`MAX_MARCHED` vertices that many
   are marched and the others take their nearest marched vertex's;
2. thin and thick: Otsu's threshold on the log thickness of the vertices
   that have one, and the two thresholds of its three-class form; a
   threshold splits off thin parts when the median thickness below it is
   at most :data:`THIN_RATIO` of the median above it, and steps 3-6 run
   for each such threshold (the longest row wins, then the most confident);
3. body and parts: the body is every connected thick region of at least
   :data:`BODY_SHARE` of the largest one's vertices; the parts are the
   connected components of the rest (a thin post with its thick cap), at
   least :data:`MIN_PART_VERTICES` vertices each;
4. alike parts: area and the three extents of the principal axes within
   :data:`ALIKE` of those of one part (a group per part);
5. feet: each part's foot is the mean of the body vertices beside it (an
   edge away, or within two mean edges for a part that only touches the
   body), moved to the nearest body vertex; a part with no foot is not
   standing on the body and is left out;
6. rows: geodesic distances between the feet over the surface; chains of
   feet one pitch apart (within :data:`ROW_GAP` of it, so a near-regular
   row holds), each step continuing the row straight on (the chain's
   geodesic distances are the sums of its gaps, within :data:`ROW_STRAIGHT`
   of a pitch: a ring of parts about a centre is no row); the longest
   chain of at least `min_elements` feet is the frieze, and the longest
   chain of the parts left is the next (a rack's second row of posts at
   its own pitch), until no chain of `min_elements` is left. Before the
   rows, a group of alike parts whose feet all stand in rings about one
   centre (each on a circle in their best plane, at equal angles, the
   geodesic gaps between neighbours even; 5-64 per ring,
   :data:`RING_ORDERS`; :func:`regrid.part_rings.feet_rings`) is a
   rotational grid, concentric rings of one order one grid: ``ij = [k,
   ring]`` in angle order, rings inner first, uv the feet's plane
   coordinates about the centre, the order the count per ring. Then, before the
   rows too, a group whose feet stand on one 2D lattice (a rack of posts
   in rows and columns, :func:`regrid.part_lattice.feet_lattice`) is a
   lattice: a true lattice of parts is never reported as its rows.

The frieze's nodes are the feet, ``ij = [i, 0]`` in row order, its uv the
distance along the row (``i`` pitches from the first, measured), its
generator ``[pitch, 0]`` with the pitch the median gap; a part's vertices
carry its element's label. Node scores say how alike a part is to the
median part (1 is identical), the confidence is their median times the
row's evenness (1 minus the largest gap deviation over :data:`ROW_GAP`).
"""

from dataclasses import dataclass, replace

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from . import mesh as _mesh
from .frieze_rows import FRIEZE_MIN_ELEMENTS
from .geodesics import geodesic_distances
from .part_lattice import feet_lattice
from .part_rings import RING_ORDERS, feet_rings
from .result import Grid, ValidatedElements

__all__ = ["ALIKE", "BODY_SHARE", "MAX_MARCHED", "MIN_PART_VERTICES", "RING_ORDERS", "ROW_GAP", "ROW_STRAIGHT",
           "THIN_RATIO", "PartRow", "find_part_rows", "thickness"]

#: The thin class's median thickness is at most this share of the thick class's (a file sorter's
#: dividers: 0.26 of its base, ``../shared/scans/file_sorter.obj`` prepared to 51K vertices).
THIN_RATIO = 0.5
#: A thick region is body when it holds at least this share of the largest thick region's vertices.
BODY_SHARE = 0.2
#: Fewest vertices of a part (fewer cannot resolve its shape; a rim's thin specks are a few vertices).
MIN_PART_VERTICES = 30
#: Alike parts: area and principal extents within this relative difference.
ALIKE = 0.15
#: Gaps of a row within this share of its pitch (a near-regular row drifts up to +-12 %).
ROW_GAP = 0.12
#: A row's geodesic distances match the sums of its gaps within this share of a pitch.
ROW_STRAIGHT = 0.25
_STEP = 1.2  # ratio of consecutive ray-march distances
_SAMPLE = 2000  # vertices of the cheap pre-test
#: Most vertices whose rays are marched: on a larger mesh the others take the thickness of the
#: nearest marched one. The meshes regrid prepares (~50K) are marched whole; at 100K a part of
#: MIN_PART_VERTICES at 50K has 60, so the sample still gives each part dozens. The march (~25
#: nearest-vertex queries of the vertices not yet hit) took 9.4 s of a 781K-vertex mug's 37 s.
MAX_MARCHED = 100_000
_OPEN = "no thin parts: few rays meet an opposite side (an open surface)"


@dataclass(frozen=True)
class PartRow:
    """Output of :func:`find_part_rows`.

    grid, elements : the frieze (:class:`regrid.result.Grid` with ``kind ==
        "frieze"`` and ``info["parts"] = True``) and its elements (every node
        validated; ``label_image`` is a 1 x 1 placeholder: the parts are
        labelled on the surface, not on an image); None when no row.
    labels : (n,) int32 per vertex, k >= 1 the part of node ``k - 1``, 0 elsewhere.
    node_xyz, node_vertex : (k, 3) the feet on the surface and (k,) their vertices.
    reason : why there is no row ("" when there is).
    info : diagnostics: ``thin_ratio``, ``parts``, ``alike`` (largest group), ``threshold``.
    open_surface : True when the surface is no solid (few rays meet an opposite side).
    more : further rows and rings (PartRows, each of other parts, none with more than this one),
        e.g. a rack's second row of posts at another pitch; their labels count from 1 as this
        one's do.
    """

    grid: Grid | None
    elements: ValidatedElements | None
    labels: np.ndarray
    node_xyz: np.ndarray
    node_vertex: np.ndarray
    reason: str
    info: dict
    open_surface: bool = False
    more: tuple = ()

    def __bool__(self):
        return self.grid is not None


def thickness(V, F, *, vertices=None, normals=None):
    """Distance from each vertex to the opposite side of the solid along its inward normal (inf where none).

    The ray from a vertex along its inward normal is marched from one mean
    edge ``h`` in steps growing by a fifth, up to half the bounding box's
    diagonal; it hits the opposite side where the nearest vertex to its tip
    lies within ``h`` (or 0.6 of the step, once steps are longer) and its
    normal points against the ray's start (cosine below -0.5); the
    thickness is where the ray crosses that vertex's tangent plane. Normals
    point outwards on each closed component (a component enclosing negative
    volume has them flipped).

    Parameters
    ----------
    V, F : the mesh.
    vertices : (k,) int, default=None
        The vertices to measure (all when None).
    normals : (n, 3) float, default=None
        Outward unit vertex normals (computed when None).

    Returns
    -------
    (k,) float64, mesh units; inf where the ray meets nothing (an open sheet).

    Examples
    --------
    >>> from regrid import synthetic
    >>> s = synthetic.make_closed("slab_family", seed=0, n_vertices=3000)
    >>> T = thickness(s.V, s.F)
    >>> top = s.normals[:, 2] > 0.99
    >>> bool(abs(np.median(T[top]) / s.params["thickness"] - 1) < 0.1)
    True
    """
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    N = outward_normals(V, F) if normals is None else np.asarray(normals, float)
    idx = np.arange(len(V)) if vertices is None else np.asarray(vertices, np.int64)
    h = float(_mesh.mean_edge_length(V, F))
    tree = cKDTree(V)
    reach = 0.5 * float(np.linalg.norm(np.ptp(V, axis=0)))
    out = np.full(len(idx), np.inf)
    todo = np.arange(len(idx))
    t = h
    while t <= reach and len(todo):
        at = idx[todo]
        bound = max(h, 0.6 * (_STEP - 1) * t)
        d, j = tree.query(V[at] - t * N[at], distance_upper_bound=bound, workers=-1)
        hit = d < bound
        cos = np.einsum("ij,ij->i", N[j[hit]], N[at[hit]])
        hit[hit] = cos < -0.5
        at, q = at[hit], j[hit]
        nq = N[q]
        cross = np.einsum("ij,ij->i", V[q] - V[at], nq) / -np.einsum("ij,ij->i", N[at], nq)
        out[todo[hit]] = np.where(cross > 0, cross, t)  # a plane behind the start: the march's own distance
        todo = todo[~hit]
        t *= _STEP
    return out


def outward_normals(V, F):
    """Unit vertex normals, flipped on each component that encloses negative volume."""
    N = _mesh.vertex_normals(V, F)
    _, comp = _mesh.connected_components(F, len(V))
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    vol = np.bincount(comp[F[:, 0]], weights=np.einsum("ij,ij->i", a, np.cross(b, c)), minlength=comp.max() + 1)
    return np.where((vol[comp] < 0)[:, None], -N, N)


def find_part_rows(V, F, *, min_elements=4, max_rows=8, kinds=("lattice", "frieze", "rotational")):
    """The longest row of at least `min_elements` (4 or more) alike parts standing on the body, and the others.

    See the module docstring for the steps.

    Parameters
    ----------
    V, F : the mesh.
    min_elements : int, default=4
        Fewest parts of a row (4 at least).
    max_rows : int, default=8
        Most rows and rings (the largest first).
    kinds : tuple of str, default=("lattice", "frieze", "rotational")
        ``"frieze"``: rows are sought; ``"rotational"``: whole rings are; ``"lattice"``: groups whose
        feet stand on one 2D lattice (:func:`regrid.part_lattice.feet_lattice`).

    Returns
    -------
    PartRow
        The longest row, the further rows of other parts in its ``more``;
        ``bool(row)`` tells whether a row was found, ``row.reason`` why not.
    """
    V = np.asarray(V, float)
    F = np.asarray(F, np.int64)
    n = len(V)
    empty = np.zeros(0, np.int64)
    min_elements = max(int(min_elements), FRIEZE_MIN_ELEMENTS)  # a row of fewer is no frieze
    max_rows = max(int(max_rows), 1)

    def none(reason, open_surface=False, **info):
        return PartRow(None, None, np.zeros(n, np.int32), np.zeros((0, 3)), empty, reason, info, open_surface)

    N = outward_normals(V, F)
    sample = np.linspace(0, n - 1, min(n, _SAMPLE)).astype(np.int64)
    for vertices in (sample, None):  # a cheap pre-test on a sample first
        T = _thickness_everywhere(V, F, N) if vertices is None else thickness(V, F, vertices=vertices, normals=N)
        splits = _thin_splits(T)
        if isinstance(splits, str):
            return none(splits, open_surface=splits == _OPEN)
    area = _vertex_areas(V, F)
    best, failed = None, ((False, -1, 0.0), "", {})
    for thr, ratio in splits:
        rows = _row_at(V, F, T, area, thr, ratio, min_elements, max_rows, kinds)
        if isinstance(rows, tuple):
            failed = max(failed, rows, key=lambda f: f[0])
            continue
        row = rows[0]
        if best is None or (len(row.grid.ij), row.grid.confidence) > (len(best[0].grid.ij), best[0].grid.confidence):
            best = rows
    if best is None:
        return none(failed[1], **failed[2])
    return replace(best[0], more=tuple(best[1:]))


def _thickness_everywhere(V, F, N):
    """:func:`thickness` of every vertex, marched at :data:`MAX_MARCHED` of them at most (see there)."""
    n = len(V)
    if n <= MAX_MARCHED:
        return thickness(V, F, normals=N)
    marched = np.sort(np.random.default_rng(0).choice(n, MAX_MARCHED, replace=False))
    T = thickness(V, F, vertices=marched, normals=N)
    return T[cKDTree(V[marched]).query(V, workers=-1)[1]]


def _row_at(V, F, T, area, thr, ratio, min_elements, max_rows, kinds):
    """The PartRows of the parts thinner than `thr` (longest first), or (how telling, reason, info) when none."""
    n = len(V)
    parts = _parts(F, n, ~(T < thr))
    shape = np.array([_shape(V[p], area[p]) for p in parts]).reshape(len(parts), 4)
    alike = _alike_groups(shape)
    info = {"thin_ratio": ratio, "threshold": thr, "parts": len(parts), "alike": max(map(len, alike), default=0)}
    failed = (False, info["alike"], -thr)  # the most telling failure: alike parts off a row, most alike, thinnest
    if len(parts) < min_elements:
        stand = "thin part stands" if len(parts) == 1 else "thin parts stand"
        return failed, f"{len(parts)} {stand} off the body (need {min_elements} alike in a row)", info
    groups = [g for g in alike if len(g) >= min_elements]
    if not groups:
        return failed, (f"no {min_elements} of the {len(parts)} thin parts are alike (largest group "
                        f"{info['alike']})"), info
    body = np.ones(n, bool)
    body[np.concatenate(parts)] = False
    grouped = sorted({k for g in groups for k in g})  # a part of several groups has one foot
    feet_of = dict(zip(grouped, _feet(V, F, [parts[k] for k in grouped], body)))
    candidates = []
    for g in groups:
        found = [(k, *feet_of[k]) for k in g if feet_of[k][0] >= 0]
        if len(found) >= min_elements:
            feet = [f[1] for f in found]
            candidates.append((found, geodesic_distances(V, F, np.asarray(feet), out_dtype=np.float64)[:, feet]))
    found_rows, used = [], set()
    for found, D in candidates if "rotational" in kinds else ():  # alike parts in rings about one centre
        if used & {f[0] for f in found}:
            continue
        for rings in feet_rings([f[2] for f in found], D, min_elements=min_elements, tolerance=ROW_GAP):
            if len(found_rows) < max_rows:
                found_rows.append(_ring_row(V, parts, shape, found, rings, info))
                used |= {found[i][0] for i in rings.members}
    for found, D in candidates if "lattice" in kinds else ():  # a rack: its feet on one 2D lattice
        free = [i for i, f in enumerate(found) if f[0] not in used]
        lattice = feet_lattice(D[np.ix_(free, free)], min_elements=min_elements, tolerance=ROW_GAP)
        if lattice is not None and len(found_rows) < max_rows:
            on = [free[i] for i in lattice.members]
            found_rows.append(_lattice_row(n, parts, shape, [found[i] for i in on], lattice, D[np.ix_(on, on)], info))
            used |= {found[i][0] for i in on}
    if "frieze" in kinds:
        found_rows += [_row(parts, shape, chain, D, n, info)
                       for chain, D in _disjoint_rows(candidates, min_elements, max_rows - len(found_rows), used)]
    if not found_rows:
        return ((True, *failed[1:]), f"{info['alike']} alike thin parts, but no {min_elements} of them stand in a "
                f"row at even gaps or in a ring at equal angles", info)
    return sorted(found_rows, key=lambda r: -len(r.grid.ij))


def _disjoint_rows(candidates, min_elements, max_rows, used):
    """Rows of distinct parts, longest first: ``[(chain, D)]``, at most `max_rows`.

    `candidates`: per group of alike parts, ``(found, D)``: its parts with their feet and the geodesic
    distances between the feet. Each round takes the longest chain (:func:`_longest_chain`) of any
    group's parts not yet in a row (nor in `used`, the parts of rings); the rounds end when none holds
    `min_elements`.
    """
    rows, used = [], set(used)
    while len(rows) < max_rows:
        best = None
        for found, D in candidates:
            free = [i for i, f in enumerate(found) if f[0] not in used]
            if len(free) < min_elements:
                continue
            sub = D[np.ix_(free, free)]
            chain = _longest_chain(sub)
            if len(chain) >= min_elements and (best is None or len(chain) > len(best[0])):
                best = ([found[free[c]] for c in chain], sub[np.ix_(chain, chain)])
        if best is None:
            break
        rows.append(best)
        used |= {c[0] for c in best[0]}
    return rows


def _thin_splits(T):
    """[(threshold, ratio)] of thin against thick thickness, or the reason the surface has no thin parts.

    The thresholds are Otsu's on the log thickness and the two of its three-class form (a post on a
    plate on a block: the plate is thin against the block, the post against both); those whose thin
    class's median is at most :data:`THIN_RATIO` of the thick class's are kept.
    """
    from skimage.filters import threshold_multiotsu, threshold_otsu

    finite = T[np.isfinite(T) & (T > 0)]
    if len(finite) < 0.2 * len(T) or len(np.unique(finite)) < 3:
        return _OPEN
    L = np.log(finite)
    cands = [float(threshold_otsu(L))]
    try:
        cands += [float(t) for t in threshold_multiotsu(L, classes=3)]
    except ValueError:  # too few distinct values for three classes
        pass
    out, ratios = [], []
    for thr in np.exp(sorted(set(cands))):
        thin, thick = finite[finite < thr], finite[finite >= thr]
        ratio = float(np.median(thin) / np.median(thick)) if len(thin) and len(thick) else 1.0
        ratios.append(ratio)
        if ratio <= THIN_RATIO:
            out.append((float(thr), ratio))
    if not out:
        return (f"no thin parts: the solid's thickness has no thin mode (ratio {min(ratios):.2f} above "
                f"{THIN_RATIO})")
    return out


def _components(F, n, mask):
    """Component label per vertex of the subgraph of edges between vertices in `mask` (-1 outside)."""
    E = _mesh.unique_edges(F)
    keep = mask[E[:, 0]] & mask[E[:, 1]]
    A = coo_matrix((np.ones(int(keep.sum())), (E[keep, 0], E[keep, 1])), shape=(n, n))
    _, lab = connected_components(A, directed=False)
    lab = np.where(mask, lab, -1)
    return lab


def _parts(F, n, thick):
    """Vertex index arrays of the parts: components of what the body (large thick regions) leaves."""
    lab = _components(F, n, thick)
    count = np.bincount(lab[thick])
    body = thick & (count[np.maximum(lab, 0)] >= BODY_SHARE * count.max())
    rest = _components(F, n, ~body)
    out = [np.flatnonzero(rest == c) for c in np.unique(rest[rest >= 0])]
    return [p for p in out if len(p) >= MIN_PART_VERTICES]


def _vertex_areas(V, F):
    a = _mesh.face_areas(V, F) / 3.0
    return np.bincount(F.ravel(), weights=np.repeat(a, 3), minlength=len(V))


def _shape(P, w):
    """(4,) area and the three principal extents (area-weighted standard deviations) of a part."""
    total = float(w.sum())
    c = (P * w[:, None]).sum(axis=0) / total
    C = ((P - c) * w[:, None]).T @ (P - c) / total
    return np.r_[total, np.sqrt(np.maximum(np.sort(np.linalg.eigvalsh(C))[::-1], 0.0))]


def _alike_groups(shape):
    """Groups (lists of rows of `shape`) of the parts alike to one of them, one per part, distinct, largest first.

    Each group is the parts within :data:`ALIKE` of one part (not pairs linked in a chain: sizes
    stepping by a tenth from part to part are no group).
    """
    S = np.maximum(shape, 1e-300)
    rel = np.abs(S[:, None, :] - S[None, :, :]) / np.maximum(S[:, None, :], S[None, :, :])
    link = np.all(rel <= ALIKE, axis=2)
    groups = {tuple(np.flatnonzero(row)) for row in link}
    return sorted((list(g) for g in groups), key=len, reverse=True)


def _feet(V, F, parts, body):
    """Per part (vertex, point): the body vertex nearest the mean of the body vertices beside it, and that mean.

    (-1, None) for a part that stands on no body vertex.
    """
    E = _mesh.unique_edges(F)
    cand = np.flatnonzero(body)
    tree = cKDTree(V[cand])
    h = float(_mesh.mean_edge_length(V, F))
    out = []
    for part in parts:
        inside = np.zeros(len(V), bool)
        inside[part] = True
        cross = E[inside[E[:, 0]] != inside[E[:, 1]]]
        beside = np.unique(cross[~inside[cross]])
        beside = beside[body[beside]]
        if len(beside) == 0:  # a part that only touches the body
            near = tree.query_ball_point(V[part], 2.0 * h)
            beside = cand[np.unique(np.concatenate([np.asarray(b, np.int64) for b in near]))]
        if len(beside) == 0:
            out.append((-1, None))
            continue
        point = V[beside].mean(axis=0)
        out.append((int(cand[tree.query(point)[1]]), point))
    return out


def _ring_row(V, parts, shape, found, rings, info):
    """The PartRow (``kind="rotational"``: one ring, or concentric rings of one order) of the parts of `found`
    in `rings` (:class:`regrid.part_rings.FeetRings`)."""
    k, m = rings.order, len(rings.members)
    members = [found[i][0] for i in rings.members]
    score = _alike_scores(shape[members])
    evenness = float(np.clip(1.0 - np.abs(rings.angle_gaps * k / (2.0 * np.pi) - 1.0).max() / ROW_GAP, 0.0, 1.0))
    uv, ij = rings.uv, rings.ij
    R = rings.radii[ij[:, 1]]
    residual = float(np.sqrt(np.mean(((np.hypot(uv[:, 0], uv[:, 1]) - R) / R) ** 2)))
    d = V - rings.centre_xyz
    centre = int(np.argmin(np.einsum("ij,ij->i", d, d)))  # on the surface: nearest vertex
    nxt = np.arange(m) - ij[:, 0] + (ij[:, 0] + 1) % k  # the next node in its ring
    grid = Grid(generators=(uv[1] - uv[0])[None, :], origin=uv[0].copy(), ij=ij, uv=uv, score=score,
                edges=np.c_[np.arange(m), nxt].astype(np.int64),
                confidence=float(np.median(score) * evenness), lattice_residual=residual,
                info={"parts": True, "gaps": rings.geodesic_gaps.tolist(),
                      "part_vertices": [int(len(parts[p])) for p in members], **info},
                kind="rotational", centre=np.zeros(2), order=k, radii=np.asarray(rings.radii, float),
                centre_vertex=centre, centre_xyz=np.array(V[centre], float))
    feet = np.array([found[i][1] for i in rings.members], np.int64)
    points = np.array([found[i][2] for i in rings.members], float)
    return _part_row(grid, len(V), parts, members, points, feet, info)


def _lattice_row(n, parts, shape, chosen, lattice, D, info):
    """The PartRow (``kind="lattice"``) of the parts `chosen` ((part, foot vertex, foot point)) on `lattice`.

    `D` holds the geodesic distances between their feet; ``gaps`` are those along the lattice's edges.
    """
    members = [c[0] for c in chosen]
    ij = lattice.ij
    step = np.abs(ij[:, None] - ij[None]).sum(axis=2) == 1  # lattice neighbours
    edges = np.argwhere(np.triu(step)).astype(np.int64)
    gaps = [float(x) for x in D[edges[:, 0], edges[:, 1]]]
    score = _alike_scores(shape[members])
    fit = float(np.clip(1.0 - lattice.residual / (0.5 * ROW_GAP), 0.0, 1.0))
    grid = Grid(generators=lattice.generators, origin=lattice.origin, ij=ij, uv=lattice.uv, score=score, edges=edges,
                confidence=float(np.median(score) * fit), lattice_residual=lattice.residual,
                info={"parts": True, "gaps": gaps, "part_vertices": [int(len(parts[m])) for m in members], **info},
                kind="lattice")
    feet = np.array([c[1] for c in chosen], np.int64)
    points = np.array([c[2] for c in chosen], float)
    return _part_row(grid, n, parts, members, points, feet, info)


def _longest_chain(D):
    """Indices (rows of `D`) of the longest straight chain of feet at even gaps (see the module docstring)."""
    k = len(D)
    best = []
    for a in range(k):
        for b in range(k):
            p = D[a, b]
            if a == b or not np.isfinite(p) or p <= 0:
                continue
            chain = [a, b]
            while True:
                last, s = chain[-1], _cumulative(D, chain)
                cand = [c for c in range(k) if c not in chain and abs(D[last, c] - p) <= ROW_GAP * p
                        and np.all(np.abs(D[chain, c] - (s[-1] + D[last, c] - s)) <= ROW_STRAIGHT * p)]
                if not cand:
                    break
                chain.append(min(cand, key=lambda c: abs(D[last, c] - p)))
            if len(chain) > len(best):
                best = chain
    return best


def _cumulative(D, chain):
    """Distance along the chain of each of its feet from the first (the sums of its gaps)."""
    return np.r_[0.0, np.cumsum([D[u, v] for u, v in zip(chain[:-1], chain[1:])])]


def _row(parts, shape, chain, D, n, info):
    """The PartRow of `chain` ((part, foot vertex, foot point) in row order) and its feet's geodesic distances `D`."""
    members = [c[0] for c in chain]
    feet = np.array([c[1] for c in chain], np.int64)
    points = np.array([c[2] for c in chain], float)
    k = len(members)
    s = _cumulative(D, list(range(k)))
    gaps = np.diff(s)
    fit = np.polyfit(np.arange(k), s, 1)  # each foot is a vertex: the slope averages their snapping out
    pitch = float(fit[0])
    score = _alike_scores(shape[members])
    evenness = float(np.clip(1.0 - np.abs(gaps / pitch - 1.0).max() / ROW_GAP, 0.0, 1.0))
    ij = np.c_[np.arange(k), np.zeros(k, np.int64)]
    uv = np.c_[s, np.zeros(k)]
    residual = float(np.sqrt(np.mean((s - np.polyval(fit, np.arange(k))) ** 2)) / pitch)
    grid = Grid(generators=np.array([[pitch, 0.0]]), origin=np.zeros(2), ij=ij, uv=uv, score=score,
                edges=np.c_[np.arange(k - 1), np.arange(1, k)].astype(np.int64),
                confidence=float(np.median(score) * evenness), lattice_residual=residual,
                info={"parts": True, "gaps": gaps.tolist(), "part_vertices": [int(len(parts[m])) for m in members],
                      **info}, kind="frieze")
    return _part_row(grid, n, parts, members, points, feet, info)


def _alike_scores(S):
    """Per part (rows of its shape measures `S`), how alike it is to the median part: 1 identical, 0 at ALIKE."""
    return np.clip(1.0 - np.abs(S / np.median(S, axis=0) - 1.0).max(axis=1) / ALIKE, 0.0, 1.0)


def _part_row(grid, n, parts, members, points, feet, info):
    """The PartRow of `grid` over the parts `members` (in node order): each part's vertices its node's label."""
    k = len(members)
    labels = np.zeros(n, np.int32)
    for r, m in enumerate(members):
        labels[parts[m]] = r + 1
    elements = ValidatedElements(label_image=np.zeros((1, 1), np.int32), validated=np.ones(k, bool),
                                 node_label=np.arange(1, k + 1, dtype=np.int32), score=grid.score,
                                 template=np.zeros((1, 1)), info={"parts": True, "n_nodes": k})
    return PartRow(grid, elements, labels, points, feet, "", info)
