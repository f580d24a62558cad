"""Every frame on the wire, in one place (``docs/protocol.md`` is the language-neutral spec).

Three sockets, three kinds of traffic (the ZeroMQ guide's Clone pattern):

- **events** (server PULL, clients PUSH): one frame, a msgpack map, the event's dict form
  (``docs/events.md``) -- :class:`EventMessage`.
- **commands** (server ROUTER, clients DEALER or REQ): envelope frames + one msgpack map
  request; the reply echoes the envelope -- :class:`Request`, :class:`Reply`.
- **poses** (server XPUB, clients SUB): ``[topic, header, joint data]`` -- :class:`PoseFrame`,
  :class:`RigChanged` and :class:`Heartbeat`; :func:`decode_update` tells them apart by the
  header's ``type``. Two topic families carry the same messages: ``pose/<character>`` (joint
  world positions) and, for subscribers that ask for them, ``trs/<character>`` (world
  positions and rotations plus each joint's transform relative to its parent).
  Echoes of applied and refused events (:class:`EventEcho`) travel on the same socket under
  their own topic prefix ``event/``, which pose subscribers (``pose/``, ``trs/``) never receive.

A snapshot (``op: snapshot`` on the command socket) carries a :class:`RigDescription` and
the current pose with the sequence number it reflects (:class:`Snapshot`).

Every message class owns its framing: ``encode() -> frames`` / ``decode(frames)`` plus
``send(socket)`` / ``recv(socket)``. Decoding never trusts the peer: anything malformed is a
:class:`ProtocolError` naming the frame or field.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import msgpack
import numpy as np
import zmq

from core.fields import short

from .errors import EndpointError, ProtocolError  # noqa: F401  (ProtocolError: part of this module's API)

#: Where a server binds by default: events PORT, commands PORT+1, poses PORT+2.
DEFAULT_BASE = "tcp://127.0.0.1:5570"

#: Version of this protocol; every header and request/reply map carries it as ``v``.
PROTOCOL_VERSION = 1

#: Topic prefix of every message on the pose socket; the topic is ``pose/<character>``.
TOPIC_PREFIX = b"pose/"

#: Topic prefix of the same messages with local transforms: ``trs/<character>`` (opt-in).
TOPIC_LOCAL_PREFIX = b"trs/"

#: Topic prefix of event echoes on the pose socket: ``event/<character>`` (:class:`EventEcho`).
ECHO_PREFIX = b"event/"

#: Joint data layout of a pose frame: 3 little-endian float32 per joint (x, y, z), rig order.
LAYOUT_POSITIONS = "p3"
#: Joint data layout on ``trs/`` topics: 14 float32 per joint -- world position (3), world
#: rotation (4, quaternion x y z w), translation relative to the parent (3), rotation
#: relative to the parent (4, x y z w); ``core.transforms`` defines them.
LAYOUT_LOCAL = "p3q4t3q4"
TRS_WIDTH = 14

#: Requests and events larger than this (bytes, all frames of a message together) get a
#: counted ``too_large`` rejection.
MAX_MESSAGE = 64 * 1024
#: ZMQ_MAXMSGSIZE on the inbound sockets (per frame): a peer sending a frame larger than
#: this is disconnected by libzmq before the server sees it. Messages up to it are read and
#: rejected ``too_large`` by the check above, so what the sender queued behind them arrives.
HARD_MAX_MESSAGE = 4 * 1024 * 1024
#: Deepest nesting of maps and arrays accepted in a decoded message (the event or request
#: map itself is level 1).
MAX_DEPTH = 32

_F32 = np.dtype("<f4")
_packb = msgpack.Packer(use_bin_type=True).pack
_unpackb = msgpack.unpackb  # raw=False (str as str) is msgpack >= 1.0's default


_SNDMORE = int(zmq.SNDMORE)


def send_frames(socket, frames, flags: int = 0) -> None:
    """``socket.send_multipart(frames, flags)`` with plain int flags: pyzmq's own does its
    per-frame flag arithmetic on enums, a few microseconds per message on the publish path."""
    flags = int(flags)
    last = len(frames) - 1
    for i, f in enumerate(frames):
        socket.send(f, flags | _SNDMORE if i < last else flags)


def pack(obj) -> bytes:
    """msgpack-encode ``obj`` (str as str, bytes as bin)."""
    return _packb(obj)


def unpack(data, what: str = "message"):
    """msgpack-decode one frame; raises :class:`ProtocolError` on anything malformed.

    Bounded at the boundary: no string, bin, array or map may declare more elements than the
    frame has bytes, and maps/arrays nest at most :data:`MAX_DEPTH` deep (``malformed``).
    """
    n = len(data)
    try:
        obj = msgpack.unpackb(data, raw=False, strict_map_key=False, max_str_len=n, max_bin_len=n,
                              max_array_len=n, max_map_len=n, max_ext_len=n)
    except (ValueError, msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, TypeError) as e:
        raise ProtocolError(what, f"malformed msgpack ({type(e).__name__}: {str(e)[:200]})") from None
    t = type(obj)
    if (t is dict or t is list) and not _depth_ok(obj, MAX_DEPTH - 1):
        raise ProtocolError(what, f"nested deeper than {MAX_DEPTH} levels")
    return obj


def within_depth(obj, depth: int = MAX_DEPTH) -> bool:
    """Whether maps/arrays (dicts/lists) nest at most ``depth`` levels in ``obj`` (``obj``
    itself level 1): the rule of :func:`unpack`, for messages decoded elsewhere (JSON)."""
    t = type(obj)
    return not (t is dict or t is list) or _depth_ok(obj, depth - 1)


def _depth_ok(obj, left: int) -> bool:
    """Whether the maps/arrays inside ``obj`` nest at most ``left`` further levels (recursion
    bounded by ``left``, so never a RecursionError)."""
    for v in (obj.values() if type(obj) is dict else obj):
        t = type(v)
        if (t is dict or t is list) and (left == 0 or not _depth_ok(v, left - 1)):
            return False
    return True


def topic_for(character: str, local: bool = False) -> bytes:
    """The pose topic of a character: ``b"pose/" + name`` (UTF-8), or ``b"trs/" + name``
    for the frames with local transforms."""
    return (TOPIC_LOCAL_PREFIX if local else TOPIC_PREFIX) + character.encode()


def joint_trs(frames, positions, rotations=None) -> np.ndarray:
    """(J, 14) float32 joint data of layout ``p3q4t3q4`` for a pose.

    ``frames``: a :class:`core.transforms.JointFrames` of the rig; ``positions`` (J, 3) world;
    ``rotations`` (J, 4) world-from-rest quaternions or None (identity).
    """
    out = np.empty((len(frames), TRS_WIDTH), dtype=_F32)
    out[:, 0:3] = positions
    out[:, 3:7] = frames.world_rotations(rotations)
    t, q = frames.local(positions, rotations)
    out[:, 7:10] = t
    out[:, 10:14] = q
    return out


def echo_topic_for(character: str) -> bytes:
    """The event-echo topic of a character: ``b"event/" + name`` (UTF-8)."""
    return ECHO_PREFIX + character.encode()


def rig_hash16(full_hash: str) -> str:
    """The wire form of a rig hash: the first 16 hex digits of the rig's sha256."""
    return full_hash[:16]


