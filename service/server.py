"""The posing server: sockets and one ``zmq.Poller`` loop; the only place that owns time.

Single-threaded: one loop polls the events socket (PULL) and the command socket (ROUTER)
with a timeout, handles at most ``batch`` messages per socket per turn (so neither can
starve the other), and publishes on the pose socket (PUB). Per accepted event::

    frame -> size check -> msgpack -> event_from_dict -> character -> time order
          -> stamp (server receive time) -> record -> session.apply -> PoseFrame -> PUB

Events that are already queued when the loop reads are a batch: every one is applied and
recorded in order, and each character they changed is published once at the end of the
batch, with its latest pose (every frame carries the full pose); their echoes follow.
``publish_every_event`` publishes one frame per event instead (replay-exact streams, tests
that compare frames one by one).

Every failure along that path is an error reply (command socket) or a counted, logged
rejection (events socket) and the loop goes on. ``docs/protocol.md`` is the wire spec.

``sketchx serve`` (``sketchx/commands/serve.py``) runs it from the command line.
"""
from __future__ import annotations

import collections
import dataclasses
import logging
import os
import random
import re
import time
from dataclasses import dataclass

import zmq

from core.errors import CoreError, EventError, SketchxError
from core.fields import short
from core.events import COMMANDS, event_from_dict
from core.poses import validate_state
from core.posing import PosingSession, retarget
from core.transforms import JointFrames
from recordings.errors import RecordingError

from . import protocol as P
from .errors import ServiceError
from .files import BoundedRecorder, FileAccess, Forbidden
from .limits import Cap, RateLimiter, key_time_problem, pose_name_problem, recv_bounded
from .losses import LossCount
from .protocol import (DEFAULT_BASE, Endpoints, EventMessage, EventEcho, Heartbeat, PoseFrame, ProtocolError,  # noqa: F401
                       Reply, Request, RigChanged, RigDescription, Snapshot)

log = logging.getLogger("sketchx.server")

NAME_RE = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")
_LOG_FIRST = 10       # log the first N rejections of each kind, then every _LOG_EVERY-th
_LOG_EVERY = 1000


#: plain ints: pyzmq's enums cost a microsecond per operation on the per-event path
_EVENTS, _POLLIN = int(zmq.EVENTS), int(zmq.POLLIN)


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


class _Slot:
    """One character being posed: its session, its sequence counter, who it follows."""

    def __init__(self, name, character, session, max_sources: int = 4096):
        self.name, self.character, self.session = name, character, session
        self.frames = JointFrames.of_rig(character.rig)   # rest rotations: local transforms
        self.description = RigDescription.of_character(character, self.frames)
        self.rig = self.description.rig
        self.seq = 0
        self.t = 0.0              # source time of the last applied event
        self.ts = 0.0             # server receive time of the last applied event
        self.last_t = Cap(max_sources)  # source -> last accepted source time (bounded, LRU)
        self.open = collections.OrderedDict()  # (source, stroke) -> (receive time, last sample)
        self.open_per_source = collections.Counter()  # source -> strokes open
        self.leader = None        # name of the character this one follows, or None
        self._blend = None        # core.blendshapes.BlendRig, made when first wanted

    def blend_rig(self):
        if self._blend is None:
            from core.blendshapes import BlendRig
            self._blend = BlendRig(self.character)
        return self._blend


class _Batched:
    """A character's pose frame during a batch of events: published once, at its end."""

    __slots__ = ("slot", "t", "ts", "pose", "changed", "seq")

    def __init__(self, slot):
        self.slot, self.changed, self.seq = slot, set(), None

    def add(self, t, ts, pose) -> None:
        self.t, self.ts, self.pose = t, ts, pose
        self.changed.update(pose.changed)


class _Rejected(ServiceError):
    """An event or request the server refuses: the ``code``, ``message`` and ``field`` of the
    error reply (or of the counted rejection, on the events socket)."""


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


