"""Shared fixtures of the filter-layer tests: small irregular meshes, one real pipeline run."""

import numpy as np
import pymeshlab
import pytest
from scipy.spatial import Delaunay


def bumpy_plate(n=2500, seed=20100726):
    """Irregular triangulation (Delaunay of jittered points) of a 40 x 30 plate with 3 x 3 bumps."""
    rng = np.random.default_rng(seed)
    k = int(np.sqrt(n * 4 / 3))
    xs, ys = np.meshgrid(np.linspace(0, 40, k), np.linspace(0, 30, int(k * 0.75)))
    P = np.column_stack([xs.ravel(), ys.ravel()])
    h = 40 / (k - 1)
    inner = (P[:, 0] > 0) & (P[:, 0] < 40) & (P[:, 1] > 0) & (P[:, 1] < 30)
    P[inner] += rng.uniform(-0.3 * h, 0.3 * h, (inner.sum(), 2))
    F = Delaunay(P).simplices
    z = np.zeros(len(P))
    for cx in (10, 20, 30):
        for cy in (7.5, 15, 22.5):
            z += np.exp(-((P[:, 0] - cx) ** 2 + (P[:, 1] - cy) ** 2) / 4.0)
    V = np.column_stack([P, z])
    return V, F.astype(np.int64)


@pytest.fixture
def plate():
    return bumpy_plate()


@pytest.fixture
def plate_ms(plate):
    V, F = plate
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(V, F.astype(np.int32)), mesh_name="plate")
    return ms


@pytest.fixture(scope="module")
def square_mesh(tmp_path_factory):
    """The synthetic 'square' shape (~10K vertices) written as a PLY, with its truth."""
    from regrid import synthetic

    from regrid.filters import io

    shape = synthetic.make("square", n_vertices=10_000, seed=0)
    path = tmp_path_factory.mktemp("square") / "square.ply"
    io.write_ply(path, shape.V, shape.F)
    return path, shape
