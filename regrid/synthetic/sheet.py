"""The stamped sheet: elements on lattices, stamped on a bent, cut triangulation.

:func:`stamped_sheet` is the single-lattice generator behind :func:`make`;
the element layers it builds (:class:`ElementLayer`) are also what
:mod:`regrid.synthetic.families` stamps several lattices and off-lattice
distractors with (:func:`build_sheet`, :func:`assemble_shape`).
"""

import numpy as np
from scipy.spatial import cKDTree

from .. import mesh as _mesh
from .._checks import check_choice, check_float, check_int, raise_parameter_error
from ..lattice import nearest_lattice_index
from ._checks import check_generators, check_pair
from .basis import lattice_nodes_in_box, reduce_generators
from .bends import BENDS, apply_bend, bend_parameters
from .cuts import Cuts, missing_part_cuts
from .stamps import HOLE_STAMPS, STAMPS, WINDOW_HALF, disc_samples, poisson_disc, relief_sign, stamp_height
from .triangulate import keep_largest_component, triangulate_sheet
from .truth import LatticeTruth, SyntheticShape


def stamped_sheet(
    *,
    size=(110.0, 90.0),
    n_vertices=50_000,
    generators=((10.0, 0.0), (0.0, 10.0)),
    origin=None,
    stamp="bump",
    stamp_radius=None,
    elevation=1.0,
    bend="sine_roll",
    bend_params=None,
    pattern_region=None,
    missing_fraction=0.0,
    noise=0.0,
    shot_noise=0.0,
    element_heights=None,
    random_spacing=10.0,
    seed=0,
    name="stamped_sheet",
):
    """Generate a bent sheet stamped with elements on a lattice.

    Parameters
    ----------
    size : (2,) float tuple, default=(110.0, 90.0)
        Flat sheet ``(W, H)`` in mm; the flat domain is ``[0, W] x [0, H]``.
    n_vertices : int, default=50000
        Target vertex count of the final mesh (within a few percent), holes
        and missing parts included: the sampling density adapts.
    generators : (2, 2) float tuple or None, default=((10.0, 0.0), (0.0, 10.0))
        Lattice vectors (rows) in flat mm; None places the elements at random
        Poisson-disc positions (no lattice, ``generators`` None in the truth).
    origin : (2,) float tuple, default=None
        One lattice node; None is the sheet centre.
    stamp : str, default="bump"
        Element: ``"bump"`` (cos^2 cap), ``"dimple"`` (negative bump),
        ``"asymmetric"`` (cap plus a smaller off-axis side cap, no point or
        mirror symmetry), ``"square"`` (raised rounded square, sides along
        ``t1``), ``"hole"`` (circular perforation of radius `stamp_radius`),
        ``"window"`` (rectangular hole ``1.2 x 1.6`` stamp radii, width along
        ``t1``) or ``"none"`` (plain sheet, no elements).
    stamp_radius : float, default=None
        Support radius of one element in mm; None is 0.3 x the shortest
        generator (or of `random_spacing`).
    elevation : float, default=1.0
        Stamp height in mm (> 0); for holes only the nominal scale of `noise`.
    bend : str, default="sine_roll"
        One of :data:`BENDS`; see :func:`bend_sheet`.
    bend_params : dict, default=None
        Bend parameters; see :func:`bend_sheet`.
    pattern_region : tuple or callable, default=None
        None (whole sheet), a box ``(xmin, ymin, xmax, ymax)`` in flat mm or a
        callable mapping (k, 2) flat points to a (k,) bool mask: only elements
        whose centre lies in the region are stamped.
    missing_fraction : float, default=0.0
        Fraction of the area removed, in [0, 0.5]: a half-disc bite out of one
        side (about 60 % of it) and two interior discs (more, smaller ones when
        two do not fit); the largest connected component is kept, and nodes
        whose element is mostly gone are dropped.
    noise : float, default=0.0
        Gaussian displacement along the base normal, std ``noise * elevation``.
    shot_noise : float, default=0.0
        Fraction of vertices (in [0, 0.5]) spiked along the normal by
        3-6 ``elevation``, random sign.
    element_heights : (2,) float tuple, default=None
        ``(lo, hi)``: per-element height multipliers drawn uniformly from
        ``[lo, hi]`` (stored in ``node_heights``); None is all 1.
    random_spacing : float, default=10.0
        Mean spacing (mm) of the random element positions when `generators`
        is None; pairwise distances are at least 0.8 of it.
    seed : int, default=0
        Seed of every random choice.
    name : str, default="stamped_sheet"
        Name stored in the result.

    Returns
    -------
    SyntheticShape
        The mesh and its exact ground truth.

    Raises
    ------
    InvalidParameterError
        For any out-of-range or wrongly typed parameter.

    Notes
    -----
    Elements sit at every lattice node ``origin + i t1 + j t2`` whose support
    disc (radius `stamp_radius`) fits in the flat domain and whose centre lies
    in `pattern_region`. The stamp displaces the base along its unit normal
    by ``elevation * height * profile``. The paper's test objects (section 5,
    "Results") are plasticine sheets stamped on square and oblique grids, a
    curved facade with windows and part of a ball.

    Examples
    --------
    >>> s = stamped_sheet(n_vertices=5000, bend="flat")
    >>> s.generators.tolist(), len(s.nodes_flat)
    ([[10.0, 0.0], [0.0, 10.0]], 99)
    """
    caller = "stamped_sheet"
    size_arr = check_pair(size, "size", caller)
    W, H = float(size_arr[0]), float(size_arr[1])
    n_vertices = check_int(n_vertices, "n_vertices", caller, min=100)
    stamp = check_choice(stamp, "stamp", caller, STAMPS)
    bend = check_choice(bend, "bend", caller, BENDS)
    bparams = bend_parameters(bend, (W, H), bend_params, caller)
    elevation = check_float(elevation, "elevation", caller, min=0.0, min_exclusive=True)
    missing_fraction = check_float(missing_fraction, "missing_fraction", caller, min=0.0, max=0.5)
    noise = check_float(noise, "noise", caller, min=0.0)
    shot_noise = check_float(shot_noise, "shot_noise", caller, min=0.0, max=0.5)
    random_spacing = check_float(random_spacing, "random_spacing", caller, min=0.0, min_exclusive=True)
    seed = check_int(seed, "seed", caller, min=0)
    if not isinstance(name, str):
        raise_parameter_error("name", caller, "a str", name)
    G = None if generators is None else reduce_generators(check_generators(generators, caller))
    if origin is None:
        o = np.array([W / 2.0, H / 2.0])
    else:
        o = check_pair(origin, "origin", caller, positive=False)
    spacing = float(np.linalg.norm(G[0])) if G is not None else random_spacing
    if stamp_radius is None:
        r = 0.3 * spacing
    else:
        r = check_float(stamp_radius, "stamp_radius", caller, min=0.0, min_exclusive=True)
    if 2 * r >= min(W, H):
        raise_parameter_error("stamp_radius", caller, f"a float < {min(W, H) / 2} (half the shorter side)",
                              stamp_radius)
    heights_range = None
    if element_heights is not None:
        heights_range = check_pair(element_heights, "element_heights", caller)
        if heights_range[0] > heights_range[1]:
            raise_parameter_error("element_heights", caller, "a pair (lo, hi) with 0 < lo <= hi", element_heights)
    region_fn = _region_test(pattern_region, caller)

    params = {
        "size": (W, H), "n_vertices": n_vertices,
        "generators": None if generators is None else np.asarray(generators, float).tolist(),
        "origin": None if origin is None else o.tolist(), "stamp": stamp, "stamp_radius": r,
        "elevation": elevation, "bend": bend, "bend_params": dict(bparams),
        "pattern_region": pattern_region if pattern_region is None or callable(pattern_region)
        else [float(v) for v in pattern_region],
        "missing_fraction": missing_fraction, "noise": noise, "shot_noise": shot_noise,
        "element_heights": None if heights_range is None else heights_range.tolist(),
        "random_spacing": random_spacing, "seed": seed, "name": name,
    }

    streams = np.random.SeedSequence(seed).spawn(6)
    seed_tri = streams[0]
    rng_missing, rng_elem, rng_height, rng_noise, rng_shot = (np.random.default_rng(s) for s in streams[1:])

    # ---- elements (flat) --------------------------------------------------
    lo = np.array([r, r])
    hi = np.array([W - r, H - r])
    centres, ij = _element_centres(stamp, G, o, lo, hi, random_spacing, rng_elem)
    if region_fn is not None and len(centres):
        inside = np.asarray(region_fn(centres.copy()), dtype=bool).reshape(-1)
        if inside.shape != (len(centres),):
            raise_parameter_error("pattern_region", caller, "a callable returning one bool per point", pattern_region)
        centres, ij = centres[inside], ij[inside]
    heights = np.ones(len(centres))
    if heights_range is not None:
        heights = rng_height.uniform(heights_range[0], heights_range[1], size=len(centres))
    angle = float(np.arctan2(G[0, 1], G[0, 0])) if G is not None else 0.0
    layers = []
    if stamp != "none":
        layers.append(ElementLayer(centres, stamp=stamp, radius=r, angle=angle, heights=heights, generators=G,
                                   origin=o))

    # ---- cuts, triangulation, bend, stamps, truth -----------------------
    missing = []
    if missing_fraction > 0:
        missing.append(missing_part_cuts((W, H), missing_fraction, rng_missing, reserve=max(2.0 * r, 0.05 * min(W, H))))
    sheet = build_sheet(
        (W, H), n_vertices, seed_tri, layers, missing=missing, bend=bend, bend_params=bparams,
        elevation=elevation, noise=noise, shot_noise=shot_noise, rng_noise=rng_noise, rng_shot=rng_shot,
    )
    return assemble_shape(name, sheet, params=params, elevation=elevation, stamp_radius=r, generators=G)


