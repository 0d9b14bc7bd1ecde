"""Friezes: one row of repeated elements on a bent sheet, with exact truth.

A frieze is repetition in one direction only: ``n`` equal elements at
``origin + i t`` (``i = 0 .. n - 1``), a plain surround and no second
generator. ``"frieze_family"`` is one such row (4-12 elements) with a few
off-row distractors; ``"friezes_family"`` two or three parallel rows of
different pitch that do not form a lattice; ``"staggered_family"`` three
to five parallel rows of one element and one pitch, each shifted along
the row from the one before by its own amount (a keyboard's rows), so
that no three rows form a lattice; ``"keys_family"`` the same with
square keys packed nearly edge to edge (a keyboard's rows, four or five).
The negatives are
``"band_bumps_family"`` (random bumps in a band: a row without a pitch)
and ``"single_element_family"`` (one element). All are drawn through
:func:`regrid.synthetic.make_family`.

Truth: one :class:`LatticeTruth` per row with ``kind="frieze"``,
``generators`` the (1, 2) pitch vector, ``ij = [i, 0]``, and ``structured``
the vertices in the square cells of side ``|t|`` aligned with the row and
centred on its nodes (the Voronoi cells of the square lattice the row would
be one row of).
"""

from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from .._checks import check_choice, check_float, check_int, raise_parameter_error
from ._checks import check_pair
from .bends import BENDS, apply_bend, bend_parameters
from .sheet import ElementLayer, assemble_shape, build_sheet
from .stamps import HOLE_STAMPS, STAMPS, relief_sign
from .truth import LatticeTruth

__all__ = ["FRIEZE_FAMILIES", "FRIEZE_NEGATIVE_FAMILIES", "DENSE_FRIEZE_FAMILIES", "frieze_row"]

#: Families of one or more friezes (rows of elements with one generator each).
FRIEZE_FAMILIES = ("frieze_family", "friezes_family", "staggered_family")
#: Friezes the detector does not yet find at the bars (docs/limitations.md): a keyboard's rows of keys
#: packed edge to edge.
DENSE_FRIEZE_FAMILIES = ("keys_family",)
#: Negatives for the frieze search: a band of random bumps, a single element.
FRIEZE_NEGATIVE_FAMILIES = ("band_bumps_family", "single_element_family")

_PITCH = (8.0, 14.0)
_N_ELEMENTS = (4, 12)
_RADIUS = (0.25, 0.35)  # of the pitch
_TILT = 25.0  # degrees: the row's direction within this of the sheet's longer side
_STAMPS = ("bump", "square", "asymmetric")
_MAX_DISTRACTORS = 3
_PITCH_RATIO = (1.25, 1.7)  # between the pitches of neighbouring rows of friezes_family
_ROW_GAP = (1.3, 1.8)  # across-row spacing of friezes_family, in the largest pitch
_TRIES = 200
_STAGGER_ROWS = (3, 5)  # rows of staggered_family
_STAGGER_GAP = (1.0, 1.4)  # its across-row spacing, in pitches (a keyboard's: 1.0)
#: Least circular distance (of the pitch) between the shifts of consecutive rows of staggered_family:
#: three rows whose shifts are equal form a lattice.
_STAGGER_APART = 0.3
_KEY_RADIUS = (0.38, 0.44)  # half the side of keys_family's square keys, of the pitch (keycaps ~15 mm on 19.05)
_KEY_GAP = (1.0, 1.1)  # its across-row spacing, in pitches
_KEY_ROWS = (4, 5)
_KEY_ELEMENTS = (8, 14)
#: Least change of shift between consecutive rows of keys_family (a keyboard's rows step by a quarter
#: and a half key).
_KEY_APART = 0.25
#: Its shifts from one row to the next, of the pitch: no two neighbouring rows' keys in line (two rows
#: in line are a lattice of two rows).
_KEY_SHIFT = (0.2, 0.8)


