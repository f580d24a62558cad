"""A canvas sample's joints, compiled (paper §4.2.1): its edit points (eq. 1 or a partial
redraw), map M onto the canvas plane in B, the reach limits at the rest depth, the depth rays'
origins; after the ray cast, the hits refined into joints and their depth held within reach
(the reference: ``core.reference.canvas``, the same bits)."""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .edit_points import eq1_points_2d, partial_points, unpack_curve
from .hinge import hinged_rows
from .jit import kernel
from .reach import reach_limit


# ------------------------------------------------------------------ a canvas placement, packed
# numba unboxes each array argument of a call from Python (about 85 ns each), so the
# per-sample entry points take a placement's constants packed into one float64 and one int64
# array; ``pack_canvas`` lays them out (once per map), ``unpack_canvas`` reads them back as
# views. The layout is named here, once, for both sides.

#: A canvas placement's floats ``pf``: where each fixed field starts (then its length).
CANVAS_AF = 0            # (4,) a0, a1, f0, f1: canvas (x, y) -> frame (right, up) on B: x a0 + f0, y a1 + f1
CANVAS_COL_B = 4         # (3,) world coordinate j = mapped[col_r[j]] * col_b[j] (an axis-aligned frame)
CANVAS_VIEW = 7          # (3,) the canvas's view direction (the depth rays')
CANVAS_FRONT = 10        # (3,) view * near: a depth ray's origin off its in-plane point
CANVAS_NEAR = 13         # () near: the depth of the rays' origins
CANVAS_REACH = 14        # () ρ_R, the region's reach (inf: none)
CANVAS_DEPTH_REACH = 15  # (2,) how far the region may move rigidly along +view, -view (inf: no limit)
CANVAS_VARIABLE = 17     # then, in order: rest_depth (t,), rest (r, 3), joint_reach (j,), allowed (a,)
#: A canvas placement's ints ``pi``.
CANVAS_LIMITED = 0       # () 1: the reach limits apply
CANVAS_T = 1             # () t, the joints placed (rest_depth's length)
CANVAS_R = 2             # () r, rest's rows (t when limited, else 0)
CANVAS_J = 3             # () j, joint_reach's length (0: no spread limit)
CANVAS_A = 4             # () a, allowed's length (0: no spacing limit)
CANVAS_COL_R = 5         # (3,) int: see CANVAS_COL_B
CANVAS_INTS = 8

#: A canvas placement's constants by name, as :func:`unpack_canvas` reads them (views of the
#: packed arrays): ``af`` (a0, a1, f0, f1) map M; ``col_r`` (3,) int, ``col_b`` (3,): world
#: coordinate j of an in-plane point is ``mapped[col_r[j]] * col_b[j]``; ``view_dir`` (3,):
#: the canvas's view (numba reserves ``.view``), ``front`` (3,); ``near``; ``rest_depth``
#: (t,); the reach limits: ``limited``, ``rest`` (t, 3) or (0, 3), ``joint_reach``, ``allowed``,
#: ``reach`` (:func:`~core.kernels.reach.reach_limit`); ``depth_reach`` (2,): along +view,
#: -view (:func:`depth_within_reach`).
Canvas = namedtuple("Canvas", ["af", "col_r", "col_b", "view_dir", "front", "near", "rest_depth", "limited", "rest",
                               "joint_reach", "allowed", "reach", "depth_reach"])


