"""VMC (Virtual Motion Capture protocol: OSC over UDP) out of the posing server.

``sketchx bridge vmc --server ENDPOINT_OR_READY_FILE --target HOST:PORT`` subscribes to a
character's frames with local transforms (``trs/<character>``, ``docs/protocol.md``) and sends,
per pose frame, what a VMC "Performer" sends a "Marionette" (VSeeFace, VMC4U / EVMC4U in Unity,
Warudo, the project's Godot example):

- ``/VMC/Ext/Root/Pos`` ``(s "root", f px py pz, f qx qy qz qw)``: the model's root, identity;
- ``/VMC/Ext/Bone/Pos`` ``(s name, f px py pz, f qx qy qz qw)`` per joint: the joint's
  transform **relative to its parent** (the VMC spec's bone "local" pose) -- the ``trs/`` frame's
  local translation and rotation, in the receiver's axes (below);
- ``/VMC/Ext/T`` ``(f seconds)``: time, seconds of **source time** (the frames' ``t``: the
  source time of the last event, as the pen or the recording stamped it) since the first pose
  the bridge sent, so a replayed take keeps its recorded timing and every bridge on a stream
  sends the same times (0 until the first event); OSC floats are float32;
- ``/VMC/Ext/OK`` ``(i 1)``: the frame is complete ("model loaded"), the frame boundary;
- per pose, from the ``blend/<character>`` frames (``docs/protocol.md``): ``/VMC/Ext/Blend/Val``
  ``(s name, f weight)`` for each of ARKit's 52 curves (``core.blendshapes``: ``jawOpen``,
  ``mouthSmileLeft``, ...; the names VSeeFace's "perfect sync" and Warudo take), then
  ``/VMC/Ext/Blend/Apply`` ``()``: apply them (the VMC spec's blendshape frame).

**Axes.** The server speaks glTF: right-handed, Y up, the face looking along +Z, metres. VMC
receivers speak Unity: **left-handed, Y up, +Z forward, metres**. The conversion is UniVRM's
(VRM 1.0) glTF-to-Unity mirror of the X axis: a position ``(x, y, z)`` is sent as
``(-x, y, z)``, a rotation quaternion ``(x, y, z, w)`` as ``(x, -y, -z, w)`` (the same rotation
seen in the mirrored frame). The face still looks along +Z, which is Unity's forward; the
character's left (+X in glTF) is Unity's -X, i.e. still its own left.

**Datagrams.** Messages travel in OSC bundles (timetag "immediately") of at most
:data:`MAX_DATAGRAM` bytes, so that no datagram is fragmented on a 1,280-byte-MTU path; a
frame of many joints takes several bundles, the last one ending with ``T`` and ``OK``.

Joint names are the rig's (``brow_l_inner``, ``jaw``, ...); ``rename`` maps them to a
receiver's bone names (e.g. Unity's ``HumanBodyBones``: ``jaw=Jaw``).
"""
from __future__ import annotations

import socket
import sys
import time

import numpy as np
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from core.errors import SketchxError

from ..errors import ServiceError

#: Largest UDP datagram the bridge sends (bytes).
MAX_DATAGRAM = 1200

ROOT_POS = "/VMC/Ext/Root/Pos"
BONE_POS = "/VMC/Ext/Bone/Pos"
TIME = "/VMC/Ext/T"
OK = "/VMC/Ext/OK"
BLEND_VAL = "/VMC/Ext/Blend/Val"
BLEND_APPLY = "/VMC/Ext/Blend/Apply"

_BUNDLE_HEADER = 16          # "#bundle\0" + 8-byte timetag
_ELEMENT_SIZE = 4            # each bundle element is prefixed by its size (int32)


class BridgeError(ServiceError):
    """Bad bridge arguments (a target that is not HOST:PORT, a rename of an unknown joint)."""

    def __init__(self, message: str):
        self.code, self.field, self.message = "bad_bridge", None, message
        SketchxError.__init__(self, message)


