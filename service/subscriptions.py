"""Which topics the pose socket's subscribers want: the XPUB's subscriptions, read and cached.

The server publishes local transforms (``trs/<character>``), event echoes (``event/<character>``)
and ARKit curves (``blend/<character>``) only while a subscriber's prefix covers their topic
(``docs/protocol.md``). libzmq's XPUB passes on the first subscription to a prefix
(``\\x01`` + prefix) and the removal of its last one (``\\x00`` + prefix), so a set of prefixes
is the whole state; whether a topic is wanted is cached until that set changes.
"""
from __future__ import annotations

import zmq

#: plain ints: pyzmq's enums cost a microsecond per operation on the per-event path
_EVENTS, _POLLIN = int(zmq.EVENTS), int(zmq.POLLIN)


class Subscriptions:
    """The subscribed prefixes of an XPUB ``socket`` (at most ``max_prefixes`` tracked; beyond
    that every topic counts as wanted)."""

    def __init__(self, socket, max_prefixes: int):
        self.socket, self.max_prefixes = socket, max_prefixes
        self.prefixes = set()        # topic prefixes subscribers asked for
        self._wanted = {}            # topic bytes -> bool (cleared when the prefixes change)

    def read(self) -> None:
        """Read every waiting (un)subscribe message of the socket."""
        while True:
            try:
                msg = self.socket.recv(zmq.NOBLOCK)
            except zmq.Again:
                return
            if not msg:
                continue
            if msg[0] == 1 and len(self.prefixes) < self.max_prefixes:
                self.prefixes.add(msg[1:])
            elif msg[0] == 1:
                self.prefixes.add(b"")  # too many to track: compute every topic
            elif msg[0] == 0:
                self.prefixes.discard(msg[1:])
            self._wanted.clear()

    def wanted(self, topic: bytes) -> bool:
        """Whether a subscriber's prefix covers ``topic`` (a subscription that arrived within
        this loop turn counts: it is read first)."""
        if self.socket.getsockopt(_EVENTS) & _POLLIN:
            self.read()
        wanted = self._wanted.get(topic)
        if wanted is None:
            wanted = self._wanted[topic] = any(topic.startswith(p) for p in self.prefixes)
        return wanted
