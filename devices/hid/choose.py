"""Which parser decodes a device or a capture: the matching table first, then the vendor
protocol of the device's family over the descriptor-driven parser.

- :func:`capture_parser` for a capture (hid-recorder, usbhid-dump): the vendor protocol is
  decided from the vendor id (when the capture has one), the descriptor and the reports, and
  the parser learns the capture's ranges (:meth:`DescriptorParser.learn`);
- :func:`device_parser` for an opened hidapi device: the family's initialisation runs on it.

Both return ``(parser, model)``; ``parser.notes`` says what was decided and why, one line each.
"""
from __future__ import annotations

from ..errors import ReportError
from . import vendors
from .models import match
from .parsers import DescriptorParser


def _descriptor_parser(protocol, where: str):
    try:
        return DescriptorParser(protocol.descriptor, fix=protocol.fix, name=protocol.name,
                                notes=protocol.notes)
    except ReportError as e:
        raise ReportError(f"{where}: {e}") from None


def capture_parser(vid, pid, descriptor: bytes, reports):
    """(parser, model or None) for a capture; ``vid`` / ``pid`` may be None (unknown)."""
    reports = list(reports)
    m = match(vid, pid) if vid is not None and pid is not None else None
    if m is not None:
        return m.make_parser(), m
    if not descriptor:
        who = f"{vid:04x}:{pid:04x}" if vid is not None and pid is not None else "the device"
        raise ReportError(f"{who}: not in the tablet table and no report descriptor")
    protocol = vendors.for_capture(vid, descriptor, reports)
    parser = _descriptor_parser(protocol, "report descriptor")
    parser.learn(reports)
    return parser, None


def device_parser(device, vid: int, pid: int, descriptor: bytes | None):
    """(parser, model or None, protocol or None) for an opened device."""
    m = match(vid, pid)
    if m is not None:
        return m.make_parser(), m, None
    if not descriptor:
        raise ReportError(f"{vid:04x}:{pid:04x}: not in the tablet table and no report descriptor")
    protocol = vendors.for_device(device, vid, pid, descriptor)
    return _descriptor_parser(protocol, f"hid {vid:04x}:{pid:04x}"), None, protocol
