"""A canvas sample's joints in numpy (§4.2.1 and the reach limits beside it): the reference of
``core.kernels.canvas`` (``canvas_origins``, ``canvas_depths``, ``depth_within_reach``)."""
from __future__ import annotations

import numpy as np

from .reach import reach_limit


def dot3(p, v):
    """(t,) each row of ``p`` (t, 3) dotted with ``v`` (3,), summed x, y, z in that order."""
    return p[:, 0] * v[0] + p[:, 1] * v[1] + p[:, 2] * v[2]


def canvas_origins(ep, drive, af, col_r, col_b, view, front, rest_depth, limit):
    """Map M and the depth rays' origins: (in-plane points (t, 3), origins (t, 3) float32,
    the reach factor, exact).

    ``ep`` (k, 2) edit points, of which ``drive`` drive the joints; ``af`` (a0, a1, f0, f1):
    canvas (x, y) -> frame (right, up) ``x a0 + f0, y a1 + f1``; on an axis-aligned frame
    world coordinate j is ``mapped[col_r[j]] * col_b[j]``. With a ``limit`` (``limit(at_rest)``
    -> (held, factor): :func:`core.reference.reach.reach_limit` with the region's constants)
    the joints are limited at their rest depth along ``view`` and put back on the canvas plane.
    ``exact``: the limit moved them (their coordinates are then the limit's, whatever their
    sign of zero)."""
    mapped = np.stack([ep[drive, 0] * af[0] + af[2], ep[drive, 1] * af[1] + af[3]], axis=1)   # canvas -> frame
    inplane = mapped[:, col_r] * col_b                                                        # frame -> world
    factor, exact = 1.0, False
    if limit is not None:
        at_rest = inplane + rest_depth[:, None] * view               # the joints at their rest depth
        held, factor = limit(at_rest)
        if factor != 1.0:                                            # limited: back onto the canvas plane
            exact = True
            inplane = held - dot3(held, view)[:, None] * view
    return inplane, (inplane + front).astype(np.float32), factor, exact


def canvas_depths(prim, coeff_a, coeff_b, inplane, view, front, near, rest_depth, exact):
    """Each depth ray's hit (``prim``: its face, -1 a miss) refined on its face's plane,
    t = B_f - A_f . o; the joint at that depth (its rest depth on a miss or a face seen
    edge-on). None where the kernel declines (not ``exact`` and a coordinate of an origin or
    a joint is exactly 0: its sign would depend on how the in-plane point was made)."""
    o = inplane + front
    hit = prim >= 0
    f = prim[hit]
    t = np.full(len(prim), np.nan)
    t[hit] = coeff_b[f] - (coeff_a[f, 0] * o[hit, 0] + coeff_a[f, 1] * o[hit, 1] + coeff_a[f, 2] * o[hit, 2])
    depth = np.where(np.isnan(t), rest_depth, near + t)
    joints = inplane + depth[:, None] * view
    if not exact and ((o == 0.0).any() or (joints == 0.0).any()):
        return None
    return joints


def depth_within_reach(joints, view, rest_depth, depth_reach, limit) -> tuple:
    """(joints, factor): ``joints`` (t, 3) at the depth rays' hits, held within the region's
    reach (the limit's factor; 1.0 and the same array when they are within it, or no
    ``limit``).

    The limit first held the joints at their rest depth; the depth ray can carry them past
    it. So when the joints break the limits, a joint whose ray went further from its rest
    depth than the region may move along the view (``depth_reach``: along +view, -view) -- a
    ray fallen into a hole of the mesh: an eye socket, the mouth -- is put back at its rest
    depth, as where the ray misses; then the joints are scaled back towards rest until they
    are within reach (continuous in the stroke). ``limit(joints)`` -> (held, factor)."""
    if limit is None:
        return joints, 1.0
    held, more = limit(joints)
    if more == 1.0:
        return joints, 1.0
    change = dot3(joints, view) - rest_depth
    far = np.where(change > 0, change > depth_reach[0], -change > depth_reach[1])
    if far.any():
        joints = joints + np.where(far, -change, 0.0)[:, None] * view
        held, more = limit(joints)
        if more == 1.0:
            return joints, 1.0
    return held, more


def limit_of(rest, joint_reach, allowed, reach, kernel=reach_limit):
    """``limit(pos)`` -> (held, factor): the reach limits of a region with these constants
    (:func:`core.reference.reach.reach_limit`'s parameters) by ``kernel`` -- this package's
    readable reach limit, or the compiled one (the same bits: ``tests/core/test_reach_kernels.py``)."""
    def limit(pos):
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        held = np.empty_like(pos)
        return held, kernel(pos, rest, joint_reach, allowed, reach, held)
    return limit
