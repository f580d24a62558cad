"""Compiled per-sample arithmetic: the reach limits, a canvas sample's joints, a mesh sample's rays.

Every stroke sample runs these on a handful of joints. In Python each float operation costs
an interpreter step and in numpy each call costs a microsecond, so the per-sample paths were
bound by overhead, not arithmetic; numba compiles these loops at their first call (or all at
once: :func:`warm`), never at import, and caches them on disk: beside this file, or where that
is not writable (a read-only install) in numba's user cache, ``$XDG_CACHE_HOME/numba``
(``~/.cache/numba``), where the next process finds them.

The arithmetic is plain IEEE double precision, each operation the one the numpy formulas do
in the same order (no fast-math: no reassociation, no fused multiply-add), so the results are
the same bits on every run and every machine; ``tests/core/test_canvas_kernels.py`` (every
canvas branch) and ``tests/core/test_per_sample_paths.py`` hold them to numpy references.

Arrays in, arrays out (preallocated by the caller); scalars are float64 / int64.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_CACHE = dict(cache=True, nogil=True)


@njit(**_CACHE)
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


@njit(**_CACHE)
def eq1_index(i, n, count, reverse):
    """Eq. 1's fractional sample index of edit point i: i (n - 1) / (count - 1), read from
    the stroke's end (``(n - 1) - index``) when ``reverse`` (``core.stroke.eq1_indices``)."""
    v = i * (n - 1) / (count - 1)
    return (n - 1) - v if reverse else v


@njit(**_CACHE)
def eq1_points_2d(samples, n, count, reverse, out):
    """Eq. 1 on the first ``n`` rows of ``samples`` (N, 2): ``count`` edit points into ``out``
    (count, 2), read from the stroke's end when ``reverse`` (``core.stroke.edit_points``)."""
    for i in range(count):
        v = eq1_index(i, n, count, reverse)
        lo = min(int(v), n - 2)
        f = v - lo
        x0 = samples[lo, 0]
        y0 = samples[lo, 1]
        out[i, 0] = x0 + (samples[lo + 1, 0] - x0) * f
        out[i, 1] = y0 + (samples[lo + 1, 1] - y0) * f


# ------------------------------------------------------------------ packed constants
# numba unboxes each array argument of a call from Python (about 85 ns each), so the
# per-sample entry points take a placement's or a curve's constants packed into one float64
# and one int64 array; ``pack_*`` lay them out (once per map or stroke) and ``unpack_*`` read
# them back as views. The layouts are named here, once, for both sides.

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

#: An old curve's ints ``ci`` (its floats ``cf``: dense (m, d), frac (m,), ep_frac (k,),
#: edit points (k, d), then k floats of scratch).
CURVE_M = 0              # () m, the dense points
CURVE_K = 1              # () k, the edit points
CURVE_D = 2              # () d, their dimension
CURVE_SCRATCH = 3        # (k,) int scratch of partial_indices


def pack_canvas(af, col_r, col_b, view, front, near, rest_depth, limited, rest, joint_reach, allowed, reach,
                depth_reach=(math.inf, math.inf)):
    """A canvas placement's constants (``core.mapping.CanvasPlacement``) as (pf, pi), laid out
    as ``CANVAS_*`` says: ``af`` (a0, a1, f0, f1), ``col_r`` (3,) int / ``col_b`` (3,) (see
    :func:`_canvas_origins`), ``view``, ``front`` (3,), ``near``, ``rest_depth`` (t,), the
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


@njit(**_CACHE)
def unpack_canvas(pf, pi):
    """(af, col_r, col_b, view, front, near, rest_depth, limited, rest, joint_reach, allowed,
    reach): views of :func:`pack_canvas`'s arrays."""
    t, r, j, a = pi[CANVAS_T], pi[CANVAS_R], pi[CANVAS_J], pi[CANVAS_A]
    o = CANVAS_VARIABLE
    rest_depth = pf[o:o + t]
    o += t
    rest = pf[o:o + 3 * r].reshape((r, 3))
    o += 3 * r
    joint_reach = pf[o:o + j]
    o += j
    allowed = pf[o:o + a]
    return (pf[CANVAS_AF:CANVAS_AF + 4], pi[CANVAS_COL_R:CANVAS_COL_R + 3], pf[CANVAS_COL_B:CANVAS_COL_B + 3],
            pf[CANVAS_VIEW:CANVAS_VIEW + 3], pf[CANVAS_FRONT:CANVAS_FRONT + 3], pf[CANVAS_NEAR], rest_depth,
            pi[CANVAS_LIMITED] != 0, rest, joint_reach, allowed, pf[CANVAS_REACH])


