"""A small Python client of the posing server: send events and commands, subscribe to poses.

::

    from service.client import Client
    with Client("tcp://127.0.0.1:5570") as c:
        c.status()
        c.send_event({"kind": "sample", "t": 0.0, ...})
        sub = c.subscribe("default")          # snapshot first, then only newer frames
        for frame in sub.poses(timeout=1.0):  # PoseFrame: .seq, .positions (J, 3) float32
            ...

The subscription follows the Clone pattern (``docs/protocol.md`` §Late joiners): subscribe,
take a snapshot, drop frames not newer than it, count gaps, and take a new snapshot when the
rig or the server (``epoch``) changes; after such a resync the snapshot's pose is handed
over as a frame (``changed``: every region) unless a newer frame follows at once. ``latest_only=True`` drains the socket on every read
and hands over only the newest frame per character (conflation in the client library:
ZMQ_CONFLATE cannot be used with multi-frame messages, nor per topic).
"""
from __future__ import annotations

import collections
import itertools
import re
import time

import numpy as np
import zmq

from .errors import CurveRefused, EndpointError, ServiceError  # noqa: F401  (raised by Client.request)
from .protocol import (BLEND_PREFIX, DEFAULT_BASE, ECHO_PREFIX, BlendFrame, blend_topic_for, HARD_MAX_MESSAGE, Endpoints, EventEcho, EventMessage, Heartbeat, PoseFrame,
                       ProtocolError, Reply, Request, RigChanged, Snapshot, TOPIC_LOCAL_PREFIX, TOPIC_PREFIX,
                       decode_update, echo_topic_for, topic_for)


def _check_size(frames) -> None:
    """Never send a frame the server's libzmq would disconnect us for (ZMQ_MAXMSGSIZE): the
    events queued behind it on this connection could be lost. Smaller oversized messages are
    sent, and rejected and counted by the server (``too_large``)."""
    for f in frames:
        if len(f) > HARD_MAX_MESSAGE:
            raise ValueError(f"a frame of {len(f)} bytes exceeds the server's hard limit of "
                             f"{HARD_MAX_MESSAGE} bytes (docs/protocol.md, limits)")


#: ZMQ_MAXMSGSIZE of this client's DEALER (replies: ``keys`` of many keys, snapshots of big
#: rigs) and SUB (pose frames) sockets, bytes per frame: a peer sending a larger frame is
#: disconnected by libzmq before it is read (the next request times out; the SUB reconnects).
MAX_REPLY = 64 * 1024 * 1024
MAX_FRAME = 16 * 1024 * 1024


def _endpoints(where) -> Endpoints:
    if isinstance(where, Endpoints):
        return where
    if isinstance(where, dict):
        return Endpoints(**{k: list(v) if isinstance(v, (list, tuple)) else [v] for k, v in where.items()})
    return Endpoints.from_base(where or DEFAULT_BASE)


def endpoints_of(spec) -> Endpoints:
    """Where a server is: a base endpoint (``tcp://HOST:PORT``), or the path of the ready file
    ``sketchx serve --ready-file`` writes (its ``endpoints`` map). Raises :class:`EndpointError`."""
    import json
    from pathlib import Path
    if isinstance(spec, str) and not re.match(r"^[a-z]+://", spec):
        try:
            ready = json.loads(Path(spec).read_text())
        except OSError as e:
            raise EndpointError(spec, "not an endpoint (tcp://HOST:PORT) and not a readable ready file "
                                f"({e.strerror})") from None
        except json.JSONDecodeError as e:
            raise EndpointError(spec, f"not a ready file (not JSON: {e.msg})") from None
        if not isinstance(ready, dict) or not isinstance(ready.get("endpoints"), dict):
            raise EndpointError(spec, "not a ready file (no 'endpoints' map)")
        return _endpoints(ready["endpoints"])
    return _endpoints(spec)


