"""Every kernel compiled (or loaded from numba's cache) ahead of the first sample."""
from __future__ import annotations

import math

import numpy as np

from .canvas import (canvas_joints, canvas_joints_hinged, canvas_origins, canvas_stroke_origins, pack_canvas,
                     stroke_points_2d)
from .edit_points import (arc_length_index, cumulative_length, eq1_points_2d, nearest_point, pack_curve,
                          partial_indices, partial_points)
from .hinge import (PR_ALL, PU_COLUMNS, RH_COLUMNS, UNIT_CARRIER, hinge_place, hinge_rotate, hinge_turn,
                    hinged_rows, pose_turns)
from .mesh import (eq1_rays, lerp_rays, mesh_edit_joints, mesh_edit_joints_hinged, offset_rays, refine_hits,
                   refine_hits_hinged)
from .pose import cached_turn, changed_rows
from .reach import reach_limit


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
                      np.empty((1, 3)))
        canvas_joints_hinged(np.full(1, -1, dtype=np.int32), np.zeros((1, 3)), np.zeros(1), inplane, pf, pi, True,
                             np.empty((1, 3)), drive, np.zeros((1, RH_COLUMNS)))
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
    hinged_rows(np.ones((1, 3)), drive, np.zeros((1, RH_COLUMNS)))
    units = np.zeros((2, PU_COLUMNS), dtype=np.int64)
    units[0, :2], units[1, :4] = (0, 1), (1, 3, UNIT_CARRIER, 1)
    pose_turns(np.ones((3, 3)), units, np.arange(3, dtype=np.int64), np.ones((3, PR_ALL)), np.empty((3, 4)))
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
    mesh_edit_joints_hinged(np.full(1, -1, dtype=np.int32), one, one, one, np.zeros(1), one, np.empty((1, 3)),
                            drive, True, one, np.ones(1), np.zeros(0), 1.0, one, 0.1, np.empty((1, 3)),
                            np.empty((1, 3)), o64, d64, o32, d32, drive, np.zeros((1, RH_COLUMNS)))
    refine_hits(np.full(1, -1, dtype=np.int32), o64, d64, np.zeros((1, 3)), np.zeros(1), one, np.empty((1, 3)))
    refine_hits_hinged(np.full(1, -1, dtype=np.int32), o64, d64, np.zeros((1, 3)), np.zeros(1), one, np.empty((1, 3)),
                       drive, np.zeros((1, RH_COLUMNS)))
