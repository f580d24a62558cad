"""The add-on's connection to a posing server: a subscriber of ``trs/<character>`` frames.

Written from ``docs/protocol.md`` (it runs in Blender's Python, where the project itself is not
installed): subscribe and connect the SUB socket first, wait for its handshake, take a snapshot
on the command socket (DEALER), then apply only frames newer than the snapshot's ``seq``; take a
new snapshot on a rig-changed notice, another ``epoch`` (a restarted server), a frame of another
rig, or a heartbeat ahead of the last frame applied. No ``bpy`` here.

A frame is a dict ``{"seq", "t", "ts", "trs", "snapshot"}``; ``trs`` is a list of J tuples of
14 floats (layout ``p3q4t3q4``: world position, world rotation x y z w, local translation,
local rotation x y z w; glTF axes), its lengths **in metres**: the wire is in character units,
and each frame's (and the snapshot's) ``units`` -- metres per unit -- is applied here, because
glTF files, and so the armatures Blender imports from them, are in metres.
"""
import json
import math
import os
import re
import struct
import time

import msgpack
import zmq

VERSION = 1
LAYOUT = "p3q4t3q4"
WIDTH = 14
#: ZMQ_MAXMSGSIZE of the link's sockets (bytes per frame; ``service.client``'s): a larger
#: frame makes libzmq drop the connection unread -- the link then goes quiet and reconnects.
MAX_FRAME = 16 * 1024 * 1024
MAX_REPLY = 64 * 1024 * 1024
#: Seconds without any message (the server heartbeats every second) after which the link
#: counts the server as gone quiet (:meth:`LiveLink.quiet_for`).
QUIET_AFTER = 3.0


class LinkError(Exception):
    """The server cannot be reached or answered with an error (the message says which)."""


def endpoints(server: str) -> dict:
    """``tcp://HOST:PORT`` (events PORT, commands PORT+1, poses PORT+2) or the path of the
    ready file ``sketchx serve --ready-file`` writes -> ``{"commands": ep, "poses": ep}``."""
    server = (server or "").strip()
    m = re.fullmatch(r"tcp://(.+):(\d+)", server)
    if m:
        host, port = m.group(1), int(m.group(2))
        return {"commands": f"tcp://{host}:{port + 1}", "poses": f"tcp://{host}:{port + 2}"}
    path = os.path.expanduser(server)
    if server and os.path.isfile(path):
        try:
            with open(path) as f:
                eps = json.loads(f.readline())["endpoints"]
            return {"commands": eps["commands"][0], "poses": eps["poses"][0]}
        except (ValueError, KeyError, IndexError, TypeError) as e:
            raise LinkError(f"{server}: not a ready file of 'sketchx serve' ({type(e).__name__})") from None
    raise LinkError(f"server {server!r}: expected tcp://HOST:PORT or the path of a ready file")


def _floats(data, count: int, what: str) -> list:
    if not isinstance(data, (bytes, bytearray)) or len(data) != 4 * WIDTH * count:
        raise LinkError(f"{what}: expected {4 * WIDTH * count} bytes for {count} joints")
    flat = struct.unpack(f"<{WIDTH * count}f", data)
    if not all(math.isfinite(v) for v in flat):
        raise LinkError(f"{what}: not every number is finite")
    return [flat[i * WIDTH:(i + 1) * WIDTH] for i in range(count)]


def _metres(rows, units: float) -> list:
    """``trs`` rows with their lengths (world position, local translation) times ``units``."""
    if units == 1.0:
        return rows
    u = units
    return [(r[0] * u, r[1] * u, r[2] * u, r[3], r[4], r[5], r[6], r[7] * u, r[8] * u, r[9] * u,
             r[10], r[11], r[12], r[13]) for r in rows]


def _units(m: dict) -> float:
    """A header's or snapshot's ``units`` (metres per character unit; 1 from older servers)."""
    u = m.get("units", 1.0)
    if isinstance(u, bool) or not isinstance(u, (int, float)) or not u > 0 or u == float("inf"):
        raise LinkError(f"units: expected a number > 0 (metres per character unit), got {u!r}")
    return float(u)