@dataclass
class Endpoints:
    """Where each of the three sockets binds (or, for a client, connects)."""

    events: list = field(default_factory=list)
    commands: list = field(default_factory=list)
    poses: list = field(default_factory=list)

    @classmethod
    def from_base(cls, base: str) -> "Endpoints":
        """``tcp://HOST:PORT`` -> PORT, PORT+1, PORT+2 (events, commands, poses);
        ``tcp://HOST:*`` -> three ephemeral ports; ``ipc://PATH`` -> ``PATH-events`` ...;
        ``inproc://NAME`` likewise."""
        m = re.fullmatch(r"tcp://(.+):(\d+|\*)", base)
        if m:
            host, port = m.groups()
            if port == "*":
                return cls([base], [base], [base])
            p = int(port)
            return cls([f"tcp://{host}:{p}"], [f"tcp://{host}:{p + 1}"], [f"tcp://{host}:{p + 2}"])
        m = re.fullmatch(r"(ipc|inproc)://(.+)", base)
        if m:
            return cls([f"{base}-events"], [f"{base}-commands"], [f"{base}-poses"])
        raise EndpointError(base, "expected tcp://HOST:PORT, tcp://HOST:*, ipc://PATH or inproc://NAME")

    def merge(self, other: "Endpoints") -> "Endpoints":
        return Endpoints(self.events + other.events, self.commands + other.commands, self.poses + other.poses)

    def to_map(self) -> dict:
        return {"events": list(self.events), "commands": list(self.commands), "poses": list(self.poses)}



