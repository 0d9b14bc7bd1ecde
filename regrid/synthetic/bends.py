"""Bends: maps of the flat sheet ``[0, W] x [0, H]`` into 3D, with unit normals.

All bends but ``"sphere_cap"`` are exact isometries (developable surfaces), so
flat distances are geodesic distances on the bent sheet.
"""

import numpy as np

from .._checks import check_choice, check_float, raise_parameter_error
from ._checks import check_pair

BENDS = ("flat", "cylinder", "sine_roll", "cone", "tilted_cylinder", "sphere_cap")


def bend_parameters(bend, size, bend_params, caller):
    W, H = size
    L = max(W, H)
    defaults = {
        "flat": {},
        "cylinder": {"radius": 0.7 * L},
        "tilted_cylinder": {"radius": 0.7 * L, "axis_angle": 30.0},
        "sine_roll": {"amplitude": 0.45, "wavelength": W / 2.0, "radius": float(W)},
        "cone": {"apex_distance": float(H), "wrap": 120.0},
        "sphere_cap": {"radius": 1.2 * L},
    }[bend]
    params = dict(defaults)
    if bend_params is not None:
        if not isinstance(bend_params, dict):
            raise_parameter_error("bend_params", caller, "None or a dict", bend_params)
        unknown = sorted(set(bend_params) - set(defaults))
        if unknown:
            raise_parameter_error("bend_params", caller, f"a dict with keys among {sorted(defaults)} for bend {bend!r}",
                                  bend_params)
        params.update(bend_params)
    for key, value in params.items():
        lo_open = key not in ("axis_angle", "amplitude")
        v = check_float(value, "bend_params", caller, min=None if key == "axis_angle" else 0.0, min_exclusive=lo_open)
        params[key] = v
    if bend in ("cylinder", "tilted_cylinder") and params["radius"] <= 0:
        raise_parameter_error("bend_params", caller, "a dict with 'radius' > 0", bend_params)
    if bend == "cone":
        phi = 2 * np.arctan2(W / 2.0, params["apex_distance"])
        if np.radians(params["wrap"]) <= phi or params["wrap"] >= 360.0:
            raise_parameter_error(
                "bend_params", caller,
                f"a dict whose cone 'wrap' (degrees) lies in ({np.degrees(phi):.4g}, 360)", bend_params,
            )
    return params


def bend_sheet(flat, *, size, bend="sine_roll", bend_params=None):
    """Map flat sheet coordinates onto a bent surface.

    Parameters
    ----------
    flat : (n, 2) float array_like
        Points of the flat rectangle ``[0, W] x [0, H]`` in mm.
    size : (2,) float tuple
        ``(W, H)``; the bends are centred on the sheet centre, which maps to
        the origin.
    bend : str, default="sine_roll"
        ``"flat"``: ``z = 0``. ``"cylinder"``: roll about an axis parallel to
        the flat y axis (``radius``). ``"tilted_cylinder"``: roll about an axis
        at ``axis_angle`` degrees to the flat x axis (``radius``, ``axis_angle``).
        ``"sine_roll"``: generalised cylinder whose profile has tangent angle
        ``theta(s) = amplitude sin(2 pi s / wavelength) + s / radius`` at arc
        length ``s`` (``amplitude`` in radians). ``"cone"``: the sheet is placed
        in a planar sector with apex ``apex_distance`` below the lower edge
        (flat y) and wrapped onto a cone so that it spans ``wrap`` degrees
        around the axis. ``"sphere_cap"``: exponential map about the sheet
        centre onto a sphere of ``radius`` (not an isometry). All others are
        exact isometries.
    bend_params : dict, default=None
        Overrides of the bend parameters named above; defaults: cylinder radius
        ``0.7 max(W, H)``, tilted axis 30 degrees, sine roll amplitude 0.45
        rad, wavelength ``W / 2``, radius ``W``, cone apex distance ``H`` and
        wrap 120 degrees, sphere radius ``1.2 max(W, H)``.

    Returns
    -------
    points : (n, 3) float64 ndarray
        Bent positions.
    normals : (n, 3) float64 ndarray
        Unit normals, oriented as ``d/dx x d/dy`` of the map (``+z`` for the
        flat sheet).

    Raises
    ------
    InvalidParameterError
        For an unknown `bend`, bad `size` or bad `bend_params`.

    Examples
    --------
    >>> P, N = bend_sheet([[55.0, 45.0]], size=(110.0, 90.0), bend="cylinder")
    >>> np.allclose(P, 0.0), np.allclose(N, [0.0, 0.0, 1.0])
    (True, True)
    """
    caller = "bend_sheet"
    size = tuple(check_pair(size, "size", caller))
    check_choice(bend, "bend", caller, BENDS)
    params = bend_parameters(bend, size, bend_params, caller)
    flat = np.asarray(flat, dtype=np.float64).reshape(-1, 2)
    return apply_bend(flat, size, bend, params)


