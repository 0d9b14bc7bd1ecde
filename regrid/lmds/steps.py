"""The steps of :func:`regrid.lmds.flatten`, each a function of the previous steps' records.

:func:`largest_component` (merge duplicates, keep the largest component,
a :class:`_Component`), :func:`prepare_surface` (the surface the geodesics
run on, a :class:`_Surface`), :func:`surface_geodesics` (its solver and
landmark sampler, :class:`_Geodesics`), :func:`landmark_rows` (landmarks and their
distance rows, :class:`_LandmarkRows`), :func:`initial_embedding`
(classical scaling), :func:`pair_weights` (the topological constraint,
:class:`_PairWeights`), :func:`interpolate_vertices` and
:func:`to_input_vertices`; :func:`landmark_distortion` scores an embedding.
"""

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .. import mesh as _mesh
from .._progress import as_progress, subprogress
from .._threads import prefer_threading_layer
from ..errors import InvalidMeshError
from ..geodesics import GeodesicSolver
from .anchored import BOUND_RADII, auto_anchors, boundary_rows_estimate, seed_nearest_landmarks, sparse_landmark_matrix
from .coarse import CoarseCopy, coarse_cell
from .constraint import kept_pairs
from .interpolation import interpolate, interpolate_kernel
from .mds import classical_scaling, pairwise_distances
from .surface import close_holes_virtually, denoised_copy, edge_adjacency


@dataclass(frozen=True)
class _Component:
    """The largest connected component of a mesh after merging duplicate vertices.

    ``V, F`` the component; ``A`` its CSR adjacency; ``comp_of`` (n,) the
    component vertex of every input vertex, -1 outside it; ``n_merged``
    duplicates merged; ``edge_length`` the component's mean edge length.
    """

    V: np.ndarray
    F: np.ndarray
    A: sp.csr_matrix
    comp_of: np.ndarray
    n_merged: int
    edge_length: float

    @property
    def flattened(self):
        """(n,) bool: input vertices in the component."""
        return self.comp_of >= 0


@dataclass(frozen=True)
class _Surface:
    """The surface the geodesics run on.

    ``V, F`` the (denoised) component or its clustered copy (``coarse``,
    None when the component itself is used; ``cell`` its cluster size);
    ``V_geodesic, F_geodesic`` the same with its ``n_closed`` inner holes
    filled by virtual vertices and faces appended after the real ones;
    ``open_loops`` the boundary loops left open; ``denoise_stats`` what the
    denoising did; ``seconds_coarsen`` the time spent on the copy.
    """

    V: np.ndarray
    F: np.ndarray
    coarse: object
    cell: float
    V_geodesic: np.ndarray
    F_geodesic: np.ndarray
    open_loops: list
    n_closed: int
    denoise_stats: dict
    seconds_coarsen: float


@dataclass(frozen=True)
class _LandmarkRows:
    """Landmarks of the geodesic surface and their distances.

    ``landmarks`` (m,) vertices of :class:`_Surface` ``V`` in FPS order and
    ``radius`` (m,) their covering radii; ``D`` (n_rows, ns) float32 full
    rows of the first ``n_rows`` landmarks (all of them unless
    ``fronts`` is set) over the real vertices; ``DL`` (m, m) landmark
    distances, 0 where unknown; ``known`` (m, m) bool, None when all are;
    ``fronts`` ``(indptr, verts, dists)`` the bounded fronts of the other
    landmarks, reaching ``bound``, or None.
    """

    landmarks: np.ndarray
    radius: np.ndarray
    D: np.ndarray
    DL: np.ndarray
    known: object
    n_rows: int
    fronts: object
    bound: float

    @property
    def sparse(self):
        """True when only the first ``n_rows`` landmarks have full rows."""
        return self.fronts is not None


@dataclass(frozen=True)
class _PairWeights:
    """SMACOF weights of the landmark pairs (None: all pairs, unweighted) after the topological
    constraint; ``n_pairs`` all pairs, ``n_pairs_dropped`` by the constraint, ``fallback`` True
    when the kept pairs split the landmarks and the constraint was not applied."""

    weights: object
    n_pairs: int
    n_pairs_dropped: int
    fallback: bool


