"""Waltop tablets (vendor id 172f).

Facts:

- From the Linux ``hid-waltop`` driver (drivers/hid/hid-waltop.c, ``waltop_raw_event``): in
  pen report 16 (at least 8 bytes) the pressure is not correct while a barrel button is
  pressed -- when ``byte1 & 0x0F > 1`` the driver reports zero pressure; so does this module.
  In the DIGImend dumps of PID 0052 the low bits ``0x03`` (tip and first barrel) come only
  with hover pressure: that is the second barrel button, not the tip touching, so it is read
  as a barrel button with the tip up.
- From the DIGImend project's dumps of Waltop PID 0052 (DIGImend/tablets): report 16 sends
  its pressure **big-endian** in bytes 6-7 (``03 ff`` is full pressure 1023) although the
  descriptor declares a little-endian 16-bit field, so read as declared it is stuck at the
  maximum. The byte order is decided from the data, for captures and live devices alike:
  the first pen report whose pressure read little-endian is past the declared maximum while
  read big-endian it fits makes every later report big-endian (noted once); a device that
  sends little-endian never triggers it.
- Without a vendor id (a usbhid-dump) the family is recognised by its pen report 16 as
  Waltop descriptors lay it out: tip, barrel, invert, eraser, in range in bits 0-4 of byte 1
  and pressure at byte 6 (or by the big-endian pressure in the data).
"""
from __future__ import annotations

from ..descriptor import ReportDescriptor
from ..parsers.generic import pen_roles

VENDOR_IDS = {0x172F: "Waltop"}
DESCRIBE = "waltop (report 16: byte order of the pressure from the data, no pressure with a barrel button)"
PEN_ID = 16


class WaltopFix:
    """The report rewrite; ``big_endian`` is None until the data has decided."""

    def __init__(self, pressure_field, notes: list):
        self.f = pressure_field
        self.big_endian = None
        self.notes = notes

    def __call__(self, r: bytes):
        if len(r) < 8 or r[0] != PEN_ID:
            return r
        d = bytearray(r)
        if (d[1] & 0x0F) > 1:                   # barrel pressed: pressure unreliable
            d[6] = d[7] = 0
            if d[1] & 0x03 == 0x03:             # the second barrel button, not the tip
                d[1] &= ~0x01 & 0xFF
            return bytes(d)
        if self.f is not None and self.big_endian is None:
            little, big = d[6] | d[7] << 8, d[7] | d[6] << 8
            if little > self.f.logical_max >= big:
                self.big_endian = True
                self.notes.append(f"waltop: report 16 pressure is big-endian ({d[6]:02x} {d[7]:02x} "
                                  f"is {big}, past the maximum {self.f.logical_max} read as declared)")
        if self.big_endian:
            d[6], d[7] = d[7], d[6]
        return bytes(d)


LAYOUT = {"tip": 8, "barrel": 9, "invert": 10, "eraser": 11, "in_range": 12, "pressure": 48}


def _bits(descriptor) -> dict:
    """{role: first bit} of report 16's pen values, and the pressure field."""
    rep = ReportDescriptor(descriptor).reports.get(("input", PEN_ID))
    if rep is None:
        return {}
    return {k: (f.bit_offset + i * f.size, f) for k, (f, i) in pen_roles(rep).items()}


def _protocol(descriptor, Protocol):
    found = _bits(descriptor).get("pressure")
    f = found[1] if found is not None and found[0] == 48 and found[1].size == 16 else None
    p = Protocol("waltop", descriptor)
    p.fix = WaltopFix(f, p.notes)
    return p


def for_capture(vid, descriptor: bytes, reports, Protocol):
    if vid is None:     # unknown vendor: Waltop's report 16 layout, or big-endian pressure in the data
        bits = _bits(descriptor)
        if all(k in bits and bits[k][0] == b for k, b in LAYOUT.items()):
            return _protocol(descriptor, Protocol)
        p = _protocol(descriptor, Protocol)
        for r in reports:
            p.fix(r)
            if p.fix.big_endian:
                p.fix.big_endian = None
                del p.notes[:]
                return p
        return None
    return _protocol(descriptor, Protocol)


def for_device(device, vid, pid, descriptor: bytes, Protocol):
    return _protocol(descriptor, Protocol)
