"""Browser pointer events -> stroke samples."""
from __future__ import annotations

import pytest

from core.events import StrokeSample
from devices.browser import BrowserSource
from devices.errors import BrowserEventError


def _msg(typ, **kw):
    d = {"type": typ, "pointerId": 7, "pointerType": "pen", "timeStamp": 1000.0, "x": 0.5, "y": 0.5,
         "pressure": 0.4, "surface": "canvas", "canvas": "mouth"}
    d.update(kw)
    return d


def test_a_pen_stroke_with_coalesced_moves():
    src = BrowserSource()
    assert src.feed(_msg("pointermove")) == []                     # hover
    [down] = src.feed(_msg("pointerdown", tiltX=10, tiltY=-5))
    moves = src.feed(_msg("pointermove", canvas="ignored", coalesced=[
        {"x": 0.6, "y": 0.5, "pressure": 0.5, "timeStamp": 1004.0},
        {"x": 0.7, "y": 0.4, "pressure": 0.6, "timeStamp": 1008.0}]))
    [up] = src.feed(_msg("pointerup", timeStamp=1010.0))
    assert isinstance(down, StrokeSample) and down.phase == "down" and down.t == 1.0
    assert (down.canvas, down.tilt_x, down.tilt_y, down.pressure) == ("mouth", 10.0, -5.0, 0.4)
    assert [(m.x, m.y, m.pressure, m.t, m.canvas) for m in moves] == [
        (0.6, 0.5, 0.5, 1.004, "mouth"), (0.7, 0.4, 0.6, 1.008, "mouth")]
    assert up.phase == "up" and {down.stroke, up.stroke} == {1}
    assert len(src.poll()) == 4 and src.poll() == []
    [d2] = src.feed(_msg("pointerdown", pointerType="mouse", pressure=0.5))
    assert d2.stroke == 2 and d2.pressure == 1.0                   # a mouse draws at full pressure


def test_mesh_rays_and_cancel():
    src = BrowserSource()
    [d] = src.feed(_msg("pointerdown", surface="mesh", origin=[0, 0, 1], direction=[0, 0, -1]))
    [m] = src.feed(_msg("pointermove", origin=[0.1, 0, 1], direction=[0, 0, -1]))
    [c] = src.feed(_msg("pointercancel"))
    assert d.surface == "mesh" and m.origin == (0.1, 0.0, 1.0) and c.phase == "cancel"


@pytest.mark.parametrize("msg,field", [
    (_msg("pointerdown", pressure=3.0), "pressure"),
    (_msg("pointerdown", x="a"), "x"),
    (_msg("pointerdown", tiltX=200), "tiltX"),
    (_msg("pointerdown", timeStamp=None), "timeStamp"),
    (_msg("pointerhop"), "type"),
    (_msg("pointerdown", pointerType="stylus"), "pointerType"),
    (_msg("pointerdown", surface="canvas", canvas=None), "canvas"),
])
def test_bad_messages_name_the_field(msg, field):
    with pytest.raises(BrowserEventError) as e:
        BrowserSource().feed(msg)
    assert e.value.field == field


def test_bad_coalesced_sample_names_its_index():
    src = BrowserSource()
    src.feed(_msg("pointerdown"))
    with pytest.raises(BrowserEventError) as e:
        src.feed(_msg("pointermove", coalesced=[{"x": 0.1, "y": 0.1, "timeStamp": 1}, {"x": 9, "y": 0.1, "timeStamp": 2}]))
    assert e.value.field == "coalesced[1].x"