def pack_curve(dense, frac, ep_frac, edit_points):
    """An old curve for partial redraws (``core.surfaces._OldCurve``: the dense points (m, d),
    their arc fractions (m,), the edit points' fractions (k,), the edit points (k, d)) as
    (cf, ci), laid out as ``CURVE_*`` says, with room for :func:`partial_indices`' scratch."""
    m, d = dense.shape
    k = len(ep_frac)
    cf = np.empty(m * d + m + k + k * d + k)
    ci = np.zeros(CURVE_SCRATCH + k, dtype=np.int64)
    ci[CURVE_M], ci[CURVE_K], ci[CURVE_D] = m, k, d
    o = 0
    for a in (dense, frac, ep_frac, edit_points):
        cf[o:o + a.size] = a.ravel()
        o += a.size
    return cf, ci


#: no old curve (a stroke that is not a partial redraw: never read)
NO_CURVE = pack_curve(np.zeros((2, 2)), np.zeros(2), np.zeros(2), np.zeros((2, 2)))


@njit(**_CACHE)
def unpack_curve(cf, ci):
    """(dense, frac, ep_frac, edit points, inside, idx): views of :func:`pack_curve`'s
    arrays (the last two: scratch)."""
    m, k, d = ci[CURVE_M], ci[CURVE_K], ci[CURVE_D]
    o = m * d
    dense = cf[:o].reshape((m, d))
    frac = cf[o:o + m]
    o += m
    ep_frac = cf[o:o + k]
    o += k
    old_ep = cf[o:o + k * d].reshape((k, d))
    o += k * d
    return dense, frac, ep_frac, old_ep, ci[CURVE_SCRATCH:CURVE_SCRATCH + k], cf[o:o + k]


# ------------------------------------------------------------------ canvas samples
@njit(**_CACHE)
def _canvas_origins(ep, drive, af, col_r, col_b, view, rest_depth, front,
                    limited, rest, joint_reach, allowed, reach, inplane, origins32):
    """The first half of a canvas sample's joints (``core.mapping.CanvasPlacement``) on an
    axis-aligned frame: M, the in-plane point, the reach limits (when ``limited``), and the
    depth rays' origins.

    ``ep`` (k, 2) edit points, ``drive`` (t,) the driving ones; ``af`` (a0, a1, f0, f1);
    ``col_r`` (3,) int / ``col_b`` (3,): world coordinate j is mapped[col_r[j]] * col_b[j];
    ``view`` (3,), ``rest_depth`` (t,), ``front`` = view * near (3,). Writes ``inplane``
    (t, 3) and ``origins32`` (t, 3) float32. Returns (factor, exact): exact is False when
    nothing was limited -- the caller must then check for exact zeros (``canvas_depths``).
    """
    t = drive.shape[0]
    a0, a1, f0, f1 = af[0], af[1], af[2], af[3]
    vx, vy, vz = view[0], view[1], view[2]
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
    if limited:
        at_rest = np.empty((t, 3))
        for k in range(t):
            r = rest_depth[k]
            at_rest[k, 0] = inplane[k, 0] + r * vx
            at_rest[k, 1] = inplane[k, 1] + r * vy
            at_rest[k, 2] = inplane[k, 2] + r * vz
        held = np.empty((t, 3))
        factor = reach_limit(at_rest, rest, joint_reach, allowed, reach, held)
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


@njit(**_CACHE)
def canvas_origins(ep, drive, pf, pi, inplane, origins32):
    """:func:`_canvas_origins` of edit points ``ep`` (k, 2) with a placement's packed
    constants (:func:`pack_canvas`). Returns (factor, exact)."""
    af, col_r, col_b, view, front, near, rest_depth, limited, rest, joint_reach, allowed, reach = unpack_canvas(pf, pi)
    return _canvas_origins(ep, drive, af, col_r, col_b, view, rest_depth, front, limited, rest, joint_reach,
                           allowed, reach, inplane, origins32)


