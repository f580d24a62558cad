"""Linear blend skinning of the active mesh A_m (paper §3).

The method only translates joints, so each joint's skinning matrix is a pure translation
by its offset from rest, and LBS reduces exactly to

    A_m = R + W · (P − P_rest)

with W the (V, J) skin weights (rows sum to 1). The rest mesh and R_m never change.
"""
from __future__ import annotations

import numpy as np


def skin(character, positions) -> np.ndarray:
    """(V, 3) active mesh for joint world ``positions`` (J, 3)."""
    delta = np.asarray(positions, dtype=np.float64) - character.rig.rest_positions
    return character.vertices + character.weights @ delta


def skin_matrices(character, matrices) -> np.ndarray:
    """(V, 3) general LBS for joint skinning matrices (J, 4, 4) (world-from-rest).

    Used for rigs posed with rotations (imported animations); :func:`skin` is the fast path.
    """
    m = np.asarray(matrices, dtype=np.float64)
    v = character.vertices
    vh = np.concatenate([v, np.ones((len(v), 1))], axis=1)          # (V, 4)
    w = character.weights.tocoo()
    out = np.zeros_like(v)
    contrib = np.einsum("nij,nj->ni", m[w.col, :3, :], vh[w.row])   # (nnz, 3)
    np.add.at(out, w.row, contrib * w.data[:, None])
    return out
