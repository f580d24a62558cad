"""Undo / redo (core/history.py): every action one step, undone bit-exactly, replayed alike."""
from __future__ import annotations

import json

import numpy as np
import pytest

from core.errors import CoreError, EventError
from core.events import event_from_dict
from core.history import History
from core.posing import PosingSession


def _stroke(canvas, stroke, t0, bend=0.3, n=12, source="pen"):
    out = []
    for i in range(n):
        u = i / (n - 1)
        out.append({"kind": "sample", "t": t0 + 0.01 * i, "stroke": stroke, "source": source,
                    "phase": "down" if i == 0 else "up" if i == n - 1 else "move", "surface": "canvas",
                    "canvas": canvas, "x": 0.1 + 0.8 * u, "y": 0.5 + bend * np.sin(np.pi * u)})
    return out


def _cmd(command, t=9.0, **args):
    return {"kind": "command", "t": t, "command": command, "source": "pen", **args}


def _apply(session, events):
    for d in events:
        session.apply(event_from_dict(d))
    return session.positions


@pytest.fixture
def session(default_character):
    return PosingSession(default_character)


def test_undo_restores_each_step_exactly_and_redo_reapplies(session):
    rest = session.positions
    after = [_apply(session, _stroke("brow_l", 1, 0.0))]
    after.append(_apply(session, _stroke("brow_l", 2, 1.0, bend=-0.2)))   # a redraw of the same curve
    after.append(_apply(session, [_cmd("set_displacement", region="brow_l", d=[0.02, 0.02, 0.01])]))
    after.append(_apply(session, [_cmd("mirror_region", region="brow_l")]))
    assert not np.array_equal(after[3], after[2])                 # brow_r got brow_l's mirror
    for want in [after[2], after[1], after[0], rest]:
        pose = session.apply(event_from_dict(_cmd("undo")))
        assert np.array_equal(session.positions, want) and np.array_equal(pose.positions, want)
    with pytest.raises(CoreError, match="nothing to undo"):
        session.apply(event_from_dict(_cmd("undo")))
    for want in after:
        session.apply(event_from_dict(_cmd("redo")))
        assert np.array_equal(session.positions, want)
    with pytest.raises(CoreError, match="nothing to redo"):
        session.apply(event_from_dict(_cmd("redo")))


def test_undo_of_a_command_restores_d_and_the_canvas_map(session, default_character):
    _apply(session, _stroke("brow_l", 1, 0.0))
    before_state, before = session.state(), session.positions
    _apply(session, [_cmd("set_displacement", region="brow_l", d=[0.03, 0.0, 0.0])])
    session.apply(event_from_dict(_cmd("undo")))
    assert session.state() == before_state and np.array_equal(session.positions, before)
    # the canvas map of the old d is the one in use again: a new stroke poses as without the change
    fresh = PosingSession(default_character)
    _apply(fresh, _stroke("brow_l", 1, 0.0))
    a = _apply(session, _stroke("brow_l", 7, 5.0, bend=0.1))
    b = _apply(fresh, _stroke("brow_l", 7, 5.0, bend=0.1))
    assert np.array_equal(a, b)


def test_what_is_not_a_step(session):
    rest = session.positions
    _apply(session, [_cmd("save_pose", name="p"), _cmd("set_key", time=0.0)])
    events = _stroke("brow_l", 1, 0.0)
    _apply(session, events[:5] + [{**events[5], "phase": "cancel"}])      # a cancelled stroke
    with pytest.raises(CoreError):                                       # a refused stroke
        _apply(session, [{**events[0], "stroke": 2}, {**events[0], "stroke": 2, "phase": "up"}])
    assert np.array_equal(session.positions, rest)
    with pytest.raises(CoreError, match="nothing to undo"):
        session.apply(event_from_dict(_cmd("undo")))


