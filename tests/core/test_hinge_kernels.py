"""The hinge kernels (``core.kernels``: ``hinge_place``, ``hinge_turn``, ``hinge_rotate`` and
what they share, the angle, the quaternion, the matrix) held to their readable reference
(``core.reference.hinge``) bit for bit, branch by branch: angles inside and outside the
limits, turns under the 1e-12 threshold, carried joints limited and not, with and without an
arm, and the joint sent back along its arc."""
from __future__ import annotations

import math

import numpy as np

from core import kernels
from core.reference import hinge as ref


def _hinge(rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    pivot = rng.normal(0, 0.1, 3)
    rest = pivot + rng.normal(0, 0.1, 3)
    u0 = rest - pivot
    u0 = u0 - axis * float(u0 @ axis)
    e1 = u0 / np.linalg.norm(u0)
    e2 = np.cross(axis, e1)
    return pivot, axis, e1, e2, rest.reshape(1, 3)


def test_hinge_place_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(51)
    seen = {"inside": 0, "below": 0, "above": 0}
    for trial in range(2000):
        pivot, axis, e1, e2, rest = _hinge(rng)
        lo, hi = sorted(rng.uniform(-1.5, 1.5, 2))
        p = rng.normal(0, 0.1, (3, 3)) + pivot
        row = int(rng.integers(0, 3))
        got = p.copy()
        kernels.hinge_place(got, row, pivot, axis, e1, e2, rest, lo, hi, got)
        want = p.copy()
        want[row] = ref.hinge_place(p[row], pivot, axis, e1, e2, rest, lo, hi)
        assert got.tobytes() == want.tobytes(), trial
        theta = ref.hinge_angle(p[row], pivot, e1, e2)
        seen["below" if theta < lo else "above" if theta > hi else "inside"] += 1
    assert min(seen.values()) > 100, seen


def test_hinge_rotate_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(52)
    for trial in range(500):
        pivot, axis, _, _, _ = _hinge(rng)
        pts = rng.normal(0, 0.1, (int(rng.integers(1, 9)), 3))
        theta = float(rng.uniform(-math.pi, math.pi))
        out = np.empty_like(pts)
        kernels.hinge_rotate(pts, pivot, axis, theta, out)
        assert out.tobytes() == ref.hinge_rotate(pts, pivot, axis, theta).tobytes(), trial


def test_hinge_turn_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(53)
    seen = {"no turn": 0, "free": 0, "held back": 0, "not held": 0, "on the axis": 0, "alone": 0}
    for trial in range(3000):
        pivot, axis, e1, e2, rest = _hinge(rng)
        k = int(rng.integers(1, 5))
        theta = float(rng.uniform(-0.6, 0.6)) if trial % 10 else float(rng.uniform(-1e-12, 1e-12))
        joint = ref.hinge_rotate(rest, pivot, axis, theta)[0] + rng.normal(0, 1e-4, 3) * (trial % 10 != 0)
        if trial % 10 == 0:
            joint = rest[0].copy()                                   # at rest: |θ| under 1e-12
        carried = pivot + rng.normal(0, 0.05, (k - 1, 3))
        if trial % 13 == 0 and k > 1:
            carried[0] = pivot + axis * 0.03                         # on the axis: no arm
        moved = np.vstack([joint, carried])
        carried_rest = carried + rng.normal(0, 0.01, (k - 1, 3))
        carried_reach = rng.uniform(0.002, 0.05, k - 1)
        limited = trial % 3 != 0
        out, q = np.full((k, 3), 7.0), np.full(4, 7.0)
        got = kernels.hinge_turn(moved, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited, out, q)
        want = ref.hinge_turn(moved, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited)
        if want is None:
            assert got == 0.0 and (out == 7.0).all() and (q == 7.0).all(), trial
            seen["no turn"] += 1
            continue
        held, rows, quat = want
        assert got == held, trial
        assert out.tobytes() == rows.tobytes() and q.tobytes() == quat.tobytes(), trial
        angle = ref.hinge_angle(joint, pivot, e1, e2)
        seen["held back" if held != angle else "not held" if limited and k > 1 else "free"] += 1
        seen["on the axis"] += int(trial % 13 == 0 and k > 1)
        seen["alone"] += int(k == 1)
    assert min(seen.values()) > 20, seen


def test_the_hinge_matrix_is_core_quaternions():
    """The matrix the kernels turn by is ``core.quaternion.to_matrix`` of the turn's
    quaternion, bit for bit (``hinge_rotate`` of the unit vectors gives its columns)."""
    rng = np.random.default_rng(54)
    for _ in range(500):
        _, axis, _, _, _ = _hinge(rng)
        theta = float(rng.uniform(-math.pi, math.pi))
        cols = np.empty((3, 3))
        kernels.hinge_rotate(np.eye(3), np.zeros(3), axis, theta, cols)
        assert cols.T.tobytes() == ref.hinge_matrix(axis, theta).tobytes()