def _axes(rng, W, H, tilt):
    """Unit vectors (along, across) of a row within `tilt` degrees of the longer side."""
    a = np.radians((0.0 if W >= H else 90.0) + float(rng.uniform(-tilt, tilt)))
    return np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])


def _fits(points, W, H, margin):
    P = np.asarray(points, float).reshape(-1, 2)
    return bool(np.all((P >= margin) & (P <= np.array([W, H]) - margin)))


def _row(centre, along, pitch, n_max, W, H, margin):
    """``(origin, n)`` of the longest row of at most `n_max` elements about `centre` that fits."""
    for n in range(n_max, 3, -1):
        origin = centre - 0.5 * (n - 1) * pitch * along
        if _fits([origin, origin + (n - 1) * pitch * along], W, H, margin):
            return origin, n
    return None, 0


def _phased_row(node, along, pitch, n_max, W, H, margin):
    """``(origin, n)`` of the longest row of at most `n_max` elements through `node` (a node of it) that fits."""
    for n in range(n_max, 3, -1):
        for first in sorted(range(-n + 1, 1), key=lambda j: abs(j + 0.5 * (n - 1))):  # most centred first
            origin = node + first * pitch * along
            if _fits([origin, origin + (n - 1) * pitch * along], W, H, margin):
                return origin, n
    return None, 0


def _draw_row(rng, pitch):
    n = int(rng.integers(_N_ELEMENTS[0], _N_ELEMENTS[1] + 1))
    stamp = _STAMPS[int(rng.integers(len(_STAMPS)))]
    radius = float(rng.uniform(*_RADIUS) * pitch)
    return n, stamp, radius


def _row_layer(origin, along, pitch, n, stamp, radius):
    t = pitch * along
    centres = origin + np.arange(n)[:, None] * t
    layer = ElementLayer(centres, stamp=stamp, radius=radius, angle=float(np.arctan2(along[1], along[0])))
    layer.frieze = {"generator": t, "origin": origin}
    return layer


def _record(layer, n):
    f = layer.frieze
    return {"kind": "frieze", "generators": [f["generator"].tolist()], "origin": f["origin"].tolist(),
            "spacing": float(np.linalg.norm(f["generator"])), "stamp": layer.stamp,
            "stamp_radius": layer.radius, "n_elements": int(n)}


def _distractors(rng, rows, W, H, pitch, radius, stamp, count):
    """Up to `count` off-row elements at least 2 pitches from every row element and from each other, and
    a pitch off each row's line (one on the line two pitches past its end is that row's element, one
    missing between)."""
    taken = np.concatenate([layer.centres for layer in rows])
    lines = [(np.asarray(layer.centres[0], float), _unit(np.asarray(layer.centres[-1], float) - layer.centres[0]))
             for layer in rows if len(layer.centres) > 1]
    out = []
    for _ in range(_TRIES):
        if len(out) >= count:
            break
        p = rng.uniform([radius + 2, radius + 2], [W - radius - 2, H - radius - 2])
        near = np.r_[taken, np.array(out).reshape(-1, 2)]
        off_lines = all(abs(float((p - c)[0] * d[1] - (p - c)[1] * d[0])) >= pitch for c, d in lines)
        if np.min(np.linalg.norm(near - p, axis=1)) >= 2.0 * pitch and off_lines:
            out.append(p)
    if not out:
        return []
    other = [s for s in _STAMPS if s != stamp]
    kinds = [stamp if k % 2 == 0 else other[int(rng.integers(len(other)))] for k in range(len(out))]
    return [ElementLayer([p], stamp=s, radius=radius * float(rng.uniform(0.8, 1.2)), angle=float(rng.uniform(0, np.pi)))
            for p, s in zip(out, kinds)]


def _unit(v):
    return v / max(float(np.linalg.norm(v)), 1e-300)