@njit(**_CACHE)
def stroke_points_2d(cf, ci, near_start, p_start, tol, samples, n, cum, expected, eq1, ep):
    """A canvas stroke's edit points ``ep`` (k, 2) for its first ``n`` samples: a partial
    redraw of the old curve (``cf``, ``ci``: :func:`pack_curve`) when the stroke starts near
    it (``near_start``; ``p_start``, ``tol``: :func:`partial_points`), else, with ``eq1``,
    eq. 1 read from the stroke's end when it runs against ``expected`` ((2,), or empty: never
    reversed; ``core.stroke.against_order``). Returns 1 (partial), 2 (eq. 1) or 0 (neither:
    the caller takes the arc-length rule)."""
    if near_start:
        dense, frac, ep_frac, old_ep, inside, idx = unpack_curve(cf, ci)
        if partial_points(dense, frac, ep_frac, old_ep, inside, idx, samples, n, cum, p_start, tol, ep):
            return 1
    if not eq1:
        return 0
    reverse = False
    if expected.shape[0] == 2:
        reverse = (samples[n - 1, 0] - samples[0, 0]) * expected[0] + \
            (samples[n - 1, 1] - samples[0, 1]) * expected[1] < 0.0
    eq1_points_2d(samples, n, ep.shape[0], reverse, ep)
    return 2


@njit(**_CACHE)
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


@njit(**_CACHE)
def canvas_depths(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out):
    """The second half: each depth ray's hit (``prim``: embree's face per ray, -1: a miss)
    refined in float64 on the hit face's plane (t = B_f - A_f . o), the joint at that depth
    (its rest depth on a miss) into ``out`` (t, 3). Returns False, unless ``exact``, when a
    coordinate of an origin or a joint is exactly 0 (its sign would depend on how the
    in-plane point was made: the caller then takes numpy's matrix product instead).
    ``pf``, ``pi``: the placement's constants (:func:`pack_canvas`)."""
    _, _, _, view, front, near, rest_depth, _, _, _, _, _ = unpack_canvas(pf, pi)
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


@njit(**_CACHE)
def depth_within_reach(joints, held, pf, pi):
    """The canvas joints ``joints`` (t, 3) at their depth rays' hits held within the region's
    reach (``core.reference.canvas.depth_within_reach``, the rule in words): 1.0 when they
    are within it or the region is not limited (``joints`` then holds them: possibly with a
    joint put back at its rest depth); else the factor of the limit, the limited joints in
    ``held`` (t, 3)."""
    _, _, _, view, _, _, rest_depth, limited, rest, joint_reach, allowed, reach = unpack_canvas(pf, pi)
    if not limited:
        return 1.0
    more = reach_limit(joints, rest, joint_reach, allowed, reach, held)
    if more == 1.0:
        return 1.0
    up = pf[CANVAS_DEPTH_REACH]
    down = pf[CANVAS_DEPTH_REACH + 1]
    vx, vy, vz = view[0], view[1], view[2]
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
    return reach_limit(joints, rest, joint_reach, allowed, reach, held)


@njit(**_CACHE)
def canvas_joints(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out, held):
    """:func:`canvas_depths` then :func:`depth_within_reach`: a canvas sample's second half in
    one call. Returns (ok, factor): ok False as :func:`canvas_depths` declines; factor 1.0:
    the joints are ``out``, else ``held``."""
    if not canvas_depths(prim, coeff_a, coeff_b, inplane, pf, pi, exact, out):
        return False, 1.0
    return True, depth_within_reach(out, held, pf, pi)


@njit(**_CACHE)
def _round_half_even(v):
    """Python's ``round`` of a non-negative float (ties to even), as an int."""
    r = math.floor(v)
    diff = v - r
    if diff > 0.5 or (diff == 0.5 and r % 2 == 1):
        r += 1
    return int(r)


