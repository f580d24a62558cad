"""Real captures of 8 tablet models from the DIGImend project's tablet database (DIGImend/tablets,
shared/assets/tablets/digimend): every capture with tip contact gives plausible pen strokes
through ``recording import`` in both forms (hid-recorder text and ``--format usbhid-dump
--descriptor RD``) and through the live hidapi source fed the same reports; captures without
tip contact say so."""
from __future__ import annotations

import json

import pytest

from devices.hid.source import HidTabletSource
from recordings.importers import import_file
from recordings.importers.hid_recorder import read_hid_recording
from tests.devices.test_hid_source import Clock, FakeHidDevice

DIGIMEND = "tablets/digimend"
#: captures the README calls out as possibly without tip contact, that indeed have none
#: (checked by hand: no report has the tip bit, or -- Waltop -- only the second barrel
#: button's 0x03 with hover pressure)
NO_TIP = {"10moons_10x6__dumps_pen_buttons", "Huion_H58L__dumps_pen_buttons",
          "Huion_Kamvas_GT191__dumps_pen_buttons", "Waltop_PID_0052__dumps_pen_buttons",
          "XP-Pen_Deco_01__dumps_pen_buttons"} | {f"KYE_EasyPen_M406__dumps_pen_buttons{i}" for i in ("", 1, 2, 3, 4)}
#: the parser each model gets from its hid-recorder capture (vendor id known)
PARSER = {"10moons_10x6": "generic", "Huion_H58L": "uclogic-v1", "Huion_H610": "generic",
          "Huion_Kamvas_GT191": "uclogic-v2", "KYE_EasyPen_M406": "kye", "Waltop_PID_0052": "waltop",
          "XP-Pen_Deco_01": "generic", "XP-Pen_G430": "generic"}


def _manifest(shared_assets):
    return json.loads((shared_assets / DIGIMEND / "MANIFEST.json").read_text())


def _entries():
    # the parametrisation needs the names before the fixture runs: read them from the file
    # when present (the test skips through the fixture otherwise)
    from tests.conftest import SHARED
    if SHARED is None:
        return ["absent"]
    return [m["file"] for m in json.loads((SHARED / "assets" / DIGIMEND / "MANIFEST.json").read_text())]


def _entry(shared_assets, name):
    return next(m for m in _manifest(shared_assets) if m["file"] == name)


def _strokes(events):
    out = {}
    for _, e in events:
        out.setdefault(e.stroke, []).append(e)
    return out


def assert_plausible(events, *, pressure_varies=True):
    """Strokes that start with down, end with up/cancel, stay in [0, 1]^2, move, and (where
    the device measures it) press with varying pressure."""
    assert events, "no events"
    strokes = _strokes(events)
    for sid, ss in strokes.items():
        assert ss[0].phase == "down" and ss[-1].phase in ("up", "cancel"), sid
        assert all(s.phase == "move" for s in ss[1:-1]), sid
    xs = [e.x for _, e in events]
    ys = [e.y for _, e in events]
    assert all(0.0 <= v <= 1.0 for v in xs + ys)
    assert max(xs) - min(xs) > 1e-3 or max(ys) - min(ys) > 1e-3, "the pen never moves"
    down = [e.pressure for _, e in events if e.phase in ("down", "move")]
    assert all(0.0 <= p <= 1.0 for p in down)
    if pressure_varies:
        assert len(set(down)) > 3, f"pressure does not vary: {sorted(set(down))[:5]}"
    else:
        assert set(down) == {1.0}
    times = [rt for rt, _ in events]
    assert times == sorted(times) and times[0] >= 0.0


