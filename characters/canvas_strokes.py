"""Stroke samples that pose a region exactly: the strokes the expressions, the demo pose and
the benchmarks draw on a 2D canvas (paper §4.2.1), made from the canvas points the region's
joints should reach."""
from __future__ import annotations

import numpy as np

from core import stroke as st
from core.events import StrokeSample

#: Samples per segment of the polyline through the edit points.
SAMPLES_PER_SEGMENT = 8


def canvas_stroke(character: str, canvas: str, driven, stroke_id: int, t0: float = 0.0,
                  ends: bool = False) -> list:
    """Stroke samples on ``canvas`` whose eq. 1 edit points put the region's joints at the
    canvas points ``driven`` (t, 2): a polyline through the edit points with the same number
    of samples per segment, so eq. 1's edit points fall exactly on its corners; timestamps
    10 ms apart from ``t0``. ``ends``: a two-joint region that follows the stroke's two ends
    (``Region.ends``), else the paper's first and middle edit points."""
    t = len(driven)
    eps = np.empty((st.edit_point_count(t), 2))
    eps[st.joint_edit_points(t, ends)] = driven
    if t == 1:                              # the joint takes the middle edit point
        eps[0], eps[2] = driven[0] - (0.2, 0.0), driven[0] + (0.2, 0.0)
    elif t == 2 and ends:                   # the two ends; the middle dips below them (a U)
        eps[1] = 0.5 * (driven[0] + driven[1]) - (0.0, 0.15)
    elif t == 2:                            # first and middle; the last continues the line
        eps[2] = 2 * driven[1] - driven[0]
    pts = [eps[0]]
    for p, q in zip(eps[:-1], eps[1:]):
        for k in range(1, SAMPLES_PER_SEGMENT + 1):
            pts.append(p + (q - p) * (k / SAMPLES_PER_SEGMENT))
    pts = np.clip(np.array(pts), 0.0, 1.0)
    phases = ["down"] + ["move"] * (len(pts) - 2) + ["up"]
    return [StrokeSample(t=t0 + 0.01 * i, stroke=stroke_id, phase=ph, surface="canvas",
                         character=character, canvas=canvas, x=float(x), y=float(y))
            for i, (ph, (x, y)) in enumerate(zip(phases, pts))]
