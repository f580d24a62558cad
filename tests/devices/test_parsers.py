"""Tablet report parsers, on reports built from the documented layouts and on the real
PenPartner hid-recorder capture (ODbL, linuxwacom wacom-hid-descriptors)."""
from __future__ import annotations

import itertools

import pytest

from devices.errors import ReportError
from devices.hid.descriptor import ReportDescriptor
from devices.hid.models import match
from devices.hid.parsers import DescriptorParser, GraphireParser, Intuos3Parser, Intuos10Parser
from recordings.importers.hid_recorder import read_hid_recording

CTL4100 = "tablets/hid/Wacom-Intuos-S-3rd-gen-CTL-4100.056A-0374.hid.bin"
PENPARTNER = "tablets/hid/Wacom-PenPartner.hidrecord.txt"


def test_generic_parser_from_the_ctl4100_descriptor_equals_the_dedicated_0x10_parser(shared_assets):
    generic = DescriptorParser((shared_assets / CTL4100).read_bytes())
    dedicated = match(0x056A, 0x0374).make_parser()
    assert generic.report_id == 0x10 and generic.report_length == 27
    assert generic.x_range == dedicated.x_range == (0, 15200)
    assert generic.y_range == dedicated.y_range == (0, 9500)
    n = 0
    for x, y, p, tip, barrel, in_range, dist in itertools.product(
            (0, 1, 7601, 15200), (0, 4750, 9500), (0, 1, 2048, 4095), (False, True), (0, 1, 2, 3),
            (True, False), (0, 63)):
        r = Intuos3Parser.build(x=x, y=y, pressure=p, tip=tip, barrel=barrel, in_range=in_range,
                                distance=dist)
        a, b = generic.parse(r), dedicated.parse(r)
        assert a == b, (x, y, p, tip, barrel, in_range)
        if in_range:
            assert (a.x, a.y, a.tip, a.barrel, a.distance) == (x, y, tip, barrel, dist)
            assert a.pressure == p / 4095
        n += 1
    assert n == 4 * 3 * 4 * 2 * 4 * 2 * 2
    assert generic.parse(bytes([0x11] + [0] * 26)) is None          # another report id


def test_generic_parser_refuses_a_vendor_defined_descriptor(shared_assets):
    rec = read_hid_recording(shared_assets / PENPARTNER)
    with pytest.raises(ReportError, match="no pen usages"):
        DescriptorParser(ReportDescriptor(rec.descriptor))


def _hand_decoded_penpartner(path) -> list:
    """The capture's ``E:`` lines decoded here, by hand, from the layout documented in
    shared/assets/README.md (not with the project's reader or parser): per report
    (time, None) for vendor reports, else (time, (in proximity, x, y, tip, pressure))."""
    out = []
    for line in path.read_text().splitlines():
        if not line.startswith("E: "):
            continue
        _, sec, n, *hexbytes = line.split()
        b = [int(h, 16) for h in hexbytes]
        assert len(b) == int(n)
        if b[0] != 0x02:                                   # 0x63: vendor data
            out.append((float(sec), None))
            continue
        out.append((float(sec), (bool(b[1] & 0x80), b[2] | b[3] << 8, b[4] | b[5] << 8,
                                 bool(b[1] & 0x01), b[6] | (b[7] & 3) << 8)))
    return out


def test_penpartner_capture_decodes_as_the_documented_layout(shared_assets):
    rec = read_hid_recording(shared_assets / PENPARTNER)
    hand = _hand_decoded_penpartner(shared_assets / PENPARTNER)
    # the facts shared/assets/README.md states about this file
    pen_hand = [v for _, v in hand if v is not None]
    near_hand = [v for v in pen_hand if v[0]]
    assert len(hand) == 874 and len(pen_hand) == 757
    assert (min(v[1] for v in near_hand), max(v[1] for v in near_hand)) == (1077, 1912)
    assert (min(v[2] for v in near_hand), max(v[2] for v in near_hand)) == (512, 1465)
    assert (min(v[4] for v in near_hand if v[3]), max(v[4] for v in near_hand if v[3])) == (57, 194)
    # the project's reader and parser give the same, report by report
    assert (rec.vid, rec.pid) == (0x056A, 0x0061)
    assert [t for t, _ in rec.reports] == [t for t, _ in hand]
    parser = match(rec.vid, rec.pid).make_parser()
    assert isinstance(parser, GraphireParser)
    for (t, data), (_, want) in zip(rec.reports, hand):
        got = parser.parse(data)
        if want is None:
            assert got is None
        elif not want[0]:
            assert not got.in_range
        else:
            assert (got.in_range, got.x, got.y, got.tip) == want[:4]
            assert abs(got.pressure * 255 - want[4]) < 1e-9
    tips = [v[3] for v in pen_hand]
    assert sum(1 for a, b in zip([False] + tips, tips) if b and not a) >= 2   # several strokes
    assert max(v[4] for v in near_hand if not v[3]) < 57   # hover noise below any tip-down pressure


@pytest.mark.parametrize("cls,kw", [(GraphireParser, {}), (Intuos10Parser, {"distance": 12})])
def test_dedicated_parsers_round_trip_their_reports(cls, kw):
    p = cls(x_max=15200, y_max=9500, pressure_max=1023 if cls is Intuos10Parser else 511)
    for x, y, pr, tip, barrel, eraser in itertools.product((0, 300, 15200), (0, 9500), (0, 1, 511),
                                                          (False, True), (0, 1, 2, 3), (False, True)):
        r = p.parse(cls.build(x=x, y=y, pressure=pr, tip=tip, barrel=barrel, eraser=eraser, **kw))
        assert (r.x, r.y, r.tip, r.in_range, r.eraser) == (x, y, tip, True, eraser)
        if cls is Intuos10Parser:
            assert r.barrel == barrel and r.pressure == pr / 1023 and r.distance == 12
        else:
            assert r.barrel == barrel and r.pressure == pr / 511
    assert not p.parse(cls.build(in_range=False)).in_range
    assert p.parse(bytes([0x63] + [0] * 9)) is None and p.parse(b"\x02") is None


def test_intuos3_tilt_is_signed_degrees():
    p = Intuos3Parser(x_max=15200, y_max=9500, pressure_max=4095)
    r = p.parse(Intuos3Parser.build(x=1, y=2, tilt_x=-40, tilt_y=55, eraser=True))
    assert (r.tilt_x, r.tilt_y, r.eraser) == (-40.0, 55.0, True)


def test_graphire_ignores_the_mouse_tool():
    p = GraphireParser(x_max=3250, y_max=2320, pressure_max=255)
    mouse = bytes([0x02, 0x80 | 0x40, 10, 0, 10, 0, 0, 0])
    assert not p.parse(mouse).in_range