def largest_component(V, F, caller="flatten"):
    """Merge exact duplicate vertices and keep the largest connected component (a :class:`_Component`)."""
    n = V.shape[0]
    Vm, Fm, merged_of = _mesh.merge_duplicate_vertices(V, F)
    if len(Fm) == 0:
        raise InvalidMeshError(f"{caller}: every face has a repeated vertex (after merging duplicates).")
    Em = _mesh.unique_edges(Fm)
    Am = edge_adjacency(Em, len(Vm))  # one edge list and adjacency for components, denoising
    _, labels = connected_components(Am, directed=False)
    counts = np.bincount(labels[Fm[:, 0]], minlength=labels.max() + 1)
    comp = labels == int(np.argmax(counts))
    if comp.all():  # one component (the usual case): nothing to cut out
        Vc, Fc, comp_to_merged = Vm, Fm, np.arange(len(Vm))
    else:
        Vc, Fc, comp_to_merged = _mesh.submesh(Vm, Fm, comp)
    nc = len(Vc)
    index_in_comp = np.full(len(Vm), -1, np.int64)
    index_in_comp[comp_to_merged] = np.arange(nc)
    Ec = index_in_comp[Em[comp[Em[:, 0]]]]  # still sorted and unique (monotone renumbering)
    edge_length = float(np.linalg.norm(Vc[Ec[:, 0]] - Vc[Ec[:, 1]], axis=1).mean())
    Ac = Am if nc == len(Vm) else edge_adjacency(Ec, nc)
    return _Component(V=Vc, F=Fc, A=Ac, comp_of=index_in_comp[merged_of], n_merged=int(n - len(Vm)),
                      edge_length=edge_length)


def prepare_surface(comp, n_landmarks, *, denoise=True, n_denoise_steps=40, smooth_relief=True,
                    coarse_to_fine=True, close_holes=True):
    """The :class:`_Surface` the geodesics of `n_landmarks` landmarks run on, from a :class:`_Component`."""
    if denoise:
        Vd, denoise_stats = denoised_copy(
            comp.V, comp.F, comp.A, comp.edge_length, max_steps=n_denoise_steps,
            relief_radius=_mesh.smoothing_radius(comp.V, comp.F) if smooth_relief else 0.0,
        )
    else:
        Vd, denoise_stats = comp.V, {}
    # coarse to fine: geodesics on a clustered copy of a much finer mesh
    t = time.perf_counter()
    cell = coarse_cell(Vd, comp.F, n_landmarks, comp.edge_length) if coarse_to_fine else 0.0
    coarse = CoarseCopy(Vd, comp.F, cell) if cell > 0 else None
    if coarse is not None and len(coarse.V) < 4 * n_landmarks:
        coarse = None  # not enough vertices to carry the landmarks: flatten the mesh itself
    Vs, Fs = (Vd, comp.F) if coarse is None else (coarse.V, coarse.F)
    seconds_coarsen = time.perf_counter() - t
    # the copy's own boundary has clustering defects (pinches, slivers): its holes
    # and outer boundary are the mesh's loops, mapped to clusters
    loops = _mesh.boundary_loops(comp.F) if coarse is None else coarse.loops(_mesh.boundary_loops(comp.F))
    if close_holes:
        Vg, Fg, open_loops, n_closed = close_holes_virtually(Vs, Fs, loops)
    else:
        Vg, Fg, open_loops, n_closed = Vs, Fs, loops, 0
    return _Surface(V=Vs, F=Fs, coarse=coarse, cell=float(cell) if coarse is not None else 0.0,
                    V_geodesic=Vg, F_geodesic=Fg, open_loops=open_loops, n_closed=int(n_closed),
                    denoise_stats=denoise_stats, seconds_coarsen=seconds_coarsen)


@dataclass(frozen=True)
class _Geodesics:
    """The fast-marching solver of a :class:`_Surface`'s geodesic mesh and its farthest-point
    sampler (the real vertices only), shared by every landmark count on the surface."""

    solver: GeodesicSolver
    sampler: object


def surface_geodesics(surface, *, seed=0, timings=None):
    """The :class:`_Geodesics` of a :class:`_Surface`; fills `timings` (a dict, if given) with ``solver``."""
    t = time.perf_counter()
    solver = GeodesicSolver(surface.V_geodesic, surface.F_geodesic)
    if timings is not None:
        timings["solver"] = time.perf_counter() - t
    # the virtual vertices that fill holes (appended after the real ones) never become landmarks
    return _Geodesics(solver=solver, sampler=solver.farthest_point_sampler(seed=seed, n_candidates=len(surface.V)))


