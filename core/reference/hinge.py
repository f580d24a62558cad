"""A hinge in numpy (``core.hinge``'s rule): the reference of the hinge kernels
(``core.kernels.hinge``), the same bits (``tests/core/test_hinge_kernels.py``).

A hinge turns its joint about a fixed ``pivot`` and unit ``axis``; ``e1`` (the direction of
the joint's rest position from the axis) and ``e2 = axis x e1`` span the plane of its arc."""
from __future__ import annotations

import math

import numpy as np

from ..quaternion import to_matrix


def dot3(d, v) -> float:
    """``d . v`` of two 3-vectors, summed x, y, z in that order."""
    return d[0] * v[0] + d[1] * v[1] + d[2] * v[2]


def hinge_angle(p, pivot, e1, e2) -> float:
    """θ of a position ``p`` (3,): the angle of its projection on the hinge's plane,
    ``atan2((p - pivot) . e2, (p - pivot) . e1)``."""
    d = p - pivot
    return math.atan2(dot3(d, e2), dot3(d, e1))


def hinge_quaternion(axis, theta: float) -> np.ndarray:
    """(4,) x y z w of the turn by θ about the unit ``axis``: (axis sin θ/2, cos θ/2)."""
    s = math.sin(0.5 * theta)
    return np.array([axis[0] * s, axis[1] * s, axis[2] * s, math.cos(0.5 * theta)])


def hinge_matrix(axis, theta: float) -> np.ndarray:
    """(3, 3) the turn by θ about ``axis``: ``core.quaternion.to_matrix`` of its quaternion."""
    return to_matrix(hinge_quaternion(axis, theta))


def turned(m, pivot, points) -> np.ndarray:
    """(n, 3) ``points`` turned by the matrix ``m`` about ``pivot``: ``m (p - pivot) + pivot``,
    each row of ``m`` dotted x, y, z in that order, then the pivot added."""
    d = np.asarray(points, dtype=np.float64).reshape(-1, 3) - pivot
    return np.stack([d[:, 0] * m[i, 0] + d[:, 1] * m[i, 1] + d[:, 2] * m[i, 2] + pivot[i] for i in range(3)],
                    axis=1)


def hinge_place(p, pivot, axis, e1, e2, rest, lo: float, hi: float) -> np.ndarray:
    """(3,) a position ``p`` put on the hinge joint's arc: its angle clamped to [lo, hi], the
    joint's rest position turned by it."""
    theta = min(max(hinge_angle(p, pivot, e1, e2), lo), hi)
    return turned(hinge_matrix(axis, theta), pivot, rest)[0]


def hinge_rotate(points, pivot, axis, theta: float) -> np.ndarray:
    """(n, 3) ``points`` turned by θ about the hinge line."""
    return turned(hinge_matrix(axis, theta), pivot, points)


def hinge_turn(moved, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited: bool):
    """The turn of the joints a hinge moves, ``moved`` (k, 3): the joint's position, then the
    carried joints'. Returns None when |θ| <= 1e-12, else (θ, their turned positions (k, 3),
    the quaternion (4,)).

    θ is the joint's angle. ``limited``: θ is held back so that no carried joint moves, to
    first order (a joint at p moves by θ |axis x (p - pivot)|), further than the reach its own
    region has left -- its reach minus how far its stroke took it from rest -- but always at
    least a fifth of its reach; the joint then goes back along its arc too. The carried joints
    are turned from the positions their own regions gave them."""
    theta = hinge_angle(moved[0], pivot, e1, e2)
    if abs(theta) <= 1e-12:
        return None
    held = theta
    if limited and len(moved) > 1:
        room = math.inf
        for p, p0, reach in zip(moved[1:], carried_rest, carried_reach):
            d = p - pivot
            u = np.array([axis[1] * d[2] - axis[2] * d[1], axis[2] * d[0] - axis[0] * d[2],
                          axis[0] * d[1] - axis[1] * d[0]])
            arm = math.sqrt(dot3(u, u))
            if arm > 0:
                o = p - p0
                left = max(reach - math.sqrt(dot3(o, o)), 0.2 * reach)
                room = min(room, left / arm)
        held = math.copysign(min(abs(theta), room), theta)
    m = hinge_matrix(axis, held)
    out = np.empty_like(moved)
    out[0] = turned(m, pivot, rest)[0] if held != theta else moved[0]
    out[1:] = turned(m, pivot, moved[1:])
    return held, out, hinge_quaternion(axis, held)
