"""What the posing server records: every accepted event, to a recording and to a take.

A recording (``record`` request, ``sketchx serve --record``) and a take (``take_start``: a
recording of its own in the takes folder, ``recordings/takes.py``) are ``recordings.format``
files; each accepted event is written, stamped with its receive time, before it is applied.
An event that cannot be written is rejected (recording goes on); a file that cannot be written
any more (disk full, removed) stops that recording or take, and serving goes on.

:class:`Recording` is a part of :class:`service.server.PosingServer` (a mixin): it holds the
server's ``recorder`` / ``recording_path`` and ``take``.
"""
from __future__ import annotations

import logging
import time

from core.errors import SketchxError
from recordings.errors import RecordingError

from .errors import Rejected
from .files import BoundedRecorder

log = logging.getLogger("sketchx.server")


class Recording:
    """The recording and the take being written (see the module)."""

    def _record(self, event, ts) -> None:
        if self.take is not None:
            self._take_write(event, ts)
        if self.recorder is None:
            return
        try:
            self.recorder.write(event.to_dict(), ts)
        except RecordingError as e:  # this event cannot be written: reject it, keep recording
            raise Rejected("invalid", f"event cannot be recorded: {e}", "event") from None
        except Exception as e:  # disk full, file removed: stop recording, keep serving
            log.error("recording to %s failed, recording stopped: %s", self.recording_path, e)
            self.counters["recording_errors"] += 1
            try:
                self._stop_recording()
            except Exception:
                self.recorder, self.recording_path = None, None

    def start_recording(self, path: str, max_bytes: int | None = None) -> None:
        """Record every accepted event to ``path`` (at most ``max_bytes``: then it stops)."""
        self._stop_recording()
        try:
            self.recorder = self.recorder_factory(path, self)
        except (OSError, SketchxError) as e:
            raise Rejected("rejected", f"cannot record to {path!r}: {e}", "path") from None
        if max_bytes is not None:
            self.recorder = BoundedRecorder(self.recorder, max_bytes)
        self.recording_path = path
        log.info("recording to %s", path)

    def _stop_recording(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            log.info("recording closed: %s", self.recording_path)
        self.recorder, self.recording_path = None, None

    # ------------------------------------------------------------------ takes
    def start_take(self, name: str, path) -> float:
        """Record take ``name`` to ``path`` (the take being recorded, if any, is closed first);
        returns when it started (server time)."""
        from recordings import format as rformat
        self._stop_take()
        started = time.time()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            writer = rformat.open_writer(str(path), characters=_identities(self),
                                         meta={"writer": "sketchx serve", "take": name, "started": started,
                                               "epoch": self.epoch})
        except (OSError, SketchxError) as e:
            raise Rejected("rejected", f"cannot record take to {str(path)!r}: {e}", "name") from None
        self.take = (name, path, writer, started)
        log.info("take %s started: %s", name, path)
        return started

    def _take_write(self, event, ts) -> None:
        try:
            self.take[2].write(event.to_dict(), ts)
        except Exception as e:  # a take that cannot be written stops; serving goes on
            log.error("take %s failed, stopped: %s", self.take[0], e)
            self.counters["recording_errors"] += 1
            self.take = None

    def _stop_take(self) -> None:
        if self.take is not None:
            name, take, self.take = self.take[0], self.take, None
            take[2].close()
            log.info("take %s closed: %s", name, take[1])


def _identities(server) -> dict:
    """{name: identity} of the characters being posed, for a recording's header."""
    from recordings import format as rformat
    return {n: rformat.character_identity(s.character) for n, s in server.slots.items()}


def default_recorder(path, server):
    """The ``recordings.format`` writer, with a header naming the characters being posed."""
    from recordings import format as rformat
    return rformat.open_writer(path, characters=_identities(server),
                               meta={"writer": "sketchx serve", "epoch": server.epoch})
