"""An example expression on the default head, made by strokes through the real posing session.

Used for the posed picture in the README and ``docs/default-character.md``: raised brows,
slightly opened lids, a smile (mouth corners up and out), the lower lip and the jaw dropped. Each
is one stroke on that region's front 2D canvas: the stroke is drawn so its edit points (eq. 1)
land where the joints should go, then the session maps the canvas into the region's deformation
space B and puts the joints back on the surface; the mesh follows by linear blend skinning.
"""
from __future__ import annotations

import numpy as np

from core import skinning
from core.mapping import CanvasFrame
from core.posing import PosingSession

from ..canvas_strokes import canvas_stroke

#: Wanted joint offsets from rest (metres, world), per region (front canvas of the same name).
EXPRESSION = {
    "brow_r": {"brow_r_outer": (0, 0.0065, 0), "brow_r_mid": (0, 0.0075, 0), "brow_r_inner": (0, 0.0045, 0)},
    "brow_l": {"brow_l_inner": (0, 0.0045, 0), "brow_l_mid": (0, 0.0075, 0), "brow_l_outer": (0, 0.0065, 0)},
    "lid_r": {"lid_r_outer": (0, 0.0010, 0), "lid_r_mid": (0, 0.0020, 0), "lid_r_inner": (0, 0.0010, 0)},
    "lid_l": {"lid_l_inner": (0, 0.0010, 0), "lid_l_mid": (0, 0.0020, 0), "lid_l_outer": (0, 0.0010, 0)},
    "mouth_corners": {"mouth_corner_r": (-0.0045, 0.0060, 0), "mouth_corner_l": (0.0045, 0.0060, 0)},
    "lip_lower": {"lip_lower_r": (0, -0.0060, 0), "lip_lower_mid": (0, -0.0070, 0), "lip_lower_l": (0, -0.0060, 0)},
    "jaw": {"jaw": (0, -0.0100, 0)},
}


def stroke_for(session: PosingSession, region: str, targets: dict, stroke_id: int, t0: float = 0.0):
    """Stroke samples on the region's front canvas whose edit points drive its joints to
    ``targets`` (joint name -> world offset from rest).

    Returns
    -------
    list of StrokeSample (down, moves, up), timestamps 10 ms apart from ``t0``
    """
    ch = session.character
    reg = ch.setup.region(region)
    canvas = ch.setup.canvas(region)
    frame = CanvasFrame(canvas.view, canvas.up)
    a, f = frame.map_coefficients(session.deformation_space(region))
    idx = ch.region_joint_indices(region)
    wanted = ch.rig.rest_positions[idx] + np.array([targets.get(j, (0, 0, 0)) for j in reg.joints], float)
    driven = (frame.to_frame(wanted)[:, :2] - f) / a              # canvas (x, y) of each joint
    ends = len(idx) == 2 and list(session.regions[region].drive) == [0, 2]
    return canvas_stroke(ch.name, canvas.name, driven, stroke_id, t0, ends)


def example_session(character, expression=None, options=None) -> PosingSession:
    """A posing session of ``character`` (the default head, or one with its setup) posed by the
    example strokes (``options``: the session's :class:`core.posing.SessionOptions`)."""
    session = PosingSession(character, options)
    t = 0.0
    for k, (region, targets) in enumerate((expression or EXPRESSION).items(), start=1):
        for sample in stroke_for(session, region, targets, k, t):
            session.apply(sample)
        t += 1.0
    return session


def posed_example(character, expression=None, options=None):
    """Pose ``character`` (the default head, or one with its setup) with the example strokes.

    Returns
    -------
    vertices : (V, 3) float, the skinned active mesh
    positions : (J, 3) float, joint world positions
    """
    pose = example_session(character, expression, options).pose()
    return skinning.skin(character, pose.positions, pose.rotations), pose.positions