@njit(**_CACHE)
def lerp_rays(rays, samples, n, idx, o64, d64, o32, d32, fallback):
    """Rays between a mesh stroke's samples at fractional sample indices ``idx`` (k,): each
    ray (origin, direction) interpolated between the two neighbouring samples' rays
    (``rays`` (N, 6), the first ``n`` rows), into ``o64``/``d64`` (k, 3) and their float32
    copies ``o32``/``d32`` for embree; ``fallback`` (k, 3) gets the nearer sample's hit
    (``samples`` (N, 3)), used where the interpolated ray misses."""
    for i in range(idx.shape[0]):
        v = idx[i]
        lo = min(int(v), n - 2)
        f = v - lo
        for c in range(3):
            a = rays[lo, c]
            o64[i, c] = a + (rays[lo + 1, c] - a) * f
            a = rays[lo, 3 + c]
            d64[i, c] = a + (rays[lo + 1, 3 + c] - a) * f
            o32[i, c] = o64[i, c]
            d32[i, c] = d64[i, c]
        j = min(_round_half_even(v), n - 1)
        for c in range(3):
            fallback[i, c] = samples[j, c]


@njit(**_CACHE)
def eq1_rays(rays, samples, n, count, reverse, o64, d64, o32, d32, fallback):
    """:func:`lerp_rays` at eq. 1's indices (:func:`eq1_index`) of a mesh stroke's ``n``
    samples: the rays of its ``count`` edit points."""
    idx = np.empty(count)
    for i in range(count):
        idx[i] = eq1_index(i, n, count, reverse)
    lerp_rays(rays, samples, n, idx, o64, d64, o32, d32, fallback)


@njit(**_CACHE)
def offset_rays(points, normals, offset, o64, d64, o32, d32):
    """Rays back onto the mesh along minus each point's normal, from ``offset`` outside
    (p + n * offset, -n) into ``o64``/``d64`` (t, 3) and their float32 copies."""
    for i in range(points.shape[0]):
        for c in range(3):
            nc = normals[i, c]
            o64[i, c] = points[i, c] + nc * offset
            d64[i, c] = -nc
            o32[i, c] = o64[i, c]
            d32[i, c] = d64[i, c]


@njit(**_CACHE)
def refine_hits(prim, o64, d64, face_normals, plane, fallback, out):
    """Each ray's first hit (``prim``: embree's face, -1 on a miss) refined in float64 on
    the face's plane -- t = (n_f . v0_f - n_f . o) / (n_f . d), p = o + t d
    (``core.raycast.RayCaster.cast``) -- into ``out`` (k, 3); where the ray misses, grazes
    its face or the point is not finite, ``fallback``'s row. Returns how many rays hit."""
    hits = 0
    for i in range(prim.shape[0]):
        f = prim[i]
        ok = False
        if f >= 0:
            nx, ny, nz = face_normals[f, 0], face_normals[f, 1], face_normals[f, 2]
            ox, oy, oz = o64[i, 0], o64[i, 1], o64[i, 2]
            dx, dy, dz = d64[i, 0], d64[i, 1], d64[i, 2]
            den = nx * dx + ny * dy + nz * dz
            if den != 0.0:
                t = (plane[f] - (nx * ox + ny * oy + nz * oz)) / den
                px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
                if math.isfinite(px) and math.isfinite(py) and math.isfinite(pz):
                    out[i, 0], out[i, 1], out[i, 2] = px, py, pz
                    ok = True
                    hits += 1
        if not ok:
            out[i, 0], out[i, 1], out[i, 2] = fallback[i, 0], fallback[i, 1], fallback[i, 2]
    return hits


@njit(**_CACHE)
def mesh_edit_joints(prim, o64, d64, face_normals, plane, fallback, ep, drive, limited, rest,
                     joint_reach, allowed, reach, normals, offset, pos, held, bo64, bd64, bo32, bd32):
    """The middle of a mesh sample: the edit points' rays' hits (:func:`refine_hits` into
    ``ep``), the driving ones (``drive``) into ``pos`` (t, 3), the reach limits (when
    ``limited``: :func:`reach_limit` into ``held``) and, where they moved the joints, the rays
    back onto R_m along ``normals`` (:func:`offset_rays` into ``bo64``... ``bd32``). Returns
    the limits' factor: 1.0 -- the joints are ``pos``; else cast the back rays and
    :func:`refine_hits` them with ``held`` as the fallback."""
    refine_hits(prim, o64, d64, face_normals, plane, fallback, ep)
    for k in range(drive.shape[0]):
        for c in range(3):
            pos[k, c] = ep[drive[k], c]
    if not limited:
        return 1.0
    factor = reach_limit(pos, rest, joint_reach, allowed, reach, held)
    if factor != 1.0:
        offset_rays(held, normals, offset, bo64, bd64, bo32, bd32)
    return factor


