"""The generated surface and its exact ground truth: :class:`SyntheticShape`, :class:`LatticeTruth`."""

from dataclasses import dataclass, field

import numpy as np

from ..result import jsonable


@dataclass(frozen=True)
class LatticeTruth:
    """Exact ground truth of one lattice of stamped elements on a synthetic sheet.

    Attributes
    ----------
    generators : (2, 2) float64 ndarray
        Lattice generators (rows) in flat mm, Lagrange-Gauss reduced (see
        :func:`reduce_generators`); for a near-regular lattice the
        component-wise median of `local_generators`, reduced within 5 %.
    origin : (2,) float64 ndarray
        One lattice point (flat mm); the lattice is ``origin + i t1 + j t2``.
    nodes_flat : (k, 2) float64 ndarray
        True nodes (element centres) of this lattice in flat coordinates,
        only those whose element lies (at least half) on the remaining surface.
    nodes_xyz : (k, 3) float64 ndarray
        The same nodes on the bent base surface (before stamps and noise).
    structured : (n,) bool ndarray
        Vertex lies in the closed lattice Voronoi cell (of this lattice) of one
        of this lattice's true nodes.
    stamp : str
        Element profile, one of :data:`STAMPS`.
    stamp_radius : float
        Support radius of one element (mm).
    sign : int
        +1 for raised elements, -1 for sunk ones (``"dimple"`` and sunk
        shapes; perforations, ``"hole"`` and ``"window"``, count as sunk).
    ij : (k, 2) int64 ndarray or None
        Lattice indices of the nodes in `generators` (near-regular lattices
        only, see :mod:`regrid.synthetic.nearregular`; None elsewhere).
    local_generators : (k, 2, 2) float64 ndarray or None
        Near-regular lattices: the generators at each node (rows ``t1, t2``
        in the basis of `generators`, flat mm), the Jacobian of the warp
        applied to the unwarped generators; `generators` is their
        component-wise median. None for a regular lattice.
    kind : str
        ``"lattice"`` (two generators) or ``"frieze"`` (one row of elements:
        `generators` is (1, 2), the pitch along the row, and `ij` is
        ``[i, 0]``; `structured` marks the square cells, one pitch on a side
        and aligned with the row, centred on the nodes). See
        :mod:`regrid.synthetic.frieze`.
    drift : dict or None
        Near-regular lattices: the spread of `local_generators` over the
        nodes (see :func:`regrid.synthetic.lattice_drift`): ``length`` (per
        generator, half the range of its length over its median length),
        ``angle_deg`` (half the range of the angle between ``t1`` and
        ``t2``), ``max_length_dev`` and ``max_angle_dev_deg`` (largest
        deviation from the median). None for a regular lattice.

    Examples
    --------
    >>> from regrid import synthetic
    >>> (lat,) = synthetic.make("square", n_vertices=3000).lattices
    >>> lat.stamp, lat.sign, len(lat.nodes_flat)
    ('bump', 1, 99)
    """

    generators: np.ndarray
    origin: np.ndarray
    nodes_flat: np.ndarray
    nodes_xyz: np.ndarray
    structured: np.ndarray
    stamp: str
    stamp_radius: float
    sign: int
    ij: np.ndarray | None = None
    local_generators: np.ndarray | None = None
    drift: dict | None = None
    kind: str = "lattice"

    def truth(self):
        """JSON-serialisable ground truth of this lattice.

        Returns
        -------
        dict
            ``generators`` (2 rows), ``origin``, ``nodes_flat``, ``nodes_xyz``,
            ``stamp``, ``stamp_radius``, ``sign``, ``n_structured`` and ``kind``; for a
            near-regular lattice also ``ij``, ``local_generators`` and ``drift``.

        Examples
        --------
        >>> from regrid import synthetic
        >>> synthetic.make("square", n_vertices=3000).lattices[0].truth()["generators"]
        [[10.0, 0.0], [0.0, 10.0]]
        """
        out = {
            "generators": self.generators.tolist(),
            "origin": self.origin.tolist(),
            "nodes_flat": self.nodes_flat.tolist(),
            "nodes_xyz": self.nodes_xyz.tolist(),
            "stamp": self.stamp,
            "stamp_radius": float(self.stamp_radius),
            "sign": int(self.sign),
            "n_structured": int(np.count_nonzero(self.structured)),
            "kind": self.kind,
        }
        for key in ("ij", "local_generators", "drift"):
            value = getattr(self, key)
            if value is not None:
                out[key] = jsonable(value)
        return out