class Client:
    """Sockets to one server (or proxy). ``where``: a base endpoint, an :class:`Endpoints`,
    or the ``endpoints`` map of the server's ready line. ``timeout`` in seconds.

    ``curve``: :class:`~service.curve.ClientKeys` for a server that uses CURVE
    (``ClientKeys.load(server_key_file, client_secret_file)``); every socket of this client
    then authenticates with them and is encrypted.

    ``number_events`` (default on): :meth:`send_event` numbers the events it pushes, ``n`` =
    0, 1, 2, ... per (character, source), replacing any ``n`` they carry, so that the server
    counts events lost on the way in (``status.counters.events_lost``, ``docs/protocol.md``)."""

    def __init__(self, where=None, *, timeout: float = 2.0, context=None, curve=None,
                 number_events: bool = True, max_reply: int = MAX_REPLY, max_frame: int = MAX_FRAME):
        self.endpoints = _endpoints(where)
        self.max_reply, self.max_frame = max_reply, max_frame
        self.number_events = number_events
        self._numbers = {}        # (character, source) -> the next n to send
        self.timeout = timeout
        self.curve = curve
        self.ctx = context or zmq.Context.instance()
        self._dealer = None
        self._watch = None        # with CURVE: the DEALER's handshakes (a refused key fails at once)
        self._push = None
        self._ids = itertools.count(1)

    # ------------------------------------------------------------ commands
    def _dealer_socket(self):
        if self._dealer is None:
            s = self._socket(zmq.DEALER)
            s.setsockopt(zmq.LINGER, 0)
            s.setsockopt(zmq.MAXMSGSIZE, self.max_reply)
            if self.curve is not None:
                from .curve import HandshakeWatch
                self._watch = HandshakeWatch(s)
            for ep in self.endpoints.commands:
                s.connect(ep)
            self._dealer = s
        return self._dealer

    def _drop_dealer(self) -> None:
        if self._watch is not None:
            self._watch.close()
        self._dealer.close(0)
        self._dealer = self._watch = None

    def _socket(self, kind):
        s = self.ctx.socket(kind)
        if self.curve is not None:
            self.curve.apply(s)
        return s

    def request(self, op: str, *, timeout: float | None = None, **fields) -> dict:
        """Send one request and wait for its reply (matched by ``id``).

        One request is in flight per socket, so an error reply *without* an id -- the server
        could not read the request's id: ``too_large``, ``malformed`` -- answers it, at once.
        Raises :class:`ServiceError` on an error reply and :class:`TimeoutError` when no reply
        came in time (the socket is then replaced, so a late reply cannot be mistaken); with
        CURVE, :class:`~service.errors.CurveRefused` (a ``TimeoutError``) as soon as the server
        refuses this client's key.
        """
        s = self._dealer_socket()
        rid = next(self._ids)
        frames = Request.encode(op, id=rid, **fields)
        _check_size(frames)
        s.send_multipart(frames)
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        poller = zmq.Poller()
        poller.register(s, zmq.POLLIN)
        if self._watch is not None:
            poller.register(self._watch.monitor, zmq.POLLIN)
        while True:
            left = deadline - time.monotonic()
            ready = dict(poller.poll(int(left * 1000) + 1)) if left > 0 else {}
            if s not in ready:
                # libzmq does not retry a connection whose key was refused: fail now, with the
                # reason; the next request makes a new socket (and handshake)
                why = self._watch.refused() if self._watch is not None else None
                if why is not None:
                    self._drop_dealer()
                    raise CurveRefused(f"{self.endpoints.commands}: {why}")
                if time.monotonic() < deadline:
                    continue
                self._drop_dealer()
                raise TimeoutError(f"no reply to {op!r} from {self.endpoints.commands} within "
                                   f"{self.timeout if timeout is None else timeout:g} s")
            try:
                body = Reply.decode(s.recv_multipart())
            except ProtocolError:
                continue  # not a reply of this protocol: wait for ours
            if body.get("id") != rid and (body.get("id") is not None or body.get("ok")):
                continue  # a late reply to an earlier request
            if not body["ok"]:
                e = body.get("error") or {}
                raise ServiceError(e.get("code"), e.get("message"), e.get("field"))
            return body

    def status(self) -> dict:
        return self.request("status")

    def snapshot(self, character: str = "default") -> Snapshot:
        return Snapshot.from_map(self.request("snapshot", character=character)["snapshot"])

    def command(self, command: str, /, character: str = "default", **args) -> dict:
        """A core command by name (``save_pose``, ``set_key``, ``reset``, ...)."""
        return self.request(command, character=character, **args)

    def load_character(self, spec: str, name: str | None = None, leader: str | None = None) -> dict:
        fields = {"spec": spec}
        if name is not None:
            fields["name"] = name
        if leader is not None:
            fields["leader"] = leader
        return self.request("load_character", **fields)

    def record(self, on: bool, path: str | None = None) -> dict:
        return self.request("record", on=on, **({"path": str(path)} if path else {}))

    # ------------------------------------------------------------ events
    def send_event(self, event) -> None:
        """Push one event (an ``Event`` or its dict form). Fire and forget: rejections are
        counted by the server (``status``), not answered; use ``request('event', ...)`` for
        an answer. Events still queued when a process exits are delivered only if its ZeroMQ
        context is terminated: ``close()``, then ``zmq.Context.instance().term()``.
        Numbered (``n``) unless the client was made with ``number_events=False``; a number
        is used up only by an event that was handed to ZeroMQ."""
        if not self.number_events:
            return self.send_raw(EventMessage.encode(event))
        if hasattr(event, "to_dict"):
            key = (event.character, event.source)
        else:                              # the server's defaults: a missing or nil name is "default"
            c, s = event.get("character"), event.get("source")
            key = ("default" if c is None else c, "default" if s is None else s)
            if not (isinstance(key[0], str) and isinstance(key[1], str)):
                return self.send_raw(EventMessage.encode(event))   # invalid: the server cannot number it either
        n = self._numbers.get(key, 0)
        self.send_raw(EventMessage.encode(event, n))
        self._numbers[key] = n + 1

    def send_raw(self, frames) -> None:
        """Push frames as they are on the events socket (also: tests of bad input)."""
        _check_size(frames)
        if self._push is None:
            s = self._socket(zmq.PUSH)
            s.setsockopt(zmq.LINGER, 10_000)  # on close, up to 10 s to deliver what is queued
            s.setsockopt(zmq.SNDTIMEO, int(1000 * self.timeout))
            for ep in self.endpoints.events:
                s.connect(ep)
            self._push = s
        try:
            self._push.send_multipart(frames)
        except zmq.Again:
            raise TimeoutError(f"events socket {self.endpoints.events} not accepting") from None

    # ------------------------------------------------------------ poses
    def subscribe(self, characters=None, *, latest_only: bool = False, rcvhwm: int = 1000,
                  wait_connected: float = 2.0, sockopts=None, local: bool = False,
                  echoes: bool = False, blend: bool = False) -> "Subscription":
        """A :class:`Subscription` to one character, several, or all (``None``).
        ``sockopts``: extra ZeroMQ options of the SUB socket, e.g. ``{zmq.RCVBUF: 4096}``.
        ``local``: frames with local transforms (``trs/`` topics: ``frame.local_translations``,
        ``frame.local_rotations``, ``frame.rotations``).
        ``echoes``: also receive :class:`EventEcho` s (every event applied or refused).
        ``blend``: also receive :class:`BlendFrame` s (ARKit's 52 curves of every pose)."""
        return Subscription(self, characters, latest_only=latest_only, rcvhwm=rcvhwm,
                            wait_connected=wait_connected, sockopts=sockopts, local=local, echoes=echoes,
                            blend=blend)

    def close(self) -> None:
        if self._watch is not None:
            self._watch.close()
        for s in (self._dealer, self._push):
            if s is not None:
                s.close()
        self._dealer = self._push = self._watch = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _Track:
    __slots__ = ("snapshot", "seq", "epoch", "rig", "positions")

    def __init__(self, snap: Snapshot):
        self.snapshot, self.seq, self.epoch, self.rig = snap, snap.seq, snap.epoch, snap.rig.rig
        self.positions = snap.positions