def to_unity(translations, rotations):
    """glTF (right-handed, Y up) -> Unity/VMC (left-handed, Y up): mirror X.

    Parameters
    ----------
    translations : (J, 3) float; rotations : (J, 4) float quaternions x y z w

    Returns
    -------
    (J, 3) float32 ``(-x, y, z)``, (J, 4) float32 ``(x, -y, -z, w)``
    """
    t = np.array(translations, dtype=np.float32).reshape(-1, 3)
    q = np.array(rotations, dtype=np.float32).reshape(-1, 4)
    t[:, 0] = 0.0 - t[:, 0]          # 0.0 - x: no negative zeros in what receivers print
    q[:, 1:3] = 0.0 - q[:, 1:3]
    return t, q


def from_unity(translations, rotations):
    """The inverse of :func:`to_unity` (the mirror is its own inverse)."""
    return to_unity(translations, rotations)


def _message(address: str, *args) -> object:
    b = OscMessageBuilder(address=address)
    for a in args:
        b.add_arg(a, "s" if isinstance(a, str) else "i" if isinstance(a, int) else "f")
    return b.build()


class VmcEncoder:
    """One pose frame -> the OSC bundles (datagrams) of one VMC frame.

    Parameters
    ----------
    joint_names : (J,) str, rig order
    rename : {joint name: bone name the receiver knows}, optional
    """

    def __init__(self, joint_names, rename=None):
        rename = dict(rename or {})
        unknown = sorted(set(rename) - set(joint_names))
        if unknown:
            raise BridgeError(f"--rename: no joint named {unknown[0]!r} (joints: {', '.join(joint_names)})")
        self.names = [rename.get(n, n) for n in joint_names]

    def bundles(self, translations, rotations, seconds: float) -> list:
        """``[bytes]``: datagrams of at most :data:`MAX_DATAGRAM` bytes for one frame.

        ``translations`` (J, 3), ``rotations`` (J, 4): local transforms in glTF axes.
        """
        t, q = to_unity(translations, rotations)
        msgs = [_message(ROOT_POS, "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)]
        for name, (px, py, pz), (qx, qy, qz, qw) in zip(self.names, t.tolist(), q.tolist()):
            msgs.append(_message(BONE_POS, name, px, py, pz, qx, qy, qz, qw))
        msgs.append(_message(TIME, float(np.float32(seconds))))
        msgs.append(_message(OK, 1))
        return _pack(msgs)

    @staticmethod
    def blend_bundles(named) -> list:
        """``[bytes]``: datagrams of one blendshape frame: ``Blend/Val`` per ``{name: weight}``
        item, then ``Blend/Apply``."""
        msgs = [_message(BLEND_VAL, str(k), float(np.float32(v))) for k, v in named.items()]
        msgs.append(_message(BLEND_APPLY))
        return _pack(msgs)


def _pack(msgs) -> list:
    """OSC messages -> bundles of at most :data:`MAX_DATAGRAM` bytes, in order."""
    out, group, size = [], [], _BUNDLE_HEADER
    for m in msgs:
        n = _ELEMENT_SIZE + m.size
        if _BUNDLE_HEADER + n > MAX_DATAGRAM:
            raise BridgeError(f"an OSC message of {m.size} bytes does not fit a {MAX_DATAGRAM}-byte datagram")
        if size + n > MAX_DATAGRAM:
            out.append(_bundle(group))
            group, size = [], _BUNDLE_HEADER
        group.append(m)
        size += n
    out.append(_bundle(group))
    return out


def _bundle(messages) -> bytes:
    b = OscBundleBuilder(IMMEDIATELY)
    for m in messages:
        b.add_content(m)
    return b.build().dgram


def parse_target(text: str) -> tuple:
    """``HOST:PORT`` -> (host, port)."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise BridgeError(f"--target {text!r}: expected HOST:PORT (e.g. 127.0.0.1:39539)")
    return host.strip("[]"), int(port)


class VmcBridge:
    """Subscribe to ``character`` on a server (``trs/`` frames) and send VMC over UDP.

    Parameters
    ----------
    client : service.client.Client
    character : str
    target : (host, port)
    rename : {joint: bone}, optional
    """

    def __init__(self, client, character: str, target, rename=None, sock=None, blend: bool = True):
        self.client, self.character, self.target = client, character, tuple(target)
        self.rename, self.blend = rename, blend
        self.sub = client.subscribe(character, local=True, blend=blend)
        snap = self.sub.snapshot(character)
        self.encoder = VmcEncoder(snap.rig.joint_names, rename)
        self.rig = snap.rig.rig
        self.sock = sock or socket.socket(socket.AF_INET6 if ":" in self.target[0] else socket.AF_INET,
                                          socket.SOCK_DGRAM)
        self.t0 = None
        self.frames = self.datagrams = self.blend_frames = 0
        self.send_frame(snap.as_frame(local=True))     # the current pose, straight away

    def send_frame(self, frame) -> None:
        if frame.trs is None:
            return
        if frame.rig != self.rig:            # a new rig: new joint names
            snap = self.sub.snapshot(self.character)
            self.encoder, self.rig = VmcEncoder(snap.rig.joint_names, self.rename), snap.rig.rig
        if self.t0 is None and frame.ts > 0:
            self.t0 = frame.t        # the first event's source time: T = 0
        seconds = frame.t - self.t0 if self.t0 is not None else 0.0
        # VMC (Unity) lengths are metres; the wire's are character units (``units`` m each)
        metres = np.asarray(frame.local_translations, dtype=np.float64) * frame.units
        if not (np.isfinite(metres).all() and np.isfinite(frame.local_rotations).all()):
            self.refused += 1            # a receiver would pose NaN bones: keep the last good pose
            return
        for d in self.encoder.bundles(metres, frame.local_rotations, seconds):
            self.sock.sendto(d, self.target)
            self.datagrams += 1
        self.frames += 1

    def step(self, timeout: float = 0.1) -> bool:
        """Send the next frame (or a resynced snapshot's pose); False when none came in time."""
        msg = self._recv(timeout)
        if msg is None:
            return False
        if msg.type == "pose":
            self.send_frame(msg)
        elif msg.type == "blend":
            for d in self.encoder.blend_bundles(msg.named):
                self.sock.sendto(d, self.target)
                self.datagrams += 1
            self.blend_frames += 1
        elif msg.type == "rig":
            self.send_frame(self.sub.snapshot(self.character).as_frame(local=True))
        return True

    def say(self, message: str) -> None:
        """Tell the user (stderr; replace it to log elsewhere)."""
        print(f"sketchx bridge vmc: {message}", file=sys.stderr, flush=True)

    def _recv(self, timeout: float):
        """The subscription's next message, or None; a server gone quiet for ``quiet_after`` s
        is told and subscribed to again (:meth:`_check_quiet`)."""
        try:
            msg = self.sub.recv(timeout)
        except (TimeoutError, ServiceError) as e:   # a resync's snapshot got no answer
            msg = None
            self.sub.heard = min(self.sub.heard, time.monotonic() - self.quiet_after)
            self.say(f"the server does not answer ({e})")
        if msg is None:
            self._check_quiet()
        elif self.quiet:
            self.quiet = False
            self.say(f"the server at {self.client.endpoints.poses} answers again")
        return msg

    def _check_quiet(self) -> None:
        now = time.monotonic()
        if now - self.sub.heard < self.quiet_after:
            return
        if not self.quiet:
            self.quiet = True
            self.say(f"the server at {self.client.endpoints.poses} has said nothing for "
                     f"{now - self.sub.heard:.0f} s; reconnecting")
        if now - self._tried < self.quiet_after:
            return
        self._tried = now
        try:
            sub = self.client.subscribe(self.character, local=True, blend=self.blend)
        except (TimeoutError, ServiceError) as e:
            self.say(f"reconnect: no snapshot ({e}); trying again in {self.quiet_after:g} s")
            return
        self.sub.close()
        self.sub = sub
        self.reconnects += 1
        self.quiet = False
        self.say(f"reconnected to {self.client.endpoints.poses}")
        self.send_frame(sub.snapshot(self.character).as_frame(local=True))

    def close(self) -> None:
        self.sub.close()
        self.sock.close()

    # (class defaults, set per bridge when they change)
    #: Seconds of silence (a server heartbeats every second) after which the bridge says so
    #: (:meth:`say`) and subscribes again, every ``quiet_after`` s until the server answers.
    quiet_after = 3.0
    quiet = False              # the server has said nothing for quiet_after s
    reconnects = refused = 0   # resubscriptions; frames not sent (non-finite numbers)
    _tried = 0.0
