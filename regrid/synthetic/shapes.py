"""Named test shapes (:func:`make`) and plain helper plates for other modules' tests."""

import numpy as np

from .._checks import check_choice, check_float, check_int, raise_parameter_error
from ..lattice import rotation_matrix
from ._checks import check_pair
from .bends import apply_bend
from .cuts import Cuts
from .sheet import stamped_sheet
from .triangulate import keep_largest_component, triangulate_sheet


def _rotated(generators, degrees):
    R = rotation_matrix(np.radians(degrees)).T  # row vectors: v @ R rotates CCW
    return tuple(map(tuple, (np.asarray(generators, float) @ R).tolist()))


_SQUARE = dict(size=(110.0, 90.0), generators=((10.0, 0.0), (0.0, 10.0)), stamp="bump", bend="sine_roll")

_SHAPES = {
    # square 10 mm lattice of bumps (radius 3, elevation 1) on a sine roll
    "square": dict(_SQUARE),
    # oblique lattice t1=(11,0), t2=(4,9.5) rotated by 15 degrees, asymmetric stamps, on a cone
    "oblique": dict(
        size=(110.0, 90.0), generators=_rotated(((11.0, 0.0), (4.0, 9.5)), 15.0), stamp="asymmetric",
        bend="cone",
    ),
    # colosseum-like facade: 160 x 80 mm on a 120-degree cylinder arc, 9 x 3
    # rectangular windows (9 x 12 mm) on a 16 x 24 mm lattice
    "wall": dict(
        size=(160.0, 80.0), generators=((16.0, 0.0), (0.0, 24.0)), stamp="window", stamp_radius=7.5,
        bend="cylinder", bend_params={"radius": 160.0 / (2 * np.pi / 3)},
    ),
    # square 10 mm lattice of bumps through the exponential map onto a sphere (R = 132 mm)
    "sphere_cap": dict(_SQUARE, bend="sphere_cap"),
    # square 10 mm lattice of bumps on the left 55 % of the sheet only
    "partial": dict(_SQUARE, pattern_region=(0.0, 0.0, 0.55 * 110.0, 90.0)),
    # bumps at Poisson-disc positions (spacing about 10 mm): no lattice
    "random_bumps": dict(_SQUARE, generators=None, random_spacing=10.0, stamp_radius=3.0),
    # square lattice with 35 % of the area missing (a side bite and two holes)
    "missing": dict(_SQUARE, missing_fraction=0.35),
    # square lattice with Gaussian normal noise of std 0.7 x elevation
    "gaussian_noise": dict(_SQUARE, noise=0.7),
    # square lattice with 1 % of the vertices spiked by 3-6 x elevation
    "shot_noise": dict(_SQUARE, shot_noise=0.01),
    # flat-ish (cylinder R = 300 mm) 160 x 120 mm plate with round holes on a 6.25 mm square lattice
    "perforated": dict(
        size=(160.0, 120.0), generators=((6.25, 0.0), (0.0, 6.25)), stamp="hole", bend="cylinder",
        bend_params={"radius": 300.0},
    ),
    # sine-rolled sheet without any element (negative case)
    "plain": dict(_SQUARE, stamp="none", generators=None),
}

NAMES = tuple(_SHAPES)


def make(name, *, n_vertices=50_000, seed=0, **overrides):
    """Generate one of the named test shapes.

    Parameters
    ----------
    name : str
        One of :data:`NAMES`:

        - ``"square"``: 110 x 90 mm, square lattice ``t1=(10,0), t2=(0,10)``,
          bumps of radius 3 mm and elevation 1 mm, ``"sine_roll"`` bend.
        - ``"oblique"``: lattice ``(11,0), (4,9.5)`` rotated by 15 degrees,
          ``"asymmetric"`` stamps, ``"cone"`` bend.
        - ``"wall"``: 160 x 80 mm on a 120-degree cylinder arc (R = 76.4 mm),
          lattice ``(16,0), (0,24)``, 9 x 12 mm rectangular windows (holes).
        - ``"sphere_cap"``: the square lattice of bumps mapped by the
          exponential map onto a sphere of radius 132 mm (non-developable).
        - ``"partial"``: the square lattice on the left 55 % of the sheet.
        - ``"random_bumps"``: the same bumps at Poisson-disc positions;
          ``generators`` None, ``structured`` all False.
        - ``"missing"``: ``"square"`` with about 35 % of the area removed.
        - ``"gaussian_noise"``: ``"square"`` with normal noise 0.7 elevation.
        - ``"shot_noise"``: ``"square"`` with 1 % spikes of 3-6 elevations.
        - ``"perforated"``: 160 x 120 mm plate on a cylinder of radius 300 mm
          with round holes (radius 1.875 mm) on a 6.25 mm square lattice.
        - ``"plain"``: the sine-rolled sheet with no elements (negative case).
    n_vertices : int, default=50000
        Target vertex count.
    seed : int, default=0
        Seed.
    **overrides
        Any :func:`stamped_sheet` parameter, replacing the shape's value.

    Returns
    -------
    SyntheticShape

    Raises
    ------
    InvalidParameterError
        For an unknown `name` or bad overrides.

    Examples
    --------
    >>> make("square", n_vertices=5000).generators.tolist()
    [[10.0, 0.0], [0.0, 10.0]]
    """
    check_choice(name, "name", "make", NAMES)
    kwargs = dict(_SHAPES[name])
    kwargs.update(overrides)
    kwargs["n_vertices"] = n_vertices
    kwargs["seed"] = seed
    kwargs.setdefault("name", name)
    return stamped_sheet(**kwargs)


