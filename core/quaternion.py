"""Unit quaternions, x y z w (glTF's order), as plain numpy.

- :func:`from_axis_angle`: (3,) axis, angle -> (4,) quaternion.
- :func:`to_matrix`: (..., 4) -> (..., 3, 3) rotation matrices.
- :func:`identity`: (J, 4) identity rotations.
"""
from __future__ import annotations

import numpy as np


def identity(count: int) -> np.ndarray:
    """(count, 4) identity rotations (0, 0, 0, 1)."""
    q = np.zeros((int(count), 4))
    q[:, 3] = 1.0
    return q


def from_axis_angle(axis, angle: float) -> np.ndarray:
    """(4,) the rotation by ``angle`` radians about the unit vector ``axis`` (right hand)."""
    a = np.asarray(axis, dtype=np.float64).reshape(3)
    a = a / np.linalg.norm(a)
    h = 0.5 * float(angle)
    s = np.sin(h)
    return np.array([a[0] * s, a[1] * s, a[2] * s, np.cos(h)])


def to_matrix(q) -> np.ndarray:
    """(..., 3, 3) rotation matrices of quaternions (..., 4) x y z w (normalised here)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - z * w)
    m[..., 0, 2] = 2 * (x * z + y * w)
    m[..., 1, 0] = 2 * (x * y + z * w)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - x * w)
    m[..., 2, 0] = 2 * (x * z - y * w)
    m[..., 2, 1] = 2 * (y * z + x * w)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m