# ----------------------------------------------------------------------------- events
class EventMessage:
    """An event, client -> server on the events socket.

    Frames: ``[msgpack map]`` -- the event's dict form (``core.events``: ``kind``, ``t``,
    ``character``, ``source``, ...). The server validates it with ``event_from_dict``.
    """

    @staticmethod
    def encode(event, n: int | None = None) -> list:
        """The frames of an event (an ``Event`` or its dict form); ``n``: the sender's number
        of it, set (or replaced) in the map."""
        d = event.to_dict() if hasattr(event, "to_dict") else dict(event)
        if n is not None:
            d["n"] = n
        return [pack(d)]

    @staticmethod
    def decode(frames, max_size: int | None = None):
        """The decoded (not yet validated) event map; raises :class:`ProtocolError`
        (code ``malformed``, or ``too_large`` for a frame over ``max_size`` bytes)."""
        if len(frames) != 1:
            raise ProtocolError("event", f"expected 1 frame, got {len(frames)}")
        if max_size is not None and len(frames[0]) > max_size:
            raise ProtocolError("event", f"{len(frames[0])} bytes > {max_size}", "too_large")
        return unpack(frames[0], "event")

    @classmethod
    def send(cls, socket, event, flags: int = 0) -> None:
        send_frames(socket, cls.encode(event), flags)


# ----------------------------------------------------------------------------- poses
def _limited_map(m) -> dict:
    """A pose header's ``limited`` ({region: factor}, absent: {}), checked."""
    if m is None:
        return {}
    if not isinstance(m, dict) or not all(isinstance(k, str) and type(v) in (int, float) and 0 < v <= 1
                                          for k, v in m.items()):
        raise ProtocolError("header.limited", "expected a map of region name -> factor in (0, 1]")
    return {k: float(v) for k, v in m.items()}


class PoseFrame:
    """A character's pose after one event, server -> subscribers on the pose socket.

    Frames:

    0. topic: ``pose/<character>`` (UTF-8)
    1. header: msgpack map ``{v, type: "pose", character, seq, epoch, t, ts, changed,
       joints, rig, layout, units[, limited]}`` (``units``: metres per character unit;
       ``limited``: {region: factor} of the regions whose stroke the reach limits scaled,
       present only when one was)
    2. joint data: ``joints * 3`` little-endian float32, (x, y, z) per joint in rig order,
       character units (times ``units``: metres), world frame (layout ``p3``, topic ``pose/``); or, with ``trs`` (topic
       ``trs/``, layout ``p3q4t3q4``), ``joints * 14`` float32 per joint: world position,
       world rotation (x y z w), local translation, local rotation (x y z w).

    ``positions`` : (J, 3) float32; ``trs`` : (J, 14) float32 or None; ``limited`` : {region:
    factor in (0, 1)} (empty: every region as drawn).
    """

    __slots__ = ("character", "seq", "epoch", "t", "ts", "changed", "rig", "positions", "trs", "units",
                 "limited")
    type = "pose"

    def __init__(self, character: str, seq: int, epoch: int, t: float, ts: float,
                 changed, rig: str, positions, trs=None, units: float = 1.0, limited=None):
        self.character, self.seq, self.epoch = character, seq, epoch
        self.limited = dict(limited) if limited else {}
        self.t, self.ts, self.changed, self.rig = t, ts, tuple(changed), rig
        self.positions = positions if trs is None else trs[:, 0:3]
        self.trs = trs
        self.units = units

    @property
    def rotations(self):
        """(J, 4) world rotations (x y z w), or None on a ``pose/`` frame."""
        return None if self.trs is None else self.trs[:, 3:7]

    @property
    def local_translations(self):
        """(J, 3) translations relative to each joint's parent, or None on a ``pose/`` frame."""
        return None if self.trs is None else self.trs[:, 7:10]

    @property
    def local_rotations(self):
        """(J, 4) rotations relative to each joint's parent (x y z w), or None."""
        return None if self.trs is None else self.trs[:, 10:14]

    def encode(self) -> list:
        if self.trs is not None:
            p, layout, prefix = np.asarray(self.trs, dtype=_F32), LAYOUT_LOCAL, TOPIC_LOCAL_PREFIX
        else:
            p, layout, prefix = self.positions, LAYOUT_POSITIONS, TOPIC_PREFIX
            p = p.astype(_F32) if isinstance(p, np.ndarray) else np.asarray(p, dtype=_F32)
        head = {"v": PROTOCOL_VERSION, "type": "pose", "character": self.character,
                "seq": self.seq, "epoch": self.epoch, "t": self.t, "ts": self.ts,
                "changed": list(self.changed), "joints": p.shape[0], "rig": self.rig,
                "layout": layout, "units": self.units}
        if self.limited:
            head["limited"] = {str(k): float(v) for k, v in self.limited.items()}
        header = _packb(head)
        return [prefix + self.character.encode(), header, p.tobytes()]

    def send(self, socket, flags: int = 0) -> None:
        send_frames(socket, self.encode(), flags)

    def __repr__(self):
        return (f"PoseFrame({self.character!r}, seq={self.seq}, t={self.t}, "
                f"changed={self.changed}, joints={len(self.positions)})")


