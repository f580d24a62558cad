"""Sessions played onto other characters (recordings/session.py): mesh and billboard strokes are
world rays of the character they were drawn on, so they are retargeted through the pose state
or refused. Uses the Lee Perry-Smith head scan (CC-BY 3.0, shared/assets/lee-perry-smith)."""
from dataclasses import replace

import numpy as np
import pytest

from recordings.importers import import_file
from recordings.session import SessionError, check_world_strokes, play, world_strokes

DEMO = "sketchx/data/demo_session.jsonl"


@pytest.fixture(scope="module")
def lps(lee_perry_smith_path):
    from characters.autorig import lee_perry_smith_character
    return lee_perry_smith_character(lee_perry_smith_path)


@pytest.fixture(scope="module")
def demo_events():
    from tests.conftest import ROOT
    return import_file(ROOT / DEMO).events


def _moved(take, character):
    """(J,) largest distance of each joint from its rest over the take, in units of the model size."""
    return np.linalg.norm(take.positions - character.rig.rest_positions, axis=2).max(axis=0) / character.scale


def test_world_strokes_of_another_head_are_retargeted_not_cast(lps, demo_events, default_character):
    """The default head's mesh rays cast straight at the Lee Perry-Smith head drive its mouth
    corners about 1.7 units into the head; played on the default head and carried over by pose
    state, every joint stays near where the default session put it."""
    assert [s[2] for s in world_strokes(demo_events)] == ["mesh", "mesh", "billboard", "billboard"]
    corners = [lps.rig.joint_names.index(n) for n in ("mouth_corner_r", "mouth_corner_l")]
    from core.posing import PosingSession, SessionOptions
    # the paper's method as written (no reach limits: core/reach.py would bound the damage)
    cast = play(demo_events, lps, session=PosingSession(lps, SessionOptions(reach=False)))
    assert _moved(cast, lps)[corners].min() > 0.1             # the defect this module prevents
    assert (cast.positions[-1, corners, 2] < lps.rig.rest_positions[corners, 2] - 1.0).all()
    retargeted = play(demo_events, lps, drawn_on=default_character)
    on_default = play(demo_events, default_character)
    assert retargeted.result.rejected == on_default.result.rejected == 0
    assert retargeted.result.poses == on_default.result.poses
    moved, moved_default = _moved(retargeted, lps), _moved(on_default, default_character)
    assert moved.max() < 0.08
    # the corners only follow the jaw's turn (a few millimetres at most), not cast (> 0.1)
    assert moved[corners].max() < 0.02 and moved_default[corners].max() < 0.02
    assert np.flatnonzero(moved > 1e-9).tolist() == np.flatnonzero(moved_default > 1e-9).tolist()


def test_world_strokes_of_an_unknown_character_are_refused_by_name(demo_events):
    events = [(rt, replace(ev, character="bob")) for rt, ev in demo_events]
    with pytest.raises(SessionError) as e:
        check_world_strokes(events, "bob", "lee-perry-smith")
    msg = str(e.value)
    assert "4 mesh/billboard stroke(s)" in msg and "'bob'" in msg and "--drawn-on" in msg
    assert "stroke 7 (mesh, source 'demo-mouse', t 2.804 s)" in msg
    assert "stroke 11 (billboard" in msg
    canvas_only = [(rt, ev) for rt, ev in events if getattr(ev, "surface", None) == "canvas"]
    check_world_strokes(canvas_only, "bob", "lee-perry-smith")     # canvas strokes mean the same anywhere


def test_take_samples_the_pose_stream_held_between_poses(default_character, demo_events):
    take = play(demo_events, default_character)
    rest = default_character.rig.rest_positions
    times, frames = take.sampled(10, rest)
    assert times[0] == 0.0 and np.allclose(np.diff(times[:-1]), 0.1)
    assert times[-1] == pytest.approx(take.times[-1] - take.start)
    assert np.array_equal(frames[0], rest)                     # before the first pose: rest
    assert np.array_equal(frames[-1], take.positions[-1])      # the last pose is the last frame
    k = 20
    before = np.flatnonzero(take.times - take.start <= times[k])[-1]
    assert np.array_equal(frames[k], take.positions[before])
    with pytest.raises(SessionError, match="no keys"):
        take.animation(30)
