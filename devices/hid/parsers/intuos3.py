"""Wacom Intuos 3rd generation pen reports, report id 0x10 (CTL-4100/6100).

Layout: byte1 bit0 tip, bits 1/2 barrel buttons, bit4 eraser, bit5 in range;
X = 24-bit LE bytes 2-4, Y = 24-bit LE bytes 5-7, pressure = LE16 bytes 8-9,
tilt x / y = signed bytes 10 / 11 (degrees; 0 on models without tilt), distance = byte 16.
"""
from __future__ import annotations

from ...pen import PenReport
from .base import FixedLayoutParser


class Intuos3Parser(FixedLayoutParser):
    #: registry name, report id, report bytes, bytes read, the in-range bit of byte 1
    name, report_id, report_length, min_length, in_range_mask = "intuos3", 0x10, 27, 17, 0x20

    def _decode(self, r: bytes, b1: int) -> PenReport:
        p = (r[8] | r[9] << 8) * self._p
        tx, ty = r[10], r[11]
        return PenReport(r[2] | r[3] << 8 | r[4] << 16, r[5] | r[6] << 8 | r[7] << 16,
                         1.0 if p > 1.0 else p, bool(b1 & 1), True, (b1 >> 1) & 3,
                         bool(b1 & 0x10), float(tx - 256 if tx > 127 else tx),
                         float(ty - 256 if ty > 127 else ty), r[16])

    @staticmethod
    def build(x=0, y=0, pressure=0, tip=False, in_range=True, barrel=0, eraser=False,
              tilt_x=0, tilt_y=0, distance=0, length=27) -> bytes:
        r = bytearray(length)
        r[0] = 0x10
        r[1] = (1 if tip else 0) | (barrel & 3) << 1 | (0x10 if eraser else 0) | (0x20 if in_range else 0)
        r[2:5] = x.to_bytes(3, "little")
        r[5:8] = y.to_bytes(3, "little")
        r[8:10] = pressure.to_bytes(2, "little")
        r[10], r[11] = tilt_x & 0xFF, tilt_y & 0xFF
        r[16] = distance
        return bytes(r)