@njit(**_CACHE)
def cumulative_length(points, out):
    """A polyline's length up to each of its ``points`` (n, d) into ``out`` (n,): 0, then each
    segment's length summed in order -- the bits of ``np.cumsum`` of
    ``np.linalg.norm(np.diff(points, axis=0), axis=1)`` after a 0 (the old curve's arc
    fractions, once per stroke)."""
    out[0] = 0.0
    for i in range(1, points.shape[0]):
        s = 0.0
        for c in range(points.shape[1]):
            v = points[i, c] - points[i - 1, c]
            s += v * v
        out[i] = out[i - 1] + math.sqrt(s)


@njit(**_CACHE)
def nearest_point(points, samples, row):
    """(squared distance, index) of the first of ``points`` (m, d) nearest to
    ``samples[row]`` (d,): a stroke's latest sample against the dense old curve."""
    best = math.inf
    at = 0
    d = points.shape[1]
    for i in range(points.shape[0]):
        d2 = 0.0
        for c in range(d):
            e = points[i, c] - samples[row, c]
            d2 += e * e
        if d2 < best:
            best = d2
            at = i
    return best, at


@njit(**_CACHE)
def arc_length_index(cum, n, f):
    """The fractional sample index where a polyline reaches the fraction ``f`` of its length:
    ``cum`` its cumulative lengths at its first ``n`` samples (``cum[0] = 0``,
    non-decreasing), linear within a segment; a zero-length polyline gives ``f (n - 1)``
    (``core.stroke.arc_length_indices``)."""
    total = cum[n - 1]
    if total <= 0:
        return f * (n - 1)
    x = f * total
    lo = 0
    hi = n
    while lo < hi:                    # bisect_right: the first j with cum[j] > x
        mid = (lo + hi) // 2
        if x < cum[mid]:
            hi = mid
        else:
            lo = mid + 1
    j = lo - 1                        # cum[j] <= x < cum[j + 1]
    if j >= n - 1:
        return float(n - 1)
    if j < 0:
        return 0.0
    return j + (x - cum[j]) / (cum[j + 1] - cum[j])


@njit(**_CACHE)
def partial_indices(dense, frac, ep_frac, inside, idx, samples, n, cum, p_start, tol):
    """Which edit points a partial redraw moves, and where on the stroke (``core.surfaces``).

    The stroke's latest sample ``samples[n - 1]`` is located on the old curve (``dense``
    (m, d), its points' arc fractions ``frac``); when it lies within ``tol`` of it and the
    stroke's ends (``p_start``: the first sample's fraction) span part of the curve, the old
    edit points whose fraction ``ep_frac`` (k,) lies between the ends move onto the stroke,
    at the same fraction of the stroke's length (``cum``: its cumulative lengths). Writes
    their numbers into ``inside`` (k,) int and their fractional sample indices into ``idx``
    (k,); returns how many, or -1: a full redraw (the end is far from the curve, the ends
    meet, or they span all of it)."""
    d2, at = nearest_point(dense, samples, n - 1)
    if math.sqrt(d2) > tol:
        return -1
    p_b = frac[at]
    forward = p_b >= p_start
    if forward:
        lo_f = p_start
        hi_f = p_b
    else:
        lo_f = p_b
        hi_f = p_start
    if hi_f - lo_f <= 1e-9:
        return -1
    k = ep_frac.shape[0]
    span = 1.0 / (k - 1) / 2
    if lo_f <= span and hi_f >= 1 - span:
        return -1
    c = 0
    for i in range(k):
        f = ep_frac[i]
        if lo_f <= f <= hi_f:
            g = (f - lo_f) / (hi_f - lo_f)
            if not forward:
                g = 1.0 - g
            inside[c] = i
            idx[c] = arc_length_index(cum, n, g)
            c += 1
    return c


