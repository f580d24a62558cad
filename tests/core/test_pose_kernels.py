"""The pose kernels (``core.kernels.changed_rows``: the pose writer's moved joints;
``cached_turn``: a hinge's kept turn) held to their readable numpy references (``core.reference.pose``), branch by branch."""
from __future__ import annotations

import numpy as np

from core import kernels
from core.reference import pose as pose_reference


reference_changed_rows = pose_reference.changed_rows
reference_cached_turn = pose_reference.cached_turn


def test_changed_rows_is_the_reference():
    rng = np.random.default_rng(21)
    seen = {"none": 0, "some": 0, "all": 0, "signed zero": 0, "nan": 0}
    for trial in range(300):
        n = int(rng.integers(1, 12))
        last = rng.normal(0, 1, (n, 3))
        a = last.copy()
        moved = rng.random(n) < [0.0, 0.3, 1.0][trial % 3]
        a[moved] += rng.normal(0, 1e-3, (int(moved.sum()), 3))
        if trial % 7 == 0:
            last[0, 1], a[0, 1] = -0.0, 0.0                          # equal as floats: not moved
            seen["signed zero"] += 1
        if trial % 11 == 0:
            a[-1, 2] = last[-1, 2] = np.nan                          # NaN != NaN: moved
            seen["nan"] += 1
        if trial % 2:
            a.setflags(write=False)                                  # a pose's positions
        want = reference_changed_rows(a, last)
        out, rows, got_last = np.empty(n, dtype=np.int64), np.empty((n, 3)), last.copy()
        k = kernels.changed_rows(a, got_last, out, rows)
        assert out[:k].tolist() == want[0].tolist(), trial
        assert rows[:k].tobytes() == want[1].tobytes(), trial
        assert got_last.tobytes() == want[2].tobytes(), trial
        seen["none" if k == 0 else "all" if k == n else "some"] += 1
    assert min(seen.values()) > 0, seen


def test_cached_turn_is_the_reference():
    rng = np.random.default_rng(22)
    seen = {"hit": 0, "hit, no turn": 0, "moved": 0, "signed zero": 0, "other length": 0}
    for trial in range(300):
        n = int(rng.integers(3, 12))
        p = rng.normal(0, 1, (n, 3))
        idx = np.sort(rng.choice(n, size=int(rng.integers(1, n)), replace=False)).astype(np.int64)
        key = p[idx].copy()
        rows = rng.normal(0, 1, (len(idx), 3)) if trial % 4 else np.empty((0, 3))
        case = trial % 5
        if case == 1:
            key[0, 0] += 1e-12                                       # the joints moved since
        elif case == 2:
            p[idx[0], 1], key[0, 1] = 0.0, -0.0                      # equal as floats, not as bits
        elif case == 3:
            key = key[:-1] if len(key) > 1 else np.zeros((2, 3))     # another hinge's key
        want_hit, want_p = reference_cached_turn(p, idx, key, rows)
        got_p = p.copy()
        hit = kernels.cached_turn(got_p, idx, key, rows)
        assert hit == want_hit, trial
        assert got_p.tobytes() == want_p.tobytes(), trial
        seen[{1: "moved", 2: "signed zero", 3: "other length"}.get(case, "hit" if len(rows) else "hit, no turn")] += 1
        if case in (0, 4):
            assert hit
    assert min(seen.values()) > 0, seen