def _region_test(pattern_region, caller):
    """The pattern region as a test ``f(points) -> bool mask``: None, the callable itself, or a box's test."""
    if pattern_region is None:
        return None
    if callable(pattern_region):
        return pattern_region
    try:
        box = np.asarray(pattern_region, dtype=float)
    except (TypeError, ValueError):
        box = None
    if box is None or box.shape != (4,) or not np.all(np.isfinite(box)) or box[2] < box[0] or box[3] < box[1]:
        raise_parameter_error("pattern_region", caller, "None, a box (xmin, ymin, xmax, ymax) or a callable",
                              pattern_region)
    return lambda p, b=box: (p[:, 0] >= b[0]) & (p[:, 0] <= b[2]) & (p[:, 1] >= b[1]) & (p[:, 1] <= b[3])


def _element_centres(stamp, G, origin, lo, hi, random_spacing, rng):
    """Element centres in the box ``[lo, hi]`` and their lattice indices: lattice nodes, a Poisson disc, or none."""
    if stamp == "none":
        return np.zeros((0, 2)), np.zeros((0, 2), dtype=np.int64)
    if G is not None:
        return lattice_nodes_in_box(G, origin, lo, hi)
    centres = poisson_disc(lo, hi, random_spacing, rng)
    return centres, np.zeros((len(centres), 2), dtype=np.int64)


