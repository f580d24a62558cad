"""Bad input against a real server process: each is an error reply or a counted, logged
rejection naming the field; the server keeps serving everyone else and loses no state."""
from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest
import zmq

from service.client import LocalServer, ServiceError
from service.protocol import HARD_MAX_MESSAGE

from .server_helpers import offline_replay, stroke_events, wait_until


@pytest.fixture(scope="module")
def server():
    with LocalServer("--character", "default", "--command-rate", "200", "--stroke-timeout", "2") as s:
        yield s


def _rejected(client, code, before):
    """Wait until the server counted one more rejection of ``code``; returns the newest
    rejection record of that code."""
    def seen():
        st = client.status()
        return st if st["rejected"].get(code, 0) > before.get(code, 0) else None
    st = wait_until(seen, timeout=20)
    return [r for r in st["recent_rejections"] if r["code"] == code][-1]


def _good_stroke(character, source):
    return stroke_events(character, strokes_per_canvas=1, samples=12, source=source)[:12]


def test_bad_events_are_counted_with_their_field_and_never_applied(server, client, default_character):
    snap0 = client.snapshot("default")
    base = {"kind": "sample", "t": 1.0, "stroke": 1, "phase": "move", "surface": "canvas",
            "canvas": default_character.setup.canvases[0].name, "x": 0.5, "y": 0.5, "source": "bad"}
    cases = [
        ([b"\x92\xc1\xff"], "malformed", "event"),                        # not msgpack
        ([msgpack.packb([1, 2, 3])], "invalid", "event"),                 # not a map
        ([b"a", b"b"], "malformed", "event"),                             # two frames
        ([msgpack.packb({**base, "x": "left"})], "invalid", "x"),         # wrong type
        ([msgpack.packb({**base, "x": math.nan})], "invalid", "x"),       # NaN
        ([msgpack.packb({**base, "t": math.inf})], "invalid", "t"),       # infinity
        ([msgpack.packb({**base, "phase": "sideways"})], "invalid", "phase"),
        ([msgpack.packb({**base, "character": "nobody"})], "unknown_character", "character"),
        ([msgpack.packb({**base, "phase": "down", "canvas": "no_such_canvas"})], "rejected", None),
        ([msgpack.packb({**base, "pad": "x" * 100_000})], "too_large", "event"),  # > 64 KiB
    ]
    for frames, code, field in cases:
        before = client.status()["rejected"]
        client.send_raw(frames)
        r = _rejected(client, code, before)
        if field is not None:
            assert r["field"] == field, (frames[0][:40], r)
        if code == "rejected":
            assert "no_such_canvas" in r["message"]
    np.testing.assert_array_equal(client.snapshot("default").positions, snap0.positions)
    assert "rejected (invalid" in server.log() and "x: not a finite number" in server.log()


def test_out_of_order_timestamps_are_rejected_per_source(server, client, default_character):
    events = _good_stroke(default_character, "ordered")
    for e in events:
        e["t"] += 100.0
    for e in events[:6]:
        client.send_event(e)
    before = client.status()["rejected"]
    late = dict(events[6], t=events[5]["t"] - 0.5)
    client.send_event(late)
    r = _rejected(client, "out_of_order", before)
    assert r["field"] == "t" and "ordered" in r["message"]
    # another source is ordered on its own; the first source goes on where it was
    other = dict(events[6], source="other", t=0.5, stroke=99, phase="cancel")
    assert client.request("event", event=other)["ok"] is True
    for e in events[6:]:
        client.send_event(e)
    expected = offline_replay(default_character, events)[-1][1]
    wait_until(lambda: np.array_equal(client.snapshot("default").positions, expected), timeout=20)


