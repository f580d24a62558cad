"""The pose's bookkeeping in numpy: the reference of ``core.kernels.pose`` (``changed_rows``:
the pose writer's moved joints; ``cached_turn``: a hinge's kept turn), the same results
(``tests/core/test_pose_kernels.py``)."""
from __future__ import annotations

import numpy as np


def changed_rows(a, last):
    """(moved row indices, their rows of ``a``, ``last`` afterwards): the rows of ``a`` that
    differ from ``last`` as floats (-0.0 == 0.0; a NaN always differs), copied into ``last``
    (a pose writer re-encodes only those joints)."""
    moved = np.flatnonzero((a != last).any(axis=1))
    after = np.array(last)
    after[moved] = a[moved]
    return moved, a[moved], after


def cached_turn(p, idx, key, rows):
    """(hit, ``p`` afterwards): a hit when rows ``idx`` of ``p`` are ``key`` bit for bit
    (equal, with the same signs of zero: the positions a hinge's cached turn was made from);
    then ``rows`` (none: the hinge does not turn) are written over them."""
    if len(key) != len(idx):
        return False, p
    here = p[idx]
    if not ((here == key).all() and (np.signbit(here) == np.signbit(key)).all()):
        return False, p
    out = np.array(p)
    if len(rows):
        out[idx] = rows
    return True, out
