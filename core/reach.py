"""Regions that cannot tear the mesh: how far a region's joints may go (beyond the paper).

The paper places joints wherever the stroke says (§4); a stroke that bunches a region's
joints together (the first samples of any stroke do), or throws one far from its rest, folds
or tears the skinned surface. Two load-time limits keep every joint *within reach*:

- **spacing**: the vector between two neighbouring joints of a region (consecutive in the
  region's order) changes by at most ``SPACING`` × its rest length, so neighbours never
  come closer than ``1 − SPACING`` or further than ``1 + SPACING`` times their rest distance
  and never pass each other. Where a pose breaks it, the joints' spread about their mean
  displacement is scaled down until it holds.
- **spread**: each joint's own part of the move (its displacement minus the region's mean)
  is at most ``REACH / c_j``, ``c_j`` the steepest slope of that joint's own weight: a joint
  moved alone changes an edge by at most ``c_j`` times its move. Scaled like the spacing.
- **reach**: a joint moves at most ``ρ_R`` from rest, ``ρ_R = REACH / c_R`` with ``c_R`` the
  steepest slope of the region's summed skin weight along any mesh edge (weight change per
  unit length): a region moved rigidly by ``m`` changes an edge's length by at most
  ``c_R·|m|`` times its rest length, so at ``ρ_R`` no edge stretches past ``1 + REACH``
  (nor shrinks to nothing). Where a pose breaks it, the whole displacement is scaled down.

Both limits cost a few operations on the region's t joints per pose (the slopes are computed
when the session is made; the arithmetic is compiled: ``core.kernels.reach_limit``), and a
pose within them is returned unchanged, bit for bit.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse

from . import kernels
from .deformation import mesh_edges

#: Neighbouring joints keep their rest distance within a factor 1 ± SPACING.
SPACING = 0.5
#: At its reach, a rigidly moved region stretches no edge past 1 + REACH.
REACH = 0.8


def weight_slopes(vertices, faces, weights, groups) -> np.ndarray:
    """(G,) the steepest slope along a mesh edge of each group's summed weight.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    weights : (V, J) sparse or dense skin weights
    groups : list of G index arrays (joints summed together, e.g. a region's)
    """
    v = np.asarray(vertices, dtype=np.float64)
    e = mesh_edges(faces)
    length = np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1)
    keep = length > 0
    e, length = e[keep], length[keep]
    w = scipy.sparse.csc_matrix(weights)
    out = np.zeros(len(groups))
    for k, g in enumerate(groups):
        col = np.asarray(w[:, np.asarray(g)].sum(axis=1)).reshape(-1)
        out[k] = float(np.max(np.abs(col[e[:, 1]] - col[e[:, 0]]) / length)) if len(e) else 0.0
    return out


#: The deformation targets a hinge's turn must keep (``docs/method.md``): every edge's stretch
#: max(L/L0, L0/L) at most ``MAX_STRETCH``; at most ``SHARE`` of the mesh's edges past
#: ``P_STRETCH`` (the 99.9th percentile's target, shared with the regions moving beside it);
#: no triangle flipped.
MAX_STRETCH = 3.5
P_STRETCH = 1.8
SHARE = 0.00025


def hinge_reach(vertices, faces, weights, group, pivot, axis, limits, *, max_stretch: float = MAX_STRETCH,
                p_stretch: float = P_STRETCH, share: float = SHARE, steps: int = 24) -> tuple:
    """(lo, hi) radians: how far a hinge may turn its joints ``group`` (summed weights, turned
    together about ``pivot`` and ``axis``) each way within ``limits`` before the skinned mesh
    breaks the targets above (bisection on the skinned mesh; the limit itself when it holds).
    A turn is not a translation, so the weight slopes that bound a region's reach say little
    about it: the chin swings, the lips part, the cheeks stretch -- the mesh is measured."""
    from .deformation import MeshGauge
    from .quaternion import from_axis_angle, to_matrix

    v = np.asarray(vertices, dtype=np.float64)
    gauge = MeshGauge(v, faces)
    w = np.asarray(scipy.sparse.csc_matrix(weights)[:, np.asarray(group)].sum(axis=1)).reshape(-1)
    moving = np.flatnonzero(w > 0)
    arm = v[moving] - np.asarray(pivot, dtype=np.float64)
    a = np.asarray(axis, dtype=np.float64)
    budget = int(share * len(gauge.edges))

    def holds(theta):
        m = to_matrix(from_axis_angle(a, theta)) - np.eye(3)
        out = v.copy()
        out[moving] += w[moving, None] * (arm @ m.T)
        d = gauge.measure(out)
        return d.flips == 0 and d.max_stretch <= max_stretch and int((d.stretch > p_stretch).sum()) <= budget

    def furthest(end):
        if end == 0 or holds(end):
            return end
        ok, bad = 0.0, end
        for _ in range(steps):
            mid = 0.5 * (ok + bad)
            ok, bad = (mid, bad) if holds(mid) else (ok, mid)
        return ok

    return furthest(float(limits[0])), furthest(float(limits[1]))


class RegionReach:
    """The spacing and reach limits of one region (see the module docstring).

    Parameters
    ----------
    rest : (t, 3) the region's rest joints, in region order
    reach : float, ρ_R (inf: no reach limit)
    spacing : float, SPACING
    joint_reach : (t,) each joint's spread limit, or None
    """

    def __init__(self, rest, reach: float, spacing: float = SPACING, joint_reach=None):
        self.rest = np.asarray(rest, dtype=np.float64)
        self.reach = float(reach)
        self.joint_reach = None if joint_reach is None else np.asarray(joint_reach, dtype=np.float64)
        gap = np.linalg.norm(np.diff(self.rest, axis=0), axis=1)
        self.allowed = spacing * gap if len(gap) else None      # (t-1,) per neighbour pair
        if self.allowed is not None and np.any(self.allowed <= 0):
            self.allowed = np.where(self.allowed > 0, self.allowed, np.inf)
        # the same as arrays for the compiled limit (empty: no such limit)
        self.rest = np.ascontiguousarray(self.rest)
        self.joint_reach_array = np.ascontiguousarray(
            np.zeros(0) if self.joint_reach is None else self.joint_reach, dtype=np.float64)
        self.allowed_array = np.ascontiguousarray(
            np.zeros(0) if self.allowed is None else self.allowed, dtype=np.float64)

    def within(self, positions) -> bool:
        """Whether ``positions`` (t, 3) keep every limit."""
        return self.limit_rows(_rows(positions))[1] == 1.0

    def limit_rows(self, rows) -> tuple:
        """(rows, factor) for joint positions as rows of 3 floats: the same object and 1.0
        when within the limits, else new rows (``core.kernels.reach_limit``)."""
        pos = np.array(rows, dtype=np.float64).reshape(-1, 3)
        out = np.empty_like(pos)
        factor = kernels.reach_limit(pos, self.rest, self.joint_reach_array, self.allowed_array,
                                     self.reach, out)
        if factor == 1.0:
            return rows, 1.0
        return out.tolist(), factor

    def limit(self, positions) -> tuple:
        """(positions, factor): ``positions`` (t, 3) within the limits, and the factor by
        which the displacement was scaled (1.0: unchanged, the same array returned)."""
        out, factor = self.limit_rows(_rows(positions))
        if factor == 1.0:
            return positions, 1.0
        return np.array(out, dtype=np.float64), factor


def _rows(positions):
    return positions.tolist() if isinstance(positions, np.ndarray) else positions
