"""Edit-point (EP) curves: cubic NURBS interpolating a stroke's edit points (paper §4).

Each stroke is kept as a degree-3 NURBS curve through its k edit points, all weights 1,
with k + 2 control points. Parameters are uniform (edit point i at u = i, Maya's default
"uniform" knot spacing); the two extra conditions are natural ends (zero second
derivative). Knots in the Maya convention: 2·3 + k − 2 = k + 4 knots, i.e. the clamped
vector without its outermost knot at each end::

    k = 3:  [0, 0, 0, 1, 2, 2, 2]
"""
from __future__ import annotations

import functools

import numpy as np
from scipy.interpolate import make_interp_spline

from .errors import CoreError

DEGREE = 3


class EPCurve:
    """A cubic curve through edit points.

    Parameters
    ----------
    edit_points : (k, d) float, k >= 2
    """

    def __init__(self, edit_points):
        ep = np.array(edit_points, dtype=np.float64)
        if ep.ndim != 2 or len(ep) < 2:
            raise CoreError(f"EPCurve: expected (k >= 2, d) edit points, got shape {ep.shape}")
        self._ep = ep
        self._ep.setflags(write=False)
        self._build()

    def _build(self):
        k = len(self._ep)
        u = np.arange(k, dtype=np.float64)
        if k == 2:
            # A cubic through two points with natural ends is the line; keep k + 2 control points.
            p0, p1 = self._ep
            ctrl = np.stack([p0, p0 + (p1 - p0) / 3, p0 + 2 * (p1 - p0) / 3, p1])
            self._spline = make_interp_spline(u, self._ep, k=1)
            self._ctrl = ctrl
            self._full_knots = np.array([0, 0, 0, 0, 1, 1, 1, 1], dtype=np.float64)
            return
        spl = make_interp_spline(u, self._ep, k=DEGREE, bc_type="natural")
        self._spline = spl
        self._ctrl = np.asarray(spl.c, dtype=np.float64)
        self._full_knots = np.asarray(spl.t, dtype=np.float64)

    @property
    def edit_points(self) -> np.ndarray:
        """(k, d) the points the curve passes through (read-only)."""
        return self._ep

    @property
    def control_points(self) -> np.ndarray:
        """(k + 2, d) control points (weights all 1)."""
        return self._ctrl.copy()

    @property
    def weights(self) -> np.ndarray:
        return np.ones(len(self._ctrl))

    @property
    def knots(self) -> np.ndarray:
        """(k + 4,) knots in the Maya convention (clamped vector minus its two outermost)."""
        return self._full_knots[1:-1].copy()

    @property
    def full_knots(self) -> np.ndarray:
        """(k + 6,) the clamped knot vector (OpenNURBS/glTF-style full form)."""
        return self._full_knots.copy()

    def evaluate(self, u) -> np.ndarray:
        """Points at parameters ``u`` in [0, k − 1] (edit point i is at u = i)."""
        u = np.clip(np.asarray(u, dtype=np.float64), 0.0, len(self._ep) - 1)
        return self._spline(u)

    def sample(self, count: int = 64) -> np.ndarray:
        """(count, d) points evenly spaced in parameter."""
        return self.evaluate(np.linspace(0.0, len(self._ep) - 1, count))


@functools.lru_cache(maxsize=64)
def sample_matrix(edit_points: int, count: int) -> np.ndarray:
    """(count, k) read-only: the curve through k edit points sampled at ``count`` parameters
    evenly spaced (:meth:`EPCurve.sample`) is linear in the edit points, so
    ``sample_matrix(k, count) @ ep`` samples it (to rounding) with one product instead of a
    spline fit -- what a stroke does once at its pen-down for the region's old curve."""
    m = EPCurve(np.eye(int(edit_points))).sample(int(count))
    m.setflags(write=False)
    return m
