"""A pose's bookkeeping, compiled: the rows a pose writer re-encodes and a hinge's kept turn
(the reference: ``core.reference.pose``)."""
from __future__ import annotations

import math

from .jit import kernel


@kernel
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


@kernel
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
