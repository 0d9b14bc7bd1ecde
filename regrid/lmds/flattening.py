"""``flatten``: landmark-MDS flattening of a surface as a sequence of named steps.

:func:`flatten` checks its options and runs, in order (the steps in
:mod:`regrid.lmds.steps`): :func:`largest_component`
(merge duplicates, keep the largest component), :func:`prepare_surface` (the
denoised, relief-removed, hole-closed surface the geodesics run on, clustered
when much finer than the landmarks need), :func:`surface_geodesics` (its
solver and landmark sampler), :func:`landmark_rows` (landmarks and
their distance rows), :func:`initial_embedding` (classical scaling),
:func:`pair_weights` (the topological constraint), :func:`smacof`,
:func:`interpolate_vertices` and :func:`to_input_vertices`. Each step takes
the previous steps' results and can be run alone. :func:`flatten_prefix`
stops after the embedding of the first landmarks (a
:class:`FlatteningPrefix`, whose ``flatten()`` continues to all of them).
"""

import inspect
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import mesh as _mesh
from .._checks import raise_parameter_error, check_bool, check_float, check_int, check_mesh
from .._progress import as_progress
from ..errors import RegridWarning
from ..result import Flattening
from .mds import smacof
from .steps import (
    initial_embedding,
    interpolate_vertices,
    landmark_distortion,
    landmark_rows,
    landmark_spacing,
    largest_component,
    pair_weights,
    prepare_surface,
    surface_geodesics,
    to_input_vertices,
)

__all__ = ["flatten", "flatten_prefix", "FlatteningPrefix", "flattenable_vertices", "MIN_LANDMARKS"]

#: Fewest landmarks a flattening takes (classical scaling in the plane needs three points).
MIN_LANDMARKS = 3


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


def _checked_options(caller, options):
    """:func:`flatten`'s keyword options (all of them, but `n_landmarks` and `progress`), checked."""
    o = dict(options)
    o["seed"] = check_int(o["seed"], "seed", caller, min=0)
    for name in ("close_holes", "constrained", "denoise", "refine_interpolation", "smooth_relief", "coarse_to_fine"):
        o[name] = check_bool(o[name], name, caller)
    o["tol"] = check_float(o["tol"], "tol", caller, min=0.0, min_exclusive=True)
    o["max_iter"] = check_int(o["max_iter"], "max_iter", caller, min=0)
    o["n_denoise_steps"] = check_int(o["n_denoise_steps"], "n_denoise_steps", caller, min=0)
    o["constraint_tol"] = check_float(o["constraint_tol"], "constraint_tol", caller, min=0.0)
    o["n_neighbors"] = check_int(o["n_neighbors"], "n_neighbors", caller, min=1)
    if o["n_anchors"] is not None:
        o["n_anchors"] = check_int(o["n_anchors"], "n_anchors", caller, min=3)
    if o["geodesic_solver"] is not None and not callable(o["geodesic_solver"]):
        raise_parameter_error("geodesic_solver", caller, "a callable (V, F) -> solver, or None", o["geodesic_solver"])
    return o


def _prefix(caller, V, F, n_first, n_landmarks, progress, options):
    """The :class:`FlatteningPrefix` of `n_first` of `n_landmarks` landmarks (arguments unchecked)."""
    t_start = time.perf_counter()
    V, F = check_mesh(V, F, caller)
    n_landmarks = check_int(n_landmarks, "n_landmarks", caller, min=MIN_LANDMARKS)
    n_first = check_int(n_first, "n_first", caller, min=MIN_LANDMARKS, max=n_landmarks)
    o = _checked_options(caller, options)
    report = as_progress(progress)
    timings = {}
    n = V.shape[0]
    comp = largest_component(V, F, caller)
    n_landmarks = check_int(n_landmarks, "n_landmarks", caller, min=MIN_LANDMARKS, max=len(comp.V))
    n_dropped = int(n - np.count_nonzero(comp.flattened))
    if n_dropped:
        warnings.warn(
            f"{n_dropped} of {n} vertices lie outside the mesh's largest connected component "
            "and are not flattened (their uv is NaN): no relief grid is sought on them.",
            RegridWarning,
            stacklevel=4,
        )
    # the surface is prepared for all the landmarks: the first ones run on it too
    surface = prepare_surface(comp, n_landmarks, denoise=o["denoise"], n_denoise_steps=o["n_denoise_steps"],
                              smooth_relief=o["smooth_relief"],
                              coarse_to_fine=o["coarse_to_fine"] and o["geodesic_solver"] is None,
                              close_holes=o["close_holes"])
    timings["prepare"] = time.perf_counter() - t_start - surface.seconds_coarsen
    timings["coarsen"] = surface.seconds_coarsen
    report(0.02, "flatten: surface prepared")
    geodesics = surface_geodesics(surface, seed=o["seed"], timings=timings)
    embedding = _embedding(surface, geodesics, n_first, o, progress, report, timings)
    timings["total"] = time.perf_counter() - t_start
    return FlatteningPrefix(n_first=n_first, n_landmarks=n_landmarks, distortion=embedding.distortion,
                            timings=timings, _state=_PrefixState(comp, surface, geodesics, embedding, n_dropped, o))