def landmark_rows(surface, n_landmarks, *, seed=0, n_anchors=None, constraint_tol=0.01, geodesic_solver=None,
                  geodesics=None, earlier=None, progress=None, timings=None):
    """Farthest-point landmarks of a :class:`_Surface` and their distances (a :class:`_LandmarkRows`).

    `geodesics`: the surface's :class:`_Geodesics` (None: made here, with
    `seed`). `earlier`: the :class:`_LandmarkRows` of fewer landmarks from
    the same `geodesics`, `n_anchors` and `geodesic_solver`; their
    landmarks are the first ones here (the sampler continues from them), and
    their full rows are taken instead of marched again (a row depends on its
    source alone). Fills `timings` (a dict, if given) with ``fps`` and
    ``distances`` seconds, and ``solver`` when `geodesics` is made here.
    """
    timings = {} if timings is None else timings
    report = as_progress(progress)
    Vg, Fg = surface.V_geodesic, surface.F_geodesic
    ns = len(surface.V)
    if geodesics is None:
        geodesics = surface_geodesics(surface, seed=seed, timings=timings)
    solver = geodesics.solver
    report(0.08, "flatten: geodesic solver built")
    t = time.perf_counter()
    fps = geodesics.sampler.samples(n_landmarks, progress=subprogress(progress, 0.08, 0.12))
    landmarks = fps.indices.astype(np.int64)
    radius = fps.radius
    timings["fps"] = time.perf_counter() - t
    t = time.perf_counter()
    m = n_landmarks
    n_rows = m if geodesic_solver is not None else min(m, auto_anchors(ns, m) if n_anchors is None else n_anchors)
    # the full rows already marched, of the first landmarks
    done = None if earlier is None else earlier.D[:min(earlier.n_rows, n_rows)]
    if n_rows == m:
        rows = solver if geodesic_solver is None else geodesic_solver(Vg, Fg)
        Dv = _full_rows(rows, landmarks[:n_rows], done, ns, subprogress(progress, 0.12, 0.8))
        DL = np.asarray(Dv[:, landmarks], dtype=np.float64)
        DL = 0.5 * (DL + DL.T)
        np.fill_diagonal(DL, 0.0)
        if not np.all(np.isfinite(DL)):  # cannot happen on one component; guard the algebra
            DL = np.where(np.isfinite(DL), DL, np.nanmax(DL[np.isfinite(DL)]))
        known_pairs, fronts, bound = None, None, 0.0
    else:
        # anchors: the first n_rows landmarks (an FPS prefix, itself well spread) get full rows
        Dv = _full_rows(solver, landmarks[:n_rows], done, ns, subprogress(progress, 0.12, 0.6))
        bound = BOUND_RADII * float(radius[-1]) * (1.0 + constraint_tol)
        fronts = solver.bounded_distances(landmarks[n_rows:], bound, progress=subprogress(progress, 0.6, 0.8))
        DL_nan = sparse_landmark_matrix(Dv, landmarks, *fronts, len(Vg))
        known_pairs = np.isfinite(DL_nan)
        np.fill_diagonal(known_pairs, False)
        DL = np.where(known_pairs, DL_nan, 0.0)
    timings["distances"] = time.perf_counter() - t
    return _LandmarkRows(landmarks=landmarks, radius=radius, D=Dv, DL=DL, known=known_pairs, n_rows=int(n_rows),
                         fronts=fronts, bound=float(bound))


def _full_rows(rows, sources, done, ns, progress):
    """(len(sources), ns) float32 distance rows over the real vertices: the rows `done` of the first
    sources (None: none), then ``rows.distances`` of the others."""
    if done is not None and len(done) == len(sources):
        return done
    D = rows.distances(sources[0 if done is None else len(done):], out_dtype=np.float32, progress=progress)
    if done is None:
        return D[:, :ns]  # a view: virtual vertices are the last columns
    return np.concatenate([done, D[:, :ns]])


def initial_embedding(rows):
    """(m, 2) start for SMACOF: classical scaling of all landmarks, or, with bounded fronts, of the
    anchors, the other landmarks placed by the landmark-MDS formula from their anchor distances."""
    if not rows.sparse:
        return classical_scaling(rows.DL, 2)
    na = rows.n_rows
    Xa = classical_scaling(rows.DL[:na, :na], 2)
    return interpolate(rows.DL[:na, :na], Xa, rows.DL[:na], refine=False)


def landmark_spacing(rows):
    """Median distance of a landmark to its nearest (known) landmark."""
    m = len(rows.landmarks)
    DL_inf = np.where(np.eye(m, dtype=bool) | (False if rows.known is None else ~rows.known), np.inf, rows.DL)
    return float(np.median(DL_inf.min(axis=1)))