class PosingServer:
    """Sockets + loop. Build it, :meth:`add_character`, then :meth:`run` until :meth:`stop`.

    Parameters
    ----------
    endpoints : Endpoints to bind.
    session_factory : ``character -> session`` with ``apply(event) -> Pose | None``,
        ``pose()``, ``state()``, ``load_state(state)``; default ``core.posing.PosingSession``.
    recorder_factory : ``(path, server) -> writer`` with ``write(event_dict, received)`` and
        ``close()``; it may raise ``OSError`` or a ``SketchxError`` (the request is then
        rejected); default :func:`_default_recorder` (the ``recordings.format`` writer).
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
        self.recorder_factory = recorder_factory or _default_recorder
        self.ctx = context or zmq.Context.instance()
        self.epoch = random.getrandbits(31) or 1
        self.slots: dict[str, _Slot] = {}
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
        self._pending = None      # during a batch of events: name -> _Batched (what to publish)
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
        self._subscriptions = set()   # topic prefixes subscribers asked for
        self._local_wanted = {}       # character -> bool (cache, cleared when subscriptions change)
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
    def add_character(self, name: str, character, leader: str | None = None, spec: str | None = None) -> _Slot:
        """Load (or reload) a character under ``name``; publishes a :class:`RigChanged`.
        ``spec``: what it was loaded from (``"default"`` or a path), reported by ``status``."""
        if not NAME_RE.match(name):
            raise _Rejected("bad_request", f"character name {name!r}: use 1-64 of A-Z a-z 0-9 _ . -", "name")
        old = self.slots.get(name)
        slot = _Slot(name, character, self.session_factory(character), self.options.max_sources)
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

    def set_leader(self, slot: _Slot, leader: str | None) -> None:
        if leader is not None:
            lead = self.slots.get(leader)
            if lead is None:
                raise _Rejected("unknown_character", f"leader {leader!r} is not loaded", "leader")
            if lead is slot or lead.leader is not None:
                raise _Rejected("bad_request", f"{slot.name!r} cannot follow {leader!r} (no chains)", "leader")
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
                self.read_subscriptions()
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

    def read_subscriptions(self) -> None:
        """Read the XPUB's subscribe (``\\x01`` + prefix) and unsubscribe (``\\x00`` +
        prefix) messages: libzmq passes the first subscription to a prefix and the removal
        of its last one, so a set of prefixes is the whole state."""
        while True:
            try:
                msg = self.poses.recv(zmq.NOBLOCK)
            except zmq.Again:
                return
            if not msg:
                continue
            if msg[0] == 1 and len(self._subscriptions) < self.options.max_subscriptions:
                self._subscriptions.add(msg[1:])
            elif msg[0] == 1:
                self._subscriptions.add(b"")  # too many to track: compute every topic
            elif msg[0] == 0:
                self._subscriptions.discard(msg[1:])
            self._local_wanted.clear()

    def local_wanted(self, name: str) -> bool:
        """Whether a subscriber's prefix covers ``trs/<name>``."""
        if self.poses.getsockopt(_EVENTS) & _POLLIN:
            self.read_subscriptions()      # a subscription that arrived within this loop turn
        wanted = self._local_wanted.get(name)
        if wanted is None:
            topic = P.topic_for(name, local=True)
            wanted = self._local_wanted[name] = any(topic.startswith(p) for p in self._subscriptions)
        return wanted

    def echo_wanted(self, name: str, topic: bytes | None = None) -> bool:
        """Whether a subscriber's prefix covers ``event/<name>`` (event echoes are sent only then),
        or ``topic`` when given (``blend/<name>``)."""
        if self.poses.getsockopt(_EVENTS) & _POLLIN:
            self.read_subscriptions()
        topic = topic or P.echo_topic_for(name)
        wanted = self._local_wanted.get(topic)      # the same cache, keyed by the topic's bytes
        if wanted is None:
            wanted = self._local_wanted[topic] = any(topic.startswith(p) for p in self._subscriptions)
        return wanted

    def stop(self) -> None:
        self._running = False

    def close(self) -> None:
        """Close the recording and the take (flushed, complete) and the sockets."""
        self._stop_recording()
        self._stop_take()
        for s in (self.events, self.commands, self.poses):
            s.close()

    # ------------------------------------------------------------------ events
    def on_event_frames(self, frames, size: int = 0, whole: bool = True) -> None:
        """One message from the events socket (not ``whole``: it was ``size`` bytes, over the
        limit, and was not read)."""
        ts = time.time()
        t0 = time.perf_counter()
        self.counters["events"] += 1
        try:
            if not whole:
                raise _Rejected("too_large", f"{size} bytes > {self.options.max_message}", "event")
            self.handle_event(None, ts, decoded=self._decode_event(frames), pushed=True)
        except _Rejected as r:
            self._reject(r)
        except Exception as e:  # a bug below must not stop the server for everyone
            log.exception("internal error on an event")
            self._reject(_Rejected("internal", f"{type(e).__name__}: {str(e)[:200]}"))
        if self._pending is None:
            self.processing.append(time.perf_counter() - t0)
        else:
            self._batch_t0.append(t0)         # published (and timed) at the batch's end

    def flush_batch(self) -> None:
        """End a batch of events: publish each character it changed once, with its latest
        pose and every region the batch changed (setup order), then its followers; then the
        batch's event echoes, each with the seq of the frame that carries its pose."""
        pending, self._pending = self._pending, None
        for b in (pending or {}).values():
            if self.slots.get(b.slot.name) is not b.slot:
                continue                      # reloaded meanwhile: its rig notice went out
            order = {r: i for i, r in enumerate(b.slot.description.regions)}
            changed = tuple(sorted(b.changed, key=lambda r: order.get(r, len(order))))
            b.seq = self._publish_all(b.slot, b.t, b.ts, dataclasses.replace(b.pose, changed=changed))
        echoes, self._batch_echoes = self._batch_echoes, []
        wanted = {}                           # character -> echo_wanted, once per batch
        for slot, event, ts, seq, rejected in echoes:
            w = wanted.get(slot.name)
            if w is None:
                w = wanted[slot.name] = self.echo_wanted(slot.name)
            if w:
                self._echo(slot, event, ts, seq.seq if isinstance(seq, _Batched) else seq, rejected)
        if self._batch_t0:
            now = time.perf_counter()
            self.processing.extend(now - t0 for t0 in self._batch_t0)
            self._batch_t0 = []

    def _decode_event(self, frames):
        """The event map of an events-socket message (``EventMessage.decode``)."""
        try:
            return EventMessage.decode(frames, self.options.max_message)
        except ProtocolError as e:
            raise _Rejected(e.code, str(e), e.field) from None

    def handle_event(self, raw, ts: float, decoded=None, pushed: bool = False):
        """Validate, stamp, record, apply, publish. Returns the seq published (or None).
        ``raw`` is one events-socket frame, or None when ``decoded`` (the event map) is given.
        ``pushed``: it came on the events socket, so its ``n`` counts for ``events_lost``."""
        if raw is not None:                   # (a decoded event may itself be nil: invalid)
            decoded = self._decode_event([raw])
        try:
            event = event_from_dict(decoded)
        except EventError as e:
            if pushed:
                self.losses.seen_refused(decoded)
            raise _Rejected("invalid", f"event.{e.field}: {e.problem}", e.field) from None
        if pushed and event.n is not None:
            self.losses.seen((event.character, event.source), event.n)
        slot = self.slots.get(event.character)
        if slot is None:
            raise _Rejected("unknown_character", f"character {event.character!r:.70} is not loaded "
                            f"(have {sorted(self.slots)})", "character")
        if event.kind == "command" and event.args.get("from") is not None:
            event = self._pose_from(slot, event, ts)
        last = slot.last_t.get(event.source)
        if last is not None and event.t < last:
            raise self._echo(slot, event, ts, None, _Rejected(
                "out_of_order", f"t {event.t} earlier than {last} (source {event.source!r}, "
                f"character {slot.name!r})", "t"))
        if event.kind == "command":
            try:
                self._check_caps(slot, event)
            except _Rejected as r:
                raise self._echo(slot, event, ts, None, r) from None
        try:
            self._record(event, ts)
        except _Rejected as r:
            raise self._echo(slot, event, ts, None, r) from None
        try:
            pose = slot.session.apply(event)
        except CoreError as e:
            raise self._echo(slot, event, ts, None, _Rejected(
                "rejected", f"{type(e).__name__}: {e}", getattr(e, "field", None))) from None
        slot.last_t.touch(event.source, event.t)
        slot.t, slot.ts = event.t, ts
        self.counters["accepted"] += 1
        if event.kind == "sample":
            self._track_stroke(slot, event, ts)
        elif self.library is not None:
            self._keep_in_library(slot, event)
        seq = None if pose is None else self._publish_all(slot, event.t, ts, pose)
        self._echo(slot, event, ts, seq)
        return seq

    def _pose_from(self, slot, event, ts):
        """``load_pose {name, from}``: another character's saved pose, as the ``apply_state``
        event that is recorded and applied (a recording stays replayable on its own)."""
        other = self.slots.get(event.args["from"])
        saved = None if other is None else other.session.saved_poses.get(event.args["name"])
        if saved is None:
            raise self._echo(slot, event, ts, None, _Rejected(
                "rejected", f"no pose {event.args['name']!r} saved on character {event.args['from']!r}", "from"))
        state = {"regions": {k: v for k, v in saved["regions"].items() if k in slot.session.regions}}
        return dataclasses.replace(event, command="apply_state", args={"state": validate_state(state)})

    def _keep_in_library(self, slot, event) -> None:
        """Write a saved pose or the keys to the library; a failed write is logged, not fatal."""
        try:
            self.library.after_command(event, slot.name, slot.session,
                                       {n: s.session for n, s in self.slots.items()})
        except (OSError, SketchxError) as e:
            log.error("library %s: could not keep %s: %s", self.library.folder, event.command, e)
            self.counters["library_errors"] += 1

    def _echo(self, slot, event, ts, seq, rejected=None):
        """Publish what became of an event (:class:`EventEcho`); returns ``rejected``.
        During a batch it is kept for :meth:`flush_batch` (after the frames)."""
        if self._pending is not None:
            if self.options.echo:
                self._batch_echoes.append((slot, event, ts, seq, rejected))
            return rejected
        if self.options.echo and self.echo_wanted(slot.name):
            error = None if rejected is None else {"code": rejected.code, "field": rejected.field,
                                                   "message": rejected.message}
            EventEcho(slot.name, self.epoch, ts, rejected is None, seq, event.to_dict(), error).send(self.poses)
        return rejected

    def _publish_all(self, slot, t, ts, pose):
        """Publish a character's new pose, then retarget it onto its followers; returns the
        seq. During a batch of events only note it and return the :class:`_Batched`."""
        if self._pending is not None:
            b = self._pending.get(slot.name)
            if b is None:
                b = self._pending[slot.name] = _Batched(slot)
            b.add(t, ts, pose)
            return b
        seq = self._publish(slot, t, ts, pose.changed, pose.positions, _rotations(pose))
        for f in self.followers(slot.name):
            try:
                fpose = retarget(slot.session, f.session, pose.changed, _region_names(slot, f))
            except CoreError as e:
                self._reject(_Rejected("rejected", f"retarget onto {f.name!r}: {e}", None))
                continue
            if fpose is None:        # the follower has none of the changed regions
                continue
            f.t, f.ts = t, ts
            self._publish(f, t, ts, fpose.changed, fpose.positions, _rotations(fpose))
        return seq

    def _check_caps(self, slot, event) -> None:
        """Per-character tables that commands grow are bounded (``limit``); a key is on the
        timeline and a pose name makes a file name (``invalid``, ``service.limits``)."""
        o, sess = self.options, slot.session
        why = (key_time_problem(event.args["time"]) if event.command == "set_key" else
               pose_name_problem(event.args["name"]) if event.command == "save_pose" else None)
        if why is not None:
            raise _Rejected("invalid", why, "time" if event.command != "save_pose" else "name")
        if event.command == "save_pose" and event.args["name"] not in sess.saved_poses \
                and len(sess.saved_poses) >= o.max_poses:
            raise _Rejected("limit", f"{slot.name!r} has {o.max_poses} saved poses (the most); "
                            "overwrite one by name", "name")
        if event.command == "set_key" and len(sess.keys) >= o.max_keys and \
                all(abs(float(k) - event.args["time"]) > 1e-9 for k in sess.keys):
            raise _Rejected("limit", f"{slot.name!r} has {o.max_keys} keys (the most)", "time")

    def _record(self, event, ts) -> None:
        if self.take is not None:
            self._take_write(event, ts)
        if self.recorder is None:
            return
        try:
            self.recorder.write(event.to_dict(), ts)
        except RecordingError as e:  # this event cannot be written: reject it, keep recording
            raise _Rejected("invalid", f"event cannot be recorded: {e}", "event") from None
        except Exception as e:  # disk full, file removed: stop recording, keep serving
            log.error("recording to %s failed, recording stopped: %s", self.recording_path, e)
            self.counters["recording_errors"] += 1
            try:
                self._stop_recording()
            except Exception:
                self.recorder, self.recording_path = None, None

    def _track_stroke(self, slot, event, ts) -> None:
        """Remember live strokes so that ones whose source went quiet (a device unplugged
        mid-stroke, a client that never sends ``up``) are cancelled instead of kept forever."""
        key = (event.source, event.stroke)
        if event.phase in ("up", "cancel"):
            if slot.open.pop(key, None) is not None:
                self._closed(slot, event.source)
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

    @staticmethod
    def _closed(slot, source) -> None:
        n = slot.open_per_source[source] - 1
        if n > 0:
            slot.open_per_source[source] = n
        else:
            del slot.open_per_source[source]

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
        self._closed(slot, key[0])
        cancel = dataclasses.replace(last, phase="cancel", t=slot.last_t.get(last.source, last.t), n=None)
        n = self.counters["strokes_expired"] = self.counters["strokes_expired"] + 1
        if n <= _LOG_FIRST or n % _LOG_EVERY == 0:
            log.info("stroke %r of source %r on %s cancelled (#%d): %s", last.stroke, last.source,
                     slot.name, n, why)
        self._record(cancel, ts)
        try:
            pose = slot.session.apply(cancel)
        except CoreError as e:
            self._reject(_Rejected("rejected", f"cancelling stroke {last.stroke!r}: {e}", None))
            return
        self._echo(slot, cancel, ts, None if pose is None else self._publish_all(slot, cancel.t, ts, pose))

    def _publish(self, slot, t, ts, changed, positions, rotations=None) -> int:
        slot.seq += 1
        units = slot.character.metres_per_unit
        limited = getattr(slot.session, "limited", None)       # {region: factor} the limits scaled
        PoseFrame(slot.name, slot.seq, self.epoch, t, ts, changed, slot.rig, positions, units=units,
                  limited=limited).send(self.poses)
        if self.local_wanted(slot.name):
            PoseFrame(slot.name, slot.seq, self.epoch, t, ts, changed, slot.rig, None,
                      P.joint_trs(slot.frames, positions, rotations), units, limited).send(self.poses)
        if self.echo_wanted(slot.name, P.blend_topic_for(slot.name)):    # ARKit curves, opt-in
            P.BlendFrame(slot.name, slot.seq, self.epoch, t, ts,
                         slot.blend_rig().curves(positions)).send(self.poses)
        self.counters["published"] += 1
        return slot.seq

    def _reject(self, r: _Rejected, counter=None) -> None:
        """Count a rejection: events (default) or, with ``counter=self.request_errors``, an
        error reply on the command socket."""
        counter = self.rejections if counter is None else counter
        n = counter[r.code] = counter[r.code] + 1
        self.recent.append({"code": r.code, "field": r.field, "message": r.message,
                            "socket": "commands" if counter is self.request_errors else "events"})
        if n <= _LOG_FIRST or n % _LOG_EVERY == 0:
            log.warning("rejected (%s #%d): %s", r.code, n, r.message)

    # ------------------------------------------------------------------ commands
    def on_request_frames(self, frames, size: int = 0, whole: bool = True) -> None:
        """One message from the command socket (not ``whole``: over the size limit; ``frames``
        are the leading frames that fitted, the envelope of the error reply)."""
        ts = time.time()
        self.counters["requests"] += 1
        envelope, raw = Request.split(frames) if whole else (list(frames), None)
        peer = envelope[0] if envelope else None
        rid = None
        try:
            if not whole:
                raise _Rejected("too_large", f"{size} bytes > {self.options.max_message}", "request")
            if not envelope:
                raise _Rejected("malformed", "no envelope", "request")
            if not self._limiter.allow(peer, ts):
                raise _Rejected("rate_limited", f"more than {self.options.command_rate:g} requests/s "
                                "from this connection", "request")
            try:
                req = Request.decode_body(envelope, raw)
            except ProtocolError as e:
                rid = e.request_id
                raise _Rejected(e.code, str(e), e.field) from None
            rid = req.body.get("id")
            fields = self.handle_request(req, ts)
            reply = Reply.ok(envelope, rid, **fields)
        except _Rejected as r:
            self._reject(r, self.request_errors)
            reply = Reply.error(envelope, r.code, r.message, r.field, rid)
        except Exception as e:  # a bug below must not stop the server for everyone
            log.exception("internal error on a request")
            msg = f"{type(e).__name__}: {str(e)[:200]}"
            self._reject(_Rejected("internal", msg), self.request_errors)
            reply = Reply.error(envelope, "internal", msg, None, rid)
        if envelope:
            self.commands.send_multipart(reply)

    def _slot(self, body, key="character") -> _Slot:
        name = body.get(key, "default")
        if not isinstance(name, str):
            raise _Rejected("bad_request", f"expected {key!r}: a character name, got {short(name)}", key)
        slot = self.slots.get(name)
        if slot is None:
            raise _Rejected("unknown_character", f"character {name!r:.70} is not loaded (have {sorted(self.slots)})", key)
        return slot

    def handle_request(self, req: Request, ts: float) -> dict:
        op, body = req.op, req.body
        handler = _OPS.get(op)
        if handler is not None:
            return handler(self, body, ts)
        if op in COMMANDS:  # a core command by name: its fields are the command's arguments
            d = {k: v for k, v in body.items() if k not in ("v", "op", "id")}
            d.update(kind="command", command=op)
            d.setdefault("source", "command")
            d.setdefault("t", self._slot(body).t)
            return {"seq": self.handle_event(None, ts, decoded=d)}
        raise _Rejected("unknown_op", f"unknown op {short(op)} (known: {sorted(_OPS) + sorted(COMMANDS)})", "op")

    def op_status(self, body, ts) -> dict:
        return {"protocol": P.PROTOCOL_VERSION, "epoch": self.epoch, "pid": os.getpid(),
                "uptime": ts - self.started, "endpoints": self.bound.to_map(),
                "recording": self.recording_path,
                "counters": dict(self.counters), "rejected": dict(self.rejections),
                "request_errors": dict(self.request_errors),
                "recent_rejections": list(self.recent), "files": self.access.describe(),
                "curve": self.curve is not None,
                "take": None if self.take is None else {"name": self.take[0], "started": self.take[3]},
                "processing_us": self._processing_stats(),
                "characters": {n: {"seq": s.seq, "joints": len(s.character.rig), "rig": s.rig,
                                   "leader": s.leader, "regions": list(s.description.regions),
                                   "spec": getattr(s, "spec", None)}
                               for n, s in self.slots.items()}}

    def _processing_stats(self) -> dict:
        """Server time per event (receive -> published), over the last 4096 events."""
        if not self.processing:
            return {"events": 0, "p50": None, "p99": None, "max": None}
        xs = sorted(self.processing)
        pick = lambda q: round(xs[min(len(xs) - 1, int(q * len(xs)))] * 1e6, 1)  # noqa: E731
        return {"events": len(xs), "p50": pick(0.5), "p99": pick(0.99), "max": round(xs[-1] * 1e6, 1)}

    def op_snapshot(self, body, ts) -> dict:
        s = self._slot(body)
        pose = s.session.pose()
        return {"snapshot": Snapshot(s.name, s.seq, self.epoch, s.description, s.t, pose.positions, s.ts,
                                     P.joint_trs(s.frames, pose.positions, _rotations(pose)),
                                     s.character.metres_per_unit).to_map()}

    def op_event(self, body, ts) -> dict:
        ev = body.get("event")
        if not isinstance(ev, dict):
            raise _Rejected("bad_request", "expected 'event': a map", "event")
        return {"seq": self.handle_event(None, ts, decoded=ev)}

    def op_load_character(self, body, ts) -> dict:
        from characters import CharacterFileError, load_character
        spec, name, leader = body.get("spec", "default"), body.get("name"), body.get("leader")
        if not isinstance(spec, str) or not spec:
            raise _Rejected("bad_request", "expected 'spec': \"default\" or a path", "spec")
        if name is not None and not isinstance(name, str):
            raise _Rejected("bad_request", "expected 'name': a character name", "name")
        if leader is not None and not isinstance(leader, str):
            raise _Rejected("bad_request", "expected 'leader': a character name or nil", "leader")
        if spec != "default":
            try:
                spec = str(self.access.readable(spec))
            except Forbidden as e:
                raise _Rejected("forbidden", str(e), "spec") from None
        try:
            character = load_character(spec)
        except (CharacterFileError, CoreError, OSError, RecursionError) as e:
            raise _Rejected("rejected", f"cannot load {spec[:200]!r}: {str(e)[:300]}", "spec") from None
        name = name if name is not None else character.name
        if name not in self.slots and len(self.slots) >= self.options.max_characters:
            raise _Rejected("limit", f"{len(self.slots)} characters are loaded (the most)", "name")
        slot = self.add_character(name, character, leader=leader,
                                  spec=spec if spec == "default" else os.path.abspath(spec))
        return {"character": name, "seq": slot.seq, "rig": slot.rig, "joints": len(character.rig)}

    def op_follow(self, body, ts) -> dict:
        slot = self._slot(body)
        leader = body.get("leader")
        if leader is not None and not isinstance(leader, str):
            raise _Rejected("bad_request", "expected 'leader': a character name or nil", "leader")
        self.set_leader(slot, leader)
        return {"character": slot.name, "leader": slot.leader}

    def op_state(self, body, ts) -> dict:
        s = self._slot(body)
        out = {"character": s.name, "state": s.session.state()}
        if body.get("overlay"):  # what a viewer draws over the 3D view (core/overlay.py)
            from core.overlay import overlay
            out.update(overlay(s.session))
        return out

    def op_keys(self, body, ts) -> dict:
        s = self._slot(body)
        return {"character": s.name, "keys": [{"time": float(t), "pose": s.session.keys[t]}
                                              for t in sorted(s.session.keys)]}

    def op_load_state(self, body, ts) -> dict:
        s = self._slot(body)
        try:
            pose = s.session.load_state(body.get("state"))
        except CoreError as e:
            raise _Rejected("rejected", f"load_state: {type(e).__name__}: {str(e)[:300]}", "state") from None
        return {"seq": self._publish(s, s.t, ts, pose.changed, pose.positions, _rotations(pose))}

    def op_list_poses(self, body, ts) -> dict:
        s = self._slot(body)
        return {"character": s.name, "poses": sorted(s.session.saved_poses),
                "keys": sorted(float(k) for k in s.session.keys),
                "library": None if self.library is None else str(self.library.folder)}

    def op_record(self, body, ts) -> dict:
        on = body.get("on")
        if not isinstance(on, bool):
            raise _Rejected("bad_request", "expected 'on': true or false", "on")
        if on:
            path = body.get("path")
            if not isinstance(path, str) or not path:
                raise _Rejected("bad_request", "expected 'path': a file name", "path")
            try:
                real = self.access.writable(path)
            except Forbidden as e:
                raise _Rejected("forbidden", str(e), "path") from None
            self.start_recording(str(real), max_bytes=self.access.max_record_bytes)
        else:
            self._stop_recording()
        return {"recording": self.recording_path}

    # ------------------------------------------------------------------ takes
    def op_take_start(self, body, ts) -> dict:
        """Start take ``name``: a recording of its own in the takes folder (recordings/takes.py)."""
        from recordings import format as rformat
        from recordings.takes import take_path
        if self.takes_dir is None:
            raise _Rejected("rejected", "this server keeps no takes (sketchx serve --takes DIR)", "name")
        try:
            path = take_path(self.takes_dir, body.get("name"))
        except RecordingError as e:
            raise _Rejected("bad_request", str(e), "name") from None
        if path.exists() and not body.get("replace"):
            raise _Rejected("rejected", f"take {body['name']!r} exists (give 'replace': true)", "name")
        self._stop_take()
        started = time.time()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            writer = rformat.open_writer(
                str(path), characters={n: rformat.character_identity(sl.character) for n, sl in self.slots.items()},
                meta={"writer": "sketchx serve", "take": body["name"], "started": started, "epoch": self.epoch})
        except (OSError, SketchxError) as e:
            raise _Rejected("rejected", f"cannot record take to {str(path)!r}: {e}", "name") from None
        self.take = (body["name"], path, writer, started)
        log.info("take %s started: %s", body["name"], path)
        return {"take": body["name"], "path": str(path), "started": started}

    def op_take_stop(self, body, ts) -> dict:
        """Stop the take being recorded (``take``: None when there was none)."""
        name, path = (self.take[0], str(self.take[1])) if self.take else (None, None)
        self._stop_take()
        return {"take": name, "path": path}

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

    # ------------------------------------------------------------------ recording
    def start_recording(self, path: str, max_bytes: int | None = None) -> None:
        """Record every accepted event to ``path`` (at most ``max_bytes``: then it stops)."""
        self._stop_recording()
        try:
            self.recorder = self.recorder_factory(path, self)
        except (OSError, SketchxError) as e:
            raise _Rejected("rejected", f"cannot record to {path!r}: {e}", "path") from None
        if max_bytes is not None:
            self.recorder = BoundedRecorder(self.recorder, max_bytes)
        self.recording_path = path
        log.info("recording to %s", path)

    def _stop_recording(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            log.info("recording closed: %s", self.recording_path)
        self.recorder, self.recording_path = None, None


_OPS = {"status": PosingServer.op_status, "snapshot": PosingServer.op_snapshot,
        "event": PosingServer.op_event, "load_character": PosingServer.op_load_character,
        "follow": PosingServer.op_follow, "state": PosingServer.op_state,
        "load_state": PosingServer.op_load_state, "list_poses": PosingServer.op_list_poses,
        "keys": PosingServer.op_keys,
        "record": PosingServer.op_record,
        "take_start": PosingServer.op_take_start, "take_stop": PosingServer.op_take_stop}


def _region_names(leader, follower) -> dict:
    """{leader region: follower region} by the region alias table (``core.regionnames``),
    made once per pair of sessions."""
    cached = getattr(follower, "_region_names", None)
    if cached is None or cached[0] is not leader.session or cached[1] is not follower.session:
        from core.regionnames import match_regions
        cached = follower._region_names = (leader.session, follower.session,
                                           match_regions(leader.session.regions, follower.session.regions))
    return cached[2]


def _rotations(pose):
    """A pose's (J, 4) world-from-rest rotations, or None (all identity; poses without them)."""
    return getattr(pose, "rotations", None)


def _default_recorder(path, server):
    """The ``recordings.format`` writer, with a header naming the characters being posed."""
    from recordings import format as rformat
    return rformat.open_writer(path, characters={n: rformat.character_identity(s.character)
                                                 for n, s in server.slots.items()},
                               meta={"writer": "sketchx serve", "epoch": server.epoch})
