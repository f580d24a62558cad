"""The posing server: sockets and one ``zmq.Poller`` loop; the only place that owns time.

Single-threaded: one loop polls the events socket (PULL) and the command socket (ROUTER)
with a timeout, handles at most ``batch`` messages per socket per turn (so neither can
starve the other), and publishes on the pose socket (XPUB). ``docs/protocol.md`` is the wire
spec. :class:`PosingServer` is made of one part per concern, each in its own module:

- ``service/pipeline.py``: the events path (decode, validate, order, record, apply, publish,
  echo) and the batching of queued events;
- ``service/operations.py``: the command socket's requests, one ``op_*`` handler per op;
- ``service/recording.py``: the recording and the take every accepted event is written to;
- ``service/expiry.py``: open strokes, cancelled when their source goes quiet;
- ``service/subscriptions.py``: which opt-in topics the subscribers want (XPUB);
- ``service/slots.py``: one character being posed (session, seq, leader).

Every failure along the way is an error reply (command socket) or a counted, logged
rejection (events socket) and the loop goes on.

``sketchx serve`` (``sketchx/commands/serve.py``) runs it from the command line.
"""
from __future__ import annotations

import collections
import logging
import random
import time
from dataclasses import dataclass

import zmq

from core.posing import PosingSession

from . import protocol as P
from .errors import Rejected
from .expiry import StrokeExpiry
from .files import FileAccess
from .limits import RateLimiter, recv_bounded
from .losses import LossCount
from .operations import Operations
from .pipeline import EventPipeline
from .protocol import (DEFAULT_BASE, Endpoints, EventMessage, EventEcho, Heartbeat, PoseFrame, ProtocolError,  # noqa: F401
                       Reply, Request, RigChanged, RigDescription, Snapshot)
from .recording import Recording, default_recorder
from .slots import NAME_RE, CharacterSlot
from .subscriptions import Subscriptions

log = logging.getLogger("sketchx.server")


@dataclass
class ServerOptions:
    """Tunables (the defaults are documented in ``docs/protocol.md``)."""

    max_message: int = P.MAX_MESSAGE        # bytes; larger events/requests are rejected
    pub_hwm: int = 1000                     # per-subscriber queue (messages) before PUB drops
    pub_sndbuf: int = 0                     # kernel send buffer per subscriber, bytes (0: OS default)
    in_hwm: int = 100                       # inbound queue per connection (messages): then backpressure
    reply_hwm: int = 10000                  # replies queued per command client (messages) before ROUTER drops
    batch: int = 256                        # messages per socket per loop turn
    poll_ms: int = 100                      # poll timeout: how soon a stop request is seen
    heartbeat: float = 1.0                  # seconds between heartbeats per character (0: none)
    command_rate: float = 500.0             # requests per second per client (token refill)
    command_burst: float = 1000.0           # token bucket size
    stroke_timeout: float = 5.0             # a stroke with no sample for this long is cancelled
    max_open_strokes: int = 64              # per source of a character; beyond it its stalest is cancelled
    echo: bool = True                       # publish an EventEcho (topic event/<character>) per event
    publish_every_event: bool = False       # one pose frame per event, not one per character per batch
    max_open_total: int = 4096              # per character, all sources; beyond it the stalest is cancelled
    max_sources: int = 4096                 # sources remembered per character (time order), LRU
    max_poses: int = 1000                   # saved poses per character (save_pose of a new name)
    max_keys: int = 10000                   # animation keys per character (set_key at a new time)
    max_peers: int = 4096                   # rate-limit buckets (command clients) remembered, LRU
    max_subscriptions: int = 4096           # distinct topic prefixes tracked on the pose socket
    max_characters: int = 64                # characters a client may have loaded (load_character)


def default_session_factory(character):
    from core.kernels import warm
    warm()               # the kernels compiled (or loaded from the cache) before the first event
    return PosingSession(character)


def _drain(socket, handle, batch: int, limit: int) -> None:
    """Handle at most ``batch`` waiting messages of ``socket`` (so no socket starves another),
    each read whole but copied only up to ``limit`` bytes (:func:`~service.limits.recv_bounded`)."""
    for _ in range(batch):
        try:
            frames, size, whole = recv_bounded(socket, limit)
        except zmq.Again:
            return
        handle(frames, size, whole)