def apply_bend(flat, size, bend, p):
    W, H = size
    x = flat[:, 0] - W / 2.0
    y = flat[:, 1] - H / 2.0
    n = len(flat)
    if bend == "flat":
        P = np.stack([x, y, np.zeros(n)], axis=1)
        N = np.tile([0.0, 0.0, 1.0], (n, 1))
    elif bend == "cylinder":
        R = p["radius"]
        t = x / R
        P = np.stack([R * np.sin(t), y, R * (1 - np.cos(t))], axis=1)
        N = np.stack([-np.sin(t), np.zeros(n), np.cos(t)], axis=1)
    elif bend == "tilted_cylinder":
        R = p["radius"]
        beta = np.radians(p["axis_angle"])
        ea = np.array([np.cos(beta), np.sin(beta), 0.0])
        ep = np.array([-np.sin(beta), np.cos(beta), 0.0])
        a = x * ea[0] + y * ea[1]
        t = (x * ep[0] + y * ep[1]) / R
        P = a[:, None] * ea + (R * np.sin(t))[:, None] * ep + (R * (1 - np.cos(t)))[:, None] * np.array([0, 0, 1.0])
        N = -np.sin(t)[:, None] * ep + np.cos(t)[:, None] * np.array([0, 0, 1.0])
    elif bend == "sine_roll":
        X, Z, theta = _sine_profile(x, W, p)
        P = np.stack([X, y, Z], axis=1)
        N = np.stack([-np.sin(theta), np.zeros(n), np.cos(theta)], axis=1)
    elif bend == "cone":
        D = p["apex_distance"]
        ay = -H / 2.0 - D
        rho = np.hypot(x, y - ay)
        phi = np.arctan2(x, y - ay)
        s = 2 * np.arctan2(W / 2.0, D) / np.radians(p["wrap"])  # sin(alpha) of the cone
        ca = np.sqrt(1.0 - s * s)
        psi = phi / s
        g = np.stack([s * np.sin(psi), ca * np.ones(n), s * np.cos(psi)], axis=1)  # unit generator
        P = rho[:, None] * g
        e_psi = np.stack([np.cos(psi), np.zeros(n), -np.sin(psi)], axis=1)
        N = np.cross(e_psi, g)  # orientation fixed against the flat map below
        rho0 = D + H / 2.0
        P = P - rho0 * np.array([0.0, ca, s])
        # d/dx maps to +e_psi, d/dy to +g near the centre: normal = e_psi x g
    elif bend == "sphere_cap":
        R = p["radius"]
        rho = np.hypot(x, y)
        t = rho / R
        f = np.where(rho > 0, R * np.sin(t) / np.where(rho > 0, rho, 1.0), 1.0)
        U = np.stack([f * x, f * y, R * np.cos(t)], axis=1)
        N = U / R
        P = U - np.array([0.0, 0.0, R])
    else:  # pragma: no cover - checked by callers
        raise ValueError(bend)
    return P, N


def _sine_profile(x, W, p):
    """Profile (X(s), Z(s), theta(s)) of the sine roll at arc lengths ``x`` (centred)."""
    a, lam, R = p["amplitude"], p["wavelength"], p["radius"]
    lo = min(-W / 2.0, float(x.min()) if len(x) else 0.0) - 1.0
    hi = max(W / 2.0, float(x.max()) if len(x) else 0.0) + 1.0
    n = 1 << 18
    s = np.linspace(lo, hi, n + 1)
    th = a * np.sin(2 * np.pi * s / lam) + s / R
    ds = s[1] - s[0]
    c, si = np.cos(th), np.sin(th)
    X = np.concatenate([[0.0], np.cumsum(0.5 * (c[1:] + c[:-1]) * ds)])
    Z = np.concatenate([[0.0], np.cumsum(0.5 * (si[1:] + si[:-1]) * ds)])
    X0, Z0 = np.interp(0.0, s, X), np.interp(0.0, s, Z)
    return np.interp(x, s, X) - X0, np.interp(x, s, Z) - Z0, a * np.sin(2 * np.pi * x / lam) + x / R