class Subscription:
    """Poses of some characters, late-joiner safe (see the module docstring).

    Counters: ``gaps`` (frames missed: sequence numbers skipped, e.g. dropped at the
    server's high-water mark), ``resyncs`` (snapshots taken after the first), ``conflated``
    (frames skipped on purpose in ``latest_only`` mode), ``stale`` (frames not newer than
    the snapshot, dropped); ``heard``: ``time.monotonic()`` of the last message read (a server
    heartbeats every second, so a ``heard`` seconds old means it has gone quiet); ``malformed`` (messages that failed ``decode_update``: a bad
    header, ``units`` not a finite number > 0, joint data of the wrong size; dropped).

    With ``echoes=True`` it also subscribes to the characters' event echoes (topic
    ``event/``): :meth:`recv` returns each :class:`EventEcho` in arrival order, never
    conflated (they carry no sequence number of the pose topic).
    """

    def __init__(self, client: Client, characters=None, *, latest_only=False, rcvhwm=1000,
                 wait_connected: float = 2.0, sockopts=None, local: bool = False, echoes: bool = False,
                 blend: bool = False):
        self.client = client
        self.local = local
        if isinstance(characters, str):
            characters = [characters]
        self.characters = set(characters) if characters else None
        self.latest_only = latest_only
        self.tracks: dict[str, _Track] = {}
        self.gaps = self.resyncs = self.conflated = self.stale = self.malformed = 0
        self.heard = time.monotonic()   # when the last message (any: heartbeats too) was read
        self._pending = collections.OrderedDict()
        self._echo_ids = itertools.count()
        s = client._socket(zmq.SUB)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.RCVHWM, rcvhwm)
        s.setsockopt(zmq.MAXMSGSIZE, client.max_frame)
        for k, v in (sockopts or {}).items():
            s.setsockopt(k, v)
        everything = TOPIC_LOCAL_PREFIX if local else TOPIC_PREFIX
        topics = [topic_for(c, local) for c in self.characters] if self.characters else [everything]
        if echoes:
            topics += [echo_topic_for(c) for c in self.characters] if self.characters else [ECHO_PREFIX]
        if blend:
            topics += [blend_topic_for(c) for c in self.characters] if self.characters else [BLEND_PREFIX]
        for topic in topics:
            s.setsockopt(zmq.SUBSCRIBE, topic)
        monitor = s.get_monitor_socket(zmq.EVENT_HANDSHAKE_SUCCEEDED) if wait_connected else None
        for ep in client.endpoints.poses:
            s.connect(ep)
        self.socket = s
        if monitor is not None:
            # Frames published before our subscription reaches the server are not ours to
            # see; waiting for the handshake makes the snapshot below cover them.
            self.connected = bool(monitor.poll(int(wait_connected * 1000)))
            s.disable_monitor()
            monitor.close(0)
        try:
            for c in sorted(self.characters or ()):
                self.resync(c)
        except BaseException:
            s.close(0)          # no snapshot (a server gone): no socket left behind either
            raise

    def resync(self, character: str) -> Snapshot:
        """Take a snapshot of ``character`` and continue from the sequence number it reflects."""
        if character in self.tracks:
            self.resyncs += 1
        snap = self.client.snapshot(character)
        self.tracks[character] = _Track(snap)
        return snap

    def snapshot(self, character: str = None) -> Snapshot:
        character = character or next(iter(self.tracks))
        return self.tracks[character].snapshot

    def positions(self, character: str) -> np.ndarray:
        """(J, 3) float32: the latest known positions (snapshot or newest frame)."""
        return self.tracks[character].positions

    def _accept(self, msg):
        """Clone-pattern bookkeeping for one decoded message; returns what is news for the
        caller: the message, the snapshot's pose after a resync the message did not cover,
        or None."""
        c = msg.character
        if self.characters is not None and c not in self.characters:
            return None  # prefix match of another name (pose/bob vs pose/bobby)
        if isinstance(msg, (EventEcho, BlendFrame)):
            return msg
        tr = self.tracks.get(c)
        resynced = None
        if tr is None or msg.epoch != tr.epoch:
            resynced = self.resync(c)
            tr = self.tracks[c]
        elif isinstance(msg, Heartbeat):
            if msg.seq <= tr.seq:
                return None
            self.gaps += msg.seq - tr.seq  # the newest frames never reached us
            resynced = self.resync(c)
            tr = self.tracks[c]
        elif isinstance(msg, RigChanged) or msg.rig != tr.rig:
            if msg.seq <= tr.seq:
                self.stale += 1
                return None
            resynced = self.resync(c)
            tr = self.tracks[c]
        if msg.seq <= tr.seq or not isinstance(msg, PoseFrame) or msg.rig != tr.rig:
            if resynced is None:
                self.stale += 1
                return None
            if isinstance(msg, RigChanged):
                return msg  # the snapshot already holds the new rig and pose
            return resynced.as_frame(self.local)
        if msg.seq > tr.seq + 1 and resynced is None:
            self.gaps += msg.seq - tr.seq - 1
        tr.seq = msg.seq
        tr.positions = msg.positions
        return msg

    def recv(self, timeout: float | None = None):
        """The next new :class:`PoseFrame` or :class:`RigChanged` (or :class:`EventEcho`, when
        subscribed to them), or None after ``timeout`` s."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            if self._pending:
                return self._pending.popitem(last=False)[1]
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not self.socket.poll(None if left is None else int(left * 1000)):
                return None
            self._read(zmq.NOBLOCK)
            if self.latest_only:
                while True:
                    try:
                        self._read(zmq.NOBLOCK)
                    except zmq.Again:
                        break
            if not self._pending and deadline is not None and time.monotonic() >= deadline:
                return None

    def _read(self, flags):
        frames = self.socket.recv_multipart(flags)
        self.heard = time.monotonic()
        try:
            msg = decode_update(frames)
        except ProtocolError:
            self.malformed += 1   # (counted, dropped: the stream goes on)
            return
        msg = self._accept(msg)
        if msg is None:
            return
        if isinstance(msg, EventEcho):
            self._pending[("echo", next(self._echo_ids))] = msg
        elif self.latest_only and isinstance(msg, PoseFrame):
            if self._pending.pop(msg.character, None) is not None:
                self.conflated += 1
            self._pending[msg.character] = msg
        else:
            key = msg.character if self.latest_only else (msg.character, msg.seq)
            self._pending[key] = msg

    def poses(self, timeout: float | None = None):
        """Iterate :class:`PoseFrame` s; stops when none arrives within ``timeout`` s."""
        while True:
            msg = self.recv(timeout)
            if msg is None:
                return
            if isinstance(msg, PoseFrame):
                yield msg

    def close(self) -> None:
        self.socket.close()


class LocalServer:
    """A ``python -m sketchx serve`` child process on free loopback ports, for scripts (the
    tests and benchmarks start their servers with it; ``sketchx demo`` runs its server in a
    thread of its own process instead). ``args`` are ``sketchx serve`` arguments (without
    ``--library``, the server keeps no pose library: ``--no-library``); the endpoints come from
    its ready line. Use as a context manager; :meth:`stop` sends SIGTERM and returns the exit
    status.
    ``command`` replaces ``python -m sketchx serve`` (any program that takes ``--bind`` and
    prints the same ready line).
    """

    def __init__(self, *args, bind: str = "tcp://127.0.0.1:*", ready_timeout: float = 120.0,
                 env=None, cwd=None, log_path=None, command=None):
        import json
        import os
        import selectors
        import subprocess
        import sys
        import tempfile
        cmd = list(command or [sys.executable, "-m", "sketchx", "serve"]) + ["--bind", bind, *map(str, args)]
        if command is None and "--library" not in cmd:
            cmd.append("--no-library")    # scripts, tests and benchmarks leave the user's library alone
        self._log = open(log_path, "w+") if log_path else tempfile.TemporaryFile("w+")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._log, text=True,
                                     env=env, cwd=cwd, start_new_session=True)
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + ready_timeout
        line = ""
        while not line.endswith("\n"):
            left = deadline - time.monotonic()
            if left <= 0 or self.proc.poll() is not None and not sel.select(0):
                self.stop(timeout=5)
                raise RuntimeError(f"server did not become ready ({' '.join(cmd)}): {self.log()[-2000:]}")
            if sel.select(min(left, 0.5)):
                chunk = os.read(self.proc.stdout.fileno(), 4096).decode()
                if not chunk and self.proc.poll() is not None:
                    continue
                line += chunk
        sel.close()
        self.ready = json.loads(line.splitlines()[0])
        self.endpoints = _endpoints(self.ready["endpoints"])
        self.epoch = self.ready["epoch"]

    @property
    def pid(self) -> int:
        return self.proc.pid

    def client(self, **kw) -> Client:
        return Client(self.endpoints, **kw)

    def log(self) -> str:
        """What the server wrote on stderr so far."""
        self._log.flush()
        self._log.seek(0)
        return self._log.read()

    def stop(self, sig=None, timeout: float = 10.0):
        """Signal the server (SIGTERM by default) and wait; kills it after ``timeout`` s."""
        import signal
        import subprocess
        if self.proc.poll() is None:
            self.proc.send_signal(sig or signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout:
            self.proc.stdout.close()
        return self.proc.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