class ElementLayer:
    """One set of equal stamped elements on the flat sheet.

    A lattice layer has ``generators`` (reduced) and ``origin`` and becomes a
    :class:`LatticeTruth`; an off-lattice layer (random bumps, distractors)
    has ``generators`` None. ``polarity`` multiplies the stamp profile (-1
    sinks a raised shape); ``angle`` (radians) orients ``"asymmetric"``,
    ``"square"`` and ``"window"`` elements: one float for all, or one per
    element (not for windows). Hole stamps carry their cut.
    """

    def __init__(self, centres, *, stamp, radius, angle=0.0, heights=None, polarity=1.0, generators=None,
                 origin=None):
        self.centres = np.asarray(centres, dtype=float).reshape(-1, 2)
        self.stamp = stamp
        self.radius = float(radius)
        self.angle = float(angle) if np.ndim(angle) == 0 else np.asarray(angle, dtype=float).reshape(len(self.centres))
        self.heights = np.ones(len(self.centres)) if heights is None else np.asarray(heights, dtype=float)
        self.polarity = float(polarity)
        self.generators = generators
        self.origin = None if origin is None else np.asarray(origin, dtype=float)
        self.cut = None
        if stamp == "hole":
            self.cut = Cuts("disc", self.centres, radii=np.full(len(self.centres), self.radius))
        elif stamp == "window":
            self.cut = Cuts("rect", self.centres, half=np.array(WINDOW_HALF) * self.radius, angle=self.angle)