def _header_only(msg, local: bool, **extra) -> list:
    """``[topic, header, b""]`` of an update with no joint data (:class:`RigChanged`,
    :class:`Heartbeat`): ``{v, type, character, seq, epoch, ts, [joints,] rig}``."""
    header = {"v": PROTOCOL_VERSION, "type": msg.type, "character": msg.character,
              "seq": msg.seq, "epoch": msg.epoch, "ts": msg.ts, **extra, "rig": msg.rig}
    return [topic_for(msg.character, local), _packb(header), b""]


class RigChanged:
    """A character was (re)loaded: its rig may differ; subscribers take a new snapshot.

    Frames: ``[topic, header, b""]`` with header ``{v, type: "rig", character, seq, epoch,
    ts, joints, rig}``. It takes a sequence number like a pose frame.
    """

    __slots__ = ("character", "seq", "epoch", "ts", "joints", "rig")
    type = "rig"

    def __init__(self, character: str, seq: int, epoch: int, ts: float, joints: int, rig: str):
        self.character, self.seq, self.epoch, self.ts = character, seq, epoch, ts
        self.joints, self.rig = joints, rig

    def encode(self, local: bool = False) -> list:
        return _header_only(self, local, joints=self.joints)

    def send(self, socket, flags: int = 0, local: bool = False) -> None:
        send_frames(socket, self.encode(local), flags)

    def __repr__(self):
        return f"RigChanged({self.character!r}, seq={self.seq}, rig={self.rig})"


class Heartbeat:
    """Sent per character every ``--heartbeat`` seconds (default 1): the server is alive and
    ``seq`` is the last sequence number it published for the character (the heartbeat does
    not take one). A subscriber behind it missed frames; one with another ``epoch`` is
    talking to a restarted server. Either way: take a snapshot.

    Frames: ``[topic, header, b""]`` with header ``{v, type: "hb", character, seq, epoch,
    ts, rig}``.
    """

    __slots__ = ("character", "seq", "epoch", "ts", "rig")
    type = "hb"

    def __init__(self, character: str, seq: int, epoch: int, ts: float, rig: str):
        self.character, self.seq, self.epoch, self.ts, self.rig = character, seq, epoch, ts, rig

    def encode(self, local: bool = False) -> list:
        return _header_only(self, local)

    def send(self, socket, flags: int = 0, local: bool = False) -> None:
        send_frames(socket, self.encode(local), flags)

    def __repr__(self):
        return f"Heartbeat({self.character!r}, seq={self.seq})"


class EventEcho:
    """An event the server applied (``accepted``) or the posing core / time order refused,
    published after the pose it produced: what every source did, for viewers that draw pen
    cursors and live strokes (the studio) or report refusals to the sender.

    Frames: ``[topic, header, b""]``, topic ``event/<character>`` (not ``pose/``: pose
    subscribers do not receive it), header ``{v, type: "event", character, epoch, ts,
    accepted: bool, seq: the pose it produced or nil, event: the event's dict form,
    error: nil or {code, field, message}}``. Events refused before a character is known
    (malformed, invalid, unknown character) are not echoed.
    """

    __slots__ = ("character", "epoch", "ts", "accepted", "seq", "event", "error")
    type = "event"

    def __init__(self, character: str, epoch: int, ts: float, accepted: bool, seq, event: dict,
                 error: dict | None = None):
        self.character, self.epoch, self.ts, self.accepted = character, epoch, ts, accepted
        self.seq, self.event, self.error = seq, event, error

    def encode(self) -> list:
        header = _packb({"v": PROTOCOL_VERSION, "type": "event", "character": self.character,
                         "epoch": self.epoch, "ts": self.ts, "accepted": self.accepted,
                         "seq": self.seq, "event": self.event, "error": self.error})
        return [echo_topic_for(self.character), header, b""]

    def send(self, socket, flags: int = 0) -> None:
        send_frames(socket, self.encode(), flags)

    def __repr__(self):
        e = self.event
        what = e.get("phase") or e.get("command")
        return (f"EventEcho({self.character!r}, {e.get('kind')} {what!r}, source={e.get('source')!r}, "
                f"accepted={self.accepted})")


