"""Tablet report parsers: one report format per module, all with the same shape.

A parser has ``x_range``, ``y_range`` (device units), ``report_id`` and ``report_length``,
and ``parse(report: bytes) -> PenReport | None`` (None: not a pen report, e.g. vendor data).
Dedicated parsers are built from a model entry (``devices/hid/tablets.json``);
the generic one from the device's report descriptor.
"""
from __future__ import annotations

from .generic import DescriptorParser
from .graphire import GraphireParser
from .intuos10 import Intuos10Parser
from .intuos3 import Intuos3Parser

#: parser name (as used in tablets.json) -> class
PARSERS = {
    GraphireParser.name: GraphireParser,
    Intuos10Parser.name: Intuos10Parser,
    Intuos3Parser.name: Intuos3Parser,
    DescriptorParser.name: DescriptorParser,
}