def build_sheet(size, n_vertices, seed_tri, layers, *, missing, bend, bend_params, elevation, noise=0.0,
                shot_noise=0.0, rng_noise=None, rng_shot=None):
    """Triangulate, cut, bend and stamp a sheet carrying element ``layers``.

    ``missing`` lists cut families of removed material (not elements); the
    hole stamps' own cuts come first. Returns a dict: ``flat``, ``F``, ``h``,
    ``base``, ``normals``, ``V``, ``layers``, ``alive`` (per layer, which
    elements remain: at least half of the support disc on the surface),
    ``size``, ``bend``, ``bend_params``.
    """
    W, H = size
    cuts = [layer.cut for layer in layers if layer.cut is not None] + list(missing)
    flat, F, h = triangulate_sheet((W, H), n_vertices, seed_tri, cuts)
    flat, F, _ = keep_largest_component(flat, F)

    # ---- which elements remain ------------------------------------------
    alive = []
    vtree = cKDTree(flat)
    for layer in layers:
        centres, r = layer.centres, layer.radius
        if not len(centres):
            alive.append(np.zeros(0, bool))
            continue
        samples = centres[:, None, :] + r * disc_samples()[None, :, :]
        S = samples.reshape(-1, 2)
        present = np.ones(len(S), bool)
        for cut in missing:
            present &= cut.sdf(S, reach=1.0) >= 0
        # samples farther than ~2 spacings from any remaining vertex are gone
        # (islands removed with the smaller components); hole interiors count
        # as present, so test the hole samples against the element outline.
        dist, _ = vtree.query(S, distance_upper_bound=3 * h)
        far = ~np.isfinite(dist)
        if layer.stamp in HOLE_STAMPS:
            far &= layer.cut.sdf(S, reach=3 * h) >= 0  # inside a hole: not evidence of loss
        present &= ~far
        alive.append(present.reshape(len(centres), -1).mean(axis=1) >= 0.5)

    # ---- bend and stamp -----------------------------------------------------
    base, normals = apply_bend(flat, (W, H), bend, bend_params)
    if len(F):
        fn = _mesh.face_normals(base, F, normalize=False)
        if np.sum(fn * normals[F[:, 0]]) < 0:  # orientation safety net
            normals = -normals
    V = base.copy()
    for layer in layers:
        if not len(layer.centres) or layer.stamp in HOLE_STAMPS:
            continue
        disp = stamp_displacement(flat, layer, vtree) * elevation
        V += disp[:, None] * normals
    if noise > 0:
        V += (rng_noise.normal(size=len(V)) * noise * elevation)[:, None] * normals
    if shot_noise > 0:
        k = int(round(shot_noise * len(V)))
        idx = rng_shot.choice(len(V), size=k, replace=False)
        amp = rng_shot.uniform(3.0, 6.0, size=k) * rng_shot.choice([-1.0, 1.0], size=k) * elevation
        V[idx] += amp[:, None] * normals[idx]
    return {
        "flat": flat, "F": F, "h": h, "base": base, "normals": normals, "V": V, "layers": layers,
        "alive": alive, "size": (W, H), "bend": bend, "bend_params": bend_params,
    }


