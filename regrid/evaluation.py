"""Scoring a detection against a synthetic shape's exact truth (tests and benchmarks).

One definition of the accuracy numbers the docs quote: generator length
and angle errors, node recall and precision (a node matches when it lies
within 0.35 of the shortest true generator of a true node, in 3D), lattice
cell IoU and wrong-grid elements, per true lattice; for a near-regular
lattice (truth with ``drift``, :func:`regrid.synthetic.lattice_drift`) the
generators compared are the true *median* generators, and a grid reporting
``info["drift"]`` (same keys) gets a drift error.
"""

import numpy as np
from scipy.spatial import cKDTree

from .grid_geometry import generator_spread
from .lattice import integer_change_of_basis, lattice_errors

__all__ = ["MATCH_TOLERANCE", "DRIFT_KEYS", "agreement", "drift_error", "score_detection", "score_rotational"]

#: A detected node matches a true node within this fraction of the shortest
#: true generator (3D distance on the surface).
MATCH_TOLERANCE = 0.35
#: Keys of a drift (truth ``LatticeTruth.drift``, detection ``Grid.info["drift"]``).
DRIFT_KEYS = ("length", "angle_deg", "max_length_dev", "max_angle_dev_deg")


def _validated_xyz(result, g):
    ok = np.asarray(result.elements[g].validated, dtype=bool)
    return np.asarray(result.node_xyz[g], dtype=float)[ok]


def _within(a, b, tol):
    """Fraction of the points `a` with a point of `b` within `tol` (0 if `a` or `b` is empty)."""
    if len(a) == 0 or len(b) == 0:
        return 0.0
    d, _ = cKDTree(b).query(a)
    return float(np.mean(d <= tol))


def _drift_in_basis(grid, generators):
    """The grid's drift measured in the basis of `generators` (the truth's), or as the grid reports it.

    A lattice has several reduced bases (a hexagonal one three), and a
    generator's drift depends on which: the grid's per-node local generators
    (``info["local_generators"]``, in uv) are mapped by the unimodular
    change of basis that takes the grid's median generators to
    `generators` before the drift is taken. Grids without local generators
    in uv (stitched over charts) give their own ``info["drift"]``.
    """
    info = grid.info or {}
    local, median = info.get("local_generators"), info.get("median_generators")
    if local is None or median is None or np.shape(median) != (2, 2) or np.shape(generators) != (2, 2):
        return info.get("drift")  # (a lattice grid matched to a frieze's truth has no basis to map)
    local = np.asarray(local, float)
    local = local[np.all(np.isfinite(local), axis=(1, 2))]
    U = integer_change_of_basis(generators, median)
    if len(local) < 2 or abs(abs(np.linalg.det(U)) - 1.0) > 1e-6:
        return info.get("drift")
    return generator_spread(np.einsum("ab,nbi->nai", U, local))


def drift_error(detected, truth):
    """Absolute error of a detected lattice drift against the true one, per key of :data:`DRIFT_KEYS`.

    Parameters
    ----------
    detected, truth : dict
        Drifts as :func:`regrid.synthetic.lattice_drift` returns them.
        ``length`` (one value per generator) is compared through its
        largest entry, since two bases of one lattice may list their
        generators in either order.

    Returns
    -------
    dict
        ``length`` (fraction), ``angle_deg``, ``max_length_dev`` (fraction),
        ``max_angle_dev_deg``: ``|detected - truth|``, lower is better; NaN
        for a key the detection lacks.

    Examples
    --------
    >>> t = {"length": [0.08, 0.05], "angle_deg": 4.0, "max_length_dev": 0.09, "max_angle_dev_deg": 4.5}
    >>> d = {"length": [0.06, 0.07], "angle_deg": 3.0, "max_length_dev": 0.09, "max_angle_dev_deg": 4.5}
    >>> {k: round(v, 6) for k, v in drift_error(d, t).items()}
    {'length': 0.01, 'angle_deg': 1.0, 'max_length_dev': 0.0, 'max_angle_dev_deg': 0.0}
    """
    out = {}
    for key in DRIFT_KEYS:
        if key not in detected:
            out[key] = float("nan")
            continue
        a, b = detected[key], truth[key]
        if key == "length":
            a, b = np.max(a), np.max(b)
        out[key] = float(abs(float(a) - float(b)))
    return out


