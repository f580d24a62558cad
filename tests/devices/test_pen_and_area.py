"""Pen reports -> strokes, tablet area -> canvas layout, layout strokes -> canvas strokes."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse

from core.character import Canvas, Character, Region, Rig, Setup
from devices.area import AreaMapping, LayoutResolver, parse_area
from devices.errors import DeviceError
from devices.pen import PenReport, PenStroker


def _stroker():
    return PenStroker(AreaMapping((0, 1000), (0, 1000)), source="tab", character="bob")


def test_tip_down_move_up_makes_one_stroke():
    s = _stroker()
    out = [s.feed(PenReport(100, 900, 0.0, False, True), 0.0),            # hover: nothing
           s.feed(PenReport(100, 900, 0.5, True, True), 0.01),
           s.feed(PenReport(200, 800, 0.7, True, True), 0.02),
           s.feed(PenReport(300, 700, 0.1, False, True), 0.03)]
    assert out[0] is None
    assert [e.phase for e in out[1:]] == ["down", "move", "up"]
    assert {e.stroke for e in out[1:]} == {1}
    assert (out[1].x, out[1].y) == (0.1, pytest.approx(0.1))              # y flipped: up is up
    assert [e.pressure for e in out[1:]] == [0.5, 0.7, 0.0]
    assert all(e.layout and e.surface == "canvas" and e.source == "tab" and e.character == "bob"
               for e in out[1:])


@pytest.mark.parametrize("how", ["proximity-out", "hover-out"])
def test_leaving_proximity_ends_the_stroke_at_the_last_position(how):
    s = _stroker()
    s.feed(PenReport(100, 100, 0.5, True, True), 0.0)
    s.feed(PenReport(150, 100, 0.5, True, True), 0.1)
    end = s.feed(PenReport(0, 0, 0.0, False, False), 0.2)
    assert end.phase == "up" and end.x == pytest.approx(0.15) and end.stroke == 1
    nxt = s.feed(PenReport(10, 10, 0.5, True, True), 0.3)
    assert nxt.phase == "down" and nxt.stroke == 2
    assert s.finish(0.4).phase == "cancel" and s.finish(0.5) is None


def test_area_mapping_full_sub_area_and_aspect():
    full = AreaMapping((0, 15200), (0, 9500))
    assert full(0, 9500) == (0.0, 0.0) and full(15200, 0) == (1.0, 1.0)
    assert full(7600, 4750) == (0.5, 0.5)
    sub = AreaMapping((0, 15200), (0, 9500), area=(0.0, 0.0, 0.5, 0.5))   # keeps aspect: square
    x0, y0, x1, y1 = sub.rect
    assert (x1 - x0) == pytest.approx(y1 - y0) == 4750
    assert sub(-500, 99999) == (0.0, 0.0)                                  # clamped to the edge
    stretched = AreaMapping((0, 15200), (0, 9500), area=(0, 0, 0.5, 0.5), keep_aspect=False)
    assert stretched.rect == (0.0, 0.0, 7600.0, 4750.0)
    assert parse_area("0,0,0.5,0.5") == (0.0, 0.0, 0.5, 0.5)
    with pytest.raises(DeviceError, match="x0,y0,x1,y1"):
        parse_area("0,1")
    with pytest.raises(DeviceError, match="sub-area"):
        AreaMapping((0, 1), (0, 1), area=(0.5, 0, 0.2, 1))
    with pytest.raises(DeviceError, match="empty range"):
        AreaMapping((5, 5), (0, 1))


def _setup():
    rig = Rig.from_positions(["a", "b"], [-1, 0], [[0, 0, 0], [1, 0, 0]])
    setup = Setup("s", (Region("r", ("a", "b")),),
                  (Canvas("left", "r", (0.0, 0.0, 0.4, 1.0)), Canvas("right", "r", (0.6, 0.0, 1.0, 1.0))))
    Character("c", np.eye(3), [[0, 1, 2]], rig, scipy.sparse.csr_matrix(np.tile([1.0, 0.0], (3, 1))), setup)
    return setup


def test_layout_resolver_gives_the_whole_stroke_to_the_pen_down_canvas():
    s = _stroker()
    res = LayoutResolver(_setup())
    a = res.feed(s.feed(PenReport(200, 500, 0.5, True, True), 0))       # layout (0.2, 0.5): left
    b = res.feed(s.feed(PenReport(700, 500, 0.5, True, True), 1))       # crosses into "right"
    assert (a.canvas, b.canvas) == ("left", "left") and not a.layout
    assert a.x == pytest.approx(0.5) and b.x == pytest.approx(1.75)
    res.feed(s.feed(PenReport(700, 500, 0.0, False, True), 2))
    c = res.feed(s.feed(PenReport(420, 500, 0.5, True, True), 3))       # 0.02 off "left": snapped
    assert c.canvas == "left"
    res.feed(s.feed(PenReport(0, 0, 0.0, False, False), 4))
    assert res.feed(s.feed(PenReport(500, 500, 0.5, True, True), 5)) is None   # the gap
    assert res.feed(s.feed(PenReport(550, 500, 0.5, True, True), 6)) is None   # whole stroke dropped
    assert res.dropped_strokes == 1
