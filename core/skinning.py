"""Linear blend skinning of the active mesh A_m (paper §3).

The paper's method only translates joints, so each joint's skinning matrix is a pure
translation by its offset from rest, and LBS reduces exactly to

    A_m = R + W · (P − P_rest)

with W the (V, J) skin weights (rows sum to 1). A hinge joint (``docs/method.md``, beyond
the paper) also rotates: its skinning transform is ``x -> R_j (x − rest_j) + p_j``, and

    A_m = R + W · (P − P_rest) + Σ_{j rotating} w_j ⊙ ((R_j − I)(x − rest_j))

so only the columns of the joints that rotate cost anything extra. The rest mesh and R_m
never change.
"""
from __future__ import annotations

import numpy as np

from . import quaternion
from .errors import CoreError


def skin(character, positions, rotations=None) -> np.ndarray:
    """(V, 3) active mesh for joint world ``positions`` (J, 3) and optional world-from-rest
    ``rotations`` (J, 4) quaternions x y z w (``Pose.rotations``; None: translations only)."""
    rest = character.rig.rest_positions
    delta = np.asarray(positions, dtype=np.float64) - rest
    out = character.vertices + character.weights @ delta
    if rotations is None:
        return out
    q = np.asarray(rotations, dtype=np.float64)
    if q.shape != (len(rest), 4):
        raise CoreError(f"rotations: expected ({len(rest)}, 4), got {q.shape}")
    turning = np.flatnonzero(np.abs(q[:, 3]) < 1.0 - 1e-15)
    if len(turning) == 0:
        return out
    w = character.weights.tocsc()
    mats = quaternion.to_matrix(q[turning]) - np.eye(3)
    for j, m in zip(turning, mats):
        lo, hi = w.indptr[j], w.indptr[j + 1]
        rows = w.indices[lo:hi]
        out[rows] += w.data[lo:hi, None] * ((character.vertices[rows] - rest[j]) @ m.T)
    return out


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


def pose_matrices(rest_positions, positions, rotations=None) -> np.ndarray:
    """(J, 4, 4) world-from-rest skinning matrices ``[R_j | p_j − R_j rest_j]`` of a pose."""
    rest = np.asarray(rest_positions, dtype=np.float64)
    p = np.asarray(positions, dtype=np.float64)
    m = np.tile(np.eye(4), (len(rest), 1, 1))
    if rotations is not None:
        m[:, :3, :3] = quaternion.to_matrix(rotations)
    m[:, :3, 3] = p - np.einsum("jik,jk->ji", m[:, :3, :3], rest)
    return m
