"""Pen report descriptors built from their layout, as the Linux drivers' templates are.

A vendor protocol whose tablet sends a report its own descriptor does not describe (Huion's
id 8 after the vendor initialisation, declared as vendor bytes) hands the descriptor parser a
replacement descriptor instead, built here: :func:`pen_descriptor` writes the HID items of one
Digitizer Pen report -- tip / barrel / second barrel bits, the in-range bit 0x40 of byte 1
(the layout of hid-uclogic's ``uclogic_rdesc_v1_pen_template_arr`` and
``uclogic_rdesc_v2_pen_template_arr``, drivers/hid/hid-uclogic-rdesc.c), X and Y of
``xy_bits`` each, 16-bit pressure and optionally signed 8-bit X / Y tilt in degrees.
The result is parsed by :class:`devices.hid.descriptor.ReportDescriptor` like any other.
"""
from __future__ import annotations

MAIN, GLOBAL, LOCAL = 0, 1, 2


def item(type_: int, tag: int, value: int = 0, *, signed: bool = False, size: int | None = None) -> bytes:
    """One short item (HID 1.11 §6.2.2.2) holding ``value`` in the fewest bytes (1, 2 or 4)."""
    if size is None:
        size = 0 if value == 0 and type_ == MAIN else 1
        while size < 4:
            lo, hi = (-(1 << (8 * size - 1)), (1 << (8 * size - 1)) - 1) if signed else (0, (1 << (8 * size)) - 1)
            if size and lo <= value <= hi:
                break
            size = 2 if size == 1 else 4
    code = {0: 0, 1: 1, 2: 2, 4: 3}[size]
    return bytes([tag << 4 | type_ << 2 | code]) + (value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")


def _g(tag, v, signed=False):
    return item(GLOBAL, tag, v, signed=signed)


def _l(tag, v):
    return item(LOCAL, tag, v)


PAGE, LMIN, LMAX, PMIN, PMAX, UEXP, UNIT, SIZE, RID, COUNT = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
USAGE = 0
INPUT, COLLECTION, END = 0x8, 0xA, 0xC
VAR, CONST_VAR = 0x02, 0x03


def _input(flags):
    return item(MAIN, INPUT, flags, size=1)


def _field(usage_page, usages, bits, lmin, lmax, count=None, pmin=None, pmax=None) -> bytes:
    out = _g(PAGE, usage_page)
    for u in usages:
        out += _l(USAGE, u)
    out += _g(LMIN, lmin, signed=True) + _g(LMAX, lmax, signed=True)
    if pmin is not None:
        out += _g(PMIN, pmin, signed=True) + _g(PMAX, pmax, signed=True)
    return out + _g(SIZE, bits) + _g(COUNT, count or len(usages)) + _input(VAR)


def pen_descriptor(report_id: int, x_max: int, y_max: int, pressure_max: int, *, xy_bits: int = 16,
                   tilt: bool = False) -> bytes:
    """The descriptor of one pen report: ``report_id``, byte 1 = tip 0x01, barrel 0x02,
    second barrel 0x04, in range 0x40; then X, Y (``xy_bits`` each, 0..max), pressure (16
    bits, 0..``pressure_max``) and with ``tilt`` X / Y tilt (signed bytes, -127..127 deg)."""
    dig, gd = 0x0D, 0x01
    out = _g(PAGE, dig) + _l(USAGE, 0x02) + item(MAIN, COLLECTION, 1, size=1)      # Pen, Application
    out += _g(RID, report_id) + _l(USAGE, 0x20) + item(MAIN, COLLECTION, 0, size=1)  # Stylus, Physical
    out += _field(dig, (0x42, 0x44, 0x5A), 1, 0, 1)                                # tip, barrels
    out += _g(COUNT, 3) + _input(CONST_VAR)
    out += _field(dig, (0x32,), 1, 0, 1)                                           # in range
    out += _g(COUNT, 1) + _input(CONST_VAR)
    out += _field(gd, (0x30,), xy_bits, 0, x_max) + _field(gd, (0x31,), xy_bits, 0, y_max)
    out += _field(dig, (0x30,), 16, 0, pressure_max)
    if tilt:
        out += _field(dig, (0x3D, 0x3E), 8, -127, 127, pmin=-127, pmax=127)
    return out + item(MAIN, END, size=0) + item(MAIN, END, size=0)
