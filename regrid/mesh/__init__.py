"""Mesh utilities shared by the stages, by job: topology and geometry, and smoothing.

:mod:`regrid.mesh.topology` holds edges, adjacency, normals, components,
boundaries and cleaning; :mod:`regrid.mesh.smoothing` the umbrella and
Taubin smoothing, their Chebyshev series, clustering and the base/detail
split. Every name is re-exported here (``from regrid.mesh import ...``,
``mesh.face_areas``).
"""

from .smoothing import (
    EDGES_PER_RADIUS,
    PARALLEL_SWEEP,
    base_offset,
    cluster_transfer,
    cluster_vertices,
    smoothing_radius,
    smoothing_steps,
    taubin_smooth,
    umbrella_power,
    umbrella_smooth,
)
from .topology import (
    SMOOTHING_FRACTION,
    adjacency_csr,
    boundary_edges,
    boundary_loops,
    connected_components,
    edges,
    face_areas,
    face_normals,
    largest_component,
    largest_submesh,
    mean_edge_length,
    merge_duplicate_vertices,
    mesh_problem,
    remove_degenerate_faces,
    sorted_unique,
    submesh,
    unique_edges,
    vertex_adjacency,
    vertex_normals,
)

__all__ = [
    "mesh_problem", "edges", "unique_edges", "vertex_adjacency", "face_normals", "face_areas", "vertex_normals",
    "mean_edge_length", "connected_components", "largest_component", "largest_submesh", "boundary_edges",
    "boundary_loops", "merge_duplicate_vertices", "remove_degenerate_faces", "submesh", "umbrella_smooth",
    "taubin_smooth", "SMOOTHING_FRACTION", "smoothing_steps", "smoothing_radius", "cluster_vertices", "base_offset",
]
