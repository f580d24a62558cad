"""Wacom Graphire / PenPartner / PenStation2 pen reports (8 bytes, report id 0x02).

Layout (Linux ``wacom_graphire_irq``): byte1 0x80 = in proximity, bits 5-6 = tool (0 pen,
1 eraser, 2-3 mouse: ignored), 0x01 = tip down, 0x02 / 0x04 = side buttons;
X = LE16 bytes 2-3, Y = LE16 bytes 4-5, pressure = byte6 | (byte7 & 3) << 8.
Reports with another id (0x63 on the PenPartner) are vendor data and give None.
Small non-zero pressures occur while hovering: ``tip`` comes from the tip bit only.
"""
from __future__ import annotations

from ...pen import PenReport
from .base import OUT_OF_RANGE, FixedLayoutParser


class GraphireParser(FixedLayoutParser):
    #: registry name, report id, report bytes, bytes read, the in-range bit of byte 1
    name, report_id, report_length, min_length, in_range_mask = "graphire", 0x02, 8, 8, 0x80

    def _decode(self, r: bytes, b1: int) -> PenReport:
        tool = (b1 >> 5) & 3
        if tool > 1:  # a puck/mouse: not a pen
            return OUT_OF_RANGE
        p = (r[6] | (r[7] & 3) << 8) * self._p
        return PenReport(r[2] | r[3] << 8, r[4] | r[5] << 8, 1.0 if p > 1.0 else p,
                         bool(b1 & 1), True, (b1 >> 1) & 3, tool == 1)

    @staticmethod
    def build(x=0, y=0, pressure=0, tip=False, in_range=True, barrel=0, eraser=False) -> bytes:
        """A report with these values (tests and simulated devices)."""
        b1 = (0x80 if in_range else 0) | (0x20 if eraser else 0) | (1 if tip else 0) | (barrel & 3) << 1
        return bytes([0x02, b1, x & 0xFF, x >> 8, y & 0xFF, y >> 8, pressure & 0xFF, (pressure >> 8) & 3])