@njit(**_CACHE)
def partial_points(dense, frac, ep_frac, old_ep, inside, idx, samples, n, cum, p_start, tol, ep):
    """A partial redraw's edit points ``ep`` (k, d): the old ones ``old_ep``, those that
    :func:`partial_indices` moves interpolated between the stroke's samples (``core.stroke.lerp``).
    Returns False: a full redraw (``ep`` unwritten; also when ``ep`` is not ``old_ep``'s shape)."""
    if ep.shape[0] != old_ep.shape[0] or ep.shape[1] != old_ep.shape[1]:
        return False
    c = partial_indices(dense, frac, ep_frac, inside, idx, samples, n, cum, p_start, tol)
    if c < 0:
        return False
    d = ep.shape[1]
    for i in range(ep.shape[0]):
        for col in range(d):
            ep[i, col] = old_ep[i, col]
    for q in range(c):
        v = idx[q]
        lo = min(int(v), n - 2)
        f = v - lo
        i = inside[q]
        for col in range(d):
            a = samples[lo, col]
            ep[i, col] = a + (samples[lo + 1, col] - a) * f
    return True


@njit(**_CACHE)
def _hinge_angle(p, k, pivot, e1, e2):
    """The hinge angle of row k of ``p`` (``core.hinge.HingeModel.angle_of``)."""
    dx = p[k, 0] - pivot[0]
    dy = p[k, 1] - pivot[1]
    dz = p[k, 2] - pivot[2]
    return math.atan2(dx * e2[0] + dy * e2[1] + dz * e2[2], dx * e1[0] + dy * e1[1] + dz * e1[2])


@njit(**_CACHE)
def _hinge_quaternion(axis, theta, q):
    """(x, y, z, w) of the turn by θ about the unit ``axis`` into ``q`` (4,)."""
    h = 0.5 * theta
    s = math.sin(h)
    q[0] = axis[0] * s
    q[1] = axis[1] * s
    q[2] = axis[2] * s
    q[3] = math.cos(h)


@njit(**_CACHE)
def _hinge_matrix(axis, theta):
    """(3, 3) the turn by θ about the unit ``axis``: the matrix of ``core.quaternion.to_matrix``
    of :func:`_hinge_quaternion`."""
    q = np.empty(4)
    _hinge_quaternion(axis, theta, q)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    x, y, z, w = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    m = np.empty((3, 3))
    m[0, 0], m[0, 1], m[0, 2] = 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)
    m[1, 0], m[1, 1], m[1, 2] = 2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)
    m[2, 0], m[2, 1], m[2, 2] = 2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)
    return m


@njit(**_CACHE)
def _turn_row(m, pivot, src, k, out, j):
    """Row k of ``src`` turned by the matrix ``m`` about the hinge's ``pivot`` into row j of
    ``out``."""
    dx = src[k, 0] - pivot[0]
    dy = src[k, 1] - pivot[1]
    dz = src[k, 2] - pivot[2]
    out[j, 0] = m[0, 0] * dx + m[0, 1] * dy + m[0, 2] * dz + pivot[0]
    out[j, 1] = m[1, 0] * dx + m[1, 1] * dy + m[1, 2] * dz + pivot[1]
    out[j, 2] = m[2, 0] * dx + m[2, 1] * dy + m[2, 2] * dz + pivot[2]


@njit(**_CACHE)
def hinge_place(p, k, pivot, axis, e1, e2, rest, lo, hi, out):
    """Row k of ``p`` put on the hinge joint's arc (``HingeModel.place_row``): its angle clamped
    to [lo, hi], the rest position ``rest`` (1, 3) turned by it, into row k of ``out``."""
    theta = _hinge_angle(p, k, pivot, e1, e2)
    if lo > theta:
        theta = lo
    if hi < theta:
        theta = hi
    _turn_row(_hinge_matrix(axis, theta), pivot, rest, 0, out, k)