def stamp_displacement(flat, layer, vtree=None):
    """(n,) unit-elevation displacement of the flat points by the elements of one (non-hole) layer."""
    vtree = cKDTree(flat) if vtree is None else vtree
    pairs = vtree.sparse_distance_matrix(cKDTree(layer.centres), layer.radius, output_type="ndarray")
    vi = pairs["i"].astype(np.int64)
    ei = pairs["j"].astype(np.int64)
    angle = layer.angle if np.ndim(layer.angle) == 0 else layer.angle[ei]
    prof = stamp_height(layer.stamp, flat[vi] - layer.centres[ei], layer.radius, angle) * layer.heights[ei]
    if layer.polarity != 1.0:
        prof = prof * layer.polarity
    return np.bincount(vi, weights=prof, minlength=len(flat))


def _lattice_truth(layer, alive, sheet):
    """(LatticeTruth, node_heights) of a lattice layer of a built sheet."""
    flat = sheet["flat"]
    G, o, centres = layer.generators, layer.origin, layer.centres
    if len(centres):
        nodes_flat = centres[alive]
        node_heights = layer.heights[alive]
        # closed Voronoi cells: a vertex on a cell border (the sheet border often is
        # one) belongs to a true node when any of the equidistant lattice points is one
        vij = nearest_lattice_index(flat, G, o)
        d_lattice = np.linalg.norm(flat - (o + vij @ G), axis=1)
        if len(nodes_flat):
            d_node, _ = cKDTree(nodes_flat).query(flat)
            structured = d_node <= d_lattice + 1e-9 * np.linalg.norm(G[0])
        else:
            structured = np.zeros(len(flat), bool)
    else:
        nodes_flat = np.zeros((0, 2))
        node_heights = np.zeros(0)
        structured = np.zeros(len(flat), bool)
    if len(nodes_flat):
        nodes_xyz = apply_bend(nodes_flat, sheet["size"], sheet["bend"], sheet["bend_params"])[0]
    else:
        nodes_xyz = np.zeros((0, 3))
    truth = LatticeTruth(
        generators=G, origin=o, nodes_flat=nodes_flat, nodes_xyz=nodes_xyz, structured=structured,
        stamp=layer.stamp, stamp_radius=layer.radius, sign=relief_sign(layer.stamp, layer.polarity),
    )
    return truth, node_heights


def assemble_shape(name, sheet, *, params, elevation, stamp_radius, generators=None):
    """Assemble the :class:`SyntheticShape` of a built sheet.

    The top-level truth is that of the first lattice layer (``structured``:
    the union over lattices); without lattice layers, ``generators`` (the
    requested ones, or None) with no nodes.
    """
    flat = sheet["flat"]
    lattices, heights = [], []
    for layer, alive in zip(sheet["layers"], sheet["alive"]):
        if layer.generators is not None:
            lat, nh = _lattice_truth(layer, alive, sheet)
            lattices.append(lat)
            heights.append(nh)
    if lattices:
        first = lattices[0]
        generators, nodes_flat, nodes_xyz = first.generators, first.nodes_flat, first.nodes_xyz
        node_heights = heights[0]
        structured = first.structured
        if len(lattices) > 1:
            structured = np.logical_or.reduce([lat.structured for lat in lattices])
    else:
        nodes_flat = np.zeros((0, 2))
        node_heights = np.zeros(0)
        structured = np.zeros(len(flat), bool)
        nodes_xyz = np.zeros((0, 3))
    elements = [layer.centres[alive] for layer, alive in zip(sheet["layers"], sheet["alive"]) if len(layer.centres)]
    elements_flat = np.concatenate(elements) if elements else np.zeros((0, 2))
    return SyntheticShape(
        name=name,
        V=sheet["V"],
        F=sheet["F"],
        flat=flat,
        generators=generators,
        nodes_flat=nodes_flat,
        nodes_xyz=nodes_xyz,
        structured=structured,
        elevation=elevation,
        edge_length=_mesh.mean_edge_length(sheet["base"], sheet["F"]),
        base=sheet["base"],
        params=params,
        node_heights=node_heights,
        normals=sheet["normals"],
        elements_flat=elements_flat,
        stamp_radius=stamp_radius,
        lattices=tuple(lattices),
    )
