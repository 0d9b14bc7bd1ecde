"""``flatten``: landmark-MDS flattening of a surface as a sequence of named steps.

:func:`flatten` checks its options and runs, in order: :func:`_largest_component`
(merge duplicates, keep the largest component), :func:`_prepare_surface` (the
denoised, relief-removed, hole-closed surface the geodesics run on, clustered
when much finer than the landmarks need), :func:`_landmark_rows` (landmarks and
their distance rows), :func:`_initial_embedding` (classical scaling),
:func:`_pair_weights` (the topological constraint), :func:`smacof`,
:func:`_interpolate_vertices` and :func:`_to_input_vertices`. Each step takes
the previous steps' results and can be run alone.
"""

import inspect
import time
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .. import mesh as _mesh
from .._checks import _fail, check_bool, check_float, check_int, check_mesh
from .._progress import as_progress, subprogress
from ..errors import InvalidMeshError, RegridWarning
from ..geodesics import GeodesicSolver
from ..result import Flattening
from .anchored import _BOUND_RADII, _auto_anchors, _boundary_rows_estimate, _seed_nearest, _sparse_landmark_matrix
from .coarse import _coarse_cell, _CoarseCopy
from .constraint import _kept_pairs
from .interpolation import _interpolate_kernel, interpolate
from .mds import _pairwise, classical_scaling, smacof
from .surface import _adjacency, _close_holes, _denoise
from .._threads import prefer_threading_layer

__all__ = ["flatten", "flattenable_vertices", "MIN_LANDMARKS"]

#: Fewest landmarks a flattening takes (classical scaling in the plane needs three points).
MIN_LANDMARKS = 3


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


def _largest_component(V, F, caller="flatten"):
    """Merge exact duplicate vertices and keep the largest connected component (a :class:`_Component`)."""
    n = V.shape[0]
    Vm, Fm, merged_of = _mesh.merge_duplicate_vertices(V, F)
    if len(Fm) == 0:
        raise InvalidMeshError(f"{caller}: every face has a repeated vertex (after merging duplicates).")
    Em = _mesh.unique_edges(Fm)
    Am = _adjacency(Em, len(Vm))  # one edge list and adjacency for components, denoising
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
    Ac = Am if nc == len(Vm) else _adjacency(Ec, nc)
    return _Component(V=Vc, F=Fc, A=Ac, comp_of=index_in_comp[merged_of], n_merged=int(n - len(Vm)),
                      edge_length=edge_length)


def flattenable_vertices(V, F):
    """How many vertices :func:`flatten` embeds: those of the largest component, duplicates merged.

    This is the most landmarks `flatten` accepts for ``V, F``; a caller that
    derives a landmark count from areas clamps it to this.

    Examples
    --------
    >>> from regrid import synthetic
    >>> s = synthetic.make("square", n_vertices=2000)
    >>> flattenable_vertices(s.V, s.F) == len(s.V)
    True
    """
    Vm, Fm, _ = _mesh.merge_duplicate_vertices(np.asarray(V, float), np.asarray(F, np.int64))
    if len(Fm) == 0:
        return 0
    labels = _mesh.connected_components(Fm, len(Vm))[1]
    largest = int(np.argmax(np.bincount(labels[Fm[:, 0]])))  # by faces, as flatten picks it
    return int(np.count_nonzero(labels == largest))


