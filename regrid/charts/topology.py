"""What a surface is: its components, Euler characteristic, boundary loops and genus."""

from dataclasses import dataclass

import numpy as np

from .. import mesh as _mesh


@dataclass(frozen=True)
class Topology:
    """What a surface is: ``euler = V - E + F``, boundary loops, genus (of the largest component).

    kind : "disc", "annulus", "sphere", "torus", or e.g. "genus 2 with 3 boundaries".
    """

    n_components: int
    euler: int
    n_boundaries: int
    genus: int
    closed: bool
    kind: str

    def as_dict(self):
        return {"components": self.n_components, "euler": self.euler, "boundaries": self.n_boundaries,
                "genus": self.genus, "closed": self.closed, "kind": self.kind}


def surface_topology(V, F):
    """The topology of the largest connected component of ``V, F``.

    Examples
    --------
    >>> from regrid import synthetic
    >>> from regrid.charts import surface_topology
    >>> surface_topology(*(lambda s: (s.V, s.F))(synthetic.make("square", n_vertices=2000))).kind
    'disc'
    """
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    n_comp, labels = _mesh.connected_components(F, n)
    used = np.zeros(n, bool)
    used[F.ravel()] = True
    comp_sizes = np.bincount(labels[used], minlength=n_comp)
    n_components = int(np.count_nonzero(comp_sizes))
    big = int(np.argmax(comp_sizes))
    Fb = F[labels[F[:, 0]] == big]
    nv = int(np.count_nonzero(used & (labels == big)))
    ne = len(_mesh.unique_edges(Fb))
    euler = nv - ne + len(Fb)
    b = len(_mesh.boundary_loops(Fb))
    genus = max(0, (2 - euler - b) // 2)
    names = {(0, 1): "disc", (0, 2): "annulus", (0, 0): "sphere", (1, 0): "torus"}
    kind = names.get((genus, b), f"genus {genus} with {b} boundaries")
    return Topology(n_components=n_components, euler=int(euler), n_boundaries=int(b), genus=int(genus),
                    closed=b == 0, kind=kind)


def is_disc(F, n_vertices):
    """Whether the triangles `F` over `n_vertices` vertices form a disc (their largest component)."""
    return surface_topology(np.zeros((n_vertices, 3)), F).kind == "disc"


def is_annulus(F, n_vertices):
    """Whether the triangles `F` over `n_vertices` vertices form an annulus (their largest component)."""
    return surface_topology(np.zeros((n_vertices, 3)), F).kind == "annulus"
