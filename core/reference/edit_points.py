"""A canvas stroke's edit points in numpy (paper §3.2's eq. 1 and the partial redraw): the
reference of ``core.kernels.edit_points`` (``arc_length_index``, ``partial_indices``,
``partial_points``, ``stroke_points_2d``), the same bits (``tests/core/test_per_sample_paths.py``,
``test_canvas_kernels.py``). Eq. 1 itself is ``core.stroke``'s (``eq1_indices``, ``lerp``)."""
from __future__ import annotations

import bisect

import numpy as np

from .. import stroke


def arc_length_index(cum, n: int, f: float) -> float:
    """The fractional sample index where a polyline reaches the fraction ``f`` of its length:
    ``cum`` its cumulative lengths at its first ``n`` samples; linear within a segment, by the
    standard library's bisection; a zero-length polyline gives ``f (n - 1)``."""
    cum = list(cum[:n])
    if cum[-1] <= 0:
        return f * (n - 1)
    x = f * cum[-1]
    j = bisect.bisect_right(cum, x) - 1                # cum[j] <= x < cum[j + 1]
    if j >= n - 1:
        return float(n - 1)
    return 0.0 if j < 0 else j + (x - cum[j]) / (cum[j + 1] - cum[j])


def partial_indices(dense, frac, ep_frac, samples, n: int, cum, p_start: float, tol: float):
    """Which edit points a partial redraw moves, and where on the stroke: (their numbers,
    their fractional sample indices), or None -- a full redraw.

    The stroke's latest sample is located on the old curve (``dense`` (m, d), its points' arc
    fractions ``frac``: the first nearest point). A partial redraw when it lies within ``tol``
    of the curve and the stroke's ends (``p_start``: the first sample's fraction) span part of
    the curve -- not nothing, and not all of it to within half an edit point's spacing at both
    ends. Then the old edit points whose fraction ``ep_frac`` lies between the ends move onto
    the stroke, at the same fraction of its length (read backwards when drawn backwards)."""
    d2 = ((dense - samples[n - 1]) ** 2).sum(axis=1)
    at = int(np.argmin(d2))
    if np.sqrt(d2[at]) > tol:
        return None
    p_b = float(frac[at])
    forward = p_b >= p_start
    lo_f, hi_f = (p_start, p_b) if forward else (p_b, p_start)
    span = 1.0 / (len(ep_frac) - 1) / 2
    if hi_f - lo_f <= 1e-9 or (lo_f <= span and hi_f >= 1 - span):
        return None
    inside, idx = [], []
    for i, f in enumerate(np.asarray(ep_frac).tolist()):
        if lo_f <= f <= hi_f:
            g = (f - lo_f) / (hi_f - lo_f)
            inside.append(i)
            idx.append(arc_length_index(cum, n, g if forward else 1.0 - g))
    return np.array(inside, dtype=np.int64), np.array(idx, dtype=np.float64)


def partial_points(dense, frac, ep_frac, old_ep, samples, n: int, cum, p_start: float, tol: float):
    """A partial redraw's edit points (k, d): the old ones ``old_ep``, those that
    :func:`partial_indices` moves put on the stroke's samples (``core.stroke.lerp``); None:
    a full redraw."""
    moved = partial_indices(dense, frac, ep_frac, samples, n, cum, p_start, tol)
    if moved is None:
        return None
    inside, idx = moved
    ep = np.array(old_ep, dtype=np.float64)
    if len(inside):
        ep[inside] = stroke.lerp(samples[:n], idx)
    return ep


def stroke_points_2d(old, near_start: bool, p_start: float, tol: float, samples, n: int, cum, expected,
                     eq1: bool, count: int):
    """A canvas stroke's edit points: (1, a partial redraw of the ``old`` curve (dense, frac,
    ep_frac, edit points)) when the stroke started near it and :func:`partial_points` applies;
    else with ``eq1`` (2, eq. 1 of its first ``n`` samples, read from the stroke's end when it
    runs against ``expected`` (2,): ``core.stroke.against_order``); else (0, None): the caller
    takes the arc-length rule."""
    if near_start:
        ep = partial_points(*old, samples, n, cum, p_start, tol)
        if ep is not None:
            return 1, ep
    if not eq1:
        return 0, None
    s = samples[:n]
    idx = stroke.eq1_indices(n, count)
    if len(expected) == 2 and stroke.against_order(s, expected):
        idx = (n - 1) - idx
    return 2, stroke.lerp(s, idx)
