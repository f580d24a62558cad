"""Strokes: edit points (paper §4, eq. 1), orientation, and the optional pre-stages.

A stroke S is its samples s_0..s_{n-1} in drawing order (irregular spacing: it follows the
drawing speed). For a region of t joints:

    ep_i = S( i·(n−1)/(t−1) ),   i = 0..t−1

with linear interpolation at fractional indices. At least three edit points are always
computed (:func:`edit_point_count`); :func:`joint_edit_points` picks the ones that drive
joints (1 joint: the middle one; 2 joints: the first and the middle one).

Beyond the paper (each off by default so the paper's method is the default):
:func:`arc_length_edit_points` spaces edit points evenly along the stroke, and
:class:`OneEuroFilter` (Casiez et al., CHI 2012) removes jitter from incoming samples.
"""
from __future__ import annotations

import math

import numpy as np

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
    n = len(s)
    if n == 1:
        return np.repeat(s, count, axis=0)
    idx = np.arange(count) * (n - 1) / (count - 1)   # integers times integers: exact
    lo = np.minimum(np.floor(idx).astype(np.intp), n - 2)
    frac = (idx - lo)[:, None]
    return s[lo] * (1.0 - frac) + s[lo + 1] * frac


def arc_length_edit_points(samples, count: int) -> np.ndarray:
    """Edit points evenly spaced along the stroke's length (optional stage, not the paper's).

    Falls back to eq. 1 for a zero-length stroke.
    """
    s = np.asarray(samples, dtype=np.float64)
    seg = np.linalg.norm(np.diff(s, axis=0), axis=1)
    total = float(seg.sum()) if len(seg) else 0.0
    if total <= 0.0:
        return edit_points(s, count)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.arange(count) * total / (count - 1)
    return np.stack([np.interp(target, cum, s[:, k]) for k in range(s.shape[1])], axis=1)


def polyline_length(samples) -> float:
    s = np.asarray(samples, dtype=np.float64)
    if len(s) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(s, axis=0), axis=1).sum())


def against_order(samples, expected_direction) -> bool:
    """True when the stroke runs against the region's joint order.

    The stroke's direction is its last sample minus its first; the region's is the vector
    from its first joint to its last (given in the same space). The stroke is against the
    order when the two point apart (negative dot product); at right angles it keeps its order.
    (``core.surfaces`` applies this same test inline on its per-sample paths.)
    """
    s = np.asarray(samples, dtype=np.float64)
    if len(s) < 2:
        return False
    return float((s[-1] - s[0]) @ np.asarray(expected_direction, dtype=np.float64)) < 0.0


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
