"""Vendor protocols (devices/hid/vendors) on their documented layouts: the UC-Logic v2 report
rearranged as hid-uclogic does, the parameter strings, the template descriptors, Waltop's byte
order decided from the data, and ``sketchx devices`` naming the family's parser."""
from __future__ import annotations

from devices.hid.descriptor import ReportDescriptor
from devices.hid.enumerate import list_tablets
from devices.hid.parsers import DescriptorParser
from devices.hid.vendors import for_capture, parser_name
from devices.hid.vendors.template import pen_descriptor
from devices.hid.vendors.uclogic import parse_v1_params, parse_v2_params, v1_fix, v2_fix
from devices.hid.vendors.waltop import _protocol
from devices.hid.vendors import Protocol


def _v2(x, y, p, tip=True, tx=0, ty=0, b1=None):
    return bytes([0x08, b1 if b1 is not None else 0x80 | tip, x & 0xFF, x >> 8 & 0xFF, y & 0xFF, y >> 8 & 0xFF,
                  p & 0xFF, p >> 8, x >> 16, y >> 16, tx & 0xFF, ty & 0xFF])


def test_uclogic_v2_report_decodes_through_the_template():
    parser = DescriptorParser(pen_descriptor(8, 100000, 60000, 8191, xy_bits=24, tilt=True), fix=v2_fix)
    assert parser.x_range == (0, 100000) and parser.report_length == 12
    r = parser.parse(_v2(86952, 47738, 4096, tx=20, ty=-30))
    assert (r.x, r.y, r.tip, r.in_range) == (86952, 47738, True, True)
    assert r.pressure == 4096 / 8191 and (r.tilt_x, r.tilt_y) == (20.0, 30.0)   # Y tilt flipped
    assert parser.parse(_v2(5, 5, 0, b1=0xE0)) is None       # a frame buttons sub-report
    assert parser.parse(_v2(5, 5, 0, b1=0xF1)) is None       # a dial sub-report
    assert not parser.parse(_v2(1, 2, 0, tip=False)).tip


def test_uclogic_parameter_strings():
    s200 = bytes([0x14, 0x03]) + (86952).to_bytes(3, "little") + (47738).to_bytes(3, "little") \
        + (8191).to_bytes(2, "little") + (5080).to_bytes(2, "little") + bytes(8)
    assert parse_v2_params(s200) == (86952, 47738, 8191, 5080)
    assert parse_v2_params(bytes([0x14, 3]) + "HUION 123".encode("utf-16-le")) is None   # only text
    assert parse_v2_params(s200[:12]) is None
    s100 = bytes([12, 3]) + (32000).to_bytes(2, "little") + (20000).to_bytes(2, "little") + bytes(2) \
        + (2047).to_bytes(2, "little") + (5080).to_bytes(2, "little")
    assert parse_v1_params(s100) == (32000, 20000, 2047, 5080)
    assert v1_fix(bytes([7, 0x81, 1, 2])) == bytes([7, 0xC1, 1, 2]) and v1_fix(b"\x09\x01") == b"\x09\x01"


def test_template_descriptor_layouts():
    d = ReportDescriptor(pen_descriptor(7, 32000, 20000, 2047))
    assert d.reports[("input", 7)].size == 8
    p = DescriptorParser(d)
    assert sorted(p.roles) == ["barrel", "barrel2", "in_range", "pressure", "tip", "x", "y"]


def _waltop_descriptor():
    # report 16 as Waltop lays it out: tip, barrel, invert, eraser, in range; X, Y, pressure LE16
    from devices.hid.vendors.template import GLOBAL, LOCAL, MAIN, item
    g = lambda t, v: item(GLOBAL, t, v)
    u = lambda v: item(LOCAL, 0, v)
    body = g(0, 0x0D) + u(2) + item(MAIN, 0xA, 1, size=1) + g(8, 16) + u(0x20) + item(MAIN, 0xA, 0, size=1)
    body += u(0x42) + u(0x44) + u(0x3C) + u(0x45) + u(0x32) + g(1, 0) + g(2, 1) + g(7, 1) + g(9, 5)
    body += item(MAIN, 8, 2, size=1) + g(9, 3) + item(MAIN, 8, 3, size=1)
    body += g(0, 1) + u(0x30) + u(0x31) + g(2, 12544) + g(7, 16) + g(9, 2) + item(MAIN, 8, 2, size=1)
    body += g(0, 0x0D) + u(0x30) + g(2, 1023) + g(9, 1) + item(MAIN, 8, 2, size=1)
    return body + item(MAIN, 0xC, size=0) + item(MAIN, 0xC, size=0)


def test_waltop_byte_order_from_the_data():
    desc = _waltop_descriptor()
    be = _protocol(desc, Protocol)
    p = DescriptorParser(be.descriptor, fix=be.fix, notes=be.notes)
    r = p.parse(bytes([16, 0x11, 0, 1, 0, 1, 0x02, 0x2E]))          # 02 2e big-endian: 558
    assert r.pressure == 558 / 1023 and "big-endian" in p.notes[0]
    assert p.parse(bytes([16, 0x13, 0, 1, 0, 1, 0x03, 0xFF])).tip is False   # second barrel
    le = _protocol(desc, Protocol)
    p = DescriptorParser(le.descriptor, fix=le.fix, notes=le.notes)
    assert p.parse(bytes([16, 0x11, 0, 1, 0, 1, 0x2E, 0x02])).pressure == 558 / 1023
    assert le.fix.big_endian is None and p.notes == []
    # without a vendor id the layout alone names the family
    assert for_capture(None, desc, []).name == "waltop"


