"""Faces that deform well: the standard expressions and the bundled session's canvas strokes
stay within the deformation targets (docs/method.md), and a jaw-open stroke parts the lips.

The Lee Perry-Smith head scan is CC-BY 3.0 (shared/assets/lee-perry-smith/LICENSE.txt).
"""
import numpy as np
import pytest
from scipy.spatial import cKDTree

from characters.expressions import EXPRESSIONS, pose_expression
from core.deformation import MeshGauge
from core.events import event_from_dict
from core.posing import PosingSession
from core.skinning import skin

MAX_STRETCH, P999_STRETCH = 4.0, 1.8


@pytest.fixture(scope="module")
def lee(lee_perry_smith_path):
    from characters.autorig import lee_perry_smith_character
    return lee_perry_smith_character(lee_perry_smith_path)


def check(gauge, ch, pose, what):
    m = gauge.measure(skin(ch, pose.positions, pose.rotations))
    assert m.flips == 0, what
    assert m.max_stretch <= MAX_STRETCH, (what, m.summary())
    assert m.stretch_percentile(99.9) <= P999_STRETCH, (what, m.summary())


def test_standard_expressions_on_the_default_head_stay_within_the_targets(default_character):
    ch = default_character
    gauge = MeshGauge(ch.vertices, ch.faces)
    session = PosingSession(ch)
    for name, expression in EXPRESSIONS.items():
        pose = pose_expression(session, expression)
        assert pose.changed, name                          # some region moved
        moved = np.abs(pose.positions - ch.rig.rest_positions).max()
        assert moved > 1e-3, name                          # the expression does something
        check(gauge, ch, pose, name)


def test_every_live_pose_of_the_demo_canvas_strokes_stays_within_the_targets(default_character):
    from sketchx.demo_session import load_demo_events
    ch = default_character
    gauge = MeshGauge(ch.vertices, ch.faces)
    session = PosingSession(ch)
    for d in load_demo_events():
        if d["kind"] == "sample" and d["surface"] != "canvas":
            continue
        pose = session.apply(event_from_dict(d))
        if pose is not None:
            check(gauge, ch, pose, d["t"])


def _lip_gap(ch, positions, rotations, upper, lower):
    v = skin(ch, positions, rotations)
    return float(np.linalg.norm(v[upper] - v[lower], axis=1).mean())


def test_jaw_open_parts_the_lips_of_lee_perry_smith(lee):
    """The lip vertices nearest the upper and lower lip joints (the scan has an open mouth
    slit): the jaw-open stroke turns the jaw, the lower lip rides on it, the gap grows."""
    ch = lee
    names = list(ch.rig.joint_names)
    tree = cKDTree(ch.vertices)
    rest = ch.rig.rest_positions
    upper = np.concatenate([tree.query(rest[names.index(n)], k=6)[1] for n in ("lip_upper_mid",)])
    lower = np.concatenate([tree.query(rest[names.index(n)], k=6)[1] for n in ("lip_lower_mid",)])
    session = PosingSession(ch)
    before = _lip_gap(ch, rest, None, upper, lower)
    pose = pose_expression(session, EXPRESSIONS["jaw open"])
    assert pose.rotations is not None
    after = _lip_gap(ch, pose.positions, pose.rotations, upper, lower)
    assert after > before + 0.1 * (before + 0.05 * ch.scale * 0.1)
    assert after > 1.3 * before
    gauge = MeshGauge(ch.vertices, ch.faces)
    check(gauge, ch, pose, "jaw open")


def test_makehuman_lids_close_over_the_eye_holes_and_the_demo_strokes_stay_within_the_targets(shared_assets):
    """The MakeHuman face's eyes are holes: a lid stroke's depth ray falls through them to the
    back of the socket. The canvas joints' depth is held within the region's reach too (it
    folded 94 triangles; the demo's brow stroke, cast past the brow's end, reached p99.9 2.02)."""
    from characters.expressions import expression_range
    from characters.makehuman import makehuman_face
    from sketchx.demo_session import load_demo_events
    ch = makehuman_face(shared_assets / "makehuman")
    gauge = MeshGauge(ch.vertices, ch.faces)
    session = PosingSession(ch)
    pose = pose_expression(session, EXPRESSIONS["lids closed"])
    check(gauge, ch, pose, "lids closed")
    assert expression_range(ch, pose)["lids down"] > 5.0          # the lids still come down
    session.reset()
    for d in load_demo_events():
        if d["kind"] == "sample" and d["surface"] != "canvas":
            continue
        pose = session.apply(event_from_dict(dict(d, character=ch.name)))
        if pose is not None:
            check(gauge, ch, pose, d["t"])