#: Topic prefix of blendshape curve frames: ``blend/<character>`` (:class:`BlendFrame`, opt-in).
BLEND_PREFIX = b"blend/"
#: Curve data layout of a blend frame: ARKit's 52 names in ``core.blendshapes.ARKIT_NAMES``
#: order, one little-endian float32 in [0, 1] each.
LAYOUT_BLEND = "arkit52"


def blend_topic_for(character: str) -> bytes:
    """The blendshape topic of a character: ``b"blend/" + name`` (UTF-8)."""
    return BLEND_PREFIX + character.encode()


class BlendFrame:
    """ARKit's 52 blendshape curves of a pose (``core.blendshapes``), published after the
    pose frame they were computed from, for subscribers of ``blend/<character>`` only.

    Frames: ``[topic, header, curves]``, topic ``blend/<character>``, header ``{v, type:
    "blend", character, seq (the pose frame's), epoch, t (source time of the last event), ts,
    layout: "arkit52", count: 52}``, curves: ``count`` little-endian float32 in
    ``core.blendshapes.ARKIT_NAMES`` order.
    """

    __slots__ = ("character", "seq", "epoch", "t", "ts", "curves")
    type = "blend"

    def __init__(self, character: str, seq: int, epoch: int, t: float, ts: float, curves):
        self.character, self.seq, self.epoch, self.t, self.ts = character, seq, epoch, t, ts
        self.curves = curves

    @property
    def named(self) -> dict:
        """{ARKit name: weight}."""
        from core.blendshapes import ARKIT_NAMES
        return dict(zip(ARKIT_NAMES, (float(v) for v in self.curves)))

    def encode(self) -> list:
        c = np.asarray(self.curves, dtype=_F32).reshape(-1)
        header = _packb({"v": PROTOCOL_VERSION, "type": "blend", "character": self.character,
                         "seq": self.seq, "epoch": self.epoch, "t": self.t, "ts": self.ts,
                         "layout": LAYOUT_BLEND, "count": int(c.size)})
        return [blend_topic_for(self.character), header, c.tobytes()]

    def send(self, socket, flags: int = 0) -> None:
        send_frames(socket, self.encode(), flags)

    def __repr__(self):
        return f"BlendFrame({self.character!r}, seq={self.seq}, t={self.t})"


def _decode_blend(topic, h, data) -> BlendFrame:
    from core.blendshapes import ARKIT_NAMES
    character = h["character"]
    if bytes(topic) != blend_topic_for(character):
        raise ProtocolError("topic", f"{bytes(topic)!r:.60} does not match character {character!r}")
    if h.get("layout") != LAYOUT_BLEND or h.get("count") != len(ARKIT_NAMES):
        raise ProtocolError("header.layout", f"expected layout {LAYOUT_BLEND!r} with {len(ARKIT_NAMES)} curves")
    if len(data) != 4 * len(ARKIT_NAMES):
        raise ProtocolError("curves", f"expected {4 * len(ARKIT_NAMES)} bytes, got {len(data)}")
    return BlendFrame(character, h["seq"], h["epoch"], h["t"], h["ts"],
                      np.ndarray((len(ARKIT_NAMES),), _F32, data))


def _decode_echo(topic, h) -> EventEcho:
    character = h["character"]
    if bytes(topic) != echo_topic_for(character):
        raise ProtocolError("topic", f"{bytes(topic)!r:.60} does not match character {character!r}")
    event, error = h["event"], h.get("error")
    if not isinstance(event, dict) or not (error is None or isinstance(error, dict)):
        raise ProtocolError("header.event", "expected a map")
    return EventEcho(character, h["epoch"], h["ts"], bool(h["accepted"]), h.get("seq"), event, error)