@pytest.mark.parametrize("name", _entries())
def test_capture_imports_in_both_forms(shared_assets, name):
    m = _entry(shared_assets, name)
    stem, model = name.removesuffix(".hidrec"), m["model"]
    base = shared_assets / DIGIMEND
    hid = import_file(base / name)
    dump = import_file(base / "raw" / m["dump"], "usbhid-dump", descriptor=base / "raw" / m["descriptor_source"])
    assert hid.stats["parser"] == PARSER[model]
    assert dump.stats["interface"] == m["interface"]
    assert dump.stats["reports"] == hid.stats["reports"] == m["reports"]
    if stem in NO_TIP:
        for imp in (hid, dump):
            assert imp.events == []
            assert imp.stats["empty_reason"].startswith("no tip contact in the capture")
        return
    kye = model.startswith("KYE")          # report 9 carries no pressure (not enabled)
    assert_plausible(hid.events, pressure_varies=not kye)
    if kye:
        assert any("report 9 only" in n for n in hid.stats["notes"])
    # the dump has no vendor id: the vendor protocol is decided from descriptor and data;
    # with the vendor id given it is the hid-recorder import exactly
    assert_plausible(dump.events, pressure_varies=not kye)
    same = import_file(base / "raw" / m["dump"], "usbhid-dump", descriptor=base / "raw" / m["descriptor_source"],
                       vid_pid=(int(m["vid"], 16), int(m["pid"], 16)))
    assert [e.to_dict() for _, e in same.events] == [e.to_dict() for _, e in hid.events]
    assert [rt for rt, _ in same.events] == pytest.approx([rt for rt, _ in hid.events], abs=1e-6)


class StringDevice(FakeHidDevice):
    """A fake hidapi device that also answers string descriptors (UC-Logic parameters)."""

    def __init__(self, reports, descriptor=b"", strings=None):
        super().__init__(reports, descriptor)
        self.strings = dict(strings or {})
        self.asked = []

    def get_indexed_string(self, i):
        self.asked.append(i)
        if i not in self.strings:
            raise OSError("string descriptor not found")
        return self.strings[i]


def _string(data: bytes) -> str:
    """A string descriptor's payload as hidapi returns it (UTF-16 decoded)."""
    return data.decode("utf-16-le", "surrogatepass")


#: Stand-ins for what the tablets' parameter strings would say: the ranges the descriptor
#: declares (H58L, string 100) and the largest values of the Kamvas captures (string 200).
H58L_S100 = _string((32000).to_bytes(2, "little") + (20000).to_bytes(2, "little") + b"\x00\x00"
                    + (2047).to_bytes(2, "little") + (5080).to_bytes(2, "little"))
GT191_S200 = _string((86952).to_bytes(3, "little") + (47738).to_bytes(3, "little") + (8191).to_bytes(2, "little")
                     + (5080).to_bytes(2, "little") + bytes(6))
@pytest.mark.parametrize("name", [n for n in _entries() if n.removesuffix(".hidrec") not in NO_TIP])
def test_live_source_fed_the_captured_reports_strokes_as_the_import(shared_assets, name):
    path = shared_assets / DIGIMEND / name
    rec = read_hid_recording(path)
    strings = {100: H58L_S100} if "H58L" in name else {200: GT191_S200} if "GT191" in name else {}
    dev = StringDevice([d for _, d in rec.reports], rec.descriptor, strings)
    src = HidTabletSource(device=dev, vid=rec.vid, pid=rec.pid, clock=Clock([0.0] + [t for t, _ in rec.reports]))
    got = []
    while dev.reports:
        got.extend((s.t, s) for s in src.poll())
    end = src.stroker.finish(rec.reports[-1][0])       # the input ends (as the importer does)
    got += [(end.t, end)] if end is not None else []
    imp = import_file(path)
    kye = "KYE" in name
    assert_plausible(got, pressure_varies=not kye)
    assert src.describe()["parser"] == PARSER[_entry(shared_assets, name)["model"]]
    assert len(_strokes(got)) == len(_strokes(imp.events))
    if kye:
        assert dev.features == [bytes([0x05, 0x12, 0x10, 0x11, 0x12, 0, 0, 0])]
    if "Huion" in name:
        assert 201 in dev.asked          # the UC-Logic initialisation reads the parameter strings
    if "GT191_" in name and "coords" in name:   # the parameters are this capture's maxima: same strokes
        assert [(e.phase, round(e.x, 9), round(e.y, 9), e.pressure) for _, e in got] == \
            [(e.phase, round(e.x, 9), round(e.y, 9), e.pressure) for _, e in imp.events]
