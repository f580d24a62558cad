"""A hinge's turns, compiled (``core.hinge``'s rule; the reference: ``core.reference.hinge``,
the same bits): a joint put on its arc, the joints it carries turned with it, the turn's
quaternion."""
from __future__ import annotations

import math

import numpy as np

from .jit import kernel


@kernel
def _hinge_angle(p, k, pivot, e1, e2):
    """The hinge angle of row k of ``p`` (``core.hinge.HingeModel.angle_of``)."""
    dx = p[k, 0] - pivot[0]
    dy = p[k, 1] - pivot[1]
    dz = p[k, 2] - pivot[2]
    return math.atan2(dx * e2[0] + dy * e2[1] + dz * e2[2], dx * e1[0] + dy * e1[1] + dz * e1[2])


@kernel
def _hinge_quaternion(axis, theta, q):
    """(x, y, z, w) of the turn by θ about the unit ``axis`` into ``q`` (4,)."""
    h = 0.5 * theta
    s = math.sin(h)
    q[0] = axis[0] * s
    q[1] = axis[1] * s
    q[2] = axis[2] * s
    q[3] = math.cos(h)


@kernel
def _hinge_matrix(axis, theta):
    """(3, 3) the turn by θ about the unit ``axis``: the matrix of ``core.quaternion.to_matrix``
    of :func:`_hinge_quaternion`."""
    q = np.empty(4)
    _hinge_quaternion(axis, theta, q)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    x, y, z, w = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    m = np.empty((3, 3))
    m[0, 0], m[0, 1], m[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    m[1, 0], m[1, 1], m[1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    m[2, 0], m[2, 1], m[2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    return m


@kernel
def _turn_row(m, pivot, src, k, out, j):
    """Row k of ``src`` turned by the matrix ``m`` about the hinge's ``pivot`` into row j of
    ``out``."""
    dx = src[k, 0] - pivot[0]
    dy = src[k, 1] - pivot[1]
    dz = src[k, 2] - pivot[2]
    out[j, 0] = m[0, 0] * dx + m[0, 1] * dy + m[0, 2] * dz + pivot[0]
    out[j, 1] = m[1, 0] * dx + m[1, 1] * dy + m[1, 2] * dz + pivot[1]
    out[j, 2] = m[2, 0] * dx + m[2, 1] * dy + m[2, 2] * dz + pivot[2]


@kernel
def hinge_place(p, k, pivot, axis, e1, e2, rest, lo, hi, out):
    """Row k of ``p`` put on the hinge joint's arc (``HingeModel.place_row``): its angle clamped
    to [lo, hi], the rest position ``rest`` (1, 3) turned by it, into row k of ``out``."""
    theta = _hinge_angle(p, k, pivot, e1, e2)
    if lo > theta:
        theta = lo
    if hi < theta:
        theta = hi
    _turn_row(_hinge_matrix(axis, theta), pivot, rest, 0, out, k)


@kernel
def hinge_turn(moved, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited, out, q):
    """The turn of the joints a hinge moves (``HingeModel.turn``): ``moved`` (k, 3) the
    joint's position, then the carried joints'. Writes their turned positions to ``out``
    (k, 3) and the quaternion to ``q`` (4,); returns θ, or 0.0 (nothing written) when
    |θ| <= 1e-12. ``limited``: the carried joints' reach holds θ back (the rule is in
    ``HingeModel.turn``'s docstring)."""
    theta = _hinge_angle(moved, 0, pivot, e1, e2)
    if abs(theta) <= 1e-12:
        return 0.0
    k = moved.shape[0]
    held = theta
    if limited and k > 1:
        ax, ay, az = axis[0], axis[1], axis[2]
        room = math.inf
        for i in range(1, k):
            dx = moved[i, 0] - pivot[0]
            dy = moved[i, 1] - pivot[1]
            dz = moved[i, 2] - pivot[2]
            ux, uy, uz = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
            arm = math.sqrt(ux * ux + uy * uy + uz * uz)
            if arm > 0:
                ox = moved[i, 0] - carried_rest[i - 1, 0]
                oy = moved[i, 1] - carried_rest[i - 1, 1]
                oz = moved[i, 2] - carried_rest[i - 1, 2]
                reach = carried_reach[i - 1]
                left = reach - math.sqrt(ox * ox + oy * oy + oz * oz)
                if 0.2 * reach > left:
                    left = 0.2 * reach
                if left / arm < room:
                    room = left / arm
        held = abs(theta)
        if room < held:
            held = room
        held = math.copysign(held, theta)
    m = _hinge_matrix(axis, held)
    if held != theta:                      # the joint goes back along its arc too
        theta = held
        _turn_row(m, pivot, rest, 0, out, 0)
    else:
        out[0, 0], out[0, 1], out[0, 2] = moved[0, 0], moved[0, 1], moved[0, 2]
    for i in range(1, k):
        _turn_row(m, pivot, moved, i, out, i)
    _hinge_quaternion(axis, theta, q)
    return theta


@kernel
def hinge_rotate(points, pivot, axis, theta, out):
    """``points`` (n, 3) turned by θ about the hinge line into ``out`` (n, 3)."""
    m = _hinge_matrix(axis, theta)
    for i in range(points.shape[0]):
        _turn_row(m, pivot, points, i, out, i)