def test_a_new_action_drops_the_redo_steps_and_history_is_bounded(default_character):
    session = PosingSession(default_character)
    session.history = History(limit=3)
    for k in range(5):
        _apply(session, _stroke("brow_l", k + 1, float(k), bend=0.05 * (k + 1)))
    for _ in range(3):                                   # the last three strokes: kept
        session.apply(event_from_dict(_cmd("undo")))
    with pytest.raises(CoreError, match="nothing to undo"):
        session.apply(event_from_dict(_cmd("undo")))
    session.apply(event_from_dict(_cmd("redo")))
    _apply(session, [_cmd("clear_region", region="brow_l")])   # a new action: no redo left
    with pytest.raises(CoreError, match="nothing to redo"):
        session.apply(event_from_dict(_cmd("redo")))
    with pytest.raises(ValueError, match="limit"):
        History(limit=0)


def test_apply_state_command_is_validated_and_undoable(session, default_character):
    _apply(session, _stroke("brow_l", 1, 0.0))
    state = session.state(["brow_l"])
    other = PosingSession(default_character)
    rest = other.positions
    _apply(other, [_cmd("apply_state", state=state)])
    assert np.array_equal(other.positions, session.positions)
    other.apply(event_from_dict(_cmd("undo")))
    assert np.array_equal(other.positions, rest)
    with pytest.raises(EventError, match="state"):
        event_from_dict(_cmd("apply_state", state={"regions": "all"}))
    with pytest.raises(CoreError, match="nowhere"):
        other.apply(event_from_dict(_cmd("apply_state", state={"regions": {"nowhere": {"surface": None}}})))


def test_replayed_twice_gives_the_same_bytes(default_character):
    events = (_stroke("brow_l", 1, 0.0) + _stroke("lip_upper", 2, 1.0) + [_cmd("undo", t=2.0)]
              + _stroke("brow_r", 3, 3.0) + [_cmd("undo", t=4.0), _cmd("undo", t=4.0), _cmd("redo", t=4.0),
                                              _cmd("mirror_region", t=4.0, region="brow_l"), _cmd("undo", t=4.0)])
    events = [json.loads(json.dumps(e)) for e in events]      # through the JSON-lines form

    def play():
        s = PosingSession(default_character)
        out = []
        for d in events:
            pose = s.apply(event_from_dict(d))
            if pose is not None:
                out.append(np.asarray(pose.positions, "<f4").tobytes())
        return b"".join(out), s.positions

    a, pa = play()
    b, pb = play()
    assert a == b and np.array_equal(pa, pb)
    rest = PosingSession(default_character).positions
    s = PosingSession(default_character)
    _apply(s, _stroke("brow_l", 1, 0.0))
    assert np.array_equal(pa, s.positions) and not np.array_equal(pa, rest)


def test_a_gesture_is_one_step(session):
    """Commands of one source sharing a ``group`` (one drag, one slider move) are one undo step;
    another group, another source's step or an undo starts a new one."""
    after_stroke = _apply(session, _stroke("brow_l", 1, 0.0))
    drag = [_cmd("move_edit_point", t=1.0 + 0.01 * i, region="brow_l", index=1, x=0.5, y=0.5 + 0.03 * i,
                 group="g1") for i in range(10)]
    after_drag = _apply(session, drag)
    assert len(session.history._undo) == 2                          # the stroke, the whole drag
    slide = [_cmd("set_displacement", t=2.0 + 0.01 * i, region="brow_l", d=[0.01 * (i + 1)] * 3, group="g2")
             for i in range(5)]
    _apply(session, slide)
    assert len(session.history._undo) == 3
    session.apply(event_from_dict(_cmd("undo", t=3.0)))
    assert np.array_equal(session.positions, after_drag)
    session.apply(event_from_dict(_cmd("undo", t=3.1)))
    assert np.array_equal(session.positions, after_stroke)
    # The same group from another source, or after an undo, is a step of its own.
    _apply(session, [dict(drag[0], t=4.0), dict(drag[1], t=4.1, source="other")])
    assert len(session.history._undo) == 3
    assert event_from_dict(drag[0]).args["group"] == "g1"
    with pytest.raises(EventError, match="group"):
        event_from_dict(_cmd("move_edit_point", region="brow_l", index=1, x=0.5, y=0.5, group=7))
