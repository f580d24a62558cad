"""The evdev decoding path, on synthetic frames and on a real evemu capture (MIT, Red Hat
evemu-devices)."""
from __future__ import annotations

import math

import pytest

from devices.errors import DeviceError
from devices.evdev_decode import (ABS_PRESSURE, ABS_TILT_X, ABS_X, ABS_Y, BTN_STYLUS, BTN_TOOL_PEN,
                                  BTN_TOOL_RUBBER, BTN_TOUCH, EV_ABS, EV_KEY, EV_SYN, SYN_DROPPED,
                                  SYN_REPORT, AbsInfo, EvdevPenDecoder, tilt_degrees)
from recordings.importers.evemu import read_evemu

INFO = {ABS_X: AbsInfo(0, 1000), ABS_Y: AbsInfo(0, 500), ABS_PRESSURE: AbsInfo(0, 2047),
        ABS_TILT_X: AbsInfo(-64, 63, 57)}


def _frame(dec, *events):
    out = None
    for e in events + ((EV_SYN, SYN_REPORT, 0),):
        out = dec.feed(*e)
    return out


def test_a_frame_per_syn_report():
    d = EvdevPenDecoder(INFO)
    assert d.feed(EV_ABS, ABS_X, 10) is None
    r = _frame(d, (EV_ABS, ABS_Y, 20), (EV_KEY, BTN_TOOL_PEN, 1))
    assert (r.x, r.y, r.in_range, r.tip, r.pressure) == (10, 20, True, False, 0.0)
    r = _frame(d, (EV_KEY, BTN_TOUCH, 1), (EV_ABS, ABS_PRESSURE, 2047), (EV_KEY, BTN_STYLUS, 1),
               (EV_ABS, ABS_TILT_X, 57))
    assert (r.tip, r.pressure, r.barrel) == (True, 1.0, 1)
    assert r.tilt_x == pytest.approx(math.degrees(1.0))
    r = _frame(d, (EV_KEY, BTN_TOOL_PEN, 0))
    assert not r.in_range
    r = _frame(d, (EV_KEY, BTN_TOOL_RUBBER, 1))
    assert r.eraser and r.in_range


def test_events_after_syn_dropped_are_discarded_until_the_next_report():
    d = EvdevPenDecoder(INFO)
    _frame(d, (EV_KEY, BTN_TOOL_PEN, 1), (EV_ABS, ABS_X, 5))
    assert d.feed(EV_SYN, SYN_DROPPED, 0) is None
    d.feed(EV_ABS, ABS_X, 999)
    assert d.feed(EV_SYN, SYN_REPORT, 0) is None
    assert _frame(d, (EV_ABS, ABS_Y, 1)).x == 5


def test_tilt_conventions_and_missing_axes():
    assert tilt_degrees(64, AbsInfo(0, 127)) == 0.0
    assert tilt_degrees(100, None) == 90.0
    assert tilt_degrees(-30, AbsInfo(-64, 63)) == -30.0
    with pytest.raises(DeviceError, match="ABS_Y"):
        EvdevPenDecoder({ABS_X: AbsInfo(0, 1)})


def test_cintiq_capture_decodes_inside_its_axis_ranges(shared_assets):
    rec = read_evemu(shared_assets / "tablets/evemu/Wacom-Cintiq-13HD-touch-Pen.events")
    assert rec.name == "Wacom Cintiq 13HD touch Pen" and (rec.vid, rec.pid) == (0x056A, 0x0333)
    assert rec.absinfo[ABS_X] == AbsInfo(400, 59152, 200)
    d = EvdevPenDecoder(rec.absinfo)
    frames = [r for _, t, c, v in rec.events if (r := d.feed(t, c, v)) is not None]
    assert len(frames) == 79
    near = [r for r in frames if r.in_range]
    assert all(400 <= r.x <= 59152 and 400 <= r.y <= 33448 for r in near)
    assert all(r.pressure == 0.0 for r in frames if not r.tip)
    assert any(r.tip and r.pressure > 0 for r in frames)
    assert all(-90 <= r.tilt_x <= 90 for r in frames)


class _FakeInputDevice:
    """python-evdev's InputDevice, replaying an evemu capture (readable pipe as its fd)."""

    def __init__(self, rec):
        import os
        from types import SimpleNamespace
        self.rec, self.name = rec, rec.name
        self._r, self._w = os.pipe()
        os.write(self._w, b"x")
        self.fd = self._r
        self.grabbed = False
        self._events = [SimpleNamespace(type=t, code=c, value=v, timestamp=lambda ts=ts: ts)
                        for ts, t, c, v in rec.events]
        self._info = SimpleNamespace

    def capabilities(self, absinfo=False):
        from types import SimpleNamespace
        return {EV_ABS: [(code, SimpleNamespace(min=a.minimum, max=a.maximum, resolution=a.resolution))
                         for code, a in self.rec.absinfo.items()]}

    def read(self):
        evs, self._events = self._events, []
        if not evs:
            raise BlockingIOError
        return iter(evs)

    def grab(self):
        self.grabbed = True

    def close(self):
        import os
        os.close(self._r)
        os.close(self._w)


def test_live_evdev_source_gives_the_importers_strokes(shared_assets, monkeypatch):
    from types import SimpleNamespace

    import devices.evdev_source as es
    from recordings.importers.evemu import import_evemu
    path = shared_assets / "tablets/evemu/Wacom-Cintiq-13HD-touch-Pen.events"
    rec = read_evemu(path)
    dev = _FakeInputDevice(rec)
    monkeypatch.setattr(es, "_evdev", lambda: SimpleNamespace(InputDevice=lambda p: dev))
    src = es.EvdevSource("/dev/input/event-fake", grab="1")
    assert dev.grabbed and src.describe()["x_range"] == [400, 59152]
    got = src.poll(0.1)
    expected, _, _ = import_evemu(path)
    strip = lambda e: {k: v for k, v in e.to_dict().items() if k != "source"}  # noqa: E731
    assert [strip(e) for e in got] == [strip(e) for _, e in expected]
    assert src.poll(0.0) == []                      # nothing more to read
    src.close()
    assert src.ended and src.poll() == []
