"""Unit quaternions, x y z w (glTF's order), as plain numpy.

- :func:`from_axis_angle`: (3,) axis, angle -> (4,) quaternion.
- :func:`to_matrix`: (..., 4) -> (..., 3, 3) rotation matrices.
- :func:`from_matrix`, :func:`multiply`, :func:`conjugate`, :func:`rotate`, :func:`canonical`
  (``w >= 0``): what ``core.transforms`` needs for parent-relative joint transforms.
"""
from __future__ import annotations

import numpy as np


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


def from_matrix(m) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions x y z w, ``w >= 0``."""
    m = np.asarray(m, dtype=np.float64)
    t = np.trace(m, axis1=-2, axis2=-1)
    d = np.diagonal(m, axis1=-2, axis2=-1)
    # Shepperd's method: build from the largest of (w, x, y, z) for stability.
    cand = np.stack([1 + t, 1 + 2 * d[..., 0] - t, 1 + 2 * d[..., 1] - t, 1 + 2 * d[..., 2] - t], -1)
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-300)) * 2  # 4 * |largest|
    q = np.empty(m.shape[:-2] + (4,))
    a = m
    w_ = k == 0
    x_ = k == 1
    y_ = k == 2
    z_ = k == 3
    q[..., 3] = np.select([w_, x_, y_, z_], [s / 4, (a[..., 2, 1] - a[..., 1, 2]) / s,
                                              (a[..., 0, 2] - a[..., 2, 0]) / s, (a[..., 1, 0] - a[..., 0, 1]) / s])
    q[..., 0] = np.select([w_, x_, y_, z_], [(a[..., 2, 1] - a[..., 1, 2]) / s, s / 4,
                                              (a[..., 0, 1] + a[..., 1, 0]) / s, (a[..., 0, 2] + a[..., 2, 0]) / s])
    q[..., 1] = np.select([w_, x_, y_, z_], [(a[..., 0, 2] - a[..., 2, 0]) / s, (a[..., 0, 1] + a[..., 1, 0]) / s,
                                              s / 4, (a[..., 1, 2] + a[..., 2, 1]) / s])
    q[..., 2] = np.select([w_, x_, y_, z_], [(a[..., 1, 0] - a[..., 0, 1]) / s, (a[..., 0, 2] + a[..., 2, 0]) / s,
                                              (a[..., 1, 2] + a[..., 2, 1]) / s, s / 4])
    return canonical(q)


#: Hamilton product as a matrix: ``a * b = (a[..., _MUL_IDX] * _MUL_SIGN) @ b`` (x y z w).
_MUL_IDX = np.array([[3, 2, 1, 0], [2, 3, 0, 1], [1, 0, 3, 2], [0, 1, 2, 3]])
_MUL_SIGN = np.array([[1.0, -1.0, 1.0, 1.0], [1.0, 1.0, -1.0, 1.0], [-1.0, 1.0, 1.0, 1.0], [-1.0, -1.0, -1.0, 1.0]])


def multiply(a, b) -> np.ndarray:
    """(..., 4) Hamilton products ``a * b`` (x y z w): rotate by b, then by a."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return ((a[..., _MUL_IDX] * _MUL_SIGN) @ b[..., None])[..., 0]


def conjugate(q) -> np.ndarray:
    """(..., 4) the inverse of unit quaternions."""
    q = np.array(q, dtype=np.float64)
    q[..., :3] *= -1
    return q


def _cross(u, v):
    return u[..., [1, 2, 0]] * v[..., [2, 0, 1]] - u[..., [2, 0, 1]] * v[..., [1, 2, 0]]


def rotate(q, v) -> np.ndarray:
    """(..., 3) vectors ``v`` rotated by unit quaternions ``q`` (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, w = q[..., :3], q[..., 3:4]
    t = 2 * _cross(u, v)
    return v + w * t + _cross(u, t)


def canonical(q) -> np.ndarray:
    """(..., 4) unit quaternions with ``w >= 0`` (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)
