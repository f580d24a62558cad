"""What the dedicated (fixed-layout) tablet parsers share: their ranges from the model table
and the first look at a report (its id, its length, the in-range bit)."""
from __future__ import annotations

from ...pen import PenReport

#: What a pen report says while the pen is away from the tablet.
OUT_OF_RANGE = PenReport(0, 0, 0.0, False, False)


class FixedLayoutParser:
    """A parser of one documented report layout; ``x_max``, ``y_max``, ``pressure_max`` come
    from the tablet's entry in ``devices/hid/tablets.json`` (other keys of the entry are the
    matching table's, not the parser's)."""

    name = "fixed"
    report_id = 0
    report_length = 0
    min_length = 0          # shortest report of this layout that carries every field read
    in_range_mask = 0       # the bit of byte 1 set while the pen is in range

    def __init__(self, x_max: int, y_max: int, pressure_max: int, **_):
        self.x_range = (0, int(x_max))
        self.y_range = (0, int(y_max))
        self._p = 1.0 / int(pressure_max)

    def parse(self, r: bytes):
        """The :class:`PenReport` of a report of this layout (:data:`OUT_OF_RANGE` while the
        pen is away), or None for another report."""
        if len(r) < self.min_length or r[0] != self.report_id:
            return None
        b1 = r[1]
        return self._decode(r, b1) if b1 & self.in_range_mask else OUT_OF_RANGE

    def _decode(self, r: bytes, b1: int) -> PenReport:
        """The report of a pen in range (``b1``: the status byte)."""
        raise NotImplementedError
