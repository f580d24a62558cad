"""``service.client`` and the VMC bridge as careful as the server (issue 23): a hostile or
dying server is played by real ZeroMQ sockets in this process (ROUTER + PUB) that answer
snapshots truthfully and then publish what a broken server would.

Counts and sizes are checked, never elapsed time (waits are bounded by timeouts only).
"""
from __future__ import annotations

import json
import math
import socket
import threading

import msgpack
import numpy as np
import pytest
import zmq

from core.transforms import JointFrames
from service.bridges.vmc import VmcBridge
from service.client import MAX_FRAME, Client, LocalServer, ServiceError
from service.protocol import (PROTOCOL_VERSION, Endpoints, Heartbeat, PoseFrame, ProtocolError, Reply,
                              RigDescription, Snapshot, decode_update, joint_trs)


class FakeServer:
    """A ROUTER answering ``snapshot`` / ``status`` for the default character, a PUB to publish
    anything on. ``serve`` False: requests are read and never answered (a server gone)."""

    def __init__(self, character, commands="tcp://127.0.0.1:*", poses="tcp://127.0.0.1:*"):
        self.ctx = zmq.Context.instance()
        self.character = character
        self.frames = JointFrames.of_rig(character.rig)
        self.rig = RigDescription.of_character(character, self.frames)
        self.router = self.ctx.socket(zmq.ROUTER)
        self.router.linger = 0
        self.router.bind(commands)
        self.pub = self.ctx.socket(zmq.PUB)
        self.pub.linger = 0
        self.pub.bind(poses)
        self.endpoints = Endpoints(["tcp://127.0.0.1:1"], [self.router.last_endpoint.decode()],
                                   [self.pub.last_endpoint.decode()])
        self.seq, self.epoch, self.serve = 0, 7, True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, daemon=True)
        self._thread.start()

    def trs(self):
        rest = self.character.rig.rest_positions
        return joint_trs(self.frames, rest)

    def snapshot(self) -> Snapshot:
        return Snapshot("default", self.seq, self.epoch, self.rig, 0.0, self.character.rig.rest_positions,
                        0.0, self.trs(), self.character.metres_per_unit)

    def _main(self):
        poller = zmq.Poller()
        poller.register(self.router, zmq.POLLIN)
        while not self._stop.is_set():
            if not poller.poll(50):
                continue
            frames = self.router.recv_multipart()
            if not self.serve:
                continue
            body = msgpack.unpackb(frames[-1], raw=False)
            if body.get("op") == "snapshot":
                reply = Reply.ok(frames[:-1], body.get("id"), snapshot=self.snapshot().to_map())
            else:
                reply = Reply.ok(frames[:-1], body.get("id"), characters={"default": {}})
            self.router.send_multipart(reply)

    def publish(self, units=None, data=None, **header):
        self.seq += 1
        frame = PoseFrame("default", self.seq, self.epoch, 0.1 * self.seq, 0.1 * self.seq, (), self.rig.rig,
                          None, self.trs(), self.character.metres_per_unit)
        topic, h, d = frame.encode()
        h = msgpack.unpackb(h, raw=False)
        if units is not None:
            h["units"] = units
        h.update(header)
        self.pub.send_multipart([topic, msgpack.packb(h), d if data is None else data])

    def heartbeat(self):
        self.pub.send_multipart(Heartbeat("default", self.seq, self.epoch, 0.0, self.rig.rig).encode(local=True))

    def close(self):
        self._stop.set()
        self._thread.join(5)
        self.router.close(0)
        self.pub.close(0)


@pytest.fixture
def fake(default_character):
    f = FakeServer(default_character)
    yield f
    f.close()


def test_units_must_be_a_finite_number_above_zero():
    base = PoseFrame("c", 1, 1, 0.0, 0.0, (), "r" * 16, np.zeros((2, 3), np.float32)).encode()
    h = msgpack.unpackb(base[1], raw=False)
    for bad in ("x", float("nan"), float("inf"), 0, -1.0, True, None, [1]):
        frames = [base[0], msgpack.packb({**h, "units": bad}), base[2]]
        with pytest.raises(ProtocolError, match="units"):
            decode_update(frames)
    assert decode_update([base[0], msgpack.packb({**h, "units": 2}), base[2]]).units == 2.0


def test_an_oversized_request_fails_at_once_not_after_the_timeout():
    """The server answers ``too_large`` without an id (it could not read one): the client takes
    it as the answer to its request in flight (before: a wait for the whole timeout)."""
    with LocalServer("--character", "default") as server:
        with Client(server.endpoints, timeout=120.0) as c:
            with pytest.raises(ServiceError) as e:
                c.request("status", pad="x" * 100_000)
            assert e.value.code == "too_large"
            assert "characters" in c.status()       # the socket goes on


