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


def hinged_rows(p, rows, pivots, axes, e1s, e2s, rests, limits):
    """(``p`` (t, 3) with each hinge of a region put on its arc, the smallest factor
    ``limit / θ`` of the angles past their limits or None): hinge i (``pivots[i]``, ...,
    ``limits[i]`` (lo, hi)) places row ``rows[i]`` (:func:`hinge_place`), in order; its
    factor is ``hi / θ`` above the limits, ``lo / θ`` below them (Python's ``min`` of the
    factors, each new one first)."""
    out = np.array(p, dtype=np.float64)
    least = None
    for r, pivot, axis, e1, e2, rest, (lo, hi) in zip(rows, pivots, axes, e1s, e2s, rests, limits):
        theta = hinge_angle(out[r], pivot, e1, e2)
        held = hi / theta if theta > hi else lo / theta if theta < lo else 1.0
        if held < 1.0:
            least = held if least is None else min(held, least)
        out[r] = hinge_place(out[r], pivot, axis, e1, e2, rest.reshape(1, 3), lo, hi)
    return out, least


def set_turn(moved, pivots, axes, e1s, e2s):
    """The turn of hinges that each move only their own joint (a lid's), from their joints'
    positions ``moved`` (k, 3) -- on their arcs already: None when no joint's angle is over
    1e-12, else (their rows, unchanged, their quaternions (k, 4): the identity for a joint
    not turned)."""
    thetas = [hinge_angle(p, pivot, e1, e2) for p, pivot, e1, e2 in zip(moved, pivots, e1s, e2s)]
    if all(abs(theta) <= 1e-12 for theta in thetas):
        return None
    quats = [np.array([0.0, 0.0, 0.0, 1.0]) if abs(theta) <= 1e-12 else hinge_quaternion(axis, theta)
             for theta, axis in zip(thetas, axes)]
    return np.array(moved, dtype=np.float64), np.array(quats)


def carrier_turn(moved, n, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited, follow):
    """The turn of a hinge that carries joints and leads others, from ``moved`` (k, 3): its
    joint's position, the ``n - 1`` carried joints', then the following joints'. None when it
    does not turn (:func:`hinge_turn`), else (their turned rows (k, 3), their quaternions
    (k, 4)): the first ``n`` turned by :func:`hinge_turn`'s θ, the followers by ``follow`` θ."""
    turn = hinge_turn(moved[:n], pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited)
    if turn is None:
        return None
    theta, rows, q = turn
    share = follow * theta
    rows = np.vstack([rows, hinge_rotate(moved[n:], pivot, axis, share)])
    quats = np.vstack([np.tile(q, (n, 1)), np.tile(hinge_quaternion(axis, share), (len(moved) - n, 1))])
    return rows, quats


def pose_turns(p, units, kept, rot):
    """A pose's hinge units turned, in order: (``p`` (J, 3) afterwards, the kept turns
    afterwards, the rotations (J, 4) afterwards, whether a unit was turned again).

    ``units``: per unit (its joints' rig indices, its turn: a function of their positions
    (k, 3) giving None or (turned rows, quaternions): :func:`set_turn`, :func:`carrier_turn`).
    ``kept``: per unit None or (the positions its kept turn was made from, the turn). A unit
    whose joints' rows of ``p`` (as earlier units left it) are its kept positions bit for bit
    (equal, with the same signs of zero; a NaN never matches) keeps its turn; the others are
    turned again and their joints' rotations set (the identity when they do not turn). A
    turned unit's rows are written over ``p``."""
    p, rot, kept, changed = np.array(p, dtype=np.float64), np.array(rot), list(kept), False
    for u, (idx, turn) in enumerate(units):
        here = p[idx]
        if kept[u] is None or not ((here == kept[u][0]).all() and (np.signbit(here) == np.signbit(kept[u][0])).all()):
            kept[u] = (here, turn(here))
            changed = True
            rot[idx] = [0.0, 0.0, 0.0, 1.0] if kept[u][1] is None else kept[u][1][1]
        if kept[u][1] is not None:
            p[idx] = kept[u][1][0]
    return p, kept, rot, changed
