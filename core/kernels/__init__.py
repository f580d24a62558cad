"""Compiled per-sample arithmetic: the paper's rules on a handful of joints, one module per
concern.

Every stroke sample runs these. In Python each float operation costs an interpreter step and
in numpy each call costs a microsecond, so the per-sample paths were bound by overhead, not
arithmetic; numba compiles these loops at their first call (or all at once: :func:`warm`),
never at import, and caches them on disk (``core.kernels.jit``). ``pip install .`` ships them
compiled (``setup.py``); elsewhere they are cached beside these modules or, where that is not
writable (a read-only install), in numba's user cache, ``$XDG_CACHE_HOME/numba``.

- :mod:`~core.kernels.reach` -- the reach limits of one region (``core.reach``);
- :mod:`~core.kernels.edit_points` -- eq. 1, and the partial redraw of the old curve;
- :mod:`~core.kernels.canvas` -- a canvas sample: its edit points, map M, the limits, the depth
  rays, the joints at their hits held within reach;
- :mod:`~core.kernels.mesh` -- a mesh sample's rays, their hits, the rays back onto R_m;
- :mod:`~core.kernels.hinge` -- a hinge's turns (``core.hinge``), a region's hinges placed, a
  pose's hinge units turned;
- :mod:`~core.kernels.pose` -- the pose writer's changed rows, a hinge's kept turn;
- :mod:`~core.kernels.warmup` -- every kernel compiled ahead of the first sample.

The arithmetic is plain IEEE double precision, each operation the one its readable numpy
reference does in the same order (``core.reference``; no fast-math: no reassociation, no fused
multiply-add), so the results are the same bits on every run and every machine; the tests
hold every kernel branch to its reference (``tests/core/test_*_kernels.py``).

Arrays in, arrays out (preallocated by the caller); scalars are float64 / int64. The public
names of the modules are this package's too (``core.kernels.reach_limit``).
"""
from .canvas import (CANVAS_A, CANVAS_AF, CANVAS_COL_B, CANVAS_COL_R, CANVAS_DEPTH_REACH, CANVAS_FRONT,  # noqa: F401
                     CANVAS_INTS, CANVAS_J, CANVAS_LIMITED, CANVAS_NEAR, CANVAS_R, CANVAS_REACH, CANVAS_T,
                     CANVAS_VARIABLE, CANVAS_VIEW, Canvas, canvas_depths, canvas_joints, canvas_joints_hinged, canvas_origins,
                     canvas_stroke_origins, depth_within_reach, pack_canvas, stroke_points_2d, unpack_canvas)
from .edit_points import (CURVE_D, CURVE_K, CURVE_M, CURVE_SCRATCH, NO_CURVE, OldCurve, arc_length_index,  # noqa: F401
                          cumulative_length, eq1_index, eq1_points_2d, nearest_point, pack_curve, partial_indices,
                          partial_points, unpack_curve)
from .hinge import hinge_place, hinge_rotate, hinge_turn, hinged_rows, pose_turns  # noqa: F401
from .mesh import (eq1_rays, lerp_rays, mesh_edit_joints, mesh_edit_joints_hinged, offset_rays, refine_hits,  # noqa: F401
                   refine_hits_hinged)
from .pose import cached_turn, changed_rows  # noqa: F401
from .reach import reach_limit  # noqa: F401
from .warmup import warm  # noqa: F401
