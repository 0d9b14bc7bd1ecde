"""Lattice metrics compared: when two charts' generators are one lattice under an integer basis change."""

import numpy as np

from ..lattice import unimodular_matrices

#: Two charts' lattices differing more in metric are not one lattice. Calibrated on: tube and capped families
#: seeds 0-2 (their tests); held out: the stitched grids' metric spread, ``benchmarks/accuracy.py --split heldout``.
SAME_METRIC = 0.25
#: The integer basis changes tried between two charts' lattices (unimodular, entries within +-2).
BASIS_CHANGES = unimodular_matrices()


def basis_change_errors(G, H):
    """Metric error of `H` under every basis change against `G`, relative to ``G G^T``'s largest entry.

    Parameters
    ----------
    G, H : (2, 2) float ndarrays
        Generators (rows) of two lattices.

    Returns
    -------
    (k,) float ndarray
        ``max |(M H)(M H)^T - G G^T| / max |G G^T|`` for each M of :data:`BASIS_CHANGES`.
    """
    gram = G @ G.T
    MH = BASIS_CHANGES @ H  # (k, 2, 2)
    return np.abs(MH @ np.transpose(MH, (0, 2, 1)) - gram).max(axis=(1, 2)) / np.abs(gram).max()


def gram_gap(A, B):
    """Largest entry of the difference of two metrics (Gram matrices), relative to A's largest."""
    return float(np.abs(B - A).max() / np.abs(A).max())
