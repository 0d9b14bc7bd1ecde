"""The random draws the families share: the bend, a lattice (spacing, angle, element), its nodes and records.

Also the ranges these draws take their parameters from, and the raster the
layout checks of :mod:`regrid.synthetic.families` and
:mod:`regrid.synthetic.holes` run on.
"""

import numpy as np

from .basis import lattice_nodes_in_box, reduce_generators
from .bends import bend_parameters
from .sheet import ElementLayer


FAMILY_CALLER = "make_family"
SPACING_RANGE = (8.0, 14.0)
_ANGLE = (60.0, 90.0)
_RATIO = 1.25
STAMP_RADIUS_RANGE = (0.25, 0.35)
_BENDS = ("flat", "cylinder", "sine_roll", "cone")
LAYOUT_CELL = 0.4  # raster cell (mm) of the layout checks


def draw_bend(rng, W, H):
    bend = _BENDS[int(rng.integers(len(_BENDS)))]
    L = max(W, H)
    if bend == "cylinder":
        p = {"radius": float(rng.uniform(0.8, 1.6) * L)}
    elif bend == "sine_roll":
        p = {"amplitude": float(rng.uniform(0.15, 0.4)), "wavelength": float(rng.uniform(0.5, 0.8) * W),
             "radius": float(rng.uniform(1.0, 2.0) * W)}
    elif bend == "cone":
        D = float(rng.uniform(1.0, 2.0) * H)
        s = float(rng.uniform(0.55, 0.85))  # sine of the cone's half angle (1: flat)
        p = {"apex_distance": D, "wrap": float(np.degrees(2 * np.arctan2(W / 2.0, D)) / s)}
    else:
        p = {}
    return bend, bend_parameters(bend, (W, H), p, FAMILY_CALLER)


def draw_lattice(rng, size, *, shapes, signed):
    """One lattice: an :class:`ElementLayer`-ready dict of generators, origin, stamp, polarity, radius."""
    W, H = size
    spacing = float(rng.uniform(*SPACING_RANGE))
    angle = float(rng.uniform(*_ANGLE))
    c = np.cos(np.radians(angle))
    ratio = float(rng.uniform(1.0, min(_RATIO, 0.5 / c) if c > 0.5 / _RATIO else _RATIO))
    orientation = float(rng.uniform(0.0, 180.0))
    a, b = np.radians(orientation), np.radians(orientation + angle)
    drawn = np.array([[np.cos(a), np.sin(a)], [ratio * np.cos(b), ratio * np.sin(b)]]) * spacing
    G = reduce_generators(drawn)
    origin = np.array([W / 2.0, H / 2.0]) + rng.uniform(size=2) @ G
    shape = shapes[int(rng.integers(len(shapes)))]
    sign = int(rng.choice([-1, 1])) if signed else 1
    if shape == "bump" and sign < 0:
        stamp, polarity = "dimple", 1.0
    else:
        stamp, polarity = shape, float(sign)
    radius = float(rng.uniform(*STAMP_RADIUS_RANGE) * spacing)
    return {
        "spacing": spacing, "angle_deg": angle, "ratio": ratio, "orientation_deg": orientation,
        "drawn_generators": drawn, "generators": G, "origin": origin, "stamp": stamp, "polarity": polarity,
        "sign": -1 if stamp == "dimple" else int(np.sign(polarity)), "stamp_radius": radius,
    }


def lattice_layer(lat, centres):
    G = lat["generators"]
    return ElementLayer(centres, stamp=lat["stamp"], radius=lat["stamp_radius"],
                        angle=float(np.arctan2(G[0, 1], G[0, 0])), polarity=lat["polarity"], generators=G,
                        origin=lat["origin"])


def lattice_record(lat, n_nodes):
    out = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in lat.items() if k != "polarity"}
    out["n_elements"] = int(n_nodes)
    return out


def sheet_raster(size, cell=LAYOUT_CELL):
    """Cell centres (nx, ny, 2) of a raster of the flat sheet (equal-area cells)."""
    W, H = size
    nx, ny = int(np.ceil(W / cell)), int(np.ceil(H / cell))
    x = (np.arange(nx) + 0.5) * (W / nx)
    y = (np.arange(ny) + 0.5) * (H / ny)
    return np.stack(np.meshgrid(x, y, indexing="ij"), axis=-1)


def nodes_inside_sheet(lat, size):
    """Lattice nodes whose support disc fits in the sheet, and their (i, j)."""
    W, H = size
    r = lat["stamp_radius"]
    return lattice_nodes_in_box(lat["generators"], lat["origin"], np.array([r, r]), np.array([W - r, H - r]))
