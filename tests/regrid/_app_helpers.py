"""Ground-truth helpers shared by the application tests and benchmarks/applications.py.

Imported as a module (``from tests.regrid._app_helpers import truth_frame``;
pytest's rootdir is the repository root). The hole fill itself is the real
filter implementation, :func:`regrid.filters.applications.close_holes`.
"""

import numpy as np

from regrid.applications.frames import LatticeFrame
from regrid.applications.sampling import point_to_surface_distance, sample_surface
from regrid.mesh import submesh

__all__ = ["truth_frame", "true_detail", "gram", "true_heights", "cut_holes", "rms_to"]


def truth_frame(shape):
    """LatticeFrame from a synthetic shape's exact flat coordinates and nodes."""
    G = np.asarray(shape.generators, float)
    o = shape.nodes_flat[0]
    ij = np.round((shape.nodes_flat - o) @ np.linalg.inv(G)).astype(np.int64)
    return LatticeFrame(shape.flat.copy(), G, o, ij, shape.nodes_flat.copy(), np.ones(len(ij), bool))


def true_detail(shape, V=None):
    """Normal displacement of ``V`` (default the shape's) from the shape's exact base."""
    V = shape.V if V is None else V
    return np.einsum("ij,ij->i", V - shape.base, shape.normals)


def gram(G):
    """Gram matrix of a Lagrange-Gauss reduced basis, invariant to sign, order and rotation."""
    G = np.asarray(G, float)
    G = G[np.argsort(np.linalg.norm(G, axis=1))]
    g = G @ G.T
    return np.array([g[0, 0], g[1, 1], abs(g[0, 1])])


def true_heights(shape, V):
    """Per true node, least-squares height multiplier of the exact stamp profile in ``V``.

    Measured against the exact base and normals, at the true node position,
    over the vertices within one stamp radius.
    """
    d_new = true_detail(shape, V)
    d_old = true_detail(shape)
    out = []
    for k, c in enumerate(shape.nodes_flat):
        m = np.linalg.norm(shape.flat - c, axis=1) < shape.stamp_radius
        profile = d_old[m] / shape.node_heights[k]
        out.append(np.dot(d_new[m], profile) / np.dot(profile, profile))
    return np.array(out)


def cut_holes(shape, *, fraction=0.2, n_holes=4, seed=0):
    """Remove ``n_holes`` discs (flat coordinates) totalling ``fraction`` of the area.

    Returns ``(V, F, radius)``.
    """
    rng = np.random.default_rng(seed)
    W, H = shape.flat.max(axis=0)
    spacing = np.linalg.norm(shape.generators, axis=1).min()
    r = np.sqrt(W * H * fraction / n_holes / np.pi)
    # Greedy random placement can paint itself into a corner (no room left for
    # the last disc): draw a bounded number of candidates, then start over.
    for _ in range(200):
        centres = []
        for _ in range(2000):
            c = rng.uniform(r + spacing, [W - r - spacing, H - r - spacing])
            if all(np.linalg.norm(c - o) > 2 * r + 0.5 * spacing for o in centres):
                centres.append(c)
                if len(centres) == n_holes:
                    break
        if len(centres) == n_holes:
            break
    else:
        raise ValueError(f"cut_holes: cannot place {n_holes} separated holes of radius {r:.1f} on the sheet")
    keep = np.ones(len(shape.V), bool)
    for c in centres:
        keep &= np.linalg.norm(shape.flat - c, axis=1) > r
    V, F, _ = submesh(shape.V, shape.F, keep)
    return V, F, r


def rms_to(intact, V, F, face_mask, n=20_000):
    """RMS distance of area-uniform samples of the masked faces of ``V, F`` to the intact surface."""
    d = point_to_surface_distance(sample_surface(V, F, n, face_mask=face_mask, seed=1), intact.V, intact.F)
    return float(np.sqrt(np.mean(d**2)))