def pair_weights(surface, rows, *, constrained=True, constraint_tol=0.01):
    """The :class:`_PairWeights` of SMACOF: the known pairs, less those the topological constraint drops."""
    DL, known, landmarks = rows.DL, rows.known, rows.landmarks
    m = len(landmarks)
    weights = None if known is None else known.astype(np.float64)
    n_pairs = m * (m - 1) // 2
    n_pairs_dropped = 0
    fallback = False
    open_loops = surface.open_loops
    boundary = np.unique(np.concatenate(open_loops)) if open_loops else np.empty(0, np.int64)
    if constrained and len(boundary):
        Dv = rows.D
        if not rows.sparse:
            Db = Dv[:, boundary]
        else:
            bidx = np.full(len(surface.V_geodesic), -1, np.int64)
            bidx[boundary] = np.arange(len(boundary))
            Al = np.ascontiguousarray(Dv[:, landmarks].T, dtype=np.float64)
            Ab = np.ascontiguousarray(Dv[:, boundary].T, dtype=np.float64)
            Db = np.empty((m, len(boundary)))
            prefer_threading_layer()
            boundary_rows_estimate(Al, Ab, np.ascontiguousarray(Dv[:, boundary], dtype=np.float64), bidx,
                                   *rows.fronts, rows.bound, Db)
        keep = kept_pairs(Db, DL, float(rows.radius[-1]), constraint_tol)
        if known is not None:
            keep &= known
        n_known = n_pairs if known is None else int(np.count_nonzero(np.triu(known, 1)))
        n_pairs_dropped = n_known - int(np.count_nonzero(np.triu(keep, 1)))
        if n_pairs_dropped:
            if connected_components(sp.csr_matrix(keep), directed=False)[0] == 1:
                weights = keep.astype(np.float64)
            else:  # the kept pairs split the landmarks: constraint unusable
                n_pairs_dropped = 0
                fallback = True
    return _PairWeights(weights=weights, n_pairs=n_pairs, n_pairs_dropped=int(n_pairs_dropped), fallback=fallback)


def interpolate_vertices(rows, U, spacing, *, refine=True, n_neighbors=16):
    """(ns, 2) uv of every vertex of the geodesic surface from the landmarks' SMACOF positions `U`
    (landmarks keep `U`), and the largest distance of the formula's landmark positions from `U`
    relative to `spacing`."""
    DL, Dv, m = rows.DL, rows.D, len(rows.landmarks)
    if not rows.sparse:
        uv = interpolate(DL, U, Dv, refine=refine, n_neighbors=n_neighbors)
    else:
        na, ns = rows.n_rows, Dv.shape[1]
        k = min(n_neighbors, m)
        prefer_threading_layer()
        seed_d, seed_i = seed_nearest_landmarks(*rows.fronts, na, ns, k)
        Ua = U[:na]
        centre = Ua.mean(axis=0)
        P = np.ascontiguousarray(np.linalg.pinv(Ua - centre))
        Daa = DL[:na, :na]
        uv = np.empty((ns, 2))
        prefer_threading_layer()
        interpolate_kernel(Dv, P, (Daa * Daa).mean(axis=0), centre, U, np.arange(na), seed_d, seed_i, k,
                           20 if refine else 0, max(spacing / 10.0, np.finfo(float).tiny), uv)
    check = uv[rows.landmarks]
    error = float(np.linalg.norm(check - U, axis=1).max() / spacing) if spacing > 0 else 0.0
    uv[rows.landmarks] = U
    return uv, error


def to_input_vertices(comp, surface, rows, uv_surface, U):
    """``(uv, landmarks)``: (n, 2) uv of the input vertices (NaN outside the component) and the
    landmarks as input vertex indices, from the geodesic surface's uv (mapped back from the
    clustered copy, if any, to first order; a landmark keeps its SMACOF position)."""
    landmarks = rows.landmarks
    uv_comp = uv_surface
    if surface.coarse is not None:  # every vertex of the component from the copy's map, to first order
        uv_comp = surface.coarse.to_fine(uv_surface)
        landmarks = surface.coarse.representative[landmarks]
        uv_comp[landmarks] = U  # a landmark's vertex keeps its SMACOF position, as on the mesh itself
    n, nc = len(comp.comp_of), len(comp.V)
    flattened = comp.flattened
    idx = np.flatnonzero(flattened)
    orig_of_comp = np.full(nc, n, np.int64)
    np.minimum.at(orig_of_comp, comp.comp_of[idx], idx)  # first original vertex of each merged one
    uv = np.full((n, 2), np.nan)
    uv[flattened] = uv_comp[comp.comp_of[flattened]]
    return uv, orig_of_comp[landmarks]


def landmark_distortion(U, DL, weights):
    """Relative RMS error of the planar against the geodesic landmark distances over the weighted pairs."""
    E = pairwise_distances(U)
    W = weights if weights is not None else 1.0 - np.eye(len(U))
    return float(np.sqrt(np.sum(W * (E - DL) ** 2) / max(np.sum(W * DL**2), np.finfo(float).tiny)))