def _prepare_surface(comp, n_landmarks, *, denoise=True, n_denoise_steps=40, smooth_relief=True,
                     coarse_to_fine=True, close_holes=True):
    """The :class:`_Surface` the geodesics of `n_landmarks` landmarks run on, from a :class:`_Component`."""
    if denoise:
        Vd, denoise_stats = _denoise(
            comp.V, comp.F, comp.A, comp.edge_length, max_steps=n_denoise_steps,
            relief_radius=_mesh.smoothing_radius(comp.V, comp.F) if smooth_relief else 0.0,
        )
    else:
        Vd, denoise_stats = comp.V, {}
    # coarse to fine: geodesics on a clustered copy of a much finer mesh
    t = time.perf_counter()
    cell = _coarse_cell(Vd, comp.F, n_landmarks, comp.edge_length) if coarse_to_fine else 0.0
    coarse = _CoarseCopy(Vd, comp.F, cell) if cell > 0 else None
    if coarse is not None and len(coarse.V) < 4 * n_landmarks:
        coarse = None  # not enough vertices to carry the landmarks: flatten the mesh itself
    Vs, Fs = (Vd, comp.F) if coarse is None else (coarse.V, coarse.F)
    seconds_coarsen = time.perf_counter() - t
    # the copy's own boundary has clustering defects (pinches, slivers): its holes
    # and outer boundary are the mesh's loops, mapped to clusters
    loops = _mesh.boundary_loops(comp.F) if coarse is None else coarse.loops(_mesh.boundary_loops(comp.F))
    if close_holes:
        Vg, Fg, open_loops, n_closed = _close_holes(Vs, Fs, loops)
    else:
        Vg, Fg, open_loops, n_closed = Vs, Fs, loops, 0
    return _Surface(V=Vs, F=Fs, coarse=coarse, cell=float(cell) if coarse is not None else 0.0,
                    V_geodesic=Vg, F_geodesic=Fg, open_loops=open_loops, n_closed=int(n_closed),
                    denoise_stats=denoise_stats, seconds_coarsen=seconds_coarsen)


def _landmark_rows(surface, n_landmarks, *, seed=0, n_anchors=None, constraint_tol=0.01,
                   geodesic_solver=None, progress=None, timings=None):
    """Farthest-point landmarks of a :class:`_Surface` and their distances (a :class:`_LandmarkRows`).

    Fills `timings` (a dict, if given) with ``solver``, ``fps`` and ``distances`` seconds.
    """
    timings = {} if timings is None else timings
    report = as_progress(progress)
    Vg, Fg = surface.V_geodesic, surface.F_geodesic
    ns = len(surface.V)
    t = time.perf_counter()
    solver = GeodesicSolver(Vg, Fg)
    timings["solver"] = time.perf_counter() - t
    report(0.08, "flatten: geodesic solver built")
    t = time.perf_counter()
    # the virtual vertices that fill holes (appended after the real ones) never become landmarks
    fps = solver.farthest_point_sampling(n_landmarks, seed=seed, n_candidates=ns,
                                         progress=subprogress(progress, 0.08, 0.12))
    landmarks = fps.indices.astype(np.int64)
    radius = fps.radius
    timings["fps"] = time.perf_counter() - t
    t = time.perf_counter()
    m = n_landmarks
    n_rows = m if geodesic_solver is not None else min(m, _auto_anchors(ns, m) if n_anchors is None else n_anchors)
    if n_rows == m:
        rows = solver if geodesic_solver is None else geodesic_solver(Vg, Fg)
        D = rows.distances(landmarks, out_dtype=np.float32, progress=subprogress(progress, 0.12, 0.8))
        Dv = D[:, :ns]  # a view: virtual vertices are the last columns
        DL = np.asarray(Dv[:, landmarks], dtype=np.float64)
        DL = 0.5 * (DL + DL.T)
        np.fill_diagonal(DL, 0.0)
        if not np.all(np.isfinite(DL)):  # cannot happen on one component; guard the algebra
            DL = np.where(np.isfinite(DL), DL, np.nanmax(DL[np.isfinite(DL)]))
        known, fronts, bound = None, None, 0.0
    else:
        # anchors: the first n_rows landmarks (an FPS prefix, itself well spread) get full rows
        D = solver.distances(landmarks[:n_rows], out_dtype=np.float32, progress=subprogress(progress, 0.12, 0.6))
        Dv = D[:, :ns]
        bound = _BOUND_RADII * float(radius[-1]) * (1.0 + constraint_tol)
        fronts = solver.bounded_distances(landmarks[n_rows:], bound, progress=subprogress(progress, 0.6, 0.8))
        DL_nan = _sparse_landmark_matrix(Dv, landmarks, *fronts, len(Vg))
        known = np.isfinite(DL_nan)
        np.fill_diagonal(known, False)
        DL = np.where(known, DL_nan, 0.0)
    timings["distances"] = time.perf_counter() - t
    return _LandmarkRows(landmarks=landmarks, radius=radius, D=Dv, DL=DL, known=known, n_rows=int(n_rows),
                         fronts=fronts, bound=float(bound))