@dataclass(frozen=True, eq=False)
class _Embedding:
    """The landmarks' rows and planar coordinates `U` (SMACOF `stress` per iteration), the pair
    weights, landmark spacing and distortion."""

    rows: object
    pairs: object
    spacing: float
    U: np.ndarray
    stress: np.ndarray
    distortion: float


def _embedding(surface, geodesics, n_landmarks, o, progress, report, timings, earlier=None):
    """The :class:`_Embedding` of the first `n_landmarks` landmarks of `geodesics` (checked options
    `o`; `earlier`: the rows of fewer of them, see :func:`landmark_rows`)."""
    rows = landmark_rows(surface, n_landmarks, n_anchors=o["n_anchors"], constraint_tol=o["constraint_tol"],
                         geodesic_solver=o["geodesic_solver"], geodesics=geodesics, earlier=earlier,
                         progress=progress, timings=timings)
    t = time.perf_counter()
    X0 = initial_embedding(rows)
    timings["classical"] = time.perf_counter() - t
    t = time.perf_counter()
    spacing = landmark_spacing(rows)
    pairs = pair_weights(surface, rows, constrained=o["constrained"], constraint_tol=o["constraint_tol"])
    U, stress = smacof(rows.DL, X0, weights=pairs.weights, tol=o["tol"], max_iter=o["max_iter"])
    timings["smacof"] = time.perf_counter() - t
    report(0.85, "flatten: landmarks embedded")
    return _Embedding(rows=rows, pairs=pairs, spacing=spacing, U=U, stress=stress,
                      distortion=landmark_distortion(U, rows.DL, pairs.weights))


@dataclass(frozen=True, eq=False)
class _PrefixState:
    """What :meth:`FlatteningPrefix.flatten` continues from: the steps' records, the vertices
    dropped and the checked options."""

    comp: object
    surface: object
    geodesics: object
    embedding: _Embedding
    n_dropped: int
    options: dict


@dataclass(frozen=True, eq=False)
class FlatteningPrefix:
    """The first landmarks of a :func:`flatten`, embedded; made by :func:`flatten_prefix`.

    Attributes
    ----------
    n_first : int
        Landmarks embedded: the first of the flattening's farthest-point order.
    n_landmarks : int
        Landmarks of the whole flattening (the surface is prepared for them).
    distortion : float
        :attr:`Flattening.distortion` of the `n_first` landmarks' embedding.
    timings : dict
        Seconds of ``prepare``, ``coarsen``, ``solver``, ``fps``,
        ``distances``, ``classical``, ``smacof`` and ``total``.
    """

    n_first: int
    n_landmarks: int
    distortion: float
    timings: dict
    _state: _PrefixState = field(repr=False)

    def flatten(self, *, progress=None):
        """The :class:`Flattening` of all `n_landmarks`, continued from this prefix.

        It equals ``flatten(V, F, n_landmarks=n_landmarks, ...)`` with the
        prefix's arguments (the same float operations on the same values): the
        prepared surface, its geodesic solver, the farthest-point sampling
        and the full distance rows of the first landmarks are this prefix's,
        and only the landmarks after `n_first` are sampled and marched. Its
        ``timings`` hold the steps it runs, and the prefix's too when
        ``n_first == n_landmarks`` (nothing left to embed; ``total`` then
        counts both); ``progress(fraction, message)``.
        May be called again: each call returns an equal flattening.

        Examples
        --------
        >>> from regrid import synthetic
        >>> s = synthetic.make("perforated", n_vertices=3000)
        >>> prefix = flatten_prefix(s.V, s.F, n_first=30, n_landmarks=90)
        >>> bool((prefix.flatten().uv == flatten(s.V, s.F, n_landmarks=90).uv).all())
        True
        """
        st, o = self._state, self._state.options
        report = as_progress(progress)
        t_start = time.perf_counter()
        fresh = self.n_first == self.n_landmarks
        timings = dict(self.timings) if fresh else {}
        embedding = st.embedding if fresh else _embedding(st.surface, st.geodesics, self.n_landmarks, o, progress,
                                                          report, timings, earlier=st.embedding.rows)
        rows, U, comp, surface = embedding.rows, embedding.U, st.comp, st.surface
        t = time.perf_counter()
        uv_surface, interp_err = interpolate_vertices(rows, U, embedding.spacing, refine=o["refine_interpolation"],
                                                      n_neighbors=o["n_neighbors"])
        timings["interpolation"] = time.perf_counter() - t
        t = time.perf_counter()
        uv, landmarks = to_input_vertices(comp, surface, rows, uv_surface, U)
        if surface.coarse is not None:
            timings["transfer"] = time.perf_counter() - t
        timings["total"] = time.perf_counter() - t_start + (self.timings["total"] if fresh else 0.0)
        report(1.0, "flatten: done")
        pairs = embedding.pairs
        info = {
            "n_pairs": pairs.n_pairs,
            "n_pairs_dropped": pairs.n_pairs_dropped,
            "n_holes_closed": surface.n_closed,
            "constraint_fallback": pairs.fallback,
            "denoise": surface.denoise_stats,
            "iterations": int(len(embedding.stress) - 1),
            "n_vertices_dropped": st.n_dropped,
            "n_duplicates_merged": comp.n_merged,
            "landmark_spacing": embedding.spacing,
            "interpolation_error": interp_err,
            "n_anchors": rows.n_rows,
            "n_coarse_vertices": int(len(surface.V)) if surface.coarse is not None else 0,
            "coarse_cell": surface.cell,
        }
        return Flattening(
            uv=uv,
            landmarks=landmarks,
            landmark_uv=U,
            stress=embedding.stress,
            distortion=embedding.distortion,
            flattened=comp.flattened,
            edge_length=comp.edge_length,
            timings=timings,
            info=info,
        )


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
    (``CoarseCopy.to_fine``), exact for a map linear on a plane and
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
    return _prefix("flatten", V, F, n_landmarks, n_landmarks, progress, dict(
        seed=seed, close_holes=close_holes, constrained=constrained, denoise=denoise, tol=tol, max_iter=max_iter,
        refine_interpolation=refine_interpolation, n_denoise_steps=n_denoise_steps, constraint_tol=constraint_tol,
        n_neighbors=n_neighbors, smooth_relief=smooth_relief, geodesic_solver=geodesic_solver,
        n_anchors=n_anchors, coarse_to_fine=coarse_to_fine)).flatten(progress=progress)


