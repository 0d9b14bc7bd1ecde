"""Geodesic distances on triangle meshes by fast marching (paper section 3.1).

The solver is a fast marching method on triangulated surfaces (Kimmel and
Sethian 1998): a Dijkstra-like front propagation in which a vertex's
tentative distance is computed from *two* accepted vertices ``v, o`` of an
incident triangle. The update uses the virtual-source construction: the
triangle is laid flat, the point ``S`` with ``|S v| = d_v`` and
``|S o| = d_o`` on the far side of edge ``(v, o)`` is the unfolded source, and
the update ``|S c|`` is accepted only when the ray ``S -> c`` crosses the edge
``(v, o)`` (the front reaches ``c`` through the triangle) and is causal
(``>= max(d_v, d_o)``); otherwise the edge updates ``d_v + |v c|`` apply.
Unlike the planar-wavefront update this is exact for a point source on a
developable surface, so it has no point-source error (about 1% mean error
otherwise) and reproduces Euclidean distances on flat meshes to ~1e-5.

Triangles obtuse at the updated vertex are split by unfolding neighbouring
triangles into their plane until a vertex is found inside the acute section
of the obtuse angle (Kimmel and Sethian, section 4); the two virtual
triangles and the virtual edge (a straight segment inside the unfolded
strip, hence a surface path) replace the obtuse corner. Unfolding and all
per-corner geometry are precomputed once by :class:`GeodesicSolver`.

Everything heavy runs in numba: one source's march is a compiled loop over an
indexed 4-ary heap with decrease-key; many sources run in parallel over the
available threads (``numba.set_num_threads`` limits them), each thread with
its own state arrays. A march is bound by memory latency (vertices are
accepted in front order, all over the mesh), so every vertex's update data
is one contiguous run of records, prefetched when the vertex is first queued.
"""

import numpy as np
import scipy.sparse as sp
from numba import get_num_threads
from scipy.sparse.csgraph import connected_components as _connected_components
from scipy.sparse.csgraph import reverse_cuthill_mckee

from . import mesh as _mesh
from ._checks import raise_parameter_error, check_float, check_int, check_mesh
from ._progress import as_progress
from ._threads import prefer_threading_layer
from .geodesic_march import bounded_parallel, distances_parallel, fps_steps
from .geodesic_records import MAX_UNFOLD, build_corners, face_neighbours, records_from_corners
from .result import FarthestPointSamples

__all__ = ["GeodesicSolver", "FarthestPointSampler", "geodesic_distances", "farthest_point_sampling"]


# --------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------


def _check_sources(sources, n, caller):
    arr = np.asarray(sources)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.integer) or arr.size == 0):
        raise_parameter_error("sources", caller, f"vertex indices (ints) in [0, {n - 1}]", sources)
    if arr.ndim > 1:
        raise_parameter_error("sources", caller, "a 1-D sequence of vertex indices", sources)
    arr = arr.reshape(-1).astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() >= n):
        raise_parameter_error("sources", caller, f"vertex indices (ints) in [0, {n - 1}]", sources)
    return arr


def _check_out_dtype(out_dtype, caller):
    try:
        dt = None if out_dtype is None else np.dtype(out_dtype)
    except TypeError:
        dt = None
    if dt is None or dt.type not in (np.float32, np.float64):
        raise_parameter_error("out_dtype", caller, "np.float32 or np.float64", out_dtype)
    return dt


