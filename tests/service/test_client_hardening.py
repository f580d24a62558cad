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
import time

import msgpack
import numpy as np
import pytest

from service.bridges.vmc import VmcBridge
from service.client import MAX_FRAME, Client, LocalServer, ServiceError
from service.protocol import PoseFrame, ProtocolError, decode_update

from .fake_server import FakeServer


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
    for _ in range(200):                  # until the subscription has reached the publisher
        fake.publish()
        time.sleep(0.01)
        if link.receive():
            break
    else:
        raise AssertionError("the link never received a frame")
    link.receive()                        # what was still queued of the warm-up
    fake.publish(units="x")
    fake.publish(units=float("nan"))
    fake.publish(data=np.full(fake.trs().shape, np.nan, np.float32).tobytes())
    fake.publish(seq="1")
    fake.publish()
    got = []
    for _ in range(200):
        got += link.receive()
        if got:
            break
        time.sleep(0.01)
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


def test_the_gateway_subscribes_again_when_the_server_goes_quiet(fake, monkeypatch, caplog):
    """A frame over the client's MAXMSGSIZE is never read; a server that says nothing (not even
    a heartbeat) for QUIET_AFTER s is subscribed to again: poses reach pages again."""
    import logging

    from service.web import upstream
    from service.web.gateway import Gateway
    caplog.set_level(logging.WARNING, "sketchx.studio")
    monkeypatch.setattr(upstream, "QUIET_AFTER", 0.5)
    gw = Gateway(fake.endpoints, port=0, timeout=2.0)
    gw.start()
    try:
        def latest():
            text = gw._latest.get("default")
            return json.loads(text) if text else {}

        def published():      # the newest frame came as published (t = 0.1 seq), not from a snapshot
            return latest().get("seq") == fake.seq and latest().get("t") == pytest.approx(0.1 * fake.seq)
        for _ in range(300):
            fake.publish(local=False)
            if published():
                break
            threading.Event().wait(0.02)
        assert published()
        # a frame over MAXMSGSIZE: libzmq drops the SUB unread (then the silence below, or
        # libzmq's own reconnect, brings the stream back)
        fake.publish(data=b"\0" * (MAX_FRAME + 8), local=False)
        for _ in range(1000):
            fake.heartbeat(local=False)
            fake.publish(local=False)
            threading.Event().wait(0.02)
            if published():
                break
        assert published()
        # the server goes quiet (no frames, no heartbeats), then speaks again
        said = lambda: [r for r in caplog.records if "subscribing again" in r.getMessage()]  # noqa: E731
        before = len(said())
        for _ in range(500):
            threading.Event().wait(0.02)
            if len(said()) > before:
                break
        assert len(said()) > before
        for _ in range(300):
            fake.publish(local=False)
            threading.Event().wait(0.02)
            if published():
                break
        assert published()
    finally:
        gw.stop()