def flatten_prefix(V, F, *, n_first=100, n_landmarks=500, seed=0, progress=None, **options):
    """The first `n_first` of the `n_landmarks` landmarks of :func:`flatten`, embedded, to be continued.

    A cheap look at a flattening before it is paid in full: the surface is
    prepared as for `n_landmarks`, and the first `n_first` landmarks of the
    farthest-point order are embedded as ``flatten`` embeds landmarks;
    :meth:`FlatteningPrefix.flatten` then continues to all `n_landmarks`
    without preparing, sampling or marching again what the prefix did.

    Parameters
    ----------
    V, F : ndarray
        The mesh, as for :func:`flatten`.
    n_first : int, default=100
        Landmarks of the prefix, ``3 <= n_first <= n_landmarks``.
    n_landmarks : int, default=500
        Landmarks of the whole flattening.
    seed : int, default=0
        Seed of the random first landmark.
    progress : callable, default=None
        ``progress(fraction, message)`` of the prefix.
    **options
        :func:`flatten`'s other keyword options, for the whole flattening.

    Returns
    -------
    FlatteningPrefix
        ``distortion`` of the prefix's embedding; ``flatten()`` the whole.

    Raises
    ------
    InvalidMeshError, InvalidParameterError
        As :func:`flatten` does (and for ``n_first > n_landmarks``); it warns
        as ``flatten`` does too.
    TypeError
        For an option :func:`flatten` does not take.

    Notes
    -----
    Farthest-point sampling is nested: sample ``k`` depends on the samples
    before it alone, so the first `n_first` landmarks of `n_landmarks` are
    the `n_first` landmarks sampled alone, and a distance row depends on
    its source alone. The prefix's embedding equals
    ``flatten(V, F, n_landmarks=n_first)``'s when the surface prepared for
    `n_landmarks` is the one prepared for `n_first` (both or neither
    clustered, see :func:`flatten`'s Notes, "Coarse to fine"); otherwise it
    is the same count of landmarks on the finer of the two.

    Examples
    --------
    >>> from regrid import synthetic
    >>> s = synthetic.make("perforated", n_vertices=3000)
    >>> prefix = flatten_prefix(s.V, s.F, n_first=30, n_landmarks=90)
    >>> bool(prefix.distortion < 0.03), prefix.flatten().landmarks.shape
    (True, (90,))
    """
    return _prefix("flatten_prefix", V, F, n_first, n_landmarks, progress, _with_defaults(
        "flatten_prefix", dict(options, seed=seed)))


def _with_defaults(caller, options):
    """:func:`flatten`'s keyword options but `n_landmarks` and `progress`: its defaults, updated by `options`."""
    defaults = {k: p.default for k, p in inspect.signature(flatten).parameters.items()
                if p.kind is inspect.Parameter.KEYWORD_ONLY and k not in ("n_landmarks", "progress")}
    unknown = sorted(set(options) - set(defaults))
    if unknown:
        raise TypeError(f"{caller}() got an unexpected keyword argument {unknown[0]!r}")
    return {**defaults, **options}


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
    return _prefix("flattening_distortion", V, F, n_landmarks, n_landmarks, None,
                   _with_defaults("flattening_distortion", {"seed": seed})).distortion
