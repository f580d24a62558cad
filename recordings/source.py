"""A recording (or any importable capture) played back as a source.

Reads ``.sxrec`` recordings, our JSON lines, evemu and hid-recorder files (through
:mod:`recordings.importers`). It is the ``recorded`` source of the ``devices`` registry, but
lives here: ``recordings`` uses the device decoders, never the reverse.
By default every event is delivered at once; ``realtime`` paces them by their receive
times (``speed`` times faster). :meth:`poll_timed` also gives the recorded receive times,
so ``sketchx record --source recorded:FILE`` keeps them.
"""
from __future__ import annotations

import time
from pathlib import Path

from devices.area import parse_flag
from devices.errors import DeviceError
from devices.source import Source

from .errors import RecordingError
from .importers import import_file

BATCH = 4096


class RecordedSource(Source):
    kind = "recorded"

    def __init__(self, path, *, format=None, realtime=False, speed=1.0, clock=time.monotonic):
        try:
            self.imported = import_file(path, format)
        except RecordingError as e:
            raise DeviceError(str(e)) from None
        self.path = Path(path)
        self.realtime = parse_flag(realtime)
        self.speed = float(speed)
        if not self.speed > 0:
            raise DeviceError(f"recorded: speed {speed!r} must be > 0")
        self._clock = clock
        self._events = self.imported.events
        self._i = 0
        self._start = None
        self.ended = not self._events

    def poll_timed(self, timeout: float = 0.0) -> list:
        """[(rt, event)] due now (realtime) or the next batch (as fast as possible)."""
        if self.ended:
            return []
        evs, i = self._events, self._i
        if not self.realtime:
            out = evs[i:i + BATCH]
        else:
            if self._start is None:
                self._start = (self._clock(), evs[0][0])
            w0, r0 = self._start
            due = lambda: r0 + (self._clock() - w0) * self.speed  # noqa: E731
            if evs[i][0] > due() and timeout > 0:
                time.sleep(min(timeout, (evs[i][0] - due()) / self.speed))
            now, j = due(), i
            while j < len(evs) and evs[j][0] <= now:
                j += 1
            out = evs[i:j]
        self._i = i + len(out)
        self.ended = self._i >= len(evs)
        return out

    def poll(self, timeout: float = 0.0) -> list:
        return [ev for _, ev in self.poll_timed(timeout)]

    def describe(self) -> dict:
        inner = self.imported.sources
        return {"kind": self.kind, "id": f"recorded:{self.path.name}", "file": self.path.name,
                "format": self.imported.stats.get("format"), "sources": inner}

    def close(self) -> None:
        self.ended = True
