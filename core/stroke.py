"""Strokes: edit points (paper §4, eq. 1), orientation, and the optional pre-stages.

A stroke S is its samples s_0..s_{n-1} in drawing order (irregular spacing: it follows the
drawing speed). For a region of t joints:

    ep_i = S( i·(n−1)/(t−1) ),   i = 0..t−1

with linear interpolation at fractional indices. At least three edit points are always
computed (:func:`edit_point_count`); :func:`joint_edit_points` picks the ones that drive
joints (1 joint: the middle one; 2 joints: the first and the middle one).

Beyond the paper (each off by default so the paper's method is the default):
``edit_point_indices(..., arc_length=True)`` spaces edit points evenly along the stroke, and
:class:`OneEuroFilter` (Casiez et al., CHI 2012) removes jitter from incoming samples.
A stroke drawn against its region's joint order is read backwards (:func:`against_order`).

These are the rules the posing session runs (``core.surfaces``): :func:`edit_point_indices`
for mesh and billboard strokes and, on a canvas, ``core.kernels.stroke_points_2d`` (eq. 1
and the orientation rule compiled, or a partial redraw) -- there is no second copy. The mesh path reads its orientation on Python
floats (:func:`against_order_rows`). Both are bit-identical to the array forms (tested).
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels
from .errors import CoreError

MIN_EDIT_POINTS = 3


def edit_point_count(joints: int) -> int:
    """How many edit points a region of ``joints`` joints computes: max(3, t)."""
    return max(MIN_EDIT_POINTS, int(joints))


def joint_edit_points(joints: int, two_joint_ends: bool = False) -> np.ndarray:
    """Indices of the edit points that drive the joints, in joint order.

    1 joint -> [1] (the middle of three); 2 joints -> [0, 1] (first and middle of three, the
    paper's rule) or, with ``two_joint_ends``, [0, 2] (the stroke's two ends);
    t >= 3 joints -> [0 .. t-1].
    """
    if joints == 1:
        return np.array([1])
    if joints == 2:
        return np.array([0, 2]) if two_joint_ends else np.array([0, 1])
    return np.arange(joints)


def lerp(samples: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Rows of ``samples`` at fractional indices ``idx >= 0`` (eq. 1's linear interpolation).

    Parameters
    ----------
    samples : (n, d) float64, n >= 1
    idx : (k,) float64, each in [0, n - 1]

    Returns
    -------
    (k, d) float64 : ``s[lo] + (s[lo + 1] - s[lo]) * (idx - lo)``, lo = floor(idx)
    """
    n = len(samples)
    if n == 1:
        return np.repeat(samples, len(idx), axis=0)
    lo = np.minimum(idx.astype(np.intp), n - 2)      # floor, for idx >= 0
    f = (idx - lo)[:, None]
    lo_rows = samples[lo]
    return lo_rows + (samples[lo + 1] - lo_rows) * f


def eq1_indices(n: int, count: int) -> np.ndarray:
    """Eq. 1's fractional sample indices i·(n−1)/(count−1), i = 0..count−1 (exact: integers
    times integers, one division)."""
    return np.arange(count, dtype=np.float64) * (n - 1) / (count - 1)


