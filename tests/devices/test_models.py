"""The tablet matching table is data; every entry must be usable."""
from __future__ import annotations

import json

import pytest

from devices.errors import DeviceError, ReportError
from devices.hid.choose import capture_parser
from devices.hid.models import load_table, match, models
from devices.hid.parsers import PARSERS


def test_every_table_entry_builds_its_parser():
    ms = models()
    assert len(ms) >= 10
    names = {m.parser for m in ms}
    assert {"graphire", "intuos10", "intuos3"} <= names
    for m in ms:
        p = m.make_parser()
        assert p.x_range == (0, m.x_max) and p.y_range == (0, m.y_max)
        assert m.report_length >= PARSERS[m.parser].report_length or m.parser == "intuos3"
        built = type(p).build(x=m.x_max, y=m.y_max, pressure=m.pressure_max, tip=True)
        r = p.parse(built)
        assert (r.x, r.y, r.pressure, r.tip) == (m.x_max, m.y_max, 1.0, True), m.name
    assert match(0x056A, 0x037A).init_feature == bytes([2, 2])          # CTL-472 leaves mouse mode
    assert match(0x056A, 0x0374).parser == "intuos3"
    assert match(0x056A, 0x0374, report_length=10) is None
    assert match(0x1234, 0x5678) is None


def test_unknown_devices_need_a_descriptor():
    with pytest.raises(ReportError, match="1234:5678"):
        capture_parser(0x1234, 0x5678, None, [])


@pytest.mark.parametrize("entry,message", [
    ({"vid": "zz"}, "models[0].vid: expected 4 hex digits"),
    ({"parser": "nope"}, "models[0].parser: unknown parser 'nope'"),
    ({"x_max": 0}, "models[0].x_max: expected a positive integer"),
    ({"init_feature": "0g"}, "models[0].init_feature: not hex"),
])
def test_bad_table_entries_are_named(tmp_path, entry, message):
    good = {"name": "t", "vid": "056a", "pid": "0001", "parser": "graphire", "report_length": 8,
            "x_max": 10, "y_max": 10, "pressure_max": 255, "init_feature": None}
    p = tmp_path / "tablets.json"
    p.write_text(json.dumps({"models": [{**good, **entry}]}))
    with pytest.raises(DeviceError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_table(p)
    p.write_text(json.dumps({"models": [good, good]}))
    with pytest.raises(DeviceError, match="duplicate"):
        load_table(p)
