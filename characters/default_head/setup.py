"""The default character's setup: 11 regions (ordered joints, displacement d) and the canvas layout.

Regions follow the paper's face rig (§3, §5): left/right brow, left/right upper lid, nose,
left/right cheek, upper lip, lower lip, mouth corners, jaw. Joints in a region are ordered by
increasing X, i.e. from the viewer's left to right on a front view, so a stroke drawn left to
right on a front canvas runs along the region.

The canvas layout is a face drawn with boxes in [0, 1]^2 (y up): brows on top, lids below them,
the nose in the middle, cheeks at the sides, lips and mouth corners below, the jaw at the bottom.
No two boxes touch, so a layout point is on at most one canvas.
Every front canvas looks along -Z (``view = (0, 0, -1)``, canvas x = world +X). One extra side
canvas, ``jaw_side``, looks along -X (from the character's left; canvas x = world -Z, so the chin
points left) to sketch the jaw in profile (open, forward, back).
"""
from __future__ import annotations

import numpy as np

from core.character import Canvas, Hinge, Region, Setup

SETUP_NAME = "default-face-29"

FRONT = (0.0, 0.0, -1.0)
SIDE = (-1.0, 0.0, 0.0)

#: name -> (ordered joints, displacement d in metres per axis). The lids reach down far enough to
#: close the eye (about 9 mm); the jaw's B stays inside the head's height (the chin is 18 mm
#: above the bottom of the mesh), so a front ray at B's bottom still meets the surface.
REGIONS = {
    "brow_r": (("brow_r_outer", "brow_r_mid", "brow_r_inner"), (0.006, 0.008, 0.004)),
    "brow_l": (("brow_l_inner", "brow_l_mid", "brow_l_outer"), (0.006, 0.008, 0.004)),
    "lid_r": (("lid_r_outer", "lid_r_mid", "lid_r_inner"), (0.004, 0.010, 0.003)),
    "lid_l": (("lid_l_inner", "lid_l_mid", "lid_l_outer"), (0.004, 0.010, 0.003)),
    "nose": (("nose_r", "nose_tip", "nose_l"), (0.005, 0.005, 0.008)),
    "cheek_r": (("cheek_r_outer", "cheek_r_inner"), (0.006, 0.006, 0.006)),
    "cheek_l": (("cheek_l_inner", "cheek_l_outer"), (0.006, 0.006, 0.006)),
    "lip_upper": (("lip_upper_r", "lip_upper_mid", "lip_upper_l"), (0.005, 0.006, 0.004)),
    "lip_lower": (("lip_lower_r", "lip_lower_mid", "lip_lower_l"), (0.005, 0.007, 0.004)),
    "mouth_corners": (("mouth_corner_r", "mouth_corner_l"), (0.010, 0.010, 0.006)),
    "jaw": (("jaw",), (0.010, 0.018, 0.010)),
}

#: canvas name -> (region, rect (x0, y0, x1, y1) in the layout, view direction)
CANVASES = {
    "brow_r": ("brow_r", (0.08, 0.82, 0.42, 0.95), FRONT),
    "brow_l": ("brow_l", (0.58, 0.82, 0.92, 0.95), FRONT),
    "lid_r": ("lid_r", (0.12, 0.68, 0.42, 0.79), FRONT),
    "lid_l": ("lid_l", (0.58, 0.68, 0.88, 0.79), FRONT),
    "nose": ("nose", (0.38, 0.45, 0.62, 0.65), FRONT),
    "cheek_r": ("cheek_r", (0.04, 0.40, 0.35, 0.64), FRONT),
    "cheek_l": ("cheek_l", (0.65, 0.40, 0.96, 0.64), FRONT),
    "lip_upper": ("lip_upper", (0.37, 0.31, 0.63, 0.42), FRONT),
    "lip_lower": ("lip_lower", (0.37, 0.21, 0.63, 0.30), FRONT),
    "mouth_corners": ("mouth_corners", (0.18, 0.13, 0.82, 0.20), FRONT),
    "jaw": ("jaw", (0.38, 0.01, 0.62, 0.11), FRONT),
    "jaw_side": ("jaw", (0.76, 0.01, 0.98, 0.11), SIDE),
}


