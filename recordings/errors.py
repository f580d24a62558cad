"""One error family for recordings and their importers. Messages name file, offset/line, field."""
from __future__ import annotations

from core.errors import SketchxError


class RecordingError(SketchxError):
    """Base of every recording error."""


class NotARecording(RecordingError):
    """The file does not start with the recording signature or its header is unreadable."""


class CorruptRecord(RecordingError):
    """A damaged record *followed by* intact ones (a cut file only damages its tail, which is
    reported as a torn tail, not raised). Carries the offset and, for a CRC error, both CRCs."""

    def __init__(self, path, offset: int, problem: str, expected=None, actual=None):
        self.path, self.offset, self.problem = str(path), offset, problem
        self.expected, self.actual = expected, actual
        crc = f" (crc expected {expected:08x}, got {actual:08x})" if expected is not None else ""
        super().__init__(f"{path}: record at offset {offset}: {problem}{crc}")


class BadRecord(RecordingError):
    """A record is intact but its content is not a valid event (names the offset and field)."""

    def __init__(self, path, offset: int, field: str, problem: str):
        self.path, self.offset, self.field, self.problem = str(path), offset, field, problem
        super().__init__(f"{path}: record at offset {offset}: {field}: {problem}")


class MalformedInput(RecordingError):
    """An input file for an importer is malformed (names the file, line and field)."""

    def __init__(self, path, line: int | None, field: str | None, problem: str):
        self.path, self.line, self.field, self.problem = str(path), line, field, problem
        where = f"{path}:{line}" if line is not None else str(path)
        super().__init__(f"{where}: {field}: {problem}" if field else f"{where}: {problem}")