def test_bad_requests_get_error_replies(server, client):
    cases = [
        ({"op": "snapshot", "character": "nobody"}, "unknown_character", "character"),
        ({"op": "no_such_op"}, "unknown_op", "op"),
        ({"op": "event", "event": {"kind": "sample", "t": -1}}, "invalid", "t"),
        ({"op": "event", "event": 5}, "bad_request", "event"),
        ({"op": "record", "on": "yes"}, "bad_request", "on"),
        ({"op": "set_displacement", "character": "default", "region": "jaw", "d": [0, 0, math.nan]},
         "invalid", "d[2]"),
        ({"op": "clear_region", "character": "default", "region": "no_region"}, "rejected", None),
        ({"op": "load_state", "character": "default", "state": "abc"}, "rejected", "state"),
        ({"op": "load_character", "spec": "/no/such/file.character.json"}, "forbidden", "spec"),
        ({"op": "record", "on": True, "path": "/tmp/x.sxrec"}, "forbidden", "path"),
        ({"op": "snapshot", "character": 123}, "bad_request", "character"),
    ]
    for fields, code, field in cases:
        with pytest.raises(ServiceError) as e:
            client.request(**fields)
        assert e.value.code == code, (fields, e.value)
        if field is not None:
            assert e.value.field == field
    ctx = zmq.Context.instance()
    d = ctx.socket(zmq.DEALER)
    d.setsockopt(zmq.LINGER, 0)
    d.connect(server.endpoints.commands[0])
    try:
        for raw, code in ((b"\xc1", "malformed"), (msgpack.packb("status"), "malformed"),
                          (msgpack.packb({"v": 9, "op": "status"}), "version"),
                          (msgpack.packb({"op": "status", "pad": "x" * 70_000}), "too_large")):
            d.send(raw)
            assert d.poll(10_000), "no reply"
            body = msgpack.unpackb(d.recv())
            assert body["ok"] is False and body["error"]["code"] == code
    finally:
        d.close()
    assert client.status()["protocol"] == 1


def test_a_malformed_pose_state_is_a_core_error_naming_the_field(server, client):
    """``load_state`` checks the state with the core's pose validator: a bad field is a
    ``rejected`` reply naming it (not an ``internal`` error), and nothing changes."""
    before = client.snapshot("default").positions
    bad = {"version": 1, "regions": {"brow_l": {"surface": None, "d": [0, 0, 0], "scale": "abc"}}}
    with pytest.raises(ServiceError) as e:
        client.request("load_state", character="default", state=bad)
    assert (e.value.code, e.value.field) == ("rejected", "state")
    assert "PoseError: pose.regions.brow_l.scale: expected a number, got str" in e.value.message
    np.testing.assert_array_equal(client.snapshot("default").positions, before)
    assert "internal" not in client.status()["rejected"]


def test_command_flood_is_rate_limited_and_others_are_served(server, client):
    ctx = zmq.Context.instance()
    flood = ctx.socket(zmq.DEALER)
    flood.setsockopt(zmq.LINGER, 0)
    flood.setsockopt(zmq.RCVHWM, 0)
    flood.connect(server.endpoints.commands[0])
    try:
        n = 3000
        for i in range(n):
            flood.send(msgpack.packb({"v": 1, "op": "status", "id": i}))
        # another client is answered while the flood is queued
        assert client.status()["protocol"] == 1
        codes = []
        while len(codes) < n and flood.poll(10_000):
            codes.append(msgpack.unpackb(flood.recv()).get("error", {}).get("code"))
        assert len(codes) == n  # every request got an answer
        assert codes.count("rate_limited") > 0
        assert codes.count(None) >= 200  # the burst went through
    finally:
        flood.close()
    assert client.status()["request_errors"]["rate_limited"] >= 1


def test_oversized_beyond_maxmsgsize_disconnects_only_that_peer(server, client, default_character):
    """The frame is really delivered: the sender waits for the handshake before sending and
    then sees the server's libzmq drop the connection (ZMQ_MAXMSGSIZE)."""
    from zmq.utils.monitor import recv_monitor_message
    ctx = zmq.Context.instance()
    big = ctx.socket(zmq.PUSH)
    big.setsockopt(zmq.LINGER, 0)
    big.setsockopt(zmq.RECONNECT_IVL, 60_000)          # no reconnect while we watch
    monitor = big.get_monitor_socket(zmq.EVENT_HANDSHAKE_SUCCEEDED | zmq.EVENT_DISCONNECTED)

    def wait_event(kind):
        while monitor.poll(20_000):
            if recv_monitor_message(monitor)["event"] == kind:
                return True
        return False

    try:
        big.connect(server.endpoints.events[0])
        assert wait_event(zmq.EVENT_HANDSHAKE_SUCCEEDED), "no handshake with the server"
        big.send(b"\x00" * (2 * HARD_MAX_MESSAGE))  # > ZMQ_MAXMSGSIZE: libzmq drops the peer
        assert wait_event(zmq.EVENT_DISCONNECTED), "the server kept a peer that sent 8 MiB"
    finally:
        big.disable_monitor()
        monitor.close(0)
        big.close()
    events = _good_stroke(default_character, "after-big")
    for e in events:
        e["t"] += 1000.0
    before = client.status()["counters"].get("accepted", 0)
    for e in events:
        client.send_event(e)
    wait_until(lambda: client.status()["counters"].get("accepted", 0) >= before + len(events), timeout=20)