#: The jaw is a hinge: it turns about the line through the jaw's pivot (where the
#: temporomandibular joints sit, in front of the ears at the height of the nose's base) along
#: +X, so a positive angle drops the chin and takes it back on an arc; the lower lip's joints
#: ride on it, so the lips part. Limits in degrees (the reach limits may allow less).
JAW_AXIS = (1.0, 0.0, 0.0)
JAW_LIMITS = (-4.0, 28.0)
JAW_CARRIES = ("lip_lower_r", "lip_lower_mid", "lip_lower_l")
JAW_PIVOT = (0.0, -0.035, 0.005)
#: The mouth corners follow the jaw by ``JAW_FOLLOW`` of its turn: they sit where the upper lip
#: (which stays) meets the lower lip (which rides on the jaw), so a corner that stayed put would
#: take the whole difference within a few millimetres of skin (measured on the jaw's turn:
#: ``docs/method.md``).
JAW_FOLLOWS = ("mouth_corner_r", "mouth_corner_l")
JAW_FOLLOW = 0.3


def jaw_hinge(pivot, joint: str = "jaw", carries=JAW_CARRIES, follows=JAW_FOLLOWS) -> Hinge:
    """The jaw's hinge about ``pivot`` (axis, limits and the corners' share of the turn are the
    same on every face rig)."""
    return Hinge(joint, pivot, JAW_AXIS, tuple(np.radians(JAW_LIMITS)), tuple(carries), tuple(follows),
                 JAW_FOLLOW if follows else 0.0)


#: The upper lids are hinges too: each lid joint turns about the line through its eye's centre
#: along +X (a positive angle brings the lid down), so a lid drawn down closes over the eyeball
#: on an arc, as the jaw turns about its pivot, instead of sliding down into the eye. Limits in
#: degrees (the measured turn may allow less: ``core.posing.hinge_turn_limits``).
LID_AXIS = (1.0, 0.0, 0.0)
LID_LIMITS = (-10.0, 60.0)
#: An adult eyeball's radius (metres), and the sine of the angle at which the upper lid's middle
#: sits above the eye's centre: where a rig does not know the eye's centre
#: (:func:`eye_centre`), it is this far behind and below the lid's middle joint.
EYE_RADIUS = 0.012
LID_ELEVATION = 0.5
#: The default head's eye centres: :func:`eye_centre` of its lids' middle joints (tested).
EYE_CENTRES = {"lid_r": (-0.032, 0.0055, 0.0732), "lid_l": (0.032, 0.0055, 0.0732)}


def eye_centre(lid_mid, scale: float = 1.0) -> np.ndarray:
    """(3,) an eye's centre estimated from its upper lid's middle joint (``scale``: the head's
    size over an adult's), rounded to 0.1 mm at an adult's size."""
    c = np.asarray(lid_mid, dtype=np.float64) - scale * EYE_RADIUS * np.array(
        [0.0, LID_ELEVATION, np.sqrt(1.0 - LID_ELEVATION ** 2)])
    return np.round(c / (1e-4 * scale)) * (1e-4 * scale)


def lid_hinges(joints, centre) -> tuple:
    """A lid's hinges: each of its joints turns about ``centre`` along :data:`LID_AXIS`."""
    return tuple(Hinge(j, centre, LID_AXIS, tuple(np.radians(LID_LIMITS))) for j in joints)


#: Regions whose two joints sit at the two ends of a feature: they follow a stroke's two ends
#: (``core.character.Region.ends``), so a U drawn across the mouth lifts both corners.
ENDS = ("mouth_corners",)


def default_setup() -> Setup:
    """The setup shared by every character built on the default 29-joint face rig."""
    regions = tuple(Region(name, joints, d, name in ENDS) for name, (joints, d) in REGIONS.items())
    canvases = tuple(Canvas(name, region, rect, view, (0.0, 1.0, 0.0))
                     for name, (region, rect, view) in CANVASES.items())
    lids = tuple(h for r, c in EYE_CENTRES.items() for h in lid_hinges(REGIONS[r][0], c))
    return Setup(SETUP_NAME, regions, canvases, (jaw_hinge(JAW_PIVOT),) + lids)
