"""What the dedicated (fixed-layout) tablet parsers share: their ranges from the model table."""
from __future__ import annotations


class FixedLayoutParser:
    """A parser of one documented report layout; ``x_max``, ``y_max``, ``pressure_max`` come
    from the tablet's entry in ``devices/hid/tablets.json`` (other keys of the entry are the
    matching table's, not the parser's)."""

    name = "fixed"
    report_id = 0
    report_length = 0

    def __init__(self, x_max: int, y_max: int, pressure_max: int, **_):
        self.x_range = (0, int(x_max))
        self.y_range = (0, int(y_max))
        self._p = 1.0 / int(pressure_max)