def _generator_errors(found, found_kind, truth, truth_kind):
    """(length error, angle error in degrees) of detected generators against true ones of the same kind.

    Lattices: :func:`regrid.lattice.lattice_errors`. Friezes (one generator):
    the relative error of its length, and NaN for the angle (a row's
    direction in the flattening is arbitrary; there is no second generator
    to measure it from). Rotational grids: both NaN (their order, angular
    step and centre are scored by :func:`score_rotational`). A grid of the
    other kind: both infinite.
    """
    if found_kind != truth_kind:
        return np.inf, np.inf
    if truth_kind == "rotational":
        return float("nan"), float("nan")
    if truth_kind != "frieze":
        return lattice_errors(found, truth)
    la, lb = float(np.linalg.norm(found)), float(np.linalg.norm(truth))
    return abs(la - lb) / lb, float("nan")


def score_detection(shape, result, *, tolerance=MATCH_TOLERANCE):
    """Accuracy of `result` on the synthetic `shape`, per true lattice.

    Parameters
    ----------
    shape : regrid.synthetic.SyntheticShape
        The input with its truth (``lattices``).
    result : RegularityResult
        :func:`regrid.detect_regularity` on ``shape.V, shape.F``.
    tolerance : float, default=0.35
        Node match radius as a fraction of the shortest true generator.

    Returns
    -------
    dict
        ``n_grids`` detected, ``n_nodes`` validated nodes in all grids,
        ``lattices``: one dict per true lattice (or frieze, truth ``kind
        "frieze"``) with ``grid`` (index of the
        detected grid matched to it, the one holding most of its nodes, or
        None), ``kind`` (that grid's) and ``kind_ok`` (the same as the
        truth's), ``length_error`` (max relative error of the sorted generator
        lengths; for a frieze of its one generator, NaN for a rotational
        grid, infinite for a grid of the other kind), ``angle_error_deg``
        (NaN for a frieze or a rotational grid), ``recall``, ``precision``, ``iou``
        (vertices of the grid's elements against the lattice's cells),
        ``offset`` (median distance of the grid's nodes to their nearest
        true node, as a fraction of the shortest true generator: 0 for the
        truth, 1/3 for nodes a third of a cell off that still match) and
        ``wrong_grid`` (elements of the matched grid sitting on another true
        lattice's node) and ``drift_error`` (:func:`drift_error` of the
        grid's ``info["drift"]`` against the lattice's ``drift``, None
        unless both have one); ``spurious_grids``: detected grids matched
        to no true lattice. For a near-regular lattice the length and
        angle errors are against its median generators (its
        ``generators``).

    Examples
    --------
    >>> from regrid import synthetic, detect_regularity
    >>> s = synthetic.make("square", n_vertices=8000)
    >>> r = detect_regularity(s.V, s.F, n_landmarks=150)
    >>> m = score_detection(s, r)["lattices"][0]
    >>> m["recall"] > 0.9 and m["length_error"] < 0.02
    True
    """
    grids = list(result.grids) if result.detected else []
    found = [_validated_xyz(result, g) for g in range(len(grids))]
    lattices = list(getattr(shape, "lattices", ()))
    out = {"n_grids": len(grids), "n_nodes": int(sum(len(f) for f in found)), "lattices": [],
           "spurious_grids": 0}
    used = set()
    for li, lat in enumerate(lattices):
        short = float(np.linalg.norm(lat.generators, axis=1).min())
        tol = tolerance * short
        truth = np.asarray(lat.nodes_xyz, dtype=float)
        hits = [(_within(f, truth, tol) * len(f), g) for g, f in enumerate(found)]
        best = max(hits, default=(0.0, None))
        entry = {"grid": None, "kind": None, "kind_ok": False, "length_error": np.inf, "angle_error_deg": np.inf,
                 "recall": 0.0, "precision": 0.0, "iou": 0.0, "offset": np.inf, "wrong_grid": 0,
                 "n_true": int(len(truth)), "drift_error": None}
        if best[1] is not None and best[0] > 0:
            g = best[1]
            used.add(g)
            kind = getattr(grids[g], "kind", "lattice")
            length_error, angle_error = _generator_errors(grids[g].generators, kind, lat.generators,
                                                          getattr(lat, "kind", "lattice"))
            mine = np.asarray(result.grid_per_vertex) == g
            cells = np.asarray(lat.structured, dtype=bool)
            others = [np.asarray(o.nodes_xyz, float) for k, o in enumerate(lattices) if k != li]
            wrong = 0
            if others and len(found[g]):
                other = np.concatenate([o for o in others if len(o)] or [np.zeros((0, 3))])
                if len(other):
                    d_other, _ = cKDTree(other).query(found[g])
                    d_own, _ = cKDTree(truth).query(found[g])  # truth is not empty: it matched
                    wrong = int(np.count_nonzero((d_other <= tol) & (d_other < d_own)))
            entry.update(
                grid=g, length_error=length_error, angle_error_deg=angle_error,
                recall=_within(truth, found[g], tol), precision=_within(found[g], truth, tol),
                iou=float(np.count_nonzero(mine & cells) / max(np.count_nonzero(mine | cells), 1)),
                offset=float(np.median(cKDTree(truth).query(found[g])[0])) / short if len(found[g]) else np.inf,
                wrong_grid=wrong, n_found=int(len(found[g])), kind=kind,
                kind_ok=kind == getattr(lat, "kind", "lattice"))
            found_drift = _drift_in_basis(grids[g], lat.generators)
            if found_drift is not None and getattr(lat, "drift", None) is not None:
                entry["drift_error"] = drift_error(found_drift, lat.drift)
        out["lattices"].append(entry)
    out["spurious_grids"] = int(len(grids) - len(used))
    return out