def pack_canvas(af, col_r, col_b, view, front, near, rest_depth, limited, rest, joint_reach, allowed, reach,
                depth_reach=(math.inf, math.inf)):
    """A canvas placement's constants (``core.mapping.CanvasPlacement``) as (pf, pi), laid out
    as ``CANVAS_*`` says: ``af`` (a0, a1, f0, f1), ``col_r`` (3,) int / ``col_b`` (3,) (see
    :data:`Canvas`), ``view``, ``front`` (3,), ``near``, ``rest_depth`` (t,), the
    reach limits (``limited``, ``rest`` (t, 3) or (0, 3), ``joint_reach``, ``allowed``,
    ``reach``: :func:`reach_limit`) and ``depth_reach`` (+view, -view: :func:`depth_within_reach`)."""
    rest = np.ravel(rest)
    pi = np.zeros(CANVAS_INTS, dtype=np.int64)
    pi[CANVAS_LIMITED] = int(limited)
    pi[CANVAS_T], pi[CANVAS_R] = len(rest_depth), len(rest) // 3
    pi[CANVAS_J], pi[CANVAS_A] = len(joint_reach), len(allowed)
    pi[CANVAS_COL_R:CANVAS_COL_R + 3] = col_r
    pf = np.empty(CANVAS_VARIABLE + len(rest_depth) + len(rest) + len(joint_reach) + len(allowed))
    pf[CANVAS_AF:CANVAS_AF + 4] = af
    pf[CANVAS_COL_B:CANVAS_COL_B + 3] = col_b
    pf[CANVAS_VIEW:CANVAS_VIEW + 3] = view
    pf[CANVAS_FRONT:CANVAS_FRONT + 3] = front
    pf[CANVAS_NEAR], pf[CANVAS_REACH] = near, reach
    pf[CANVAS_DEPTH_REACH:CANVAS_DEPTH_REACH + 2] = depth_reach
    pf[CANVAS_VARIABLE:] = np.concatenate([rest_depth, rest, joint_reach, allowed])
    return pf, pi


@kernel
def unpack_canvas(pf, pi):
    """The :data:`Canvas` constants of :func:`pack_canvas`'s arrays (views)."""
    t, r, j, a = pi[CANVAS_T], pi[CANVAS_R], pi[CANVAS_J], pi[CANVAS_A]
    o = CANVAS_VARIABLE
    rest_depth = pf[o:o + t]
    o += t
    rest = pf[o:o + 3 * r].reshape((r, 3))
    o += 3 * r
    joint_reach = pf[o:o + j]
    o += j
    allowed = pf[o:o + a]
    return Canvas(pf[CANVAS_AF:CANVAS_AF + 4], pi[CANVAS_COL_R:CANVAS_COL_R + 3], pf[CANVAS_COL_B:CANVAS_COL_B + 3],
                  pf[CANVAS_VIEW:CANVAS_VIEW + 3], pf[CANVAS_FRONT:CANVAS_FRONT + 3], pf[CANVAS_NEAR], rest_depth,
                  pi[CANVAS_LIMITED] != 0, rest, joint_reach, allowed, pf[CANVAS_REACH],
                  pf[CANVAS_DEPTH_REACH:CANVAS_DEPTH_REACH + 2])


# ------------------------------------------------------------------ canvas samples
@kernel
def _canvas_origins(ep, drive, c, inplane, origins32):
    """The first half of a canvas sample's joints (``core.mapping.CanvasPlacement``) on an
    axis-aligned frame: M, the in-plane point, the reach limits (when ``c.limited``), and the
    depth rays' origins.

    ``ep`` (k, 2) edit points, ``drive`` (t,) the driving ones; ``c`` the placement's
    :data:`Canvas` constants. Writes ``inplane`` (t, 3) and ``origins32`` (t, 3) float32.
    Returns (factor, exact): exact is False when nothing was limited -- the caller must then
    check for exact zeros (``canvas_depths``).
    """
    t = drive.shape[0]
    af, col_r, col_b, rest_depth, front = c.af, c.col_r, c.col_b, c.rest_depth, c.front
    a0, a1, f0, f1 = af[0], af[1], af[2], af[3]
    vx, vy, vz = c.view_dir[0], c.view_dir[1], c.view_dir[2]
    m = np.empty(2)
    for k in range(t):
        i = drive[k]
        m[0] = ep[i, 0] * a0 + f0
        m[1] = ep[i, 1] * a1 + f1
        inplane[k, 0] = m[col_r[0]] * col_b[0]
        inplane[k, 1] = m[col_r[1]] * col_b[1]
        inplane[k, 2] = m[col_r[2]] * col_b[2]
    factor = 1.0
    exact = False
    if c.limited:
        at_rest = np.empty((t, 3))
        for k in range(t):
            r = rest_depth[k]
            at_rest[k, 0] = inplane[k, 0] + r * vx
            at_rest[k, 1] = inplane[k, 1] + r * vy
            at_rest[k, 2] = inplane[k, 2] + r * vz
        held = np.empty((t, 3))
        factor = reach_limit(at_rest, c.rest, c.joint_reach, c.allowed, c.reach, held)
        if factor != 1.0:
            exact = True
            for k in range(t):
                x = held[k, 0]
                y = held[k, 1]
                z = held[k, 2]
                kk = x * vx + y * vy + z * vz
                inplane[k, 0] = x - kk * vx
                inplane[k, 1] = y - kk * vy
                inplane[k, 2] = z - kk * vz
    for k in range(t):
        origins32[k, 0] = inplane[k, 0] + front[0]
        origins32[k, 1] = inplane[k, 1] + front[1]
        origins32[k, 2] = inplane[k, 2] + front[2]
    return factor, exact