# --------------------------------------------------------------------------
# plain helper geometry for other modules' tests


def flat_plate(*, size=(100.0, 80.0), n_vertices=10_000, seed=0):
    """Irregular Delaunay triangulation of a flat rectangle (``z = 0``).

    Parameters
    ----------
    size : (2,) float tuple, default=(100.0, 80.0)
        ``(W, H)``; the plate is ``[0, W] x [0, H]``.
    n_vertices : int, default=10000
        Target vertex count.
    seed : int, default=0
        Seed.

    Returns
    -------
    V : (n, 3) float64 ndarray
    F : (m, 3) int64 ndarray
        Counter-clockwise seen from ``+z``.

    Raises
    ------
    InvalidParameterError
        For bad parameters.

    Examples
    --------
    >>> V, F = flat_plate(n_vertices=2000)
    >>> bool(np.all(V[:, 2] == 0))
    True
    """
    caller = "flat_plate"
    W, H = check_pair(size, "size", caller)
    n_vertices = check_int(n_vertices, "n_vertices", caller, min=10)
    seed = check_int(seed, "seed", caller, min=0)
    P, F, _ = triangulate_sheet((W, H), n_vertices, seed)
    return np.column_stack([P, np.zeros(len(P))]), F


def rolled_plate(*, size=(100.0, 80.0), radius=40.0, n_vertices=10_000, seed=0):
    """A flat plate rolled isometrically onto a cylinder.

    Parameters
    ----------
    size : (2,) float tuple, default=(100.0, 80.0)
        Flat ``(W, H)``; the roll axis is parallel to the flat y axis.
    radius : float, default=40.0
        Cylinder radius, ``> W / (2 pi)`` so the roll does not close.
    n_vertices : int, default=10000
        Target vertex count.
    seed : int, default=0
        Seed.

    Returns
    -------
    V : (n, 3) float64 ndarray
        Rolled vertices; geodesic distances equal flat distances.
    F : (m, 3) int64 ndarray
    flat : (n, 2) float64 ndarray
        Flat (unrolled) coordinates in ``[0, W] x [0, H]``.

    Raises
    ------
    InvalidParameterError
        For bad parameters.

    Examples
    --------
    >>> V, F, flat = rolled_plate(n_vertices=2000)
    >>> V.shape == (len(flat), 3)
    True
    """
    caller = "rolled_plate"
    W, H = check_pair(size, "size", caller)
    radius = check_float(radius, "radius", caller, min=W / (2 * np.pi), min_exclusive=True)
    n_vertices = check_int(n_vertices, "n_vertices", caller, min=10)
    seed = check_int(seed, "seed", caller, min=0)
    P, F, _ = triangulate_sheet((W, H), n_vertices, seed)
    V, _ = apply_bend(P, (W, H), "cylinder", {"radius": radius})
    return V, F, P


def plate_with_hole(*, size=(100.0, 80.0), hole_center=None, hole_radius=15.0, n_vertices=10_000, seed=0):
    """A flat plate with one circular hole (clean sampled rim).

    Parameters
    ----------
    size : (2,) float tuple, default=(100.0, 80.0)
        ``(W, H)``; the plate is ``[0, W] x [0, H]``, ``z = 0``.
    hole_center : (2,) float tuple, default=None
        Hole centre; None is the plate centre. The hole must lie inside.
    hole_radius : float, default=15.0
        Hole radius.
    n_vertices : int, default=10000
        Target vertex count.
    seed : int, default=0
        Seed.

    Returns
    -------
    V : (n, 3) float64 ndarray
    F : (m, 3) int64 ndarray

    Raises
    ------
    InvalidParameterError
        For bad parameters or a hole not strictly inside the plate.

    Examples
    --------
    >>> V, F = plate_with_hole(n_vertices=2000)
    >>> bool(np.min(np.hypot(V[:, 0] - 50, V[:, 1] - 40)) > 14.9)
    True
    """
    caller = "plate_with_hole"
    W, H = check_pair(size, "size", caller)
    c = np.array([W / 2, H / 2]) if hole_center is None else check_pair(hole_center, "hole_center", caller,
                 positive=False)
    hole_radius = check_float(hole_radius, "hole_radius", caller, min=0.0, min_exclusive=True)
    n_vertices = check_int(n_vertices, "n_vertices", caller, min=10)
    seed = check_int(seed, "seed", caller, min=0)
    if not (hole_radius < c[0] < W - hole_radius and hole_radius < c[1] < H - hole_radius):
        raise_parameter_error("hole_center", caller, f"a point at least hole_radius={hole_radius} inside the plate",
                              hole_center)
    cuts = [Cuts("disc", c[None, :], radii=[hole_radius])]
    P, F, _ = triangulate_sheet((W, H), n_vertices, seed, cuts)
    P, F, _ = keep_largest_component(P, F)
    return np.column_stack([P, np.zeros(len(P))]), F