def agreement(V_ref, result_ref, V, result):
    """How far `result` on the mesh `V` agrees with `result_ref` on `V_ref` (one surface, two samplings).

    The measures of resolution invariance: ``lattice`` (largest relative
    generator length error of any grid against the reference grid nearest
    it, inf when the grid counts differ), ``angle`` (degrees, likewise),
    ``elements`` (relative difference of the element counts) and ``iou``
    (structured vertices, label > 0, each vertex of `V` taking the label of
    its nearest vertex of `V_ref`).

    Examples
    --------
    >>> from regrid import detect_regularity, synthetic
    >>> s = synthetic.make("square", n_vertices=8000)
    >>> r = detect_regularity(s.V, s.F, n_landmarks=150)
    >>> agreement(s.V, r, s.V, r)
    {'lattice': 0.0, 'angle': 0.0, 'elements': 0.0, 'iou': 1.0}
    """
    ref = [g.generators for g in result_ref.grids]
    length = angle = 0.0
    if len(ref) != len(result.grids):
        length = angle = np.inf
    else:
        for g in result.grids:
            e = min((lattice_errors(g.generators, h) for h in ref), default=(np.inf, np.inf))
            length, angle = max(length, e[0]), max(angle, e[1])
    n_ref, n = int(result_ref.labels.max(initial=0)), int(result.labels.max(initial=0))
    nearest = cKDTree(np.asarray(V_ref, float)).query(np.asarray(V, float))[1]
    a, b = result_ref.labels[nearest] > 0, result.labels > 0
    union = int(np.count_nonzero(a | b))
    return {"lattice": float(length), "angle": float(angle), "elements": abs(n - n_ref) / max(n_ref, 1),
            "iou": float(np.count_nonzero(a & b) / union) if union else 1.0}


