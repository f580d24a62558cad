"""The reach limit (``core.kernels.reach_limit``) held to its readable reference
(``core.reference.reach.reach_limit``) bit for bit, branch by branch, on 20,000 random regions:
within the limits, the spread or the spacing broken, the reach broken, the directional reach
broken, each alone and together, and regions of one joint."""
from __future__ import annotations

import math

import numpy as np

from core import kernels
from core.reference.reach import reach_limit as reference


def _case(rng, trial):
    t = int(rng.integers(1, 7))
    rest = rng.normal(0, 0.1, (t, 3))
    scale = [1e-4, 1e-2, 5e-2, 2e-1][trial % 4]
    pos = rest + rng.normal(0, scale, (t, 3)) + rng.normal(0, scale, 3)
    kind = trial % 5
    joint_reach = rng.uniform(0.005, 0.1, t) if kind in (1, 3, 4) else np.zeros(0)
    if kind == 4:                                          # + the directional reach
        joint_reach = np.concatenate([joint_reach if trial % 2 else np.full(t, np.inf),
                                      rng.uniform(0.01, 0.2, 6), rng.uniform(0.3, 1.0, 8)])
    allowed = rng.uniform(0.005, 0.1, t - 1) if kind in (2, 3, 4) and t > 1 else np.zeros(0)
    reach = float(rng.uniform(0.01, 0.3)) if trial % 3 else math.inf
    if trial % 7 == 0:
        pos[0] = rest[0]                                   # a joint at rest: zero displacements
    return pos, rest, joint_reach, allowed, reach


def test_reach_limit_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(41)
    seen = {"within": 0, "spread or spacing": 0, "reach": 0, "directional": 0, "both": 0, "one joint": 0}
    for trial in range(20000):
        pos, rest, joint_reach, allowed, reach = _case(rng, trial)
        got, want = np.full_like(pos, 7.0), np.full_like(pos, 7.0)
        f_got = kernels.reach_limit(pos, rest, joint_reach, allowed, reach, got)
        f_want = reference(pos, rest, joint_reach, allowed, reach, want)
        assert f_got == f_want, trial
        assert got.tobytes() == want.tobytes(), trial          # (untouched alike when within)
        if f_got == 1.0:
            seen["within"] += 1
            continue
        spread = reference(pos, rest, joint_reach[:len(pos)], allowed, math.inf, np.empty_like(pos))
        if len(joint_reach) == len(pos) + 14:
            seen["directional"] += 1
        elif spread == 1.0:
            seen["reach"] += 1
        elif spread == f_got:
            seen["spread or spacing"] += 1
        else:
            seen["both"] += 1
        seen["one joint"] += len(pos) == 1
    assert min(seen.values()) > 50, seen
