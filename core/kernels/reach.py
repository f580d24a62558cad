"""The reach limits of one region, compiled (``core.reach``'s rules; the reference:
``core.reference.reach.reach_limit``, the same bits)."""
from __future__ import annotations

import math

import numpy as np

from .jit import kernel


@kernel
def reach_limit(pos, rest, joint_reach, allowed, reach, out):
    """The reach limits of one region (``core.reach``): ``pos`` (t, 3) joint positions; when a
    limit is broken, the limited positions go to ``out`` (t, 3). Returns the factor by which
    the displacement was scaled (1.0: within the limits, ``out`` untouched).

    ``joint_reach`` (t,) or empty (no spread limit), or (t + 14,): then followed by the region's
    directional reach (``core.reach.directional_reach``: radii +x +y +z -x -y -z, one factor per
    octant); ``allowed`` (t - 1,) or empty (no spacing limit); ``reach`` ρ_R (inf: none)."""
    t = pos.shape[0]
    directional = joint_reach.shape[0] == t + 14
    d = np.empty((t, 3))
    sx = 0.0
    sy = 0.0
    sz = 0.0
    for k in range(t):
        x = pos[k, 0] - rest[k, 0]
        y = pos[k, 1] - rest[k, 1]
        z = pos[k, 2] - rest[k, 2]
        d[k, 0] = x
        d[k, 1] = y
        d[k, 2] = z
        sx += x
        sy += y
        sz += z
    mx = sx / t
    my = sy / t
    mz = sz / t
    worst = 0.0                                   # spacing and spread: scale the spread
    spread = joint_reach.shape[0] > 0 and t > 1
    spacing = allowed.shape[0] > 0
    for k in range(t):
        x = d[k, 0]
        y = d[k, 1]
        z = d[k, 2]
        if spread:
            ex = x - mx
            ey = y - my
            ez = z - mz
            v = math.sqrt(ex * ex + ey * ey + ez * ez) / joint_reach[k]
            if v > worst:
                worst = v
        if k > 0 and spacing:
            ex = x - d[k - 1, 0]
            ey = y - d[k - 1, 1]
            ez = z - d[k - 1, 2]
            v = math.sqrt(ex * ex + ey * ey + ez * ez) / allowed[k - 1]
            if v > worst:
                worst = v
    factor = 1.0
    if worst > 1.0:
        for k in range(t):
            d[k, 0] = mx + (d[k, 0] - mx) / worst
            d[k, 1] = my + (d[k, 1] - my) / worst
            d[k, 2] = mz + (d[k, 2] - mz) / worst
        factor = 1.0 / worst
    far = -1.0
    for k in range(t):
        x = d[k, 0]
        y = d[k, 1]
        z = d[k, 2]
        v = math.sqrt(x * x + y * y + z * z)
        if v > far:
            far = v
    far /= reach
    if directional:
        for k in range(t):
            x = d[k, 0]
            y = d[k, 1]
            z = d[k, 2]
            rx = joint_reach[t] if x > 0 else joint_reach[t + 3]
            ry = joint_reach[t + 1] if y > 0 else joint_reach[t + 4]
            rz = joint_reach[t + 2] if z > 0 else joint_reach[t + 5]
            o = (4 if x > 0 else 0) + (2 if y > 0 else 0) + (1 if z > 0 else 0)
            q = math.sqrt((x / rx) ** 2 + (y / ry) ** 2 + (z / rz) ** 2) / joint_reach[t + 6 + o]
            if q > far:
                far = q
    if far > 1.0:
        for k in range(t):
            d[k, 0] = d[k, 0] / far
            d[k, 1] = d[k, 1] / far
            d[k, 2] = d[k, 2] / far
        factor /= far
    if factor != 1.0:
        for k in range(t):
            out[k, 0] = rest[k, 0] + d[k, 0]
            out[k, 1] = rest[k, 1] + d[k, 1]
            out[k, 2] = rest[k, 2] + d[k, 2]
    return factor