@kernel
def canvas_origins(ep, drive, pf, pi, inplane, origins32):
    """:func:`_canvas_origins` of edit points ``ep`` (k, 2) with a placement's packed
    constants (:func:`pack_canvas`). Returns (factor, exact)."""
    return _canvas_origins(ep, drive, unpack_canvas(pf, pi), inplane, origins32)


@kernel
def stroke_points_2d(cf, ci, near_start, p_start, tol, samples, n, cum, expected, eq1, ep):
    """A canvas stroke's edit points ``ep`` (k, 2) for its first ``n`` samples: a partial
    redraw of the old curve (``cf``, ``ci``: :func:`pack_curve`) when the stroke starts near
    it (``near_start``; ``p_start``, ``tol``: :func:`partial_points`), else, with ``eq1``,
    eq. 1 read from the stroke's end when it runs against ``expected`` ((2,), or empty: never
    reversed; ``core.stroke.against_order``). Returns 1 (partial), 2 (eq. 1) or 0 (neither:
    the caller takes the arc-length rule)."""
    if near_start:
        old = unpack_curve(cf, ci)
        if partial_points(old.dense, old.frac, old.ep_frac, old.edit_points, old.inside, old.idx, samples, n, cum,
                          p_start, tol, ep):
            return 1
    if not eq1:
        return 0
    reverse = False
    if expected.shape[0] == 2:
        reverse = (samples[n - 1, 0] - samples[0, 0]) * expected[0] + \
            (samples[n - 1, 1] - samples[0, 1]) * expected[1] < 0.0
    eq1_points_2d(samples, n, ep.shape[0], reverse, ep)
    return 2


@kernel
def canvas_stroke_origins(cf, ci, near_start, p_start, tol, samples, n, cum, expected, eq1, ep, drive, pf, pi,
                          inplane, origins32):
    """:func:`stroke_points_2d`, then :func:`canvas_origins` of the driving edit points: a
    canvas sample's first half in one call. Returns (how, factor, exact); how 0: nothing
    placed."""
    how = stroke_points_2d(cf, ci, near_start, p_start, tol, samples, n, cum, expected, eq1, ep)
    if how == 0:
        return 0, 1.0, False
    factor, exact = canvas_origins(ep, drive, pf, pi, inplane, origins32)
    return how, factor, exact


