"""Hinge joints (core/hinge.py): the default head's jaw turns about its pivot and carries the
lower lip; Pose.rotations holds the rotation."""
import numpy as np
import pytest

from core import quaternion
from core.events import StrokeSample
from core.posing import PosingSession, SessionOptions


@pytest.fixture(scope="module")
def ch(default_character):
    return default_character


def jaw_stroke(canvas="jaw", y1=0.0, n=12):
    ys = np.linspace(0.5, y1, n)
    return [StrokeSample(t=i / 240, stroke=1, surface="canvas", canvas=canvas, x=0.5, y=float(y),
                         phase="down" if i == 0 else "up" if i == n - 1 else "move")
            for i, y in enumerate(ys)]


def run(session, events):
    pose = None
    for e in events:
        pose = session.apply(e) or pose
    return pose


def test_rest_pose_has_no_rotations(ch):
    assert PosingSession(ch).pose().rotations is None


def test_jaw_stroke_turns_the_jaw_on_its_arc_and_carries_the_lower_lip(ch):
    s = PosingSession(ch)
    h = ch.setup.hinges[0]
    assert h.joint == "jaw"
    pose = run(s, jaw_stroke())
    names = list(ch.rig.joint_names)
    j = names.index("jaw")
    rest = ch.rig.rest_positions
    assert pose.rotations is not None and pose.rotations.shape == (len(names), 4)
    q = pose.rotations[j]
    angle = 2 * np.arctan2(np.linalg.norm(q[:3]), q[3])
    assert np.degrees(angle) > 2.0                              # the jaw opened
    np.testing.assert_allclose(q[:3] / np.linalg.norm(q[:3]), h.axis, atol=1e-12)
    # on the arc: the same distance from the pivot, turned by the rotation
    r = quaternion.to_matrix(q)
    np.testing.assert_allclose(pose.positions[j], h.pivot + r @ (rest[j] - h.pivot), atol=1e-12)
    assert pose.positions[j, 1] < rest[j, 1] and pose.positions[j, 2] < rest[j, 2]   # down and back
    for name in h.carries:                                      # the lower lip rides on the jaw
        k = names.index(name)
        np.testing.assert_array_equal(pose.rotations[k], q)
        np.testing.assert_allclose(pose.positions[k], h.pivot + r @ (rest[k] - h.pivot), atol=1e-12)
    upper = names.index("lip_upper_mid")
    np.testing.assert_array_equal(pose.rotations[upper], [0, 0, 0, 1])
    np.testing.assert_array_equal(pose.positions[upper], rest[upper])


def test_the_side_canvas_drives_the_same_hinge(ch):
    pose = run(PosingSession(ch), jaw_stroke("jaw_side", y1=0.05))
    assert pose.rotations is not None


def test_hinge_angle_stays_within_its_limits(ch):
    s = PosingSession(ch)
    lo, hi = s.hinges[0].limits
    assert np.degrees(hi) <= 28.0 and lo < 0 < hi
    pose = run(s, jaw_stroke(y1=0.0))
    q = pose.rotations[ch.rig.index("jaw")]
    assert 2 * np.arctan2(np.linalg.norm(q[:3]), q[3]) <= hi + 1e-12
    pose = run(s, jaw_stroke(y1=1.0))                            # closing past rest: the low limit
    q = pose.rotations[ch.rig.index("jaw")]
    assert -2 * np.arctan2(np.linalg.norm(q[:3]), q[3]) >= lo - 1e-12


def test_hinges_off_is_the_papers_translation(ch):
    pose = run(PosingSession(ch, SessionOptions(hinges=False, reach=False)), jaw_stroke())
    assert pose.rotations is None
    assert pose.positions[ch.rig.index("jaw"), 1] < ch.rig.rest_positions[ch.rig.index("jaw"), 1]
