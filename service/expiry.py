"""Open strokes the server keeps track of, and their expiry.

A stroke whose source went quiet (a device unplugged mid-stroke, a client that never sends
``up``) is cancelled instead of kept forever: after ``stroke_timeout`` seconds without a
sample (:meth:`StrokeExpiry.expire_strokes`, called by the loop once a heartbeat period), or
when a source (``max_open_strokes``) or the character (``max_open_total``) has too many open.
The cancel is recorded, applied and echoed like any event.

:class:`StrokeExpiry` is a part of :class:`service.server.PosingServer` (a mixin): it uses the
slots' ``open`` tables and the events path's ``_record`` / ``_publish_all`` / ``_echo``.
"""
from __future__ import annotations

import dataclasses
import logging

from core.errors import CoreError

from .errors import Rejected
from .pipeline import LOG_EVERY, LOG_FIRST

log = logging.getLogger("sketchx.server")


class StrokeExpiry:
    """The open strokes of each character's sources, and their cancelling (see the module)."""

    def _track_stroke(self, slot, event, ts) -> None:
        """Remember a live stroke's latest sample (forget it at ``up`` / ``cancel``)."""
        key = (event.source, event.stroke)
        if event.phase in ("up", "cancel"):
            if slot.open.pop(key, None) is not None:
                _closed(slot, event.source)
            return
        if key not in slot.open:
            slot.open_per_source[event.source] += 1
        slot.open[key] = (ts, event)
        slot.open.move_to_end(key)
        if slot.open_per_source[event.source] > self.options.max_open_strokes:
            stalest = next(k for k in slot.open if k[0] == event.source)
            self._expire(slot, stalest, ts, f"too many open strokes from source {event.source!r:.70}")
        while len(slot.open) > self.options.max_open_total:
            self._expire(slot, next(iter(slot.open)), ts, "too many open strokes on the character")

    def expire_strokes(self, now: float) -> None:
        """Cancel every stroke with no sample for ``stroke_timeout`` seconds."""
        limit = now - self.options.stroke_timeout
        for slot in self.slots.values():
            while slot.open:
                key, (last, _) = next(iter(slot.open.items()))
                if last > limit:
                    break
                self._expire(slot, key, now, f"no sample for {self.options.stroke_timeout:g} s")

    def _expire(self, slot, key, ts, why: str) -> None:
        _, last = slot.open.pop(key)
        _closed(slot, key[0])
        cancel = dataclasses.replace(last, phase="cancel", t=slot.last_t.get(last.source, last.t), n=None)
        n = self.counters["strokes_expired"] = self.counters["strokes_expired"] + 1
        if n <= LOG_FIRST or n % LOG_EVERY == 0:
            log.info("stroke %r of source %r on %s cancelled (#%d): %s", last.stroke, last.source,
                     slot.name, n, why)
        self._record(cancel, ts)
        try:
            pose = slot.session.apply(cancel)
        except CoreError as e:
            self._reject(Rejected("rejected", f"cancelling stroke {last.stroke!r}: {e}", None))
            return
        self._echo(slot, cancel, ts, None if pose is None else self._publish_all(slot, cancel.t, ts, pose))


def _closed(slot, source) -> None:
    """One stroke of ``source`` fewer open on ``slot``."""
    n = slot.open_per_source[source] - 1
    if n > 0:
        slot.open_per_source[source] = n
    else:
        del slot.open_per_source[source]
