"""ARKit's 52 curves from a pose (core/blendshapes.py): the documented rules on the default head,
and the ``blend/`` frame that carries them (service/protocol.py)."""
from __future__ import annotations

import numpy as np
import pytest

from core.blendshapes import ARKIT_NAMES, BlendRig


def _moved(c, joint_moves):
    p = c.rig.rest_positions.copy()
    for joint, (axis, fraction) in joint_moves.items():
        region = next(r for r in c.setup.regions if joint in r.joints)
        p[c.rig.index(joint), axis] += fraction * region.displacement[axis]
    return p


def test_52_names_zero_at_rest(default_character):
    assert len(ARKIT_NAMES) == 52 == len(set(ARKIT_NAMES))
    b = BlendRig(default_character)
    assert np.array_equal(b.curves(default_character.rig.rest_positions), np.zeros(52))
    assert "jawOpen" in b.driven and "tongueOut" not in b.driven


def _jaw_turned(c, degrees):
    """Rest positions with the jaw joint turned about its hinge (positive: opening)."""
    from scipy.spatial.transform import Rotation
    h = c.setup.hinges[0]
    p = c.rig.rest_positions.copy()
    j = c.rig.index(h.joint)
    p[j] = h.pivot + Rotation.from_rotvec(np.radians(degrees) * h.axis).apply(p[j] - h.pivot)
    return p


@pytest.mark.parametrize("degrees, value", [(14.0, 0.5), (28.0, 1.0), (40.0, 1.0), (-4.0, 0.0)])
def test_a_hinged_jaw_opens_by_its_turn(default_character, degrees, value):
    """The default's jaw turns about its hinge (opening limit 28°): jawOpen is the turn over it."""
    named = BlendRig(default_character).named(_jaw_turned(default_character, degrees))
    assert named["jawOpen"] == pytest.approx(value, abs=1e-9)


def test_an_unhinged_jaw_opens_by_its_drop(default_character):
    import dataclasses
    c = dataclasses.replace(default_character, setup=dataclasses.replace(default_character.setup, hinges=()))
    assert BlendRig(c).named(_moved(c, {"jaw": (1, -0.5)}))["jawOpen"] == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("moves, curve, value", [
    ({"jaw": (0, 0.25)}, "jawLeft", 0.25),
    ({"mouth_corner_l": (1, 0.8)}, "mouthSmileLeft", 0.8),
    ({"mouth_corner_r": (1, -0.3)}, "mouthFrownRight", 0.3),
    ({"mouth_corner_l": (0, 0.4)}, "mouthStretchLeft", 0.4),
    ({"brow_l_inner": (1, 0.6), "brow_r_inner": (1, 0.2)}, "browInnerUp", 0.4),
    ({"brow_r_outer": (1, 0.7)}, "browOuterUpRight", 0.7),
    ({"lid_l_inner": (1, -0.9), "lid_l_mid": (1, -0.9), "lid_l_outer": (1, -0.9)}, "eyeBlinkLeft", 0.9),
    ({"cheek_r_inner": (1, 0.5), "cheek_r_outer": (1, 0.5)}, "cheekSquintRight", 0.5),
    ({"mouth_corner_l": (1, 3.0)}, "mouthSmileLeft", 1.0),       # clipped
])
def test_each_rule_reads_its_joints(default_character, moves, curve, value):
    named = BlendRig(default_character).named(_moved(default_character, moves))
    assert named[curve] == pytest.approx(value, abs=1e-9)
    assert all(0.0 <= v <= 1.0 for v in named.values())


def test_left_and_right_swap_under_the_mirror(default_character):
    c = default_character
    left = BlendRig(c).named(_moved(c, {"mouth_corner_l": (1, 0.6), "brow_l_outer": (1, 0.3)}))
    right = BlendRig(c).named(_moved(c, {"mouth_corner_r": (1, 0.6), "brow_r_outer": (1, 0.3)}))
    for name, v in left.items():
        twin = name.replace("Left", "#").replace("Right", "Left").replace("#", "Right")
        assert right[twin] == pytest.approx(v, abs=1e-9), name


def test_the_blend_frame_round_trips(default_character):
    from service.protocol import BlendFrame, ProtocolError, decode_update
    curves = BlendRig(default_character).curves(_jaw_turned(default_character, 14.0))
    frames = BlendFrame("default", 7, 3, 1.25, 99.0, curves).encode()
    assert frames[0] == b"blend/default" and len(frames[2]) == 52 * 4
    got = decode_update(frames)
    assert (got.type, got.seq, got.epoch, got.t) == ("blend", 7, 3, 1.25)
    assert got.named["jawOpen"] == pytest.approx(0.5, abs=1e-7)
    with pytest.raises(ProtocolError, match="curves"):
        decode_update(frames[:2] + [frames[2][:-4]])


def test_the_compiled_curves_are_the_numpy_rules(default_character, lee_perry_smith_path):
    from characters.autorig import lee_perry_smith_character
    rng = np.random.default_rng(7)
    for c in (default_character, lee_perry_smith_character(lee_perry_smith_path)):
        b = BlendRig(c)
        scale = float(np.ptp(c.rig.rest_positions, axis=0).max()) * 0.05
        for _ in range(300):
            p = c.rig.rest_positions + rng.normal(0, scale, c.rig.rest_positions.shape)
            assert np.abs(b.curves(p) - b.curves_numpy(p)).max() <= 1e-12
        assert np.array_equal(b.curves(c.rig.rest_positions), np.zeros(52))
        assert not np.signbit(b.curves(c.rig.rest_positions)).any()
