"""The reach limits of one region in numpy (``core.reach``'s rules): the reference of
``core.kernels.reach.reach_limit``, the same bits (``tests/core/test_reach_kernels.py``).

The order of the operations is the kernel's: the mean displacement is summed row by row from
0.0, a length is ``sqrt(x*x + y*y + z*z)``, and a ratio that is NaN never wins a maximum."""
from __future__ import annotations

import numpy as np


def _norms(d):
    """(t,) each row's length, summed x, y, z in that order."""
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


def _worst(ratios, start):
    """The largest of ``ratios`` above ``start`` (NaN skipped), else ``start``."""
    ratios = np.asarray(ratios, dtype=np.float64)
    keep = ratios > start
    return float(ratios[keep].max()) if keep.any() else start


def reach_limit(pos, rest, joint_reach, allowed, reach, out) -> float:
    """The reach limits of one region: ``pos`` (t, 3) joint positions, ``rest`` (t, 3) their
    rest. When a limit is broken the limited positions go to ``out`` (t, 3); returns the factor
    by which the displacement was scaled (1.0: within the limits, ``out`` untouched).

    ``joint_reach`` (t,): each joint's spread limit, or empty (none), or (t + 14,): then
    followed by the region's directional reach (``core.reach.directional_reach``: radii
    +x +y +z -x -y -z, one factor per octant); ``allowed`` (t - 1,): each neighbour pair's
    spacing limit, or empty (none); ``reach`` ρ_R (inf: none).

    1. spacing and spread: the displacements' spread about their mean is scaled by the worst
       of (each joint's distance from the mean / its spread limit) and (each neighbour pair's
       change of spacing / its limit), when that is over 1;
    2. reach: then the whole displacement is scaled by the worst of (the furthest joint's
       distance from rest / ρ_R) and, with a directional reach, each joint's
       ``sqrt(sum_i (d_i / r_i)^2) / c_o`` (r_i the radius on its side of axis i, c_o its
       octant's factor), when that is over 1.
    """
    t = len(pos)
    d = pos - rest
    total = np.zeros(3)
    for row in d:                                         # summed from 0.0, row by row
        total = total + row
    mean = total / t
    ratios = []
    if len(joint_reach) > 0 and t > 1:                    # spread
        ratios.append(_norms(d - mean) / joint_reach[:t])
    if len(allowed) > 0:                                  # spacing
        ratios.append(_norms(d[1:] - d[:-1]) / allowed)
    worst = _worst(np.concatenate(ratios) if ratios else [], 0.0)
    factor = 1.0
    if worst > 1.0:
        d = mean + (d - mean) / worst
        factor = 1.0 / worst
    far = _worst(_norms(d), -1.0) / reach                 # reach
    if len(joint_reach) == t + 14:                        # directional reach
        x, y, z = d[:, 0], d[:, 1], d[:, 2]
        rx = np.where(x > 0, joint_reach[t], joint_reach[t + 3])
        ry = np.where(y > 0, joint_reach[t + 1], joint_reach[t + 4])
        rz = np.where(z > 0, joint_reach[t + 2], joint_reach[t + 5])
        octant = 4 * (x > 0) + 2 * (y > 0) + 1 * (z > 0)
        q = np.sqrt((x / rx) ** 2 + (y / ry) ** 2 + (z / rz) ** 2) / joint_reach[t + 6 + octant]
        far = _worst(q, far)
    if far > 1.0:
        d = d / far
        factor /= far
    if factor != 1.0:
        out[:] = rest + d
    return factor
