"""HID report descriptors: items, fields, reports (CTL-4100 descriptor, ODbL, linuxwacom
wacom-hid-descriptors; PenPartner recording, same licence)."""
from __future__ import annotations

import pytest

from devices.errors import ReportError
from devices.hid.descriptor import ReportDescriptor, parse_items
from devices.hid.parsers.generic import X, Y, equivalent_usage

CTL4100 = "tablets/hid/Wacom-Intuos-S-3rd-gen-CTL-4100.056A-0374.hid.bin"


@pytest.fixture(scope="module")
def ctl4100(shared_assets):
    return ReportDescriptor((shared_assets / CTL4100).read_bytes())


def test_pen_report_layout_matches_the_documented_one(ctl4100):
    rep = ctl4100.reports[("input", 16)]
    assert rep.size == 27 and ctl4100.uses_report_ids
    fields = {equivalent_usage(u): (f.bit_offset + i * f.size, f.size, f.logical_max)
              for f in rep.fields for i, u in enumerate(f.usages)}
    assert fields[X] == (16, 24, 15200)          # bytes 2-4
    assert fields[Y] == (40, 24, 9500)           # bytes 5-7
    assert fields[0x0D0030] == (64, 16, 4095)    # tip pressure, bytes 8-9
    assert fields[0x0D0042] == (8, 1, 1)         # tip switch, byte 1 bit 0
    assert fields[0x0D0032] == (13, 1, 1)        # in range, byte 1 bit 5
    assert fields[0x010032] == (128, 8, 63)      # distance, byte 16


def test_field_get_sign_extends_and_checks_length(ctl4100):
    rep = ctl4100.reports[("input", 16)]
    serial = next(f for f in rep.fields if 0xFF0D005B in f.usages)
    assert serial.signed
    data = bytearray(27)
    data[0] = 16
    data[17:21] = (-5).to_bytes(4, "little", signed=True)
    assert serial.get(bytes(data), 0) == -5
    with pytest.raises(ReportError, match="20 bytes, field needs bits 136..167"):
        serial.get(bytes(data[:20]), 0)


def test_items_and_errors():
    items = parse_items(bytes([0x05, 0x0D, 0x09, 0x02, 0xA1, 0x01, 0xC0]))
    assert [(i.type, i.tag, i.unsigned) for i in items] == [(1, 0, 0x0D), (2, 0, 2), (0, 0xA, 1), (0, 0xC, 0)]
    with pytest.raises(ReportError, match="offset 2"):
        parse_items(bytes([0x05, 0x0D, 0x26, 0xFF]))
    with pytest.raises(ReportError, match="Pop without Push"):
        ReportDescriptor(bytes([0xB4]))
    with pytest.raises(ReportError, match="End Collection"):
        ReportDescriptor(bytes([0xC0]))


def test_push_pop_and_unsigned_logical_max():
    # Usage Page 0x0D, Logical Max 255 in one byte, Push, Report Size 8, Count 1, Usage 0x30,
    # Input; Pop (Report Size back to 0 -> set 1), Count 2, Input constant
    d = bytes([0x05, 0x0D, 0x15, 0x00, 0x25, 0xFF, 0xA4, 0x75, 0x08, 0x95, 0x01, 0x09, 0x30, 0x81, 0x02,
               0xB4, 0x75, 0x01, 0x95, 0x02, 0x81, 0x03])
    rep = ReportDescriptor(d).reports[("input", 0)]
    assert rep.fields[0].logical_max == 255 and rep.fields[0].usages == (0x0D0030,)
    assert rep.fields[1].bit_offset == 8 and rep.fields[1].constant and rep.size == 2


def test_a_hid_recorder_descriptor_line_parses(shared_assets):
    from recordings.importers.hid_recorder import read_hid_recording
    rec = read_hid_recording(shared_assets / "tablets/hid/Wacom-PenPartner.hidrecord.txt")
    d = ReportDescriptor(rec.descriptor)
    assert len(d.data) == 110
    assert {k for k in d.reports if k[0] == "input"} == {("input", 1), ("input", 2), ("input", 99)}