def _initial_embedding(rows):
    """(m, 2) start for SMACOF: classical scaling of all landmarks, or, with bounded fronts, of the
    anchors, the other landmarks placed by the landmark-MDS formula from their anchor distances."""
    if not rows.sparse:
        return classical_scaling(rows.DL, 2)
    na = rows.n_rows
    Xa = classical_scaling(rows.DL[:na, :na], 2)
    return interpolate(rows.DL[:na, :na], Xa, rows.DL[:na], refine=False)


def _landmark_spacing(rows):
    """Median distance of a landmark to its nearest (known) landmark."""
    m = len(rows.landmarks)
    DL_inf = np.where(np.eye(m, dtype=bool) | (False if rows.known is None else ~rows.known), np.inf, rows.DL)
    return float(np.median(DL_inf.min(axis=1)))


def _pair_weights(surface, rows, *, constrained=True, constraint_tol=0.01):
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
            _boundary_rows_estimate(Al, Ab, np.ascontiguousarray(Dv[:, boundary], dtype=np.float64), bidx,
                                    *rows.fronts, rows.bound, Db)
        keep = _kept_pairs(Db, DL, float(rows.radius[-1]), constraint_tol)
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


def _interpolate_vertices(rows, U, spacing, *, refine=True, n_neighbors=16):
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
        seed_d, seed_i = _seed_nearest(*rows.fronts, na, ns, k)
        Ua = U[:na]
        centre = Ua.mean(axis=0)
        P = np.ascontiguousarray(np.linalg.pinv(Ua - centre))
        Daa = DL[:na, :na]
        uv = np.empty((ns, 2))
        prefer_threading_layer()
        _interpolate_kernel(Dv, P, (Daa * Daa).mean(axis=0), centre, U, np.arange(na), seed_d, seed_i, k,
                            20 if refine else 0, max(spacing / 10.0, np.finfo(float).tiny), uv)
    check = uv[rows.landmarks]
    error = float(np.linalg.norm(check - U, axis=1).max() / spacing) if spacing > 0 else 0.0
    uv[rows.landmarks] = U
    return uv, error


def _to_input_vertices(comp, surface, rows, uv_surface, U):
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


def _distortion(U, DL, weights):
    """Relative RMS error of the planar against the geodesic landmark distances over the weighted pairs."""
    E = _pairwise(U)
    W = weights if weights is not None else 1.0 - np.eye(len(U))
    return float(np.sqrt(np.sum(W * (E - DL) ** 2) / max(np.sum(W * DL**2), np.finfo(float).tiny)))


def _embed_landmarks(V, F, caller, t_start, timings, report, progress, *, n_landmarks, seed, close_holes,
                     constrained, denoise, tol, max_iter, n_denoise_steps, constraint_tol, smooth_relief,
                     geodesic_solver, n_anchors, coarse_to_fine):
    """The steps of :func:`flatten` up to the landmarks' planar coordinates (checked arguments)."""
    n = V.shape[0]
    comp = _largest_component(V, F, caller)
    n_landmarks = check_int(n_landmarks, "n_landmarks", caller, min=MIN_LANDMARKS, max=len(comp.V))
    n_dropped = int(n - np.count_nonzero(comp.flattened))
    if n_dropped:
        warnings.warn(
            f"flatten: {n_dropped} of {n} vertices lie outside the largest connected component "
            "and are not flattened (their uv is NaN).",
            RegridWarning,
            stacklevel=4,
        )
    surface = _prepare_surface(comp, n_landmarks, denoise=denoise, n_denoise_steps=n_denoise_steps,
                               smooth_relief=smooth_relief, coarse_to_fine=coarse_to_fine and geodesic_solver is None,
                               close_holes=close_holes)
    timings["prepare"] = time.perf_counter() - t_start - surface.seconds_coarsen
    timings["coarsen"] = surface.seconds_coarsen
    report(0.02, "flatten: surface prepared")

    rows = _landmark_rows(surface, n_landmarks, seed=seed, n_anchors=n_anchors, constraint_tol=constraint_tol,
                          geodesic_solver=geodesic_solver, progress=progress, timings=timings)

    t = time.perf_counter()
    X0 = _initial_embedding(rows)
    timings["classical"] = time.perf_counter() - t
    t = time.perf_counter()
    spacing = _landmark_spacing(rows)
    pairs = _pair_weights(surface, rows, constrained=constrained, constraint_tol=constraint_tol)
    U, stress = smacof(rows.DL, X0, weights=pairs.weights, tol=tol, max_iter=max_iter)
    timings["smacof"] = time.perf_counter() - t
    report(0.85, "flatten: landmarks embedded")

    return comp, surface, rows, pairs, spacing, U, stress, n_dropped