def _angle_step(grid, validated):
    """The angular step (radians) fitted to a rotational grid's validated nodes about its centre.

    Per ring, the angles ``theta_k`` of the nodes (index ``k``) less ``2 pi k /
    n`` are made continuous about their circular mean; one slope over all
    rings (one intercept each) fitted to ``theta_k`` against ``k``.
    """
    ij = np.asarray(grid.ij)[validated]
    d = np.asarray(grid.uv, float)[validated] - np.asarray(grid.centre, float)
    theta = np.arctan2(d[:, 1], d[:, 0])
    n = int(grid.order)
    rows, rhs = [], []
    rings = np.unique(ij[:, 1])
    for j, ring in enumerate(rings):
        m = ij[:, 1] == ring
        k = ij[m, 0].astype(float)
        rest = theta[m] - 2 * np.pi * k / n
        mean = np.angle(np.mean(np.exp(1j * rest)))
        unwrapped = mean + np.angle(np.exp(1j * (rest - mean))) + 2 * np.pi * k / n
        X = np.zeros((int(m.sum()), 1 + len(rings)))
        X[:, 0] = k
        X[:, 1 + j] = 1.0
        rows.append(X)
        rhs.append(unwrapped)
    sol, *_ = np.linalg.lstsq(np.concatenate(rows), np.concatenate(rhs), rcond=None)
    return float(sol[0])


def score_rotational(shape, result, *, tolerance=MATCH_TOLERANCE):
    """Scores of a detection against a synthetic shape's rotational truth (``kind "rotational"``).

    The detected grid matched is the one holding most validated nodes
    within `tolerance` of the shortest true chord (3D) of a true node.

    Returns
    -------
    dict
        ``kind`` of that grid (None without one) and ``kind_ok``,
        ``order`` and ``order_ok`` (exact), ``step_error`` (relative error
        of the angular step fitted to its nodes, :func:`_angle_step`,
        against ``2 pi / n``), ``centre_error`` (3D distance of its centre
        to the true one, in true chords), ``recall`` and ``precision``
        (nodes, as in :func:`score_detection`), ``n_true``, ``n_found``.
    """
    truth = next(lat for lat in shape.lattices if getattr(lat, "kind", "") == "rotational")
    info = shape.params["rotational"]
    chord = float(np.linalg.norm(truth.generators, axis=1).min())
    tol = tolerance * chord
    true_xyz = np.asarray(truth.nodes_xyz, float)
    grids = list(result.grids) if result.detected else []
    found = [_validated_xyz(result, g) for g in range(len(grids))]
    hits = [(_within(f, true_xyz, tol) * len(f), g) for g, f in enumerate(found)]
    best = max(hits, default=(0.0, None))
    out = {"kind": None, "kind_ok": False, "order": 0, "order_ok": False, "step_error": np.inf,
           "centre_error": np.inf, "recall": 0.0, "precision": 0.0, "n_true": int(len(true_xyz)), "n_found": 0}
    if best[1] is None or best[0] <= 0:
        return out
    g = best[1]
    grid = grids[g]
    out.update(kind=grid.kind, kind_ok=grid.kind == "rotational", recall=_within(true_xyz, found[g], tol),
               precision=_within(found[g], true_xyz, tol), n_found=int(len(found[g])))
    if grid.kind == "rotational":
        ok = np.asarray(result.elements[g].validated, bool)
        true_step = 2 * np.pi / int(info["order"])
        out.update(order=int(grid.order), order_ok=int(grid.order) == int(info["order"]),
                   step_error=abs(_angle_step(grid, ok) - true_step) / true_step)
        if grid.centre_xyz is not None:
            out["centre_error"] = float(np.linalg.norm(np.asarray(grid.centre_xyz) - info["centre_xyz"])) / chord
    return out
