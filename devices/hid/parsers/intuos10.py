"""Wacom Intuos / Bamboo "protocol 10-byte" pen reports (CTL-470/472/480; report id 0x02).

Layout (Linux ``wacom_bpt_pen``): byte1 0x80 = pen in hover range, 0x40 = pen data present
(position valid), 0x20 = pressure/buttons valid, 0x08 = eraser, 0x04 / 0x02 = side buttons,
0x01 = tip; X = LE16 bytes 2-3, Y = LE16 bytes 4-5, pressure = LE16 bytes 6-7, hover
distance = byte 8. These tablets start in mouse mode: send feature report ``02 02``.
"""
from __future__ import annotations

from ...pen import PenReport
from .base import FixedLayoutParser


class Intuos10Parser(FixedLayoutParser):
    #: registry name, report id, report bytes, bytes read, the in-range bit of byte 1
    name, report_id, report_length, min_length, in_range_mask = "intuos10", 0x02, 10, 9, 0x40

    def _decode(self, r: bytes, b1: int) -> PenReport:
        if b1 & 0x20:
            p = (r[6] | r[7] << 8) * self._p
            tip, barrel = bool(b1 & 1), (b1 >> 1) & 3
        else:
            p, tip, barrel = 0.0, False, 0
        return PenReport(r[2] | r[3] << 8, r[4] | r[5] << 8, 1.0 if p > 1.0 else p, tip, True,
                         barrel, bool(b1 & 0x08), 0.0, 0.0, r[8])

    @staticmethod
    def build(x=0, y=0, pressure=0, tip=False, in_range=True, barrel=0, eraser=False, distance=0) -> bytes:
        b1 = (0xE0 if in_range else 0) | (8 if eraser else 0) | (barrel & 3) << 1 | (1 if tip else 0)
        return bytes([0x02, b1, x & 0xFF, x >> 8, y & 0xFF, y >> 8, pressure & 0xFF, pressure >> 8,
                      distance & 0xFF, 0])