class PosingServer(EventPipeline, Operations, Recording, StrokeExpiry):
    """Sockets + loop. Build it, :meth:`add_character`, then :meth:`run` until :meth:`stop`.

    Parameters
    ----------
    endpoints : Endpoints to bind.
    session_factory : ``character -> session`` with ``apply(event) -> Pose | None``,
        ``pose()``, ``state()``, ``load_state(state)``; default ``core.posing.PosingSession``.
    recorder_factory : ``(path, server) -> writer`` with ``write(event_dict, received)`` and
        ``close()``; it may raise ``OSError`` or a ``SketchxError`` (the request is then
        rejected); default :func:`service.recording.default_recorder` (the ``recordings.format`` writer).
    access : :class:`~service.files.FileAccess`, which files ``record`` and ``load_character``
        requests may touch (default: none).
    curve : :class:`~service.curve.CurveServer` to make every socket a CURVE server (only
        authorised client keys connect), or None.
    """

    def __init__(self, endpoints: Endpoints, *, options: ServerOptions | None = None,
                 session_factory=None, recorder_factory=None, context=None, access=None, curve=None):
        self.options = options or ServerOptions()
        self.access = access or FileAccess()
        self.curve = curve
        self.session_factory = session_factory or default_session_factory
        self.recorder_factory = recorder_factory or default_recorder
        self.ctx = context or zmq.Context.instance()
        self.epoch = random.getrandbits(31) or 1
        self.slots: dict[str, CharacterSlot] = {}
        self.counters = collections.Counter(dict.fromkeys(
            ("events", "accepted", "published", "requests", "strokes_expired", "recording_errors"), 0))
        self.rejections = collections.Counter()       # events socket: code -> count
        self.losses = LossCount(self.counters, self.options.max_sources)  # senders' numbers: events_lost
        self.request_errors = collections.Counter()   # command socket error replies: code -> count
        self.recent = collections.deque(maxlen=20)
        self.processing = collections.deque(maxlen=4096)  # seconds per event, receive -> published
        self.recorder = None
        self.recording_path = None
        self.library = None           # a characters.library.PoseLibrary: saved poses and keys on disk
        self.takes_dir = None         # where take_start writes takes (recordings/takes.py); None: no takes
        self.take = None              # (name, path, writer, started) of the take being recorded
        self._limiter = RateLimiter(self.options.command_rate, self.options.command_burst,
                                    self.options.max_peers)
        self._pending = None      # during a batch of events: name -> pipeline.Batched (what to publish)
        self._batch_echoes = []   # during a batch: the echoes, published after the frames
        self._batch_t0 = []       # perf_counter at each batched event's receive
        self._running = False
        self.started = time.time()
        o = self.options
        self.events = self._socket(zmq.PULL, endpoints.events, RCVHWM=o.in_hwm)
        self.commands = self._socket(zmq.ROUTER, endpoints.commands, RCVHWM=o.in_hwm,
                                     SNDHWM=o.reply_hwm, ROUTER_MANDATORY=0)
        # XPUB: a PUB that also tells which topics are subscribed, so that frames with local
        # transforms (``trs/<character>``) are computed only while someone wants them.
        self.poses = self._socket(zmq.XPUB, endpoints.poses, SNDHWM=o.pub_hwm, MAXMSGSIZE=1024,
                                  **({"SNDBUF": o.pub_sndbuf} if o.pub_sndbuf > 0 else {}))
        self.subscriptions = Subscriptions(self.poses, o.max_subscriptions)
        self.bound = Endpoints(*[[s.getsockopt_string(zmq.LAST_ENDPOINT)] if len(eps) == 1 else list(eps)
                                 for s, eps in ((self.events, endpoints.events),
                                                (self.commands, endpoints.commands),
                                                (self.poses, endpoints.poses))])

    def _socket(self, kind, endpoints, **opts):
        s = self.ctx.socket(kind)
        s.setsockopt(zmq.LINGER, 200)
        if kind not in (zmq.PUB, zmq.XPUB):
            s.setsockopt(zmq.MAXMSGSIZE, P.HARD_MAX_MESSAGE)
        if self.curve is not None:
            self.curve.serve(s)
        for k, v in opts.items():
            s.setsockopt(getattr(zmq, k), v)
        try:
            for ep in endpoints:
                s.bind(ep)
        except zmq.ZMQError as e:
            s.close(0)
            raise OSError(f"cannot bind {ep}: {e}") from None
        return s

    # ------------------------------------------------------------------ characters
    def add_character(self, name: str, character, leader: str | None = None, spec: str | None = None) -> CharacterSlot:
        """Load (or reload) a character under ``name``; publishes a :class:`RigChanged`.
        ``spec``: what it was loaded from (``"default"`` or a path), reported by ``status``."""
        if not NAME_RE.match(name):
            raise Rejected("bad_request", f"character name {name!r}: use 1-64 of A-Z a-z 0-9 _ . -", "name")
        old = self.slots.get(name)
        slot = CharacterSlot(name, character, self.session_factory(character), self.options.max_sources)
        slot.spec = spec
        if old is not None:
            slot.seq, slot.leader = old.seq, old.leader
        if leader is not None:
            self.set_leader(slot, leader)
        self.slots[name] = slot
        if self.library is not None:
            self.library.restore(name, slot.session)
        slot.seq += 1
        rig_changed = RigChanged(name, slot.seq, self.epoch, time.time(), len(character.rig), slot.rig)
        rig_changed.send(self.poses)
        rig_changed.send(self.poses, local=True)
        self.counters["published"] += 1
        log.info("character %s loaded: %d joints, rig %s", name, len(character.rig), slot.rig)
        return slot

    def set_leader(self, slot: CharacterSlot, leader: str | None) -> None:
        if leader is not None:
            lead = self.slots.get(leader)
            if lead is None:
                raise Rejected("unknown_character", f"leader {leader!r} is not loaded", "leader")
            if lead is slot or lead.leader is not None:
                raise Rejected("bad_request", f"{slot.name!r} cannot follow {leader!r} (no chains)", "leader")
        slot.leader = leader

    def followers(self, name: str):
        return [s for s in self.slots.values() if s.leader == name]

    # ------------------------------------------------------------------ loop
    def run(self) -> None:
        """Serve until :meth:`stop` (safe to call from a signal handler)."""
        poller = zmq.Poller()
        poller.register(self.events, zmq.POLLIN)
        poller.register(self.commands, zmq.POLLIN)
        poller.register(self.poses, zmq.POLLIN)       # XPUB: (un)subscriptions
        self._running = True
        batch, hb = self.options.batch, self.options.heartbeat
        next_hb = time.monotonic() + (hb if hb > 0 else 1.0)
        while self._running:
            ready = dict(poller.poll(self.options.poll_ms))
            if self.poses in ready:
                self.subscriptions.read()
            if time.monotonic() >= next_hb:
                if hb > 0:
                    self.heartbeat()
                self.expire_strokes(time.time())
                next_hb = time.monotonic() + (hb if hb > 0 else 1.0)
            limit = self.options.max_message
            if self.events in ready:
                if not self.options.publish_every_event:
                    self._pending = {}
                try:
                    _drain(self.events, self.on_event_frames, batch, limit)
                finally:
                    self.flush_batch()
            if self.commands in ready:
                _drain(self.commands, self.on_request_frames, batch, limit)

    def heartbeat(self) -> None:
        """Tell subscribers, per character, the last seq published (see :class:`Heartbeat`)."""
        ts = time.time()
        for s in self.slots.values():
            hb = Heartbeat(s.name, s.seq, self.epoch, ts, s.rig)
            hb.send(self.poses)
            hb.send(self.poses, local=True)

    def stop(self) -> None:
        self._running = False

    def close(self) -> None:
        """Close the recording and the take (flushed, complete) and the sockets."""
        self._stop_recording()
        self._stop_take()
        for s in (self.events, self.commands, self.poses):
            s.close()