@njit(**_CACHE)
def hinge_turn(moved, pivot, axis, e1, e2, rest, carried_rest, carried_reach, limited, out, q):
    """The turn of the joints a hinge moves (``HingeModel.turn``): ``moved`` (k, 3) the
    joint's position, then the carried joints'. Writes their turned positions to ``out``
    (k, 3) and the quaternion to ``q`` (4,); returns θ, or 0.0 (nothing written) when
    |θ| <= 1e-12. ``limited``: the carried joints' reach holds θ back (the rule is in
    ``HingeModel.turn``'s docstring)."""
    theta = _hinge_angle(moved, 0, pivot, e1, e2)
    if abs(theta) <= 1e-12:
        return 0.0
    k = moved.shape[0]
    held = theta
    if limited and k > 1:
        ax, ay, az = axis[0], axis[1], axis[2]
        room = math.inf
        for i in range(1, k):
            dx = moved[i, 0] - pivot[0]
            dy = moved[i, 1] - pivot[1]
            dz = moved[i, 2] - pivot[2]
            ux, uy, uz = ay * dz - az * dy, az * dx - ax * dz, ax * dy - ay * dx
            arm = math.sqrt(ux * ux + uy * uy + uz * uz)
            if arm > 0:
                ox = moved[i, 0] - carried_rest[i - 1, 0]
                oy = moved[i, 1] - carried_rest[i - 1, 1]
                oz = moved[i, 2] - carried_rest[i - 1, 2]
                reach = carried_reach[i - 1]
                left = reach - math.sqrt(ox * ox + oy * oy + oz * oz)
                if 0.2 * reach > left:
                    left = 0.2 * reach
                if left / arm < room:
                    room = left / arm
        held = abs(theta)
        if room < held:
            held = room
        held = math.copysign(held, theta)
    m = _hinge_matrix(axis, held)
    if held != theta:                      # the joint goes back along its arc too
        theta = held
        _turn_row(m, pivot, rest, 0, out, 0)
    else:
        out[0, 0], out[0, 1], out[0, 2] = moved[0, 0], moved[0, 1], moved[0, 2]
    for i in range(1, k):
        _turn_row(m, pivot, moved, i, out, i)
    _hinge_quaternion(axis, theta, q)
    return theta


@njit(**_CACHE)
def hinge_rotate(points, pivot, axis, theta, out):
    """``points`` (n, 3) turned by θ about the hinge line into ``out`` (n, 3)."""
    m = _hinge_matrix(axis, theta)
    for i in range(points.shape[0]):
        _turn_row(m, pivot, points, i, out, i)


@njit(**_CACHE)
def changed_rows(a, last, out, rows):
    """The indices of the rows where ``a`` differs from ``last`` (n, d) (compared as floats:
    -0.0 == 0.0) into ``out`` (n,) int64, and those rows of ``a`` into ``rows`` (n, d) and
    into ``last`` (which then equals ``a``); returns how many (a pose writer re-encodes only
    those joints). ``a`` may be read-only (a pose's positions)."""
    k = 0
    for i in range(a.shape[0]):
        for c in range(a.shape[1]):
            if a[i, c] != last[i, c]:
                out[k] = i
                for cc in range(a.shape[1]):
                    rows[k, cc] = a[i, cc]
                    last[i, cc] = a[i, cc]
                k += 1
                break
    return k


@njit(**_CACHE)
def cached_turn(p, idx, key, rows):
    """A hinge turn's cache check and its use in one call: True when rows ``idx`` of ``p``
    (n, 3) are bit for bit ``key`` (k, 3) -- the positions the cached turn was made from;
    then ``rows`` (k, 3; (0, 3): the hinge does not turn) are written over them. False (and
    ``p`` untouched) when they differ or ``key`` has another length."""
    k = idx.shape[0]
    if key.shape[0] != k:
        return False
    for i in range(k):
        j = idx[i]
        for c in range(3):
            a = p[j, c]
            b = key[i, c]
            if a != b or math.copysign(1.0, a) != math.copysign(1.0, b):
                return False
    for i in range(rows.shape[0]):
        j = idx[i]
        for c in range(3):
            p[j, c] = rows[i, c]
    return True


