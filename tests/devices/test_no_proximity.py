"""Pens that report no proximity: tip contact alone starts and ends strokes.

The evdev case is read from ``tests/devices/data/huion-no-proximity.events``, an evemu file
written from the kernel's documented event sequence (its header says how); the HID case is
a hand-written report descriptor with tip switch and pressure but no in-range usage."""
from __future__ import annotations

from pathlib import Path

from devices.area import AreaMapping
from devices.evdev_decode import (ABS_PRESSURE, ABS_X, ABS_Y, BTN_TOOL_PEN, BTN_TOUCH, EV_ABS, EV_KEY,
                                  EV_SYN, SYN_REPORT, AbsInfo, EvdevPenDecoder)
from devices.hid.parsers import DescriptorParser
from devices.pen import PenStroker
from recordings.importers import import_file
from recordings.importers.evemu import read_evemu

CAPTURE = Path(__file__).with_name("data") / "huion-no-proximity.events"
INFO = {ABS_X: AbsInfo(0, 1000), ABS_Y: AbsInfo(0, 1000), ABS_PRESSURE: AbsInfo(0, 1023)}


def _phases(events):
    return [(e.stroke, e.phase) for _, e in events if e.phase != "move"]


def test_the_capture_declares_no_tool_codes():
    rec = read_evemu(CAPTURE)
    assert BTN_TOUCH in rec.key_codes and not any(0x140 <= k <= 0x147 for k in rec.key_codes)


def test_importing_a_capture_without_proximity_gives_its_strokes(default_character):
    imp = import_file(CAPTURE, character=default_character)
    assert imp.stats["strokes"] == 3 and imp.stats["proximity"] is False
    assert _phases(imp.events) == [(1, "down"), (1, "up"), (2, "down"), (2, "up"), (3, "down"), (3, "up")]
    assert len(imp.events) == 3 * 41  # 40 contact frames + the release, per stroke
    assert all(e.canvas for _, e in imp.events)  # resolved onto the default character's canvases
    # the pressure follows the capture (2000..5000 of 8191 while touching, 0 on release)
    downs = [e.pressure for _, e in imp.events if e.phase in ("down", "move")]
    assert 0.2 < min(downs) and max(downs) < 0.7


def test_without_capability_lines_the_decoder_decides_from_the_data(tmp_path):
    bare = tmp_path / "bare.events"
    bare.write_text("".join(l for l in CAPTURE.read_text().splitlines(True) if not l.startswith("B:")))
    imp = import_file(bare, "evemu")
    assert imp.stats["strokes"] == 3
    # a device that does report proximity keeps the old rule: no tool, no stroke
    d = EvdevPenDecoder(INFO, proximity=True)
    for e in ((EV_ABS, ABS_X, 5), (EV_KEY, BTN_TOUCH, 1), (EV_SYN, SYN_REPORT, 0)):
        r = d.feed(*e)
    assert not r.in_range


def test_auto_mode_switches_to_proximity_on_the_first_tool_event():
    d = EvdevPenDecoder(INFO)
    r = [d.feed(*e) for e in ((EV_KEY, BTN_TOUCH, 1), (EV_ABS, ABS_PRESSURE, 512), (EV_SYN, SYN_REPORT, 0))][-1]
    assert r.in_range and r.tip and abs(r.pressure - 0.5) < 0.01
    r = [d.feed(*e) for e in ((EV_KEY, BTN_TOUCH, 0), (EV_SYN, SYN_REPORT, 0))][-1]
    assert not r.in_range
    r = [d.feed(*e) for e in ((EV_KEY, BTN_TOOL_PEN, 1), (EV_SYN, SYN_REPORT, 0))][-1]
    assert d.proximity is True and r.in_range and not r.tip


# Digitizer pen: tip + barrel bits, X/Y 16 bit, pressure 16 bit; no In Range usage.
NO_RANGE_DESCRIPTOR = bytes([
    0x05, 0x0D, 0x09, 0x02, 0xA1, 0x01, 0x85, 0x07, 0x09, 0x20, 0xA1, 0x00,
    0x09, 0x42, 0x09, 0x44, 0x15, 0x00, 0x25, 0x01, 0x75, 0x01, 0x95, 0x02, 0x81, 0x02,
    0x95, 0x06, 0x81, 0x03,
    0x05, 0x01, 0x09, 0x30, 0x09, 0x31, 0x26, 0xFF, 0x7F, 0x75, 0x10, 0x95, 0x02, 0x81, 0x02,
    0x05, 0x0D, 0x09, 0x30, 0x26, 0xFF, 0x1F, 0x95, 0x01, 0x81, 0x02,
    0xC0, 0xC0])


def _report(x, y, p, tip):
    return bytes([0x07, 1 if tip else 0]) + x.to_bytes(2, "little") + y.to_bytes(2, "little") + p.to_bytes(2, "little")


def test_hid_layout_without_in_range_strokes_on_tip_contact():
    parser = DescriptorParser(NO_RANGE_DESCRIPTOR)
    assert "in_range" not in parser.roles and "tip" in parser.roles
    stroker = PenStroker(AreaMapping(parser.x_range, parser.y_range), source="hid:test")
    reports = [_report(1000, 1000, 0, False)] + [_report(1000 + 300 * i, 1000, 3000, True) for i in range(10)] \
        + [_report(4000, 1000, 0, False)] * 3 + [_report(9000 + 300 * i, 5000, 4000, True) for i in range(6)] \
        + [_report(11000, 5000, 0, False)]
    out = [s for i, r in enumerate(reports) if (s := stroker.feed(parser.parse(r), i * 0.005)) is not None]
    assert [(s.stroke, s.phase) for s in out if s.phase != "move"] == [(1, "down"), (1, "up"), (2, "down"), (2, "up")]
    assert len(out) == 10 + 1 + 6 + 1