def flatten(
    V,
    F,
    *,
    n_landmarks=500,
    seed=0,
    close_holes=True,
    constrained=True,
    denoise=True,
    tol=1e-5,
    max_iter=300,
    refine_interpolation=True,
    n_denoise_steps=40,
    constraint_tol=0.01,
    n_neighbors=16,
    smooth_relief=True,
    geodesic_solver=None,
    n_anchors=None,
    coarse_to_fine=True,
    progress=None,
):
    """Flatten a surface into the plane by landmark MDS.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    n_landmarks : int, default=500
        Farthest-point landmarks, ``3 <= n_landmarks <=`` vertices of the
        flattened (largest) component. The paper uses 500.
    seed : int, default=0
        Seed of the random first landmark.
    close_holes : bool, default=True
        Close every inner boundary loop (all but the one of largest 3D
        length) with virtual triangles (rings shrunk towards the hole's
        centre), used only for the geodesics, so that distances cross holes
        instead of bending around them.
    constrained : bool, default=True
        Drop landmark pairs whose geodesic runs along the boundary left open
        (topologically constrained MDS, Rosman et al.) and fit the rest by
        weighted SMACOF.
    denoise : bool, default=True
        Compute the geodesics on a denoised copy: spikes replaced by their
        neighbour mean along the normal, then Taubin steps (at most
        `n_denoise_steps`), displacements projected onto the normal.
    tol : float, default=1e-5
        SMACOF stops when the relative stress decrease of one iteration is
        below `tol`.
    max_iter : int, default=300
        Maximum SMACOF iterations (0: classical scaling only).
    refine_interpolation : bool, default=True
        Refine the interpolated vertices by local stress majorisation
        against their `n_neighbors` nearest landmarks (see
        :func:`interpolate`).
    n_denoise_steps : int, default=40
        Most Taubin lambda/mu steps of the denoised copy, ``>= 0``; they run
        in blocks of 5 while a block still lowers the roughness (median
        normal offset from the neighbour mean) by 5%, so a clean surface
        gets 5 steps and a noisy one up to this many.
    constraint_tol : float, default=0.01
        Relative slack ``eps`` of the boundary criterion
        ``d(i, bd) + d(j, bd) <= d(i, j) (1 + eps)``; it absorbs the first-order
        fast-marching error (about 1%).
    n_neighbors : int, default=16
        Landmarks used per vertex by the interpolation refinement.
    smooth_relief : bool, default=True
        With `denoise`, also remove the relief (stamps, long-wavelength
        noise) from the geodesic copy by a shrink-compensated umbrella
        low-pass of radius 4 % of ``sqrt(area)`` (see
        :func:`regrid.mesh.base_offset`), so distances are measured on
        the base surface; vertices move only along the normal.
    geodesic_solver : callable, default=None
        Alternative backend for the landmark distance rows:
        ``geodesic_solver(V, F)`` returns an object with
        ``.distances(sources, *, out_dtype, progress)`` like
        :class:`GeodesicSolver` (e.g. the pymeshlab filter in
        ``regrid.filters``). It is called on the prepared surface (merged,
        largest component, denoised, holes closed); landmarks are still chosen
        by fast marching. None uses fast marching for everything. A custom
        backend always computes full rows (`n_anchors` is ignored).
    n_anchors : int, default=None
        Landmarks (the first ones in FPS order) whose distance rows are
        computed over the whole surface, ``>= 3``; the others get fronts
        bounded to a few landmark spacings (see Notes). None: all landmarks
        while ``n_vertices * n_landmarks <= 5e6`` (e.g. 500 landmarks up to
        10K vertices), else ``max(64, 5e6 // n_vertices)`` (100 at 50K, 64
        from 80K vertices on).
    coarse_to_fine : bool, default=True
        When the mesh is much finer than the landmarks need (see Notes),
        compute the geodesics, landmarks, MDS and interpolation on a
        clustered copy of the prepared surface, then map the coordinates to
        every vertex to first order. False always flattens the mesh itself.
    progress : callable, default=None
        ``progress(fraction, message)``.

    Returns
    -------
    Flattening
        ``uv`` (n, 2), NaN on vertices outside the largest component;
        ``landmarks``, ``landmark_uv``, ``stress`` (normalised, entry 0 the
        classical-scaling start), ``distortion`` (lower is better),
        ``flattened``, ``edge_length``; ``timings`` in seconds for
        ``prepare``, ``solver``, ``fps``, ``distances``, ``classical``,
        ``smacof``, ``interpolation`` and ``total``; ``info`` with ``n_pairs_dropped``,
        ``n_pairs``, ``n_holes_closed``, ``constraint_fallback`` (True when
        the kept pairs did not connect the landmarks), ``denoise`` (dict, empty when
        `denoise` is False: ``n_spikes``, ``n_taubin_steps``,
        ``roughness_before``, ``roughness_after`` (median normal offset / h),
        ``rms_shift``, ``max_shift``), ``iterations``,
        ``n_vertices_dropped``, ``n_duplicates_merged``, ``landmark_spacing``,
        ``interpolation_error`` (largest distance of an interpolated landmark
        from its SMACOF position, relative to ``landmark_spacing``),
        ``n_anchors`` (landmarks with full distance rows; ``n_landmarks``
        when all have them).

    Raises
    ------
    InvalidMeshError
        For unusable `V, F` (empty, non-finite, bad indices).
    InvalidParameterError
        For out-of-range options, e.g. more landmarks than vertices.

    Warns
    -----
    RegridWarning
        When vertices outside the largest component are left unflattened.

    Notes
    -----
    Section 3.1 of Mitra, Bronstein & Bronstein (2010): FPS landmarks
    (eq. 1), fast-marching distances, classical scaling, SMACOF (eq. 2-3),
    landmark interpolation.

    The topological constraint (Rosman et al.) drops a landmark pair when a
    path through the open boundary is as short as its geodesic, i.e. the
    geodesic touches the boundary. The usual test
    ``d(i, bd) + d(j, bd) <= d(i, j) (1 + eps)`` is only a lower bound of the
    length through the boundary: on a plain rectangle it drops about 75 % of
    the pairs (every pair of landmarks nearer the border than to each other),
    and every pair of a landmark lying on the boundary. Because the
    fast-marching rows ``d(i, p)`` from every landmark to every boundary vertex
    ``p`` are already in the distance matrix, the exact test
    ``min_p d(i, p) + d(p, j) <= d(i, j) (1 + eps)`` is used instead (a small
    compiled loop, ``m^2/2 x |bd|``), with ``p`` restricted to boundary
    vertices farther than the landmark covering radius (last FPS radius) from
    both ends, so a geodesic that merely starts or ends on the boundary is
    not "touching" it. These distances carry the same first-order
    fast-marching error as ``d(i, j)``, which ``constraint_tol`` absorbs; a
    multi-source edge Dijkstra for ``d(., bd)`` would overestimate by the 2-8 %
    of graph paths, more than the slack. On a convex sheet the test drops
    only pairs grazing a straight border (a few percent); on a sheet with a
    bite it drops the pairs whose geodesic wraps around the bite. If the kept
    pairs do not connect all landmarks the constraint is not applied.
    Classical scaling uses all pairs (a sane start even when many are
    dropped); SMACOF uses the kept ones.

    Large meshes (``n_vertices * n_landmarks > 5e6`` by default, see
    `n_anchors`): full rows cost ``n`` vertex updates per landmark, so only
    the first ``n_anchors`` landmarks of the FPS order (a coarser FPS sample
    themselves) get them; every other landmark's front stops at
    ``4 (1 + constraint_tol)`` covering radii (99 % of the vertices have their
    16 nearest landmarks that close; the values are the full march's,
    unchanged). The known pairs are then anchor-to-landmark and
    landmark-to-landmark within that radius: the anchors are placed by
    classical scaling, the other landmarks by the landmark-MDS formula from
    their anchor distances, and weighted SMACOF fits the known (and kept)
    pairs. The constraint test uses exact boundary distances where a front
    reached the boundary vertex, else the anchor lower bound
    ``max_a |d(a, i) - d(a, p)|`` (it can only drop a pair more). Vertices
    start from the formula over the anchors and are refined against their
    nearest landmarks from the bounded fronts and the anchor rows. The cost
    drops from ``m n`` to about ``(n_anchors + 30) n`` vertex updates and the
    matrix from ``m x n`` to ``n_anchors x n`` float32 (1M vertices, 500
    landmarks: 64 anchors, 0.26 GB instead of 2 GB); on the test sheets
    (bent, holes, bite, windows) the flat RMS is unchanged to 1e-5 of the
    diameter.

    Coarse to fine (`coarse_to_fine`): the landmark spacing ``sqrt(2 area /
    (sqrt(3) m))`` needs about ``EDGES_PER_SPACING`` (10) edges, what the
    50K-vertex sheets have at 500 landmarks. When a cell of a tenth of the
    spacing is at least two mean edges, the prepared (denoised,
    relief-removed) surface is clustered with that cell
    (:func:`regrid.mesh.cluster_vertices`, its largest component kept) and
    everything from the boundary loops to the interpolation runs on the
    copy; each vertex then takes the partition-of-unity blend of the copy's
    coordinates extrapolated along their least-squares gradients
    (``_CoarseCopy.to_fine``), exact for a map linear on a plane and
    ``O(h_copy**2 / R)`` on a surface bent to radius ``R``. The copy has
    about ``100 m`` vertices whatever the resolution, so above ~200K
    vertices (500 landmarks) the geodesics cost a constant and the rest is
    linear. `landmarks` are then the vertices nearest the copy's landmark
    clusters; ``info["n_coarse_vertices"]`` and ``info["coarse_cell"]``
    report the copy (0 when the mesh itself was flattened).

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial import Delaunay
    >>> P = np.random.default_rng(0).random((400, 2))
    >>> V = np.c_[P, np.zeros(len(P))]
    >>> res = flatten(V, Delaunay(P).simplices, n_landmarks=40)
    >>> res.uv.shape, bool(res.distortion < 0.02)
    ((400, 2), True)
    """
    caller = "flatten"
    t_start = time.perf_counter()
    V, F = check_mesh(V, F, caller)
    n_landmarks = check_int(n_landmarks, "n_landmarks", caller, min=MIN_LANDMARKS)
    seed = check_int(seed, "seed", caller, min=0)
    close_holes = check_bool(close_holes, "close_holes", caller)
    constrained = check_bool(constrained, "constrained", caller)
    denoise = check_bool(denoise, "denoise", caller)
    tol = check_float(tol, "tol", caller, min=0.0, min_exclusive=True)
    max_iter = check_int(max_iter, "max_iter", caller, min=0)
    refine_interpolation = check_bool(refine_interpolation, "refine_interpolation", caller)
    n_denoise_steps = check_int(n_denoise_steps, "n_denoise_steps", caller, min=0)
    constraint_tol = check_float(constraint_tol, "constraint_tol", caller, min=0.0)
    n_neighbors = check_int(n_neighbors, "n_neighbors", caller, min=1)
    smooth_relief = check_bool(smooth_relief, "smooth_relief", caller)
    if n_anchors is not None:
        n_anchors = check_int(n_anchors, "n_anchors", caller, min=3)
    coarse_to_fine = check_bool(coarse_to_fine, "coarse_to_fine", caller)
    if geodesic_solver is not None and not callable(geodesic_solver):
        _fail("geodesic_solver", caller, "a callable (V, F) -> solver, or None", geodesic_solver)
    report = as_progress(progress)
    timings = {}
    n = V.shape[0]
    comp, surface, rows, pairs, spacing, U, stress, n_dropped = _embed_landmarks(
        V, F, caller, t_start, timings, report, progress, n_landmarks=n_landmarks, seed=seed,
        close_holes=close_holes, constrained=constrained, denoise=denoise, tol=tol, max_iter=max_iter,
        n_denoise_steps=n_denoise_steps, constraint_tol=constraint_tol, smooth_relief=smooth_relief,
        geodesic_solver=geodesic_solver, n_anchors=n_anchors, coarse_to_fine=coarse_to_fine)

    t = time.perf_counter()
    uv_surface, interp_err = _interpolate_vertices(rows, U, spacing, refine=refine_interpolation,
                                                   n_neighbors=n_neighbors)
    timings["interpolation"] = time.perf_counter() - t
    t = time.perf_counter()
    uv, landmarks = _to_input_vertices(comp, surface, rows, uv_surface, U)
    if surface.coarse is not None:
        timings["transfer"] = time.perf_counter() - t
    distortion = _distortion(U, rows.DL, pairs.weights)
    timings["total"] = time.perf_counter() - t_start
    report(1.0, "flatten: done")
    info = {
        "n_pairs": pairs.n_pairs,
        "n_pairs_dropped": pairs.n_pairs_dropped,
        "n_holes_closed": surface.n_closed,
        "constraint_fallback": pairs.fallback,
        "denoise": surface.denoise_stats,
        "iterations": int(len(stress) - 1),
        "n_vertices_dropped": n_dropped,
        "n_duplicates_merged": comp.n_merged,
        "landmark_spacing": spacing,
        "interpolation_error": interp_err,
        "n_anchors": rows.n_rows,
        "n_coarse_vertices": int(len(surface.V)) if surface.coarse is not None else 0,
        "coarse_cell": surface.cell,
    }
    return Flattening(
        uv=uv,
        landmarks=landmarks,
        landmark_uv=U,
        stress=stress,
        distortion=distortion,
        flattened=comp.flattened,
        edge_length=comp.edge_length,
        timings=timings,
        info=info,
    )


