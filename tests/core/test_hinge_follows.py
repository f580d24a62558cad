"""Joints that follow a hinge by a share of its turn (``core.character.Hinge.follows``): the
default head's mouth corners turn by ``JAW_FOLLOW`` of the jaw's angle about its pivot, from
where their own region puts them, with that share's rotation; the export reads the same."""
import numpy as np

from characters.default_head.setup import JAW_FOLLOW
from core.events import StrokeSample
from core.hinge import HingeModel, hinge_rotations
from core.posing import PAPER, PosingSession


def stroke(canvas, ys, x=0.5, stroke_id=1):
    return [StrokeSample(t=stroke_id + i / 240, stroke=stroke_id, surface="canvas", canvas=canvas, x=float(x),
                         y=float(y), phase="down" if i == 0 else "up" if i == len(ys) - 1 else "move")
            for i, y in enumerate(ys)]


def run(session, events):
    pose = None
    for e in events:
        pose = session.apply(e) or pose
    return pose


def test_the_mouth_corners_follow_the_jaw_by_their_share_of_its_turn(default_character):
    ch = default_character
    h = ch.setup.hinges[0]
    assert h.joint == "jaw" and h.follows == ("mouth_corner_r", "mouth_corner_l") and h.follow == JAW_FOLLOW
    s = PosingSession(ch)
    pose = run(s, stroke("jaw", np.linspace(0.5, 0.0, 12)))
    jaw = ch.rig.index("jaw")
    theta = 2 * np.arctan2(pose.rotations[jaw][0], pose.rotations[jaw][3])
    assert theta > np.radians(5)
    model = HingeModel(jaw, ch.rig.rest_positions[jaw], h.pivot, h.axis, h.limits, [])
    for name in h.follows:
        j = ch.rig.index(name)
        # turned about the jaw's pivot by its share of the angle, from rest (no corner stroke)
        expected = model.rotate(JAW_FOLLOW * theta, ch.rig.rest_positions[j])[0]
        np.testing.assert_allclose(pose.positions[j], expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(pose.rotations[j], model.quaternion(JAW_FOLLOW * theta), rtol=0, atol=1e-15)
    # the exporter reads the same rotations off the positions
    np.testing.assert_allclose(hinge_rotations(ch, pose.positions), pose.rotations, rtol=0, atol=1e-12)


def test_a_smiling_corner_turns_from_where_its_stroke_put_it(default_character):
    ch = default_character
    s = PosingSession(ch)
    smile = stroke("mouth_corners", 0.9 - 0.8 * np.sin(np.pi * np.linspace(0, 1, 30)), stroke_id=1)
    smile = [StrokeSample(**{**e.__dict__, "x": float(x)}) for e, x in zip(smile, np.linspace(0.1, 0.9, 30))]
    before = run(s, smile).positions.copy()
    pose = run(s, stroke("jaw", np.linspace(0.5, 0.0, 12), stroke_id=2))
    h = ch.setup.hinges[0]
    jaw = ch.rig.index("jaw")
    theta = 2 * np.arctan2(pose.rotations[jaw][0], pose.rotations[jaw][3])
    model = HingeModel(jaw, ch.rig.rest_positions[jaw], h.pivot, h.axis, h.limits, [])
    for name in h.follows:
        j = ch.rig.index(name)
        np.testing.assert_allclose(pose.positions[j], model.rotate(JAW_FOLLOW * theta, before[j])[0], atol=1e-12)


def test_the_papers_method_moves_the_corners_only_by_their_own_strokes(default_character):
    ch = default_character
    pose = run(PosingSession(ch, PAPER), stroke("jaw", np.linspace(0.5, 0.0, 12)))
    assert pose.rotations is None
    for name in ch.setup.hinges[0].follows:
        j = ch.rig.index(name)
        np.testing.assert_array_equal(pose.positions[j], ch.rig.rest_positions[j])