class Snapshot:
    """The rig and the current pose (``docs/protocol.md`` §Late joiners)."""

    def __init__(self, m: dict):
        rig = m["rig"]
        self.character, self.seq, self.epoch = m["character"], m["seq"], m["epoch"]
        self.t, self.ts = m.get("t", 0.0), m.get("ts", 0.0)
        self.joint_names = list(rig["joint_names"])
        self.parents = list(rig["parents"])
        self.rig = rig["rig"]
        J = len(self.joint_names)
        self.units = u = _units(m)
        rest = struct.unpack(f"<{16 * J}f", rig["rest"])
        self.rest_positions = [(rest[16 * j + 3] * u, rest[16 * j + 7] * u, rest[16 * j + 11] * u) for j in range(J)]
        if "rest_local" not in rig or "trs" not in m:
            raise LinkError("the server sends no local transforms (rest_local/trs): it predates them")
        local = struct.unpack(f"<{7 * J}f", rig["rest_local"])
        self.rest_local = [(v[0] * u, v[1] * u, v[2] * u, *v[3:]) for v in (local[7 * j:7 * j + 7] for j in range(J))]
        self.trs = _metres(_floats(m["trs"], J, "snapshot.trs"), u)

    def frame(self) -> dict:
        return {"seq": self.seq, "t": self.t, "ts": self.ts, "trs": self.trs, "snapshot": True}


