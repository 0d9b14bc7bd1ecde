"""A slab: a closed genus-0 box with rounded edges whose lattice lies on its top face only.

Known answers: ``regrid.synthetic.make_closed("slab_family")`` (a rounded
rectangle in plan, a thin cross-section with filleted corners; bumps,
dimples or square keys on a square, hexagonal or oblique lattice on the top
face, inside a plain margin; the sides and the bottom plain), a keyboard,
tile set or tray. Its rounded edges are no creases, so the pipeline splits
it into its flat panels (``split_into_panels``), the top face one of them.
Developed on seeds 0-5; the slow detection cases assert on seeds 13-17,
not looked at while developing.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from regrid import detect_regularity, synthetic
from regrid.charts import surface_topology
from regrid.charts.creases import split_at_creases, split_into_panels
from regrid.evaluation import score_detection
from regrid.synthetic.slab import slab_distance

N = 20_000


def _slab(seed, elements="lattice"):
    return synthetic.make_closed("slab_family", seed=seed, n_vertices=N, elements=elements)


def _min_angles(V, F):
    out = []
    for k in range(3):
        a, b = V[F[:, (k + 1) % 3]] - V[F[:, k]], V[F[:, (k + 2) % 3]] - V[F[:, k]]
        cos = np.einsum("ij,ij->i", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        out.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.min(out, axis=0)


@pytest.mark.parametrize("seed", (0, 1, 2, 3))
def test_slab_draw_is_a_closed_rounded_box_with_its_lattice_on_the_top_face(seed):
    s = _slab(seed)
    again = _slab(seed)
    assert np.array_equal(s.V, again.V) and np.array_equal(s.F, again.F)
    assert s.params == again.params
    p = s.params
    # a closed, oriented genus-0 surface, every base vertex on the slab, well-shaped triangles
    topo = surface_topology(s.V, s.F)
    assert topo.kind == "sphere" and p["topology"] == "sphere"
    H = np.r_[s.F[:, [0, 1]], s.F[:, [1, 2]], s.F[:, [2, 0]]]
    assert len(np.unique(H, axis=0)) == len(H)  # each directed edge once ...
    assert len(np.unique(np.sort(H, axis=1), axis=0)) * 2 == len(H)  # ... and each edge both ways
    assert np.abs(slab_distance(p, s.base)).max() < 1e-9
    assert abs(len(s.V) - N) <= 0.03 * N
    angles = _min_angles(s.base, s.F)
    assert angles.min() > 5.0 and np.percentile(angles, 1) > 20.0
    a, b, c = s.base[s.F[:, 0]], s.base[s.F[:, 1]], s.base[s.F[:, 2]]
    assert np.einsum("ij,ij->i", a, np.cross(b, c)).sum() > 0  # outwards
    # the draw's ranges
    width = 2 * p["half_width"]
    assert 1.2 <= p["aspect"] <= 3.5 and 0.08 <= p["thickness"] / width <= 0.2 + 1e-12
    assert 0.3 <= p["fillet"] / p["thickness"] <= 0.5 and p["corner_radius"] > p["fillet"]
    assert 6 <= p["n_along"] <= 14 and p["n_across"] >= 3 and p["kind"] in ("square", "hexagonal", "oblique")
    longest = float(np.linalg.norm(p["unreduced_generators"], axis=1).max())
    assert min(p["margin"]) >= longest
    # the truth: the lattice's nodes on the top face, its elements there only, inside the margin
    (lat,) = s.lattices
    assert np.allclose(lat.nodes_xyz[:, 2], 0.5 * p["thickness"])
    assert np.allclose(lat.origin + lat.ij @ lat.generators, lat.nodes_flat)
    assert len(lat.nodes_flat) == p["n_elements"] >= (p["n_across"] + 1) * p["n_along"]
    top = np.isfinite(s.flat).all(axis=1)
    assert np.allclose(s.flat[top], s.base[top, :2]) and np.allclose(s.base[top, 2], 0.5 * p["thickness"])
    raised = np.linalg.norm(s.V - s.base, axis=1) > 1e-9
    assert raised.any() and top[raised].all() and top[s.structured].all()
    edge = np.abs(s.base[raised, :2]).max(axis=0)  # the elements' extent against the flat top face's
    assert np.all(edge <= np.array([p["half_length"], p["half_width"]]) - p["fillet"] - longest)
    _, k = cKDTree(lat.nodes_flat).query(s.flat[raised])
    assert np.array_equal(np.unique(k), np.arange(len(lat.nodes_flat)))  # every node stamped


def test_slab_draws_differ_by_seed():
    a, b = _slab(0), _slab(1)
    assert a.params["half_length"] != b.params["half_length"]
    assert len(a.V) != len(b.V) or not np.allclose(a.V, b.V)


@pytest.mark.parametrize("seed", (0, 1, 2, 3, 4, 5))
def test_slab_rounded_edges_are_no_creases_and_the_top_face_is_a_panel(seed):
    s = _slab(seed)
    # the fillets are smooth at the crease angle: one piece
    (piece,) = split_at_creases(s.V, s.F)
    assert len(piece) == len(s.F)
    # the top face is the largest or second-largest flat panel (the bottom, with no element, may be
    # larger), and holds every true node (its nearest vertex of the top face)
    panels = split_into_panels(s.V, s.F)
    assert len(panels) >= 3
    top = np.flatnonzero(np.isfinite(s.flat).all(axis=1))
    _, k = cKDTree(s.flat[top]).query(s.nodes_flat)
    near = top[k]
    holding = [np.isin(near, s.F[p]).all() for p in panels]
    assert holding[0] or holding[1], holding


@pytest.mark.parametrize("elements", ("plain", "random"))
def test_slab_negatives_truth(elements):
    # the same surface and triangulation as the lattice draw of the seed, with no element or about as
    # many at random places on the same window, pairwise 0.8 of the lattice's shortest spacing apart
    s, pos = _slab(1, elements), _slab(1)
    assert s.lattices == () and s.generators is None and not s.structured.any() and len(s.nodes_xyz) == 0
    assert s.params["elements"] == elements
    assert np.array_equal(s.F, pos.F) and np.allclose(s.base, pos.base)
    relief = np.einsum("ij,ij->i", s.V - s.base, s.normals)
    if elements == "plain":
        assert np.abs(relief).max() < 1e-9 and len(s.elements_flat) == 0
        return
    assert np.abs(relief).max() == pytest.approx(pos.elevation, rel=0.05)
    assert 0.4 <= len(s.elements_flat) / len(pos.nodes_flat) <= 1.5
    spacing = float(np.linalg.norm(pos.generators, axis=1).min())
    assert cKDTree(s.elements_flat).query(s.elements_flat, k=2)[0][:, 1].min() >= 0.8 * spacing * (1 - 1e-9)
    assert np.isfinite(s.flat[np.abs(relief) > 1e-9]).all()  # on the top face only
    with pytest.raises(Exception, match="elements"):
        synthetic.make_closed("slab_family", seed=0, n_vertices=3000, elements="bond")


@pytest.mark.slow
@pytest.mark.parametrize("seed", (13, 14, 15, 16, 17))
def test_slab_lattice_found_on_the_top_face(seed):
    # one lattice, on the top face's panel: the families' bars (benchmarks/accuracy.py)
    s = _slab(seed)
    r = detect_regularity(s.V, s.F, n_landmarks=300)
    assert r.detected, (r.reason, r.charts_why)
    assert len(r.grids) == 1
    score = score_detection(s, r)
    (m,) = score["lattices"]
    assert score["spurious_grids"] == 0
    assert m["recall"] >= 0.9 and m["precision"] >= 0.9, m
    assert m["length_error"] <= 0.02 and m["angle_error_deg"] <= 1.5, m
    labelled = r.labels > 0
    assert np.isfinite(s.flat[labelled]).all()  # nothing off the top face labelled


@pytest.mark.slow
@pytest.mark.parametrize("seed", (0, 1))
@pytest.mark.parametrize("elements", ("plain", "random"))
def test_slab_negatives_give_no_grid(elements, seed):
    s = _slab(seed, elements)
    r = detect_regularity(s.V, s.F, n_landmarks=300, seed=seed)
    assert not r.detected and r.reason, [int(e.validated.sum()) for e in r.elements]
    assert score_detection(s, r)["n_nodes"] == 0
    assert np.all(r.labels == 0) and np.all(r.grid_per_vertex == -1)