def test_subscription_drops_hostile_frames_and_counts_them(fake):
    with Client(fake.endpoints, timeout=10.0, max_frame=64 * 1024) as c:
        sub = c.subscribe("default", local=True)
        fake.publish(units="x")
        fake.publish(units=float("nan"))
        fake.publish(units=-1.0)
        fake.publish(data=b"\0" * 12)                       # joint data of the wrong size
        fake.publish()
        for _ in range(100):
            msg = sub.recv(timeout=0.05)
            if msg is not None:
                break
        assert isinstance(msg, PoseFrame) and msg.seq == fake.seq and math.isfinite(msg.units)
        assert sub.malformed == 4
        # over MAXMSGSIZE: libzmq disconnects the SUB without reading it (and does not reconnect
        # after such a protocol error: the subscriber goes quiet, ``heard`` stops moving, and a
        # new subscription -- what the VMC bridge and the gateway make then -- reads on)
        heard = sub.heard
        fake.publish(data=b"\0" * (256 * 1024))
        fake.publish()
        assert sub.recv(timeout=0.5) is None and sub.heard == heard
        sub.close()
        sub = c.subscribe("default", local=True)
        for _ in range(100):
            fake.publish()
            msg = sub.recv(timeout=0.05)
            if msg is not None:
                break
        assert isinstance(msg, PoseFrame)
        sub.close()


def test_vmc_bridge_survives_hostile_frames_and_says_when_the_server_goes_quiet(fake):
    said = []
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    udp.bind(("127.0.0.1", 0))
    udp.settimeout(10)
    with Client(fake.endpoints, timeout=1.0) as c:
        bridge = VmcBridge(c, "default", udp.getsockname())
        bridge.quiet_after, bridge.say = 0.5, said.append
        assert bridge.frames == 1                            # the snapshot's pose
        fake.publish(units="x")
        fake.publish(units=float("nan"))
        nan = np.full(fake.trs().shape, np.nan, np.float32).tobytes()
        fake.publish(data=nan)                               # well-formed, but NaN bones
        fake.publish()
        fake.publish(data=b"\0" * (MAX_FRAME + 8))           # over MAXMSGSIZE: the SUB is dropped
        for _ in range(100):
            bridge.step(timeout=0.05)
            if bridge.frames >= 2:
                break
        assert bridge.frames == 2 and bridge.refused == 1 and bridge.sub.malformed == 2
        # the server goes quiet: no frames, no heartbeats, no answers
        fake.serve = False
        for _ in range(200):
            bridge.step(timeout=0.05)
            if any("reconnect:" in m for m in said):
                break
        assert any("has said nothing" in m for m in said), said
        assert any("reconnect: no snapshot" in m for m in said), said
        # ... and comes back: the bridge subscribes again and sends the current pose
        fake.serve = True
        for _ in range(400):
            fake.heartbeat()
            bridge.step(timeout=0.05)
            if bridge.reconnects:
                break
        assert bridge.reconnects == 1 and any("reconnected" in m for m in said), said
        before = bridge.frames
        for _ in range(100):
            fake.publish()
            bridge.step(timeout=0.05)
            if bridge.frames > before:
                break
        assert bridge.frames > before
        bridge.close()
    udp.close()


def _blender_link():
    """The add-on's ``link.py`` (no ``bpy`` in it), loaded by path: the package needs Blender."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).resolve().parents[2] / "service" / "bridges" / "blender" / "sketchx_live" / "link.py"
    spec = importlib.util.spec_from_file_location("sketchx_live_link", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_blender_link_refuses_hostile_frames_and_reconnects(fake, tmp_path):
    link_mod = _blender_link()
    ready = tmp_path / "ready.json"
    ready.write_text(json.dumps({"endpoints": fake.endpoints.to_map()}) + "\n")
    link = link_mod.LiveLink(str(ready), "default", timeout=1.0, quiet_after=0.5)
    fake.publish(units="x")
    fake.publish(units=float("nan"))
    fake.publish(data=np.full(fake.trs().shape, np.nan, np.float32).tobytes())
    fake.publish(seq="1")
    fake.publish()
    got = []
    for _ in range(100):
        got += link.receive()
        if got:
            break
    assert len(got) == 1 and link.refused == 4 and all(math.isfinite(v) for v in got[0]["trs"][0])
    fake.serve = False
    for _ in range(200):
        link.receive()
        if link.quiet_for() >= link.quiet_after:
            break
    with pytest.raises(link_mod.LinkError):
        link.reconnect()
    assert link.receive() == []                    # no sockets until a reconnect succeeds
    fake.serve = True
    frame = link.reconnect()
    assert frame["snapshot"] and link.reconnects == 1
    before, new = link.frames, []
    for _ in range(100):
        fake.publish()
        new = link.receive()
        if new:
            break
    assert new and link.frames == before + len(new) and not new[-1]["snapshot"]
    link.close()