def flattening_distortion(V, F, *, n_landmarks=500, seed=0):
    """The :attr:`Flattening.distortion` that :func:`flatten` with the same arguments reports, without its uv.

    The distortion is measured at the landmarks alone, so the placement of
    the other vertices (interpolation and its refinement) is skipped: a
    cheaper answer to "does this surface flatten within a bound?".

    Examples
    --------
    >>> from regrid import synthetic
    >>> s = synthetic.make("square", n_vertices=2000)
    >>> flattening_distortion(s.V, s.F, n_landmarks=40) == flatten(s.V, s.F, n_landmarks=40).distortion
    True
    """
    caller = "flattening_distortion"
    t_start = time.perf_counter()
    V, F = check_mesh(V, F, caller)
    n_landmarks = check_int(n_landmarks, "n_landmarks", caller, min=MIN_LANDMARKS)
    seed = check_int(seed, "seed", caller, min=0)
    # flatten's defaults for every step before the interpolation
    skipped = ("n_landmarks", "seed", "progress", "refine_interpolation", "n_neighbors")
    defaults = {k: p.default for k, p in inspect.signature(flatten).parameters.items()
                if p.kind is inspect.Parameter.KEYWORD_ONLY and k not in skipped}
    _, _, rows, pairs, _, U, _, _ = _embed_landmarks(V, F, caller, t_start, {}, as_progress(None), None,
                                                     n_landmarks=n_landmarks, seed=seed, **defaults)
    return _distortion(U, rows.DL, pairs.weights)
