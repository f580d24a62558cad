"""One error family for input sources. Every message names the device, field or value."""
from __future__ import annotations

from core.errors import SketchxError


class DeviceError(SketchxError):
    """Base of every error a source raises (open, read, decode, configuration)."""


class SourceNotFound(DeviceError):
    """No source is registered under that name (names the known ones)."""


class ReportError(DeviceError):
    """A HID report or descriptor could not be decoded (names the offset and the problem)."""


class BrowserEventError(DeviceError):
    """A browser pointer-event message was malformed (names the field)."""

    def __init__(self, field: str, problem: str):
        self.field, self.problem = field, problem
        super().__init__(f"pointer event: {field}: {problem}")
