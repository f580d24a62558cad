"""Events lost on the way in, counted from the senders' own numbers (``n``).

libzmq gives the server no signal when it drops a sender's connection (a frame over
ZMQ_MAXMSGSIZE, a network failure): the events that sender had already written behind the
drop are gone without a trace. A sender that numbers its events -- ``n`` = 0, 1, 2, ... per
(character, source), ``docs/protocol.md`` -- makes the loss countable: when event ``n``
arrives and the one expected was ``e < n``, the ``n - e`` events in between never arrived.

The rule per (character, source), for every numbered event that arrives on the events socket
(applied or refused, as long as its ``n``, ``character`` and ``source`` could be read):

- ``n == expected``: in order, nothing lost;
- ``n > expected``: ``n - expected`` events lost (``status.counters.events_lost``);
- ``n < expected``: the sender restarted (a new process numbers from 0 again): nothing lost;
- the first ``n`` of a pair the server does not know (new, or forgotten) is taken as its start.

Then ``n + 1`` is expected. Per event this is one dict pop, one dict store and an int
compare; at most ``limit`` pairs are remembered (the least recently seen is forgotten).
"""
from __future__ import annotations

import logging

from core.events import numbering

log = logging.getLogger("sketchx.server")

_LOG_FIRST = 10       # log the first N losses, then every _LOG_EVERY-th
_LOG_EVERY = 1000


class LossCount:
    """The next expected ``n`` per (character, source); losses go to ``counters["events_lost"]``
    (the server's status counters) and to the log."""

    __slots__ = ("expected", "counters", "limit", "gaps", "restarts")

    def __init__(self, counters, limit: int = 4096):
        self.expected = {}        # (character, source) -> next n; insertion order = least recently seen first
        self.counters = counters
        self.counters["events_lost"] = 0
        self.limit = limit
        self.gaps = 0             # how many times a loss was found (for the log)
        self.restarts = 0         # how many times a sender numbered from lower again (for the log)

    def __len__(self) -> int:
        return len(self.expected)

    def seen(self, key, n: int) -> int:
        """Event ``n`` of ``key`` = (character, source) arrived; returns how many were lost
        just before it (0 almost always)."""
        expected = self.expected
        e = expected.pop(key, None)
        expected[key] = n + 1                 # re-inserted: now the most recently seen
        if e is None:
            if len(expected) > self.limit:
                del expected[next(iter(expected))]
            return 0
        if n <= e:
            return 0 if n == e else self._restarted(key, n, e)
        return self._lost(key, n, e)

    def _lost(self, key, n: int, e: int) -> int:
        lost = n - e
        self.counters["events_lost"] += lost
        self.gaps += 1
        if self.gaps <= _LOG_FIRST or self.gaps % _LOG_EVERY == 0:
            log.warning("events lost (#%d): %d of source %r on %r (numbers %d..%d never arrived)",
                        self.gaps, lost, key[1][:70], key[0], e, n - 1)
        return lost

    def _restarted(self, key, n: int, e: int) -> int:
        self.restarts += 1
        if self.restarts <= _LOG_FIRST or self.restarts % _LOG_EVERY == 0:
            log.info("source %r on %r numbers from %d again (expected %d, #%d): a restarted sender, "
                     "nothing lost", key[1][:70], key[0], n, e, self.restarts)
        return 0

    def seen_refused(self, decoded) -> None:
        """An event map refused by validation arrived too: its number counts as seen when its
        ``n``, ``character`` and ``source`` are readable (``core.events.numbering``)."""
        numbered = numbering(decoded)
        if numbered is not None:
            self.seen(*numbered)
