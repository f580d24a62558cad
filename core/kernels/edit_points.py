"""A stroke's edit points, compiled: eq. 1 (paper §3.2) and the partial redraw of the old
curve, with the old curve's constants packed for the per-sample calls (the reference:
``core.reference.edit_points``, the same bits)."""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from .jit import kernel


@kernel
def eq1_index(i, n, count, reverse):
    """Eq. 1's fractional sample index of edit point i: i (n - 1) / (count - 1), read from
    the stroke's end (``(n - 1) - index``) when ``reverse`` (``core.stroke.eq1_indices``)."""
    v = i * (n - 1) / (count - 1)
    return (n - 1) - v if reverse else v


@kernel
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


# ------------------------------------------------------------------ the old curve, packed
# numba unboxes each array argument of a call from Python (about 85 ns each), so the
# per-sample entry points take an old curve's constants packed into one float64 and one
# int64 array; ``pack_curve`` lays them out (once per stroke), ``unpack_curve`` reads them
# back as views.

#: An old curve's ints ``ci`` (its floats ``cf``: dense (m, d), frac (m,), ep_frac (k,),
#: edit points (k, d), then k floats of scratch).
CURVE_M = 0              # () m, the dense points
CURVE_K = 1              # () k, the edit points
CURVE_D = 2              # () d, their dimension
CURVE_SCRATCH = 3        # (k,) int scratch of partial_indices

#: An old curve by name, as :func:`unpack_curve` reads it (views): ``dense`` (m, d) points
#: and their arc fractions ``frac`` (m,), the edit points' fractions ``ep_frac`` (k,) and the
#: ``edit_points`` (k, d); ``inside`` (k,) int and ``idx`` (k,): :func:`partial_indices`'
#: scratch.
OldCurve = namedtuple("OldCurve", ["dense", "frac", "ep_frac", "edit_points", "inside", "idx"])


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


@kernel
def unpack_curve(cf, ci):
    """The :data:`OldCurve` of :func:`pack_curve`'s arrays (views)."""
    m, k, d = ci[CURVE_M], ci[CURVE_K], ci[CURVE_D]
    o = m * d
    dense = cf[:o].reshape((m, d))
    frac = cf[o:o + m]
    o += m
    ep_frac = cf[o:o + k]
    o += k
    old_ep = cf[o:o + k * d].reshape((k, d))
    o += k * d
    return OldCurve(dense, frac, ep_frac, old_ep, ci[CURVE_SCRATCH:CURVE_SCRATCH + k], cf[o:o + k])


@kernel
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


@kernel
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


@kernel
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


@kernel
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


@kernel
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