def frieze_family(params, rng, rl):
    """One row of 4-12 elements (pitch 8-14 mm) plus 0-3 off-row distractors; see :func:`make_family`."""
    W, H = params["size"]
    pitch = float(rng.uniform(*_PITCH))
    n, stamp, radius = _draw_row(rng, pitch)
    along, across = _axes(rng, W, H, _TILT)
    for _ in range(_TRIES):
        centre = np.array([W, H]) / 2.0 + float(rl.uniform(-0.15, 0.15)) * min(W, H) * across
        origin, n_fit = _row(centre, along, pitch, n, W, H, radius + 0.5 * pitch)
        if n_fit >= 4:
            break
    layer = _row_layer(origin, along, pitch, n_fit, stamp, radius)
    extra = _distractors(rl, [layer], W, H, pitch, radius, stamp, int(rl.integers(0, _MAX_DISTRACTORS + 1)))
    params.update(lattices=[_record(layer, n_fit)], n_distractors=len(extra))
    return [layer] + extra, []


def friezes_family(params, rng, rl):
    """Two or three parallel rows of different pitch (ratios 1.25-1.7); see :func:`make_family`."""
    W, H = params["size"]
    k = int(rng.integers(2, 4))
    along, across = _axes(rng, W, H, 10.0)
    for _ in range(_TRIES):
        pitches = [float(rng.uniform(*_PITCH))]
        for _ in range(k - 1):
            r = float(rng.uniform(*_PITCH_RATIO))
            up = pitches[-1] * r
            pitches.append(up if up <= _PITCH[1] * 1.2 else pitches[-1] / r)
        if min(pitches) < 6.0:
            continue
        gap = float(rng.uniform(*_ROW_GAP)) * max(pitches)
        rows = [_draw_row(rng, p) for p in pitches]
        centre = np.array([W, H]) / 2.0
        layers = []
        for m, (p, (n, stamp, radius)) in enumerate(zip(pitches, rows)):
            c = centre + (m - 0.5 * (k - 1)) * gap * across + float(rl.uniform(-0.5, 0.5)) * p * along
            origin, n_fit = _row(c, along, p, n, W, H, radius + 0.5 * p)
            if n_fit < 4:
                break
            layers.append(_row_layer(origin, along, p, n_fit, stamp, radius))
        if len(layers) == k:
            break
    else:  # pragma: no cover - the draws above always fit a sheet of at least 80 mm
        raise RuntimeError("friezes_family: no layout fits the sheet")
    params.update(lattices=[_record(layer, len(layer.centres)) for layer in layers], row_gap=gap)
    return layers, []


def staggered_family(params, rng, rl):
    """Three to five parallel rows of one element at one pitch, staggered unevenly; see :func:`make_family`."""
    W, H = params["size"]
    pitch = float(rng.uniform(*_PITCH))
    k = int(rng.integers(_STAGGER_ROWS[0], _STAGGER_ROWS[1] + 1))
    gap = float(rng.uniform(*_STAGGER_GAP)) * pitch
    _, stamp, radius = _draw_row(rng, pitch)
    return _staggered_rows(params, rng, rl, pitch=pitch, k=k, gap=gap, stamp=stamp, radius=radius,
                           apart=_STAGGER_APART, n_range=_N_ELEMENTS)


def keys_family(params, rng, rl):
    """Four or five rows of square keys packed edge to edge, staggered like a keyboard's; see
    :func:`make_family`."""
    pitch = float(rng.uniform(*_PITCH))
    k = int(rng.integers(_KEY_ROWS[0], _KEY_ROWS[1] + 1))
    gap = float(rng.uniform(*_KEY_GAP)) * pitch
    radius = float(rng.uniform(*_KEY_RADIUS)) * pitch
    return _staggered_rows(params, rng, rl, pitch=pitch, k=k, gap=gap, stamp="square", radius=radius,
                           apart=_KEY_APART, n_range=_KEY_ELEMENTS, shift=_KEY_SHIFT)