@kernel
def canvas_depths(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out):
    """The second half: each depth ray's hit (``prim``: embree's face per ray, -1: a miss)
    refined in float64 on the hit face's plane (t = B_f - A_f . o), the joint at that depth
    (its rest depth on a miss) into ``out`` (t, 3). Returns False, unless ``exact``, when a
    coordinate of an origin or a joint is exactly 0 (its sign would depend on how the
    in-plane point was made: the caller then takes numpy's matrix product instead).
    ``pf``, ``pi``: the placement's constants (:func:`pack_canvas`)."""
    c = unpack_canvas(pf, pi)
    view, front, near, rest_depth = c.view_dir, c.front, c.near, c.rest_depth
    t = inplane.shape[0]
    vx, vy, vz = view[0], view[1], view[2]
    for k in range(t):
        x = inplane[k, 0]
        y = inplane[k, 1]
        z = inplane[k, 2]
        ox = x + front[0]
        oy = y + front[1]
        oz = z + front[2]
        if not exact and (ox == 0.0 or oy == 0.0 or oz == 0.0):
            return False
        f = prim[k]
        if f < 0:
            depth = rest_depth[k]
        else:
            tt = coeff_b[f] - (coeff_a[f, 0] * ox + coeff_a[f, 1] * oy + coeff_a[f, 2] * oz)
            depth = rest_depth[k] if tt != tt else near + tt          # NaN: a face seen edge-on
        px = x + depth * vx
        py = y + depth * vy
        pz = z + depth * vz
        if not exact and (px == 0.0 or py == 0.0 or pz == 0.0):
            return False
        out[k, 0] = px
        out[k, 1] = py
        out[k, 2] = pz
    return True


@kernel
def depth_within_reach(joints, held, pf, pi):
    """The canvas joints ``joints`` (t, 3) at their depth rays' hits held within the region's
    reach (``core.reference.canvas.depth_within_reach``, the rule in words): 1.0 when they
    are within it or the region is not limited (``joints`` then holds them: possibly with a
    joint put back at its rest depth); else the factor of the limit, the limited joints in
    ``held`` (t, 3)."""
    c = unpack_canvas(pf, pi)
    if not c.limited:
        return 1.0
    more = reach_limit(joints, c.rest, c.joint_reach, c.allowed, c.reach, held)
    if more == 1.0:
        return 1.0
    up, down = c.depth_reach[0], c.depth_reach[1]
    rest_depth = c.rest_depth
    vx, vy, vz = c.view_dir[0], c.view_dir[1], c.view_dir[2]
    t = joints.shape[0]
    back = np.empty(t)
    far = False
    for k in range(t):
        change = (joints[k, 0] * vx + joints[k, 1] * vy + joints[k, 2] * vz) - rest_depth[k]
        out = change > up if change > 0 else -change > down
        back[k] = -change if out else 0.0
        far = far or out
    if not far:
        return more
    for k in range(t):
        w = back[k]
        joints[k, 0] = joints[k, 0] + w * vx
        joints[k, 1] = joints[k, 1] + w * vy
        joints[k, 2] = joints[k, 2] + w * vz
    return reach_limit(joints, c.rest, c.joint_reach, c.allowed, c.reach, held)


@kernel
def canvas_joints(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out):
    """:func:`canvas_depths` then :func:`depth_within_reach`: a canvas sample's second half in
    one call, the joints into ``out`` (t, 3). Returns (ok, factor): ok False as
    :func:`canvas_depths` declines; the factor of the depth's limit (1.0: none)."""
    if not canvas_depths(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out):
        return False, 1.0
    held = np.empty_like(out)
    more = depth_within_reach(out, held, pf, pi)
    if more != 1.0:
        for k in range(out.shape[0]):          # (a loop: a slice assignment compiles numba's
            out[k, 0] = held[k, 0]             # shape-error formatting, seconds of compile)
            out[k, 1] = held[k, 1]
            out[k, 2] = held[k, 2]
    return True, more


@kernel
def canvas_joints_hinged(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out, rows, table):
    """:func:`canvas_joints` then, when it placed the joints, the region's hinges put on their
    arcs in ``out`` (``core.kernels.hinge.hinged_rows`` of ``rows``, ``table``): a hinge
    region's canvas sample in one call. Returns (ok, factor, held): ``hinged_rows``' held
    factor (NaN: none held back, or not ok)."""
    ok, more = canvas_joints(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out)
    if not ok:
        return False, 1.0, math.nan
    return True, more, hinged_rows(out, rows, table)