@dataclass(frozen=True)
class SyntheticShape:
    """A generated surface and its exact ground truth.

    Attributes
    ----------
    name : str
        Shape name (one of :data:`NAMES`, :data:`FAMILIES`,
        :data:`NEGATIVE_FAMILIES`, :data:`NEARREGULAR_FAMILIES` or
        :data:`CLOSED_FAMILIES`, or ``"stamped_sheet"``).
    V : (n, 3) float64 ndarray
        Final surface: bent, stamped, holes cut, noise added.
    F : (m, 3) int64 ndarray
        Triangles, counter-clockwise in the flat domain.
    flat : (n, 2) float64 ndarray
        True flat (intrinsic) coordinates of each vertex in mm, in
        ``[0, W] x [0, H]``; for ``"sphere_cap"`` the exponential-map
        coordinates about the sheet centre ``(W/2, H/2)`` (offset by it);
        for ``"tapered_wall_family"`` the cone's development (apex at the
        origin); for closed shapes see :mod:`regrid.synthetic.closed` (NaN
        where a vertex has none).
    generators : (2, 2) float64 ndarray or None
        True lattice generators (rows) in flat mm, Lagrange-Gauss reduced (see
        :func:`reduce_generators`); None when there is no lattice. With several
        lattices, those of ``lattices[0]``.
    nodes_flat : (k, 2) float64 ndarray
        True nodes (element centres) in flat coordinates, only those whose
        element lies (at least half) on the surface that remains. With several
        lattices, those of ``lattices[0]`` (the others are in `lattices`).
    nodes_xyz : (k, 3) float64 ndarray
        The same nodes on the bent base surface (before stamps and noise),
        also when a node sits in a hole (window centre).
    structured : (n,) bool ndarray
        Vertex lies in the (closed) lattice Voronoi cell of a true node; with
        several lattices, the union of the per-lattice masks of `lattices`
        (which are disjoint for :func:`make_family` shapes).
    elevation : float
        Stamp elevation in mm (> 0); for holes the nominal stamp scale.
    edge_length : float
        Mean edge length of ``V, F``.
    base : (n, 3) float64 ndarray
        The bent base surface without stamps and noise.
    params : dict
        Everything needed to regenerate: ``stamped_sheet(**params)`` for
        :func:`stamped_sheet` and :func:`make` shapes; for
        :func:`make_family` shapes every drawn parameter, and
        ``make_family(params["family"], seed=params["seed"],
        n_vertices=params["n_vertices"])``.
    node_heights : (k,) float64 ndarray
        Height multiplier of each true node's element (1 unless
        ``element_heights`` was given); with several lattices, of
        ``lattices[0]``.
    normals : (n, 3) float64 ndarray
        Unit normals of the base surface (the stamp direction).
    elements_flat : (e, 2) float64 ndarray
        Centres of all stamped elements on the remaining surface, lattice or
        not: for ``"random_bumps"`` the random positions, where ``nodes_flat``
        is empty; for families the nodes of every lattice, in order, then the
        off-lattice distractor elements.
    stamp_radius : float
        Support radius of one element (mm): the stamp is zero beyond it; with
        several lattices, of ``lattices[0]``.
    lattices : tuple of LatticeTruth
        One entry per lattice of elements: for a single-lattice shape one entry
        equal to the top-level fields (``generators``, ``nodes_flat``,
        ``nodes_xyz``, ``structured``, ``stamp_radius``); empty where there is
        no lattice (``"random_bumps"``, ``"plain"``, ``stamp="none"``).
    """

    name: str
    V: np.ndarray
    F: np.ndarray
    flat: np.ndarray
    generators: np.ndarray | None
    nodes_flat: np.ndarray
    nodes_xyz: np.ndarray
    structured: np.ndarray
    elevation: float
    edge_length: float
    base: np.ndarray
    params: dict
    node_heights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    elements_flat: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    stamp_radius: float = 0.0
    lattices: tuple = ()

    def truth(self):
        """JSON-serialisable ground truth.

        Returns
        -------
        dict
            ``name``, ``generators`` (list of 2 rows or None), ``nodes_flat``,
            ``nodes_xyz``, ``node_heights``, ``elevation``, ``edge_length``,
            ``stamp_radius``, ``n_vertices``, ``n_structured``, ``lattices``
            (one :meth:`LatticeTruth.truth` dict per lattice: ``generators``,
            ``origin``, ``nodes_flat``, ``nodes_xyz``, ``stamp``,
            ``stamp_radius``, ``sign``, ``n_structured``) and ``params``
            (callables written as their ``repr``).

        Examples
        --------
        >>> import json
        >>> from regrid import synthetic
        >>> t = json.loads(json.dumps(synthetic.make("square", n_vertices=3000).truth()))
        >>> t["generators"] == t["lattices"][0]["generators"]
        True
        """
        return {
            "name": self.name,
            "generators": None if self.generators is None else self.generators.tolist(),
            "nodes_flat": self.nodes_flat.tolist(),
            "nodes_xyz": self.nodes_xyz.tolist(),
            "node_heights": self.node_heights.tolist(),
            "elevation": float(self.elevation),
            "edge_length": float(self.edge_length),
            "stamp_radius": float(self.stamp_radius),
            "n_vertices": int(len(self.V)),
            "n_structured": int(np.count_nonzero(self.structured)),
            "lattices": [lat.truth() for lat in self.lattices],
            "params": jsonable(self.params),
        }