class GeodesicSolver:
    """Fast-marching geodesic distances on a triangle mesh, precomputed once.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.

    Attributes
    ----------
    n_vertices : int
        Number of vertices ``n``.
    component_per_vertex : (n,) int ndarray
        Edge-connected component label of every vertex (an unreferenced
        vertex is a component of its own).
    largest_component : (k,) int64 ndarray
        Sorted vertex indices of the largest component (the one that
        farthest-point sampling, and the flattening, work on).
    mean_edge_length : float
        Mean length of the undirected edges, the mesh resolution ``h``.
    info : dict
        Precomputation statistics: ``n_obtuse_split`` corners split by
        unfolding, ``n_obtuse_unsplit`` obtuse corners whose unfolding hit a
        boundary (updated with the causality check only), ``n_degenerate``
        corners with (near) zero area (edge updates only).

    Raises
    ------
    InvalidMeshError
        For empty meshes, non-finite coordinates or bad face indices.

    Notes
    -----
    Fast marching (Kimmel & Sethian 1998), the distance solver of section
    3.1 of Mitra, Bronstein & Bronstein (2010). The solver tolerates
    boundaries and holes (fronts propagate only through triangles and
    edges), several components (unreachable vertices get ``inf``),
    duplicate vertices, zero-area faces (edge updates only), faces with
    repeated indices (their distinct pair acts as an edge) and
    non-manifold edges (updates use vertex-to-face adjacency; unfolding
    stops at such edges).

    Internally vertices are renumbered by reverse Cuthill-McKee for memory
    locality; results are returned in the caller's vertex order.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> round(float(GeodesicSolver(V, F).distances([0])[0, 3]), 4)
    1.4142
    """

    def __init__(self, V, F):
        V, F = check_mesh(V, F, "GeodesicSolver")
        n = V.shape[0]
        self.n_vertices = n
        # one edge list and adjacency for the statistics, components and ordering
        E = _mesh.unique_edges(F)
        self.mean_edge_length = float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean()) if len(E) else 0.0
        indptr, indices = _mesh.adjacency_csr(E[:, 0], E[:, 1], n)
        adj = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n, n))
        _, labels = _connected_components(adj, directed=False)
        self.component_per_vertex = labels
        area = float(_mesh.face_areas(V, F).sum())
        self._area_per_vertex = max(area / max(int(np.count_nonzero(np.bincount(F.ravel(), minlength=n))), 1),
                                    np.finfo(float).tiny)
        referenced = np.zeros(n, bool)
        referenced[F.ravel()] = True
        counts = np.bincount(labels[referenced], minlength=labels.max() + 1)
        lc = (labels == int(np.argmax(counts))) & referenced
        self.largest_component = np.flatnonzero(lc).astype(np.int64)

        # renumber for locality: new index = new_of_old[old]
        old_of_new = np.asarray(reverse_cuthill_mckee(adj, symmetric_mode=True), np.int64)
        new_of_old = np.empty(n, np.int64)
        new_of_old[old_of_new] = np.arange(n)
        Vn = np.ascontiguousarray(V[old_of_new])
        Fn = new_of_old[F]
        # faces with a repeated index: keep their distinct pair as an edge
        rep = (Fn[:, 0] == Fn[:, 1]) | (Fn[:, 1] == Fn[:, 2]) | (Fn[:, 2] == Fn[:, 0])
        Fgood = Fn[~rep]
        # faces in vertex-memory order (smallest new index): the per-emitter scatter stays cache-local
        Fgood = np.ascontiguousarray(Fgood[np.argsort(Fgood.min(axis=1), kind="stable")])
        nbr = face_neighbours(Fgood) if len(Fgood) else np.empty((0, 3), np.int64)
        ci, cf, ce, n_split, n_fail = build_corners(Vn, Fgood, nbr, MAX_UNFOLD)
        if rep.any():
            E = np.sort(np.concatenate([Fn[rep][:, [0, 1]], Fn[rep][:, [1, 2]]]), axis=1)
            E = np.unique(E[E[:, 0] != E[:, 1]], axis=0)
            L = np.linalg.norm(Vn[E[:, 0]] - Vn[E[:, 1]], axis=1)
            # edge-only records (c, a, a) with nan dot, both directions
            eci = np.concatenate([np.c_[E[:, 0], E[:, 1], E[:, 1]], np.c_[E[:, 1], E[:, 0], E[:, 0]]])
            ecf = np.tile(np.c_[L, L, np.full(len(L), np.nan)], (2, 1))
            ece = np.tile(np.c_[np.ones(len(L), bool), np.zeros(len(L), bool)], (2, 1))
            ci = np.concatenate([ci, eci])
            cf = np.concatenate([cf, ecf])
            ce = np.concatenate([ce, ece])
        rstart, ints, buf, n_pairs, n_tri = records_from_corners(ci, cf, ce, n)
        self._rstart = rstart
        self._ri, self._rf = ints, buf
        self._old_of_new = old_of_new
        self._new_of_old = new_of_old
        self.info = {
            "n_obtuse_split": int(n_split),
            "n_obtuse_unsplit": int(n_fail),
            "n_degenerate": int(np.count_nonzero(~np.isfinite(cf[:, 2]))),
            "n_directed_edges": int(n_pairs),
            "n_update_triangles": int(n_tri),
        }

    def _kernel_args(self):
        return self._rstart, self._ri, self._rf

    def distances(self, sources, *, out_dtype=np.float32, progress=None):
        """Geodesic distance from each source vertex to every vertex.

        Parameters
        ----------
        sources : (k,) int array_like
            Source vertex indices in ``[0, n)`` (a scalar counts as one
            source); repeats are allowed.
        out_dtype : numpy dtype, default=np.float32
            ``np.float32`` (default: halves the memory of the (k, n) matrix,
            relative rounding 6e-8, far below the discretisation error) or
            ``np.float64``. The march itself always runs in float64.
        progress : callable, default=None
            ``progress(fraction, message)``, called between batches of sources.

        Returns
        -------
        (k, n) ndarray of `out_dtype`
            Row ``i`` holds the fast-marching distances from ``sources[i]``;
            0 at the source, ``inf`` on vertices of other components.

        Raises
        ------
        InvalidParameterError
            If `sources` holds non-integers or indices out of range, or
            `out_dtype` is not float32/float64.

        Notes
        -----
        Sources are marched in parallel over ``numba.get_num_threads()``
        threads (one heap and state per thread); the first call in a fresh
        interpreter loads (or, once per install, compiles) the numba kernels.
        """
        caller = "GeodesicSolver.distances"
        src = _check_sources(sources, self.n_vertices, caller)
        dt = _check_out_dtype(out_dtype, caller)
        report = as_progress(progress)
        out = np.empty((len(src), self.n_vertices), dt)
        if len(src) == 0:
            report(1.0, "geodesic distances")
            return out
        src_new = self._new_of_old[src]
        threads = get_num_threads()
        if progress is None:
            batches = [(0, len(src))]
        else:
            size = max(threads, -(-len(src) // 20))
            batches = [(lo, min(lo + size, len(src))) for lo in range(0, len(src), size)]
        for lo, hi in batches:
            n_chunks = min(threads, hi - lo)
            prefer_threading_layer()
            distances_parallel(src_new[lo:hi], n_chunks, out[lo:hi], self._new_of_old, *self._kernel_args())
            report(hi / len(src), f"geodesic distances: {hi}/{len(src)} sources")
        return out

    def bounded_distances(self, sources, radius, *, progress=None):
        """Geodesic distances from each source to the vertices within `radius` of it.

        Parameters
        ----------
        sources : (k,) int array_like
            Source vertex indices in ``[0, n)``.
        radius : float
            Fronts stop at this geodesic distance, ``>= 0``.
        progress : callable, default=None
            ``progress(fraction, message)``, called between batches of sources.

        Returns
        -------
        indptr : (k + 1,) int64 ndarray
            Entries of source ``i`` are ``indptr[i]:indptr[i + 1]``.
        vertices : int32 ndarray
            Vertex indices (caller's order), in order of increasing distance
            within each source.
        distances : float32 ndarray
            Their distances, all ``<= radius``; identical to the entries of
            :meth:`distances` (a bounded front is the exact prefix of the
            full one).

        Raises
        ------
        InvalidParameterError
            For bad `sources` or a negative / non-finite `radius`.

        Notes
        -----
        The cost is proportional to the vertices inside the fronts, so for
        a radius of a few landmark spacings it is a small fraction of full
        rows. Output buffers are sized from the mean vertex area and grown
        (by re-marching the sources that filled them) when a front holds more.
        """
        caller = "GeodesicSolver.bounded_distances"
        src = _check_sources(sources, self.n_vertices, caller)
        radius = check_float(radius, "radius", caller, min=0.0)
        report = as_progress(progress)
        n = self.n_vertices
        k = len(src)
        if k == 0:
            report(1.0, "bounded geodesic distances")
            return np.zeros(1, np.int64), np.empty(0, np.int32), np.empty(0, np.float32)
        # expected front size: disc area / mean vertex area, with a margin (fuller fronts re-march)
        cap = int(min(n, 1.25 * np.pi * radius**2 / self._area_per_vertex + 64))
        src_new = self._new_of_old[src]
        threads = get_num_threads()
        out_v = np.empty((k, cap), np.int32)
        out_d = np.empty((k, cap), np.float32)
        counts = np.zeros(k, np.int64)
        size = k if progress is None else max(threads, -(-k // 20))
        for lo in range(0, k, size):
            hi = min(lo + size, k)
            prefer_threading_layer()
            bounded_parallel(src_new[lo:hi], float(radius), min(threads, hi - lo), out_v[lo:hi], out_d[lo:hi],
                              counts[lo:hi], self._old_of_new.astype(np.int32), *self._kernel_args())
            report(hi / k, f"bounded geodesic distances: {hi}/{k} sources")
        extra = {}
        full = np.flatnonzero(counts >= cap)
        big = cap
        while len(full) and big < n:  # fronts that filled their buffer: re-march with a larger one
            big = min(n, 4 * big)
            ev = np.empty((len(full), big), np.int32)
            ed = np.empty((len(full), big), np.float32)
            ec = np.zeros(len(full), np.int64)
            prefer_threading_layer()
            bounded_parallel(src_new[full], float(radius), min(threads, len(full)), ev, ed, ec,
                              self._old_of_new.astype(np.int32), *self._kernel_args())
            for j, i in enumerate(full):
                extra[int(i)] = (ev[j, : ec[j]], ed[j, : ec[j]])
                counts[i] = ec[j]
            full = full[ec >= big]
        indptr = np.zeros(k + 1, np.int64)
        np.cumsum(counts, out=indptr[1:])
        vertices = np.empty(indptr[-1], np.int32)
        distances = np.empty(indptr[-1], np.float32)
        for i in range(k):
            a, b = indptr[i], indptr[i + 1]
            if i in extra:
                vertices[a:b], distances[a:b] = extra[i]
            else:
                vertices[a:b] = out_v[i, : b - a]
                distances[a:b] = out_d[i, : b - a]
        return indptr, vertices, distances

    def farthest_point_sampling(self, n_samples, *, seed=0, n_candidates=None, progress=None):
        """Pick well-spread vertices by farthest-point sampling on geodesic distance.

        Parameters
        ----------
        n_samples : int
            Number of samples, ``1 <= n_samples <=`` the candidates.
        seed : int, default=0
            Seed of ``np.random.default_rng`` that draws the first sample.
        n_candidates : int, default=None
            Only vertices ``0 .. n_candidates - 1`` of the largest component
            are sampled (the distances still run over every vertex), e.g. the
            real vertices of a mesh whose holes were filled by virtual ones
            appended after them. None: every vertex.
        progress : callable, default=None
            ``progress(fraction, message)``, called every few samples.

        Returns
        -------
        FarthestPointSamples
            ``indices`` (n_samples,) int64 in selection order; ``radius``
            (n_samples,) float64, ``radius[0] = inf`` and ``radius[i]`` the
            distance of sample i to samples ``0..i-1`` when chosen
            (non-increasing).

        Raises
        ------
        InvalidParameterError
            If `n_samples` is not an int in ``[1, len(largest_component)]``
            or `seed` is not an int.

        Notes
        -----
        Paper eq. (1), section 3.1. Sampling runs on the largest connected
        component (the one that gets flattened): the first sample is a
        uniformly random vertex of it, each next one maximises the running
        minimum distance to the samples so far. The running minimum is kept
        as one distance field; each new sample's front is truncated where it
        no longer lowers it (a multi-source fast march, extended one source
        at a time), so the total cost is about ``n log(n_samples)`` vertex
        updates instead of ``n_samples`` full marches. The sampling is the
        first `n_samples` of :meth:`farthest_point_sampler`'s sequence.
        """
        caller = "GeodesicSolver.farthest_point_sampling"
        sampler = self.farthest_point_sampler(seed=seed, n_candidates=n_candidates, caller=caller)
        return sampler.samples(n_samples, progress=progress, caller=caller)

    def farthest_point_sampler(self, *, seed=0, n_candidates=None, caller="GeodesicSolver.farthest_point_sampler"):
        """A :class:`FarthestPointSampler`: farthest-point sampling that continues where it stopped.

        Parameters
        ----------
        seed : int, default=0
            Seed of ``np.random.default_rng`` that draws the first sample.
        n_candidates : int, default=None
            Only vertices ``0 .. n_candidates - 1`` of the largest component
            are sampled, as in :meth:`farthest_point_sampling`.
        caller : str, default="GeodesicSolver.farthest_point_sampler"
            Name in error messages.

        Returns
        -------
        FarthestPointSampler
            ``samples(k)`` gives the first ``k`` samples, computing only those
            not drawn yet: ``samples(100)`` then ``samples(500)`` costs one
            sampling of 500, and its first 100 are the earlier ones.

        Raises
        ------
        InvalidParameterError
            For a bad `seed` or `n_candidates`.

        Examples
        --------
        >>> import numpy as np
        >>> from scipy.spatial import Delaunay
        >>> P = np.random.default_rng(0).random((300, 2))
        >>> solver = GeodesicSolver(np.c_[P, np.zeros(len(P))], Delaunay(P).simplices)
        >>> sampler = solver.farthest_point_sampler(seed=1)
        >>> first = sampler.samples(10).indices
        >>> bool(np.array_equal(sampler.samples(40).indices[:10], first))
        True
        """
        comp_old = self.largest_component
        if n_candidates is not None:
            n_candidates = check_int(n_candidates, "n_candidates", caller, min=1)
            comp_old = comp_old[comp_old < n_candidates]
            if len(comp_old) == 0:
                raise_parameter_error("n_candidates", caller, "above a vertex index of the largest component",
                                      n_candidates)
        seed = check_int(seed, "seed", caller, min=0)
        return FarthestPointSampler(self, comp_old, seed)


class FarthestPointSampler:
    """Farthest-point sampling of a :class:`GeodesicSolver`'s surface, continued on demand.

    Made by :meth:`GeodesicSolver.farthest_point_sampler`. It keeps the
    running minimum distance field of the samples drawn so far, so
    ``samples(k)`` marches only from the samples after those already drawn;
    the sequence is the one :meth:`GeodesicSolver.farthest_point_sampling`
    draws with the same seed and candidates (each sample is a function of
    the earlier ones alone), so every call returns a prefix of the same
    sequence.
    """

    def __init__(self, solver, comp_old, seed):
        self._solver = solver
        self._comp = np.sort(solver._new_of_old[comp_old])
        n = solver.n_vertices
        rng = np.random.default_rng(seed)
        first_old = int(comp_old[rng.integers(len(comp_old))])
        # indices[count] is already picked (the next sample) once count samples are drawn
        self._indices = np.array([solver._new_of_old[first_old]], np.int64)
        self._radius = np.array([np.inf])
        self._count = 0
        self._dist = np.full(n, np.inf)
        self._chosen = np.zeros(n, np.bool_)

    @property
    def n_candidates(self):
        """Vertices that can be sampled (the most samples)."""
        return len(self._comp)

    def samples(self, n_samples, *, progress=None, caller="FarthestPointSampler.samples"):
        """The first `n_samples` samples, a :class:`FarthestPointSamples` (see
        :meth:`GeodesicSolver.farthest_point_sampling`); `progress` is called
        every few new samples. Raises InvalidParameterError unless
        ``1 <= n_samples <=`` :attr:`n_candidates`."""
        n_samples = check_int(n_samples, "n_samples", caller, min=1, max=self.n_candidates)
        report = as_progress(progress)
        k0 = self._count
        if n_samples > k0:
            # room for the sample after the last one, picked by the last step
            size = min(n_samples + 1, self.n_candidates)
            indices, radius = np.empty(size, np.int64), np.empty(size, np.float64)
            indices[: len(self._indices)], radius[: len(self._radius)] = self._indices, self._radius
            self._indices, self._radius = indices, radius
            n = self._solver.n_vertices
            # the march's scratch (heap and positions), not kept between calls
            hk, hv, pos = np.empty(n + 1, np.float64), np.empty(n + 1, np.int32), np.empty(n, np.int32)
            step = n_samples - k0 if progress is None else max(1, -(-(n_samples - k0) // 20))
            for lo in range(k0, n_samples, step):
                hi = min(lo + step, n_samples)
                fps_steps(lo, hi, indices, radius, self._dist, self._chosen, self._comp, hk, hv, pos,
                          *self._solver._kernel_args())
                self._count = hi
                report((hi - k0) / (n_samples - k0), f"farthest point sampling: {hi}/{n_samples}")
        else:
            report(1.0, f"farthest point sampling: {n_samples}/{n_samples}")
        return FarthestPointSamples(indices=self._solver._old_of_new[self._indices[:n_samples]],
                                    radius=self._radius[:n_samples].copy())


def geodesic_distances(V, F, sources, *, out_dtype=np.float32):
    """Geodesic distances from source vertices to every vertex (fast marching).

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    sources : (k,) int array_like
        Source vertex indices in ``[0, n)``.
    out_dtype : numpy dtype, default=np.float32
        ``np.float32`` or ``np.float64`` (see :meth:`GeodesicSolver.distances`).

    Returns
    -------
    (k, n) ndarray of `out_dtype`
        Distances; ``inf`` on other components.

    Raises
    ------
    InvalidMeshError
        For unusable `V, F`.
    InvalidParameterError
        For bad `sources` or `out_dtype`.

    Notes
    -----
    Builds a :class:`GeodesicSolver` and calls its ``distances``; reuse a
    solver when calling repeatedly on the same mesh.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> geodesic_distances(V, F, [0]).shape
    (1, 4)
    """
    return GeodesicSolver(V, F).distances(sources, out_dtype=out_dtype)


def farthest_point_sampling(V, F, n_samples, *, seed=0):
    """Pick well-spread vertices by farthest-point sampling on geodesic distance.

    Parameters
    ----------
    V : (n, 3) float ndarray
        Vertex positions.
    F : (m, 3) int ndarray
        Triangles, zero-based indices into `V`.
    n_samples : int
        Number of samples, ``1 <= n_samples <= `` size of the largest component.
    seed : int, default=0
        Seed of the random first sample.

    Returns
    -------
    FarthestPointSamples
        ``indices`` (n_samples,) int64; ``radius`` (n_samples,) float64, non-increasing.

    Raises
    ------
    InvalidMeshError
        For unusable `V, F`.
    InvalidParameterError
        If `n_samples` is out of range.

    Notes
    -----
    Section 3.1, eq. (1) of Mitra, Bronstein & Bronstein (2010); runs on the
    largest connected component. See :meth:`GeodesicSolver.farthest_point_sampling`.

    Examples
    --------
    >>> import numpy as np
    >>> V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    >>> F = np.array([[0, 1, 2], [1, 3, 2]])
    >>> farthest_point_sampling(V, F, 2).indices.shape
    (2,)
    """
    return GeodesicSolver(V, F).farthest_point_sampling(n_samples, seed=seed)