def arc_length_indices(samples: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """Fractional sample indices at the given fractions (in [0, 1]) of the polyline's length;
    a zero-length stroke falls back to the same fractions of its index range
    (``core.kernels.arc_length_index`` on the polyline's cumulative lengths, as a live stroke
    keeps them)."""
    seg = np.linalg.norm(np.diff(samples, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return np.array([kernels.arc_length_index(cum, len(cum), f) for f in np.asarray(fractions, dtype=np.float64).tolist()],
                    dtype=np.float64)


def edit_point_indices(samples: np.ndarray, count: int, *, arc_length: bool = False,
                       expected=None) -> np.ndarray:
    """The fractional sample indices of a stroke's ``count`` edit points: eq. 1 (or, with
    ``arc_length``, evenly spaced along the stroke), read from the stroke's end when the
    stroke runs against ``expected`` (the region's joint direction; None: never reversed).

    This is what the posing session runs (``core.surfaces``): on the mesh the indices pick
    rays to cast, elsewhere points (:func:`lerp`).
    """
    n = len(samples)
    if arc_length:
        idx = arc_length_indices(samples, np.arange(count) / (count - 1))
    else:
        idx = eq1_indices(n, count)
    if expected is not None and against_order(samples, expected):
        idx = (n - 1) - idx                  # the same points, read from the stroke's end
    return idx


def edit_points(samples, count: int) -> np.ndarray:
    """Eq. 1: ``count`` edit points of a stroke.

    Parameters
    ----------
    samples : (n, d) float, n >= 1, in drawing order
    count : int >= 2

    Returns
    -------
    (count, d) float64
    """
    s = np.asarray(samples, dtype=np.float64)
    return lerp(s, eq1_indices(len(s), count))


def against_order_rows(first, last, expected) -> bool:
    """:func:`against_order` on a stroke's first and last samples given as 3D rows of Python
    floats; a product within rounding of 0 (the sign could depend on how the dot product is
    summed) is decided by numpy's own dot product, so the answer is always the same."""
    u0, u1, u2 = last[0] - first[0], last[1] - first[1], last[2] - first[2]
    e0, e1, e2 = expected
    dot = u0 * e0 + u1 * e1 + u2 * e2
    if abs(dot) <= 1e-12 * (abs(u0 * e0) + abs(u1 * e1) + abs(u2 * e2)):
        dot = float((np.array(last) - np.array(first)) @ np.array(expected))
    return dot < 0.0


def against_order(samples, expected_direction) -> bool:
    """True when the stroke runs against the region's joint order.

    The stroke's direction is its last sample minus its first; the region's is the vector
    from its first joint to its last (given in the same space). The stroke is against the
    order when the two point apart (negative dot product); at right angles it keeps its order.
    ``samples`` : (n, d) float64 array; ``expected_direction`` : (d,).
    """
    if len(samples) < 2:
        return False
    return float((samples[-1] - samples[0]) @ expected_direction) < 0.0


class OneEuroFilter:
    """The 1€ filter (Casiez, Roussel, Vogel, CHI 2012) on d-dimensional samples.

    A first-order low-pass filter whose cut-off rises with speed: little lag when the pen
    moves fast, little jitter when it moves slowly. Timestamps come from the events (source
    time), so the result is deterministic.

    Parameters
    ----------
    min_cutoff : float, Hz (default 1.0)
    beta : float, speed coefficient (default 0.007)
    d_cutoff : float, Hz, cut-off of the speed estimate (default 1.0)
    """

    def __init__(self, min_cutoff: float = 1.0, beta: float = 0.007, d_cutoff: float = 1.0):
        if min_cutoff <= 0 or d_cutoff <= 0 or beta < 0:
            raise CoreError("OneEuroFilter: min_cutoff and d_cutoff must be > 0, beta >= 0")
        self.min_cutoff, self.beta, self.d_cutoff = float(min_cutoff), float(beta), float(d_cutoff)
        self.reset()

    def reset(self):
        self._t = None
        self._x = None
        self._dx = None

    @staticmethod
    def _alpha(cutoff: float, dt: float) -> float:
        tau = 1.0 / (2.0 * math.pi * cutoff)
        return 1.0 / (1.0 + tau / dt)

    def __call__(self, t: float, x) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if self._t is None:
            self._t, self._x, self._dx = t, x.copy(), np.zeros_like(x)
            return x.copy()
        dt = t - self._t
        if dt <= 0:  # same or older timestamp: no new information on speed
            dt = 1e-3
        dx = (x - self._x) / dt
        a_d = self._alpha(self.d_cutoff, dt)
        self._dx = a_d * dx + (1 - a_d) * self._dx
        cutoff = self.min_cutoff + self.beta * float(np.linalg.norm(self._dx))
        a = self._alpha(cutoff, dt)
        self._x = a * x + (1 - a) * self._x
        self._t = t
        return self._x.copy()