def decode_update(frames):
    """Decode one message from the pose socket: :class:`PoseFrame`, :class:`RigChanged`,
    :class:`Heartbeat`, (topic ``event/``) :class:`EventEcho` or (topic ``blend/``)
    :class:`BlendFrame`.

    Raises :class:`ProtocolError` naming the frame or header field that is wrong.
    """
    if len(frames) != 3:
        raise ProtocolError("update", f"expected 3 frames, got {len(frames)}")
    topic, hdr, data = frames
    try:
        h = _unpackb(hdr)
    except Exception as e:  # msgpack raises several unrelated types on bad input
        raise ProtocolError("header", f"malformed msgpack ({type(e).__name__}: {e})") from None
    if type(h) is not dict:
        raise ProtocolError("header", "expected a map")
    if h.get("v") != PROTOCOL_VERSION:
        raise ProtocolError("header.v", f"unsupported protocol version {h.get('v')!r:.20}", "version")
    if h.get("type") == "pose":
        units_of(h, "header.units")     # every length is scaled by it: a finite number > 0
    try:
        character = h["character"]
        if h.get("type") == "event":
            return _decode_echo(topic, h)
        if h.get("type") == "blend":
            return _decode_blend(topic, h, data)
        local = topic[:4] == TOPIC_LOCAL_PREFIX
        cut = 4 if local else 5
        if topic[cut:] != character.encode() or not (local or topic[:5] == TOPIC_PREFIX):
            raise ProtocolError("topic", f"{bytes(topic)!r:.60} does not match character {character!r}")
        kind = h["type"]
        if kind == "pose":
            n = h["joints"]
            layout, width = (LAYOUT_LOCAL, TRS_WIDTH) if local else (LAYOUT_POSITIONS, 3)
            if h.get("layout") != layout:
                raise ProtocolError("header.layout", f"unsupported layout {h.get('layout')!r:.40} "
                                    f"on a {bytes(topic[:cut])!r} topic (expected {layout!r})")
            if type(n) is not int or len(data) != n * 4 * width:
                raise ProtocolError("joint data", f"expected {4 * width} bytes per joint for {n!r:.20} "
                                    f"joints, got {len(data)}")
            units = h.get("units", 1.0)
            limited = _limited_map(h.get("limited"))
            if local:
                return PoseFrame(character, h["seq"], h["epoch"], h["t"], h["ts"], h["changed"], h["rig"],
                                 None, np.ndarray((n, TRS_WIDTH), _F32, data), units, limited)
            return PoseFrame(character, h["seq"], h["epoch"], h["t"], h["ts"], h["changed"], h["rig"],
                             np.ndarray((n, 3), _F32, data), units=units,
                             limited=limited)  # a read-only view of the frame
        if kind == "rig":
            return RigChanged(character, h["seq"], h["epoch"], h["ts"], h["joints"], h["rig"])
        if kind == "hb":
            return Heartbeat(character, h["seq"], h["epoch"], h["ts"], h["rig"])
    except (KeyError, AttributeError, TypeError) as e:
        raise ProtocolError(f"header.{e.args[0] if isinstance(e, KeyError) else _bad_header_field(h)}",
                            "missing or wrong type") from None
    raise ProtocolError("header.type", f"unknown update type {kind!r:.40}")


def units_of(m: dict, field: str) -> float:
    """A header's or snapshot's ``units`` (metres per character unit; 1.0 when absent): a
    finite number > 0, else :class:`ProtocolError` -- a subscriber scales every length by it."""
    u = m.get("units", 1.0)
    if (type(u) is float or type(u) is int) and math.isfinite(u) and u > 0:   # (a bool is not an int here)
        return float(u)
    raise ProtocolError(field, f"expected metres per character unit, a finite number > 0, got {u!r:.40}")


#: The type of each field of a pose-socket header (what :func:`decode_update` builds from).
_HEADER_TYPES = (("character", str), ("type", str), ("seq", int), ("epoch", int),
                 ("t", (int, float)), ("ts", (int, float)), ("changed", (list, tuple)),
                 ("joints", int), ("rig", str))


def _bad_header_field(h: dict) -> str:
    """The first header field of the wrong type (looked for only once decoding failed)."""
    for key, kind in _HEADER_TYPES:
        if key in h and (isinstance(h[key], bool) or not isinstance(h[key], kind)):
            return key
    return "character"


# ----------------------------------------------------------------------------- snapshots
def _f32_bytes(a, shape_tail) -> bytes:
    a = np.ascontiguousarray(a, dtype=_F32)
    if a.shape[1:] != shape_tail:
        raise ValueError(f"expected (n, {shape_tail}), got {a.shape}")
    return a.tobytes()


def _f32_array(data, shape, field: str) -> np.ndarray:
    if not isinstance(data, (bytes, bytearray)):
        raise ProtocolError(field, f"expected bin, got {type(data).__name__}")
    n = int(np.prod(shape)) * 4
    if len(data) != n:
        raise ProtocolError(field, f"expected {n} bytes, got {len(data)}")
    return np.frombuffer(data, dtype=_F32).reshape(shape)