class LiveLink:
    """Sockets to one server for one character.

    Parameters
    ----------
    server : ``tcp://HOST:PORT`` or a ready-file path
    character : the character's name on the server
    timeout : seconds to wait for the handshake and for each reply
    quiet_after : seconds of silence after which the server counts as gone quiet (the add-on
        then says so and calls :meth:`reconnect`)
    """

    def __init__(self, server: str, character: str = "default", timeout: float = 2.0, context=None,
                 quiet_after: float = QUIET_AFTER):
        self.server, self.character, self.timeout = server, character, timeout
        self.quiet_after = quiet_after
        self.eps = endpoints(server)
        self.ctx = context or zmq.Context.instance()
        self.topic = b"trs/" + character.encode()
        self.frames = self.gaps = self.resyncs = self.reconnects = self.refused = 0
        self._id = 0
        self._open()

    def _open(self) -> None:
        """The SUB socket (its handshake awaited) and the first snapshot; raises LinkError."""
        timeout = self.timeout
        self.sub = self.ctx.socket(zmq.SUB)
        self.sub.setsockopt(zmq.LINGER, 0)
        self.sub.setsockopt(zmq.MAXMSGSIZE, MAX_FRAME)
        self.sub.setsockopt(zmq.SUBSCRIBE, self.topic)
        monitor = self.sub.get_monitor_socket(zmq.EVENT_HANDSHAKE_SUCCEEDED)
        self.sub.connect(self.eps["poses"])
        connected = monitor.poll(int(timeout * 1000))
        self.sub.disable_monitor()
        monitor.close(0)
        self.dealer = None
        self.heard = time.monotonic()
        if not connected:
            self.close()
            raise LinkError(f"no pose socket at {self.eps['poses']} (is the server running?)")
        try:
            self.snapshot = self.take_snapshot()
        except LinkError:
            self.close()
            raise
        self.seq = self.snapshot.seq

    def quiet_for(self) -> float:
        """Seconds since the last message of any kind (frames, heartbeats) arrived."""
        return time.monotonic() - self.heard

    def reconnect(self) -> dict:
        """New sockets and a new snapshot (a server restarted, or gone quiet); returns the
        snapshot's pose as a frame. Raises LinkError while the server does not answer (and
        restarts :meth:`quiet_for`'s clock, so a caller retries once per ``QUIET_AFTER``)."""
        self.close()
        self._open()
        self.reconnects += 1
        return self.snapshot.frame()

    # ------------------------------------------------------------------ commands
    def request(self, op: str, **fields) -> dict:
        if self.dealer is None:
            self.dealer = self.ctx.socket(zmq.DEALER)
            self.dealer.setsockopt(zmq.LINGER, 0)
            self.dealer.setsockopt(zmq.MAXMSGSIZE, MAX_REPLY)
            self.dealer.connect(self.eps["commands"])
        self._id += 1
        self.dealer.send(msgpack.packb({"v": VERSION, "op": op, "id": self._id, **fields}, use_bin_type=True))
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not self.dealer.poll(int(left * 1000) + 1):
                self.dealer.close(0)
                self.dealer = None
                raise LinkError(f"no reply to {op!r} from {self.eps['commands']} within {self.timeout:g} s")
            try:
                body = msgpack.unpackb(self.dealer.recv_multipart()[-1], raw=False)
            except ValueError:
                continue
            # one request in flight: an error without an id (too_large, malformed) is its answer
            if not isinstance(body, dict) or (body.get("id") != self._id and
                                              (body.get("id") is not None or body.get("ok"))):
                continue
            if not body.get("ok"):
                e = body.get("error") or {}
                raise LinkError(f"{op}: {e.get('code')}: {e.get('message')}")
            return body

    def take_snapshot(self) -> Snapshot:
        try:
            return Snapshot(self.request("snapshot", character=self.character)["snapshot"])
        except (KeyError, TypeError, struct.error) as e:
            raise LinkError(f"snapshot: malformed ({type(e).__name__}: {e})") from None

    def resync(self) -> dict:
        self.resyncs += 1
        self.snapshot = self.take_snapshot()
        self.seq = self.snapshot.seq
        return self.snapshot.frame()

    # ------------------------------------------------------------------ poses
    def receive(self, max_frames=None) -> list:
        """New frames waiting on the socket, oldest first (non-blocking; at most ``max_frames``).
        A resync puts the new snapshot's pose in the list, marked ``"snapshot": True``."""
        out = []
        if self.sub is None:             # a reconnect that has not succeeded yet
            return out
        while max_frames is None or len(out) < max_frames:
            try:
                topic, header, payload = self.sub.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            except ValueError:           # not three frames
                self.heard = time.monotonic()
                continue
            self.heard = time.monotonic()
            if topic != self.topic:
                continue
            try:
                h = msgpack.unpackb(header, raw=False)
            except ValueError:
                continue
            if not isinstance(h, dict) or h.get("v") != VERSION or not all(
                    type(h.get(k)) is int for k in ("seq", "epoch")):
                self.refused += 1
                continue
            kind = h.get("type")
            if (h.get("epoch") != self.snapshot.epoch or kind == "rig" or (kind == "hb" and h.get("seq", 0) > self.seq)
                    or (kind == "pose" and h.get("rig") != self.snapshot.rig)):
                frame = self.resync()
                if kind == "pose" and h["seq"] > self.seq and h.get("rig") == self.snapshot.rig:
                    pass             # the frame is newer than the snapshot: apply it below
                else:
                    out.append(frame)
                    continue
            if kind != "pose" or h["seq"] <= self.seq or h.get("layout") != LAYOUT:
                continue
            if h["seq"] > self.seq + 1:
                self.gaps += h["seq"] - self.seq - 1
            self.seq = h["seq"]
            try:
                trs = _metres(_floats(payload, h["joints"], "pose frame"), _units(h))
            except (LinkError, KeyError, TypeError):
                self.refused += 1        # bad units, NaN, wrong size: the armature keeps its pose
                continue
            self.frames += 1
            out.append({"seq": h["seq"], "t": h.get("t", 0.0), "ts": h.get("ts", 0.0), "trs": trs, "snapshot": False})
        return out

    def close(self) -> None:
        for s in (self.sub, self.dealer):
            if s is not None:
                s.close(0)
        self.sub = self.dealer = None