def test_strokes_that_never_end_are_cancelled(server, client, default_character):
    canvases = [c.name for c in default_character.setup.canvases]

    def expired():
        return client.status()["counters"]["strokes_expired"]

    def dangle(strokes, t0):  # a client that starts strokes and never lifts the pen
        for k in strokes:
            for i, phase in enumerate(("down", "move")):
                client.send_event({"kind": "sample", "t": t0 + k + i * 0.01, "stroke": k, "phase": phase,
                                   "surface": "canvas", "canvas": canvases[k % len(canvases)],
                                   "x": 0.3 + 0.2 * i, "y": 0.5, "source": "dangling"})

    before = expired()
    dangle(range(3), 5000.0)
    wait_until(lambda: expired() - before == 3, timeout=30)  # quiet for 2 s: cancelled
    assert "no sample for 2 s" in server.log()
    dangle(range(100, 180), 6000.0)
    # at most 64 stay open per character; the rest go when their source has been quiet 2 s
    wait_until(lambda: expired() - before >= 3 + 80 - 64, timeout=20)
    assert "too many open strokes" in server.log()
    wait_until(lambda: expired() - before == 3 + 80, timeout=30)


class _Broken:
    """A session whose mapping has a bug (raises a non-core error) on every 'move'."""

    def __init__(self, character):
        from core.posing import PosingSession
        self.inner = PosingSession(character)
        self.regions, self.saved_poses, self.keys = self.inner.regions, {}, {}

    def apply(self, event):
        if getattr(event, "phase", None) == "move":
            raise IndexError("bug in the mapping")
        return self.inner.apply(event)

    def __getattr__(self, name):
        return getattr(self.inner, name)


class _FailingRecorder:
    def __init__(self, path, server):
        self.closed = False

    def write(self, event_dict, received):
        raise OSError(28, "No space left on device")

    def close(self):
        self.closed = True


def test_internal_errors_and_a_failing_recording_do_not_stop_the_server(default_character, tmp_path):
    """In-process server on inproc sockets with a buggy session and a full disk."""
    import threading

    from service.client import Client
    from service.files import FileAccess
    from service.server import Endpoints, PosingServer
    ctx = zmq.Context.instance()
    server = PosingServer(Endpoints.from_base("inproc://sx-broken"), session_factory=_Broken,
                          recorder_factory=_FailingRecorder, context=ctx,
                          access=FileAccess(record_dirs=[tmp_path]))
    server.add_character("default", default_character)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        c = Client(server.bound, timeout=10.0, context=ctx)
        ev = _good_stroke(default_character, "x")
        with pytest.raises(ServiceError) as e:
            c.request("event", event=ev[0])
            c.request("event", event=ev[1])
        assert e.value.code == "internal" and "bug in the mapping" in e.value.message
        assert c.record(True, tmp_path / "r.sxrec")["recording"] is not None
        c.request("event", event=dict(ev[-1], t=ev[-1]["t"] + 1.0))  # recording fails here
        st = c.status()
        assert st["recording"] is None and st["counters"]["recording_errors"] == 1
        assert st["request_errors"]["internal"] == 1
        c.close()
    finally:
        server.stop()
        thread.join(timeout=10)
        server.close()


def test_an_event_flood_does_not_starve_another_connection(server, client, default_character):
    """The events socket has no routing id to rate-limit by: libzmq fair-queues its
    connections, each holding at most 100 queued messages, so a tablet is served while
    another connection floods (docs/protocol.md, *Limits and protection*)."""
    from service.protocol import EventEcho
    ctx = zmq.Context.instance()
    flood = ctx.socket(zmq.PUSH)
    flood.setsockopt(zmq.LINGER, 0)
    flood.setsockopt(zmq.SNDHWM, 0)                     # the whole flood queued on our side
    flood.connect(server.endpoints.events[0])
    sub = client.subscribe("default", echoes=True)
    tablet = [dict(e, t=1e6 + e["t"]) for e in _good_stroke(default_character, "fair-tablet")]
    try:
        n = 4000
        flood_stroke = _good_stroke(default_character, "flooder")
        for i in range(n):
            e = dict(flood_stroke[1 + i % 10], t=1e6 + i * 1e-3, phase="move")
            flood.send(msgpack.packb(e))
        for e in tablet:
            client.send_event(e)
        flood_before, seen = 0, set()
        while len(seen) < len(tablet):
            msg = sub.recv(timeout=30)
            assert msg is not None, "the tablet's events did not come through"
            if not isinstance(msg, EventEcho):
                continue
            source = msg.event.get("source")
            if source == "fair-tablet":
                seen.add(msg.event["t"])
            elif source == "flooder":
                flood_before += 1
        assert flood_before < n / 2, f"the tablet waited behind {flood_before} of {n} flood events"
    finally:
        flood.close()
        sub.close()