class RigDescription:
    """What a subscriber needs to draw a character's skeleton.

    Map fields: ``joint_names`` [str] (rig order), ``parents`` [int] (-1 = root),
    ``rest`` bin (J*16 little-endian float32: each joint's 4x4 world rest transform,
    row-major, column-vector convention so translation is elements 3, 7, 11), ``rig``
    (16 hex digits), ``regions`` {region: [joint names, in the region's order]}.

    ``rest_local`` (optional): bin (J*7 float32: each joint's rest translation (3) and
    rotation (4, x y z w) relative to its parent, as a ``trs/`` frame's local part).

    ``rest_world`` : (J, 4, 4) float32; ``rest_local`` : (J, 7) float32 or None
    """

    __slots__ = ("joint_names", "parents", "rest_world", "rig", "regions", "rest_local")

    def __init__(self, joint_names, parents, rest_world, rig: str, regions: dict, rest_local=None):
        self.joint_names = tuple(joint_names)
        self.parents = tuple(int(p) for p in parents)
        self.rest_world = np.asarray(rest_world, dtype=_F32).reshape(len(self.joint_names), 4, 4)
        self.rig, self.regions = rig, {k: tuple(v) for k, v in regions.items()}
        self.rest_local = None if rest_local is None else np.asarray(rest_local, dtype=_F32).reshape(-1, 7)

    @classmethod
    def of_character(cls, character, frames=None) -> "RigDescription":
        """``frames``: the rig's :class:`core.transforms.JointFrames` (made when omitted)."""
        from core.transforms import JointFrames
        rig = character.rig
        frames = frames or JointFrames.of_rig(rig)
        return cls(rig.joint_names, rig.parents, rig.rest_world, rig_hash16(character.rig_hash()),
                   {r.name: r.joints for r in character.setup.regions},
                   np.concatenate(frames.rest_local, axis=1))

    def to_map(self) -> dict:
        m = {"joint_names": list(self.joint_names), "parents": list(self.parents),
             "rest": _f32_bytes(self.rest_world, (4, 4)), "rig": self.rig,
             "regions": {k: list(v) for k, v in self.regions.items()}}
        if self.rest_local is not None:
            m["rest_local"] = _f32_bytes(self.rest_local, (7,))
        return m

    @classmethod
    def from_map(cls, m) -> "RigDescription":
        try:
            names = m["joint_names"]
            if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
                raise ProtocolError("rig.joint_names", "expected a list of strings")
            parents = m["parents"]
            if not isinstance(parents, list) or len(parents) != len(names):
                raise ProtocolError("rig.parents", f"expected {len(names)} integers")
            rest = _f32_array(m["rest"], (len(names), 4, 4), "rig.rest")
            rest_local = m.get("rest_local")
            if rest_local is not None:
                rest_local = _f32_array(rest_local, (len(names), 7), "rig.rest_local")
            return cls(names, parents, rest, m["rig"], m.get("regions", {}), rest_local)
        except (KeyError, TypeError) as e:
            raise ProtocolError(f"rig.{e.args[0] if isinstance(e, KeyError) else '?'}",
                                "missing or wrong type") from None