def _staggered_rows(params, rng, rl, *, pitch, k, gap, stamp, radius, apart, n_range, shift=(0.0, 1.0)):
    """`k` rows `gap` apart across, each shifted along from the one before by its own amount (in `shift`,
    of the pitch), consecutive shifts at least `apart` (modulo one) apart, each of `n_range` elements
    through its own node (shortened to fit): the layers, and ``params`` updated with their truth."""
    W, H = params["size"]
    along, across = _axes(rng, W, H, 10.0)
    while True:  # shifts of each row from the one before, consecutive ones apart (no three in a lattice)
        shifts = rng.uniform(shift[0], shift[1], k - 1)
        step = np.abs(np.diff(shifts))
        if np.all(np.minimum(step, 1.0 - step) >= apart):
            break
    offsets = np.r_[0.0, np.cumsum(shifts)] - 0.5 * shifts.sum()
    centre = np.array([W, H]) / 2.0
    layers = []
    for m in range(k):
        line = centre + (m - 0.5 * (k - 1)) * gap * across + offsets[m] * pitch * along  # a node of row m
        origin, n_fit = _phased_row(line, along, pitch, int(rl.integers(n_range[0], n_range[1] + 1)),
                                    W, H, radius + 0.5 * pitch)
        if n_fit >= 4:
            layers.append(_row_layer(origin, along, pitch, n_fit, stamp, radius))
    params.update(lattices=[_record(layer, len(layer.centres)) for layer in layers], row_gap=gap,
                  shifts=shifts.tolist())
    return layers, []


def band_bumps_family(params, rng, rl):
    """Random bumps in a band (no pitch: gaps 0.9-2.2 spacings, jittered across); see :func:`make_family`."""
    W, H = params["size"]
    spacing = float(rng.uniform(*_PITCH))
    radius = float(rng.uniform(*_RADIUS) * spacing)
    along, across = _axes(rng, W, H, _TILT)
    centre = np.array([W, H]) / 2.0
    reach = 0.5 * max(W, H)
    centres, t = [], -reach + float(rl.uniform(0.0, spacing))
    while t <= reach:
        centres.append(centre + t * along + float(rl.uniform(-0.6, 0.6)) * spacing * across)
        t += float(rl.uniform(0.9, 2.2)) * spacing
    centres = np.array(centres)
    centres = centres[np.all((centres >= radius + 1) & (centres <= np.array([W, H]) - radius - 1), axis=1)]
    params.update(lattices=[], band={"spacing": spacing, "stamp_radius": radius, "n_elements": int(len(centres))})
    return [ElementLayer(centres, stamp="bump", radius=radius)], []


def single_element_family(params, rng, rl):
    """One element at a random place on a plain sheet; see :func:`make_family`."""
    W, H = params["size"]
    radius = float(rng.uniform(*_RADIUS) * rng.uniform(*_PITCH))
    stamp = _STAMPS[int(rng.integers(len(_STAMPS)))]
    p = rl.uniform([0.3 * W, 0.3 * H], [0.7 * W, 0.7 * H])
    params.update(lattices=[], single={"stamp": stamp, "stamp_radius": radius, "centre": p.tolist()})
    return [ElementLayer([p], stamp=stamp, radius=radius)], []


def frieze_truths(sheet):
    """One :class:`LatticeTruth` (``kind="frieze"``) per frieze layer of a built sheet."""
    flat = sheet["flat"]
    out = []
    for layer, alive in zip(sheet["layers"], sheet["alive"]):
        f = getattr(layer, "frieze", None)
        if f is None:
            continue
        t = np.asarray(f["generator"], float)
        L = float(np.linalg.norm(t))
        along = t / L
        across = np.array([-along[1], along[0]])
        ij = np.c_[np.flatnonzero(alive), np.zeros(int(alive.sum()), int)].astype(np.int64)
        nodes = layer.centres[alive]
        structured = np.zeros(len(flat), bool)
        if len(nodes):
            _, k = cKDTree(nodes).query(flat)
            d = flat - nodes[k]
            structured = (np.abs(d @ along) <= 0.5 * L + 1e-9) & (np.abs(d @ across) <= 0.5 * L + 1e-9)
        xyz = apply_bend(nodes, sheet["size"], sheet["bend"],
                         sheet["bend_params"])[0] if len(nodes) else np.zeros((0, 3))
        out.append(LatticeTruth(generators=t[None, :], origin=np.asarray(f["origin"], float), nodes_flat=nodes,
                                nodes_xyz=xyz, structured=structured, stamp=layer.stamp, stamp_radius=layer.radius,
                                sign=relief_sign(layer.stamp, layer.polarity), ij=ij, kind="frieze"))
    return out