def warm() -> None:
    """Compile (or load from numba's cache) every kernel for the types the core passes.

    Nothing compiles at import: each kernel compiles (or loads from the cache) at its first
    call. A server calls this before it takes events, so that its first stroke sample costs
    what the others do (loading the cached kernels takes ~0.5 s; compiling them, on a fresh
    cache, several seconds: ``benchmarks/bench_startup.py``)."""
    one = np.zeros((1, 3))
    reach_limit(one, one, np.ones(1), np.zeros(0), 1.0, np.empty((1, 3)))
    samples = np.zeros((2, 2))
    ep = np.empty((3, 2))
    eq1_points_2d(samples, 2, 3, False, ep)
    drive = np.arange(1, dtype=np.int64)
    col_r, col_b = np.zeros(3, dtype=np.int64), np.zeros(3)
    view = np.array([0.0, 0.0, -1.0])
    inplane, o32 = np.empty((1, 3)), np.empty((1, 3), dtype=np.float32)
    for limited in (False, True):
        pf, pi = pack_canvas(np.zeros(4), col_r, col_b, view, view, -1.0, np.zeros(1), limited,
                             one if limited else np.zeros((0, 3)), np.ones(1) if limited else np.zeros(0), np.zeros(0),
                             1.0 if limited else math.inf)
        canvas_origins(ep, drive, pf, pi, inplane, o32)
        canvas_joints(np.full(1, -1, dtype=np.int32), np.zeros((1, 3)), np.zeros(1), inplane, pf, pi, True,
                      np.empty((1, 3)), np.empty((1, 3)))
    cf, ci = pack_curve(np.zeros((3, 2)), np.linspace(0.0, 1.0, 3), np.linspace(0.0, 1.0, 3), np.zeros((3, 2)))
    canvas_stroke_origins(cf, ci, True, 0.0, 1.0, samples, 2, np.zeros(2), np.zeros(2), True, ep, drive, pf, pi,
                          inplane, o32)
    stroke_points_2d(cf, ci, True, 0.0, 1.0, samples, 2, np.zeros(2), np.zeros(0), True, ep)
    nearest_point(samples, samples, 1)
    cum, ins, idx = np.zeros(2), np.empty(3, dtype=np.int64), np.empty(3)
    arc_length_index(cum, 2, 0.5)
    frac3 = np.linspace(0.0, 1.0, 3)
    for d in (2, 3):
        dense, old = np.zeros((3, d)), np.zeros((3, d))
        partial_indices(dense, frac3, frac3, ins, idx, np.zeros((2, d)), 2, cum, 0.0, 1.0)
        partial_points(dense, frac3, frac3, old, ins, idx, np.zeros((2, d)), 2, cum, 0.0, 1.0, np.empty((3, d)))
    cumulative_length(samples, np.empty(2))
    cumulative_length(np.zeros((2, 3)), np.empty(2))
    nearest_point(one, one, 0)
    x3, e1 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    hinge_place(np.ones((1, 3)), 0, np.zeros(3), x3, e1, x3, np.ones((1, 3)), -1.0, 1.0, np.empty((1, 3)))
    hinge_turn(np.ones((2, 3)), np.zeros(3), x3, e1, x3, np.ones((1, 3)), np.ones((1, 3)), np.ones(1), True,
               np.empty((2, 3)), np.empty(4))
    hinge_rotate(np.ones((1, 3)), np.zeros(3), x3, 0.1, np.empty((1, 3)))
    frozen = np.zeros((1, 3))
    frozen.setflags(write=False)                 # (a pose's positions: read-only)
    for a in (one, frozen):
        changed_rows(a, np.zeros((1, 3)), np.empty(1, dtype=np.int64), np.empty((1, 3)))
    cached_turn(np.ones((2, 3)), drive, one, np.empty((0, 3)))
    o64, d64, d32 = np.empty((1, 3)), np.empty((1, 3)), np.empty((1, 3), dtype=np.float32)
    lerp_rays(np.zeros((2, 6)), np.zeros((2, 3)), 2, np.zeros(1), o64, d64, o32, d32, np.empty((1, 3)))
    two, two32 = np.empty((2, 3)), np.empty((2, 3), dtype=np.float32)
    eq1_rays(np.zeros((2, 6)), np.zeros((2, 3)), 2, 2, False, two, two.copy(), two32, two32.copy(), two.copy())
    offset_rays(one, one, 0.1, o64, d64, o32, d32)
    mesh_edit_joints(np.full(1, -1, dtype=np.int32), one, one, one, np.zeros(1), one, np.empty((1, 3)),
                     drive, True, one, np.ones(1), np.zeros(0), 1.0, one, 0.1, np.empty((1, 3)),
                     np.empty((1, 3)), o64, d64, o32, d32)
    refine_hits(np.full(1, -1, dtype=np.int32), o64, d64, np.zeros((1, 3)), np.zeros(1), one, np.empty((1, 3)))