class Snapshot:
    """The reply to ``op: snapshot``: rig + current pose + the sequence number it reflects.

    Map fields (the reply's ``snapshot`` value): ``character``, ``seq`` (the last sequence
    number published for this character; apply only frames with a larger one), ``epoch``,
    ``rig`` (:class:`RigDescription` map), ``t`` (source time of the last event), ``ts``
    (server receive time of the last event, 0 before any), ``positions`` bin (J*3 float32,
    like a pose frame's joint data), ``trs`` bin (optional: J*14 float32, the same pose in
    the ``p3q4t3q4`` layout of ``trs/`` frames), ``units`` (metres per character unit).
    """

    __slots__ = ("character", "seq", "epoch", "rig", "t", "ts", "positions", "trs", "units")

    def __init__(self, character, seq, epoch, rig: RigDescription, t, positions, ts=0.0, trs=None,
                 units: float = 1.0):
        self.character, self.seq, self.epoch, self.rig, self.t = character, seq, epoch, rig, t
        self.ts, self.units = ts, units
        self.positions = np.asarray(positions, dtype=_F32).reshape(-1, 3)
        self.trs = None if trs is None else np.asarray(trs, dtype=_F32).reshape(-1, TRS_WIDTH)

    def to_map(self) -> dict:
        m = {"character": self.character, "seq": self.seq, "epoch": self.epoch,
             "rig": self.rig.to_map(), "t": self.t, "ts": self.ts,
             "positions": _f32_bytes(self.positions, (3,)), "units": self.units}
        if self.trs is not None:
            m["trs"] = _f32_bytes(self.trs, (TRS_WIDTH,))
        return m

    def as_frame(self, local: bool = False) -> PoseFrame:
        """The snapshot's pose as a frame (``changed``: every region); ``local``: as a ``trs/``
        frame (needs the snapshot's ``trs``)."""
        return PoseFrame(self.character, self.seq, self.epoch, self.t, self.ts,
                         tuple(self.rig.regions), self.rig.rig, self.positions,
                         self.trs if local else None, self.units)

    @classmethod
    def from_map(cls, m) -> "Snapshot":
        if not isinstance(m, dict):
            raise ProtocolError("snapshot", "expected a map")
        try:
            rig = RigDescription.from_map(m["rig"])
            pos = _f32_array(m["positions"], (len(rig.joint_names), 3), "snapshot.positions")
            trs = m.get("trs")
            if trs is not None:
                trs = _f32_array(trs, (len(rig.joint_names), TRS_WIDTH), "snapshot.trs")
            return cls(m["character"], m["seq"], m["epoch"], rig, m["t"], pos, m.get("ts", 0.0), trs,
                       units_of(m, "snapshot.units"))
        except KeyError as e:
            raise ProtocolError(f"snapshot.{e.args[0]}", "missing") from None


# ----------------------------------------------------------------------------- commands
class Request:
    """A request on the command socket, as the server's ROUTER receives it.

    Frames: ``[envelope..., body]`` -- the **last** frame is the request body (a msgpack
    map ``{v, op, id?, ...}``); every frame before it (the ROUTER identity, a REQ socket's
    empty delimiter, proxy hops) is the envelope, echoed back unchanged on the reply.
    """

    __slots__ = ("envelope", "body")

    def __init__(self, envelope: list, body: dict):
        self.envelope, self.body = envelope, body

    @staticmethod
    def split(frames) -> tuple:
        """``(envelope, raw body)``; the envelope is known even when the body is bad."""
        return list(frames[:-1]), frames[-1]

    @classmethod
    def decode_body(cls, envelope: list, raw) -> "Request":
        """The request; :class:`ProtocolError` otherwise, whose ``request_id`` is the body's
        ``id`` when the body was a readable map (the error reply echoes it)."""
        body = unpack(raw, "request")
        if not isinstance(body, dict):
            raise ProtocolError("request", f"expected a map, got {type(body).__name__}")
        try:
            v = body.get("v", PROTOCOL_VERSION)
            if type(v) is not int or v != PROTOCOL_VERSION:
                raise ProtocolError("v", f"unsupported protocol version {short(v)}", "version")
            op = body.get("op")
            if not isinstance(op, str) or not op:
                raise ProtocolError("op", f"expected a non-empty string, got {short(op)}", "bad_request")
        except ProtocolError as e:
            e.request_id = body.get("id")
            raise
        return cls(envelope, body)

    @property
    def op(self) -> str:
        return self.body["op"]

    @staticmethod
    def encode(op: str, **fields) -> list:
        """Client side: the body frame of a request (a DEALER adds no envelope)."""
        return [pack({"v": PROTOCOL_VERSION, "op": op, **fields})]


class Reply:
    """A reply on the command socket: ``[envelope..., body]``.

    Body: ``{v, id, ok: true, ...}`` or ``{v, id, ok: false, error: {code, field, message}}``.
    """

    @staticmethod
    def ok(envelope, request_id=None, **fields) -> list:
        return list(envelope) + [pack({"v": PROTOCOL_VERSION, "id": request_id, "ok": True, **fields})]

    @staticmethod
    def error(envelope, code: str, message: str, field=None, request_id=None) -> list:
        return list(envelope) + [pack({"v": PROTOCOL_VERSION, "id": request_id, "ok": False,
                                       "error": {"code": code, "field": field, "message": message}})]

    @staticmethod
    def decode(frames) -> dict:
        """Client side: the reply body of a DEALER's received frames (the last one)."""
        if not frames:
            raise ProtocolError("reply", "no frames")
        body = unpack(frames[-1], "reply")
        if not isinstance(body, dict) or "ok" not in body:
            raise ProtocolError("reply", "expected a map with 'ok'")
        return body

