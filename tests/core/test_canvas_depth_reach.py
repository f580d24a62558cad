"""A canvas joint's depth held within its region's reach (issue 24's rule, compiled for issue
25: ``core.kernels.depth_within_reach`` / ``canvas_joints``) held to its readable reference
(``core.reference.canvas.depth_within_reach``) bit for bit: every branch on random regions,
and every sample of real strokes on the default head, whose compiled path must give what the
numpy path (the general frame's) gives."""
from __future__ import annotations

import math

import numpy as np
import pytest

from core import kernels
from core.events import StrokeSample
from core.posing import PosingSession
from core.reach import RegionReach
from core.reference import canvas as ref

from .test_canvas_kernels import AXES


def _region(rng, t):
    rest = rng.normal(0, 0.1, (t, 3))
    directional = None
    if rng.random() < 0.5:
        directional = np.concatenate([rng.uniform(0.02, 0.1, 6), rng.uniform(0.5, 1.0, 8)])
    return RegionReach(rest, float(rng.uniform(0.02, 0.1)), joint_reach=rng.uniform(0.02, 0.08, t),
                       directional=directional)


def test_depth_within_reach_is_the_reference_bit_for_bit():
    rng = np.random.default_rng(31)
    seen = {"within": 0, "limited": 0, "a joint back at its rest depth": 0, "then within": 0, "no limit": 0}
    for trial in range(3000):
        t = int(rng.integers(1, 6))
        col_r, col_b = AXES[trial % len(AXES)]
        view = np.zeros(3)
        view[int(np.flatnonzero(col_b == 0)[0])] = rng.choice([-1.0, 1.0])
        limited = trial % 10 != 0
        lim = _region(rng, t) if limited else None
        rest_depth = (lim.rest @ view) if limited else rng.uniform(-0.2, 0.2, t)
        depth_reach = (float(rng.uniform(0.005, 0.05)), float(rng.uniform(0.005, 0.05)))
        constants = (True, lim.rest, lim.joint_reach_array, lim.allowed_array, lim.reach) if limited else \
            (False, np.zeros((0, 3)), np.zeros(0), np.zeros(0), math.inf)
        pf, pi = kernels.pack_canvas(np.ones(4), col_r, col_b, view, view * -2.0, -2.0, rest_depth, *constants,
                                     depth_reach if limited else (math.inf, math.inf))
        base = lim.rest if limited else np.zeros((t, 3))
        joints = base + rng.normal(0, [0.001, 0.01, 0.05][trial % 3], (t, 3))
        if trial % 4 == 0:                                            # a ray fallen into a hole
            joints[0] += view * rng.choice([-1.0, 1.0]) * 0.2
        limit = None if lim is None else ref.limit_of(lim.rest, lim.joint_reach_array, lim.allowed_array, lim.reach)
        want, want_factor = ref.depth_within_reach(joints.copy(), view, rest_depth, depth_reach, limit)
        got, held = joints.copy(), np.empty((t, 3))
        factor = kernels.depth_within_reach(got, held, pf, pi)
        assert factor == want_factor, trial
        assert (got if factor == 1.0 else held).tobytes() == want.tobytes(), trial
        if lim is None:
            seen["no limit"] += 1
            continue
        first = ref.limit_of(lim.rest, lim.joint_reach_array, lim.allowed_array, lim.reach)(joints)[1]
        change = joints @ view - rest_depth
        far = np.where(change > 0, change > depth_reach[0], -change > depth_reach[1])
        if first == 1.0:
            seen["within"] += 1
        elif far.any():
            seen["a joint back at its rest depth"] += 1
            seen["then within" if factor == 1.0 else "limited"] += 1
        else:
            seen["limited"] += 1
    assert min(seen.values()) > 5, seen


@pytest.fixture(scope="module")
def session(default_character):
    return PosingSession(default_character)


def test_real_canvas_strokes_are_the_numpy_path_bit_for_bit(session):
    """Every sample of arcs drawn across each canvas of the default head, to its edges: the
    joints the compiled path places (``CanvasPlacement.joints_of_sample``) are the numpy
    path's (``CanvasPlacement._general``: numpy's matrix product, the reference's depth within
    reach) for the same edit points, bit for bit, limited or not."""
    rng = np.random.default_rng(32)
    checked, limited = 0, 0
    for m in session.regions.values():
        for canvas in session.character.setup.canvases:
            placement = session._canvas_map(m, canvas.name)[3]
            if placement._cols is None:
                continue
            for sweep in range(6):
                n = 24
                s = np.linspace(0.0, 1.0, n)[:, None]
                a, b = rng.uniform(0.0, 1.0, 2), rng.uniform(0.0, 1.0, 2)
                samples = a + (b - a) * s + np.array([0.0, 0.3]) * np.sin(np.pi * s) * (-1) ** sweep
                samples = np.clip(samples, 0.0, 1.0)
                cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(samples, axis=0), axis=1))])
                for k in range(2, n + 1):
                    got = placement.joints_of_sample(kernels.NO_CURVE, False, 0.0, 0.0, samples, k, cum,
                                                     np.zeros(0), True, m.drive, m.count)
                    ep, joints, factor = got
                    want, want_factor = placement._general(ep[m.drive])
                    assert joints.tobytes() == want.tobytes(), (m.name, canvas.name, k)
                    assert factor == want_factor
                    checked += 1
                    limited += factor < 1.0
    assert checked > 500 and limited > 50, (checked, limited)