BUILDERS = {"frieze_family": frieze_family, "friezes_family": friezes_family, "staggered_family": staggered_family,
            "keys_family": keys_family, "band_bumps_family": band_bumps_family,
            "single_element_family": single_element_family}


def frieze_row(n_elements, *, pitch=13.0, size=(140.0, 70.0), stamp="bump", bend="sine_roll", n_vertices=50_000,
               seed=0):
    """A bent sheet with one centred row of `n_elements` equal elements along its longer side.

    Parameters
    ----------
    n_elements : int
        Elements in the row (``>= 1``); the row must fit the sheet with half a
        pitch to spare at each end.
    pitch : float, default=13.0
        Spacing of the elements (mm); their radius is 0.3 of it.
    size : (2,) float tuple, default=(140.0, 70.0)
        Flat sheet ``(W, H)`` in mm.
    stamp : str, default="bump"
        Element profile (:data:`regrid.synthetic.STAMPS`, not a hole).
    bend : str, default="sine_roll"
        Bend of the sheet (:data:`regrid.synthetic.BENDS`), default parameters.
    n_vertices : int, default=50000
        Target vertex count.
    seed : int, default=0
        Seed of the triangulation.

    Returns
    -------
    SyntheticShape
        One :class:`LatticeTruth` with ``kind="frieze"`` in ``lattices``.

    Raises
    ------
    InvalidParameterError
        For a bad count, or a row that does not fit the sheet.

    Examples
    --------
    >>> s = frieze_row(9, n_vertices=3000)
    >>> s.lattices[0].kind, len(s.lattices[0].nodes_flat), s.lattices[0].generators.tolist()
    ('frieze', 9, [[13.0, 0.0]])
    """
    caller = "frieze_row"
    n_elements = check_int(n_elements, "n_elements", caller, min=1)
    pitch = check_float(pitch, "pitch", caller, min=0.0, min_exclusive=True)
    W, H = (float(x) for x in check_pair(size, "size", caller))
    check_choice(stamp, "stamp", caller, tuple(s for s in STAMPS if s not in HOLE_STAMPS))
    check_choice(bend, "bend", caller, BENDS)
    n_vertices = check_int(n_vertices, "n_vertices", caller, min=100)
    seed = check_int(seed, "seed", caller, min=0)
    if n_elements * pitch > max(W, H):
        raise_parameter_error("n_elements", caller,
                              f"at most {int(max(W, H) // pitch)} elements of pitch {pitch:g} on this sheet",
                              n_elements)
    along = np.array([1.0, 0.0]) if W >= H else np.array([0.0, 1.0])
    origin = np.array([W, H]) / 2.0 - 0.5 * (n_elements - 1) * pitch * along
    layer = _row_layer(origin, along, pitch, n_elements, stamp, 0.3 * pitch)
    bend_params = bend_parameters(bend, (W, H), None, caller)
    params = {"n_elements": n_elements, "pitch": pitch, "size": (W, H), "stamp": stamp, "bend": bend,
              "n_vertices": n_vertices, "seed": seed}
    sheet = build_sheet((W, H), n_vertices, np.random.SeedSequence(seed), [layer], missing=[], bend=bend,
                        bend_params=bend_params, elevation=1.0)
    shape = assemble_shape("frieze_row", sheet, params=params, elevation=1.0, stamp_radius=layer.radius)
    (row,) = frieze_truths(sheet)
    return replace(shape, lattices=(row,), generators=row.generators, nodes_flat=row.nodes_flat,
                   nodes_xyz=row.nodes_xyz, structured=row.structured)
