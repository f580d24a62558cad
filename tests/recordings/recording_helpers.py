"""What the recording tests read back: a whole recording at once."""
from __future__ import annotations

from recordings.format import RecordingReader


def read_events(path) -> tuple:
    """(header, [(rt, event)], torn_tail) of a whole recording."""
    r = RecordingReader(path)
    evs = list(r.events())
    return r.header, evs, r.torn_tail
