"""The server's per-message and per-peer limits: bounded reads and request rates.

- :func:`recv_bounded` reads one whole message (every frame) but copies at most the size
  limit: ZMQ_MAXMSGSIZE bounds each *frame*, this bounds the *message* (20 frames of 1 MB
  are counted, not read).
- :class:`RateLimiter` keeps one token bucket per peer -- the ROUTER's routing id, the
  first envelope frame, which libzmq assigns per connection -- in a table of bounded size
  (least recently seen peers are forgotten first), so extra envelope frames neither make a
  new bucket nor grow the table.
- :class:`Cap` is a small bounded "most recently used" map (per-source tables of a character).
- :func:`key_time_problem` / :func:`pose_name_problem`: values the server refuses where they
  enter (a key off the timeline, a pose name no library file can hold); the studio's gateway
  checks pages' commands with the same two.

``docs/protocol.md`` (*Limits and protection*) lists every limit and its rejection code.
"""
from __future__ import annotations

import collections

import zmq


def recv_bounded(socket, limit: int, flags: int = zmq.NOBLOCK):
    """``(frames, total, complete)`` of one message: its total size in bytes, and whether it
    fits ``limit``. When it does not, ``frames`` holds only the leading frames that fitted (on
    a ROUTER: the envelope, to address the error reply) and the rest were taken without
    copying and dropped. Raises ``zmq.Again`` when no message is waiting (``zmq.NOBLOCK``)."""
    frame = socket.recv(flags)
    total = len(frame)
    over = total > limit
    frames = [] if over else [frame]
    while socket.getsockopt(zmq.RCVMORE):
        if over:
            total += len(socket.recv(copy=False))  # the rest of this message: no copy
            continue
        frame = socket.recv()
        total += len(frame)
        if total > limit:
            over = True
        else:
            frames.append(frame)
    return frames, total, not over


class RateLimiter:
    """Token buckets per peer: ``rate`` per second sustained, bursts of ``burst``, for at most
    ``max_peers`` peers (the least recently seen is forgotten when a new one comes)."""

    def __init__(self, rate: float, burst: float, max_peers: int = 4096):
        self.rate, self.burst, self.max_peers = rate, burst, max_peers
        self._buckets = collections.OrderedDict()

    def __len__(self) -> int:
        return len(self._buckets)

    def allow(self, peer: bytes, now: float) -> bool:
        """Take one token from ``peer``'s bucket; False when it is empty."""
        b = self._buckets.pop(peer, None)
        if b is None:
            tokens = self.burst
            while len(self._buckets) >= self.max_peers:
                self._buckets.popitem(last=False)
        else:
            tokens = min(self.burst, b[0] + (now - b[1]) * self.rate)
        ok = tokens >= 1.0
        self._buckets[peer] = (tokens - 1.0 if ok else tokens, now)
        return ok


class Cap(collections.OrderedDict):
    """A map of at most ``limit`` entries, ordered by last use: :meth:`touch` sets a value
    and marks it used; beyond the limit the least recently used entries are dropped."""

    def __init__(self, limit: int):
        super().__init__()
        self.limit = limit

    def touch(self, key, value) -> None:
        self[key] = value
        self.move_to_end(key)
        while len(self) > self.limit:
            self.popitem(last=False)


# ----------------------------------------------------------------------------- values
#: The timeline: a key is set at a time in [0, MAX_KEY_TIME] seconds (``set_key``).
MAX_KEY_TIME = 600.0
#: Longest file name (bytes) a saved pose may need: NAME_MAX of Linux, macOS and Windows.
MAX_FILE_NAME = 255


def key_time_problem(t) -> str | None:
    """Why ``t`` is not a key time on the timeline, or None (a finite number, 0..MAX_KEY_TIME)."""
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0.0 <= t <= MAX_KEY_TIME:
        return f"a key time is in 0..{MAX_KEY_TIME:g} s (the timeline), got {t!r:.40}"
    return None


def pose_name_problem(name) -> str | None:
    """Why a saved pose could not be kept under ``name`` in a pose library (its file name,
    ``characters.library.file_stem`` + ``.pose.json``, longer than :data:`MAX_FILE_NAME`
    bytes), or None. Checked whether or not the server keeps a library, so that a pose saved
    now is one a library can keep."""
    from characters.library import POSE_SUFFIX, file_stem
    if not isinstance(name, str) or not name:
        return "expected a pose name"
    n = len((file_stem(name) + POSE_SUFFIX).encode())
    if n > MAX_FILE_NAME:
        return (f"the name {name[:40]!r}... makes a file name of {n} bytes (at most {MAX_FILE_NAME}: "
                "use a shorter name, or fewer characters outside A-Z a-z 0-9 _ - .)")
    return None