def test_sketchx_devices_names_the_family_parser():
    devs = [{"path": b"/dev/hidraw-h", "vendor_id": 0x256C, "product_id": 0x006E, "interface_number": 0,
             "usage_page": 0xFF00, "usage": 1, "product_string": "Kamvas"},
            {"path": b"/dev/hidraw-k", "vendor_id": 0x0458, "product_id": 0x5005, "interface_number": 0,
             "usage_page": 0x0D, "usage": 2, "product_string": "EasyPen"}]
    found = list_tablets(devices=devs)
    assert [t.parser for t in found] == [parser_name(0x0458, 0x5005), parser_name(0x256C, 0x006E)]
    assert found[0].parser.startswith("kye") and found[1].parser.startswith("uclogic")


def _touch_descriptor():
    from devices.hid.vendors.template import GLOBAL, LOCAL, MAIN, item
    g = lambda t, v: item(GLOBAL, t, v)
    u = lambda v: item(LOCAL, 0, v)
    body = g(0, 0x0D) + u(0x04) + item(MAIN, 0xA, 1, size=1) + g(8, 3) + u(0x22) + item(MAIN, 0xA, 2, size=1)
    body += u(0x42) + g(1, 0) + g(2, 1) + g(7, 1) + g(9, 1) + item(MAIN, 8, 2, size=1)
    body += g(9, 7) + item(MAIN, 8, 3, size=1)
    body += g(0, 1) + u(0x30) + u(0x31) + g(2, 4095) + g(7, 16) + g(9, 2) + item(MAIN, 8, 2, size=1)
    return body + item(MAIN, 0xC, size=0) + item(MAIN, 0xC, size=0)


def test_touch_screen_reports_are_not_pen_reports():
    import pytest

    from devices.errors import ReportError
    with pytest.raises(ReportError, match="no pen usages"):
        DescriptorParser(_touch_descriptor())
    p = DescriptorParser(pen_descriptor(7, 32000, 20000, 2047) + _touch_descriptor())
    assert p.report_ids == [7]
    assert p.parse(bytes([3, 1, 0, 1, 0, 1])) is None


def test_live_values_past_the_declared_maximum_are_noted_once():
    p = DescriptorParser(pen_descriptor(7, 32000, 20000, 1023))
    r = p.parse(bytes([7, 0x41]) + (100).to_bytes(2, "little") + (200).to_bytes(2, "little") + (2047).to_bytes(2, "little"))
    assert r.pressure == 1.0 and p.notes == ["pressure reaches 2047 past the declared maximum 1023: taken as "
                                             "0..2047 from now on"]
    r = p.parse(bytes([7, 0x41]) + (100).to_bytes(2, "little") + (200).to_bytes(2, "little") + (1023).to_bytes(2, "little"))
    assert r.pressure == 1023 / 2047
    p.parse(bytes([7, 0x41]) + (40000).to_bytes(2, "little") + (200).to_bytes(2, "little") + (5).to_bytes(2, "little"))
    p.parse(bytes([7, 0x41]) + (40001).to_bytes(2, "little") + (200).to_bytes(2, "little") + (5).to_bytes(2, "little"))
    assert len(p.notes) == 2 and "held at the edge" in p.notes[1]


def test_a_capture_learns_its_ranges_and_its_report():
    p = DescriptorParser(pen_descriptor(7, 32000, 20000, 1023) + pen_descriptor(9, 2048, 2048, 1023))
    assert p.report_id == 7 and p.x_range == (0, 32000)
    reps = [bytes([9, 0x41]) + (2048).to_bytes(2, "little") + (1024).to_bytes(2, "little") + (1800).to_bytes(2, "little")]
    notes = p.learn(reps)
    assert p.report_id == 9 and p.x_range == (0, 2048)
    assert notes == ["report 9: pressure reaches 1800 past the declared maximum 1023: taken as 0..2047"]
    r = p.parse(bytes([7, 0x41]) + (32000).to_bytes(2, "little") + (10000).to_bytes(2, "little") + (0).to_bytes(2, "little"))
    assert (r.x, r.y) == (2048, 1024)          # report 7 in report 9's range


def test_sketchx_devices_names_the_pen_reports_of_a_readable_descriptor(shared_assets):
    from recordings.importers.hid_recorder import read_hid_recording
    base = shared_assets / "tablets/digimend"
    descs = {b"/dev/hidraw-a": read_hid_recording(base / "XP-Pen_G430__dumps_pen_coords.hidrec").descriptor,
             b"/dev/hidraw-b": read_hid_recording(base / "10moons_10x6__dumps_pen_coords.hidrec").descriptor,
             b"/dev/hidraw-c": bytes([0x06, 0x00, 0xFF, 0x09, 0x01, 0xA1, 0x01, 0x85, 0x02, 0x09, 0x01, 0x15, 0x00,
                                      0x26, 0xFF, 0x00, 0x75, 0x08, 0x95, 0x07, 0x81, 0x02, 0xC0])}
    devs = [{"path": b"/dev/hidraw-a", "vendor_id": 0x28BD, "product_id": 0x0075, "usage_page": 0x0D},
            {"path": b"/dev/hidraw-b", "vendor_id": 0x08F2, "product_id": 0x6811, "usage_page": 0x0D},
            {"path": b"/dev/hidraw-c", "vendor_id": 0x08F2, "product_id": 0x6812, "usage_page": 0x0D}]
    found = {t.path: t.parser for t in list_tablets(devices=devs, read_descriptor=descs.get)}
    assert found[b"/dev/hidraw-a"].endswith("; descriptor pen reports: 9")
    assert found[b"/dev/hidraw-a"].startswith("uclogic")
    assert found[b"/dev/hidraw-b"] == "generic (descriptor pen reports: 5)"
    assert found[b"/dev/hidraw-c"] == "none (the report descriptor describes no pen report)"
