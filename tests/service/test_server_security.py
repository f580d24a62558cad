"""Security limits against a real server: files confined to the operator's directories,
rate limits per connection, message size per message, caps per character and per source,
and no silent loss behind an oversized message."""
from __future__ import annotations

import json
import os

import msgpack
import numpy as np
import pytest
import zmq

from service.client import LocalServer, ServiceError

from .server_helpers import offline_replay, stroke_events, wait_until


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("sec")
    load, rec, outside = root / "load", root / "rec", root / "outside"
    for d in (load, rec, outside):
        d.mkdir()
    os.mkfifo(load / "fifo.character.json")
    (outside / "secret.character.json").write_text("{}")
    os.symlink(outside / "secret.character.json", load / "link.character.json")
    (load / "escape.character.json").write_text(json.dumps(
        {"format": "sketchx-character", "version": 1, "name": "esc", "mesh": "../outside/secret.obj",
         "setup": "setup.json"}))
    (load / "big.glb").write_bytes(b"\0" * 5000)
    return root


@pytest.fixture(scope="module")
def server(dirs):
    with LocalServer("--character", "default", "--allow-load", dirs / "load", "--allow-record", dirs / "rec",
                     "--max-load-bytes", "4096", "--command-rate", "100", "--command-burst", "50") as s:
        yield s


def _dealer(server):
    d = zmq.Context.instance().socket(zmq.DEALER)
    d.setsockopt(zmq.LINGER, 0)
    d.connect(server.endpoints.commands[0])
    return d


def _code(client, op, **fields):
    with pytest.raises(ServiceError) as e:
        client.request(op, **fields)
    return e.value


def test_load_character_only_regular_files_inside_the_allowed_directory(client, dirs):
    forbidden = {}
    for spec in (dirs / "outside/secret.character.json", dirs / "load/link.character.json",
                 dirs / "load/fifo.character.json", dirs / "load/missing.character.json",
                 dirs / "load/../outside/secret.character.json", dirs / "load/escape.character.json",
                 dirs / "load/big.glb", "/dev/zero", dirs / "load"):
        e = _code(client, "load_character", spec=str(spec))
        assert e.code == "forbidden" and e.field == "spec", (spec, e)
        forbidden[str(spec)] = e.message.replace(str(spec)[:200], "<spec>")
    # missing and forbidden files read the same: nothing tells which exist
    escape = forbidden.pop(str(dirs / "load/escape.character.json"))
    assert "refers to" in escape and "secret.obj" in escape
    assert len(set(forbidden.values())) == 1, forbidden
    assert client.status()["protocol"] == 1  # the FIFO did not hang the loop


def test_record_only_new_files_inside_the_allowed_directory(client, dirs):
    for path in (str(dirs / "outside/r.sxrec"), "../outside/r.sxrec", "/dev/null"):
        assert _code(client, "record", on=True, path=path).code == "forbidden"
    r = client.record(True, "take1.sxrec")
    assert r["recording"] == str((dirs / "rec/take1.sxrec").resolve())
    client.record(False)
    assert _code(client, "record", on=True, path="take1.sxrec").code == "forbidden"  # never overwritten


def test_off_by_default():
    with LocalServer("--character", "default") as s, s.client(timeout=10.0) as c:
        for op, f in (("load_character", {"spec": "/etc/hostname"}), ("record", {"on": True, "path": "x.sxrec"})):
            e = _code(c, op, **f)
            assert e.code == "forbidden" and "off" in e.message


def test_rate_limit_is_per_connection_whatever_the_envelope(server, client):
    d = _dealer(server)
    try:
        n = 400
        for i in range(n):  # a fresh extra envelope frame each time used to make a fresh bucket
            d.send_multipart([b"hop-%d" % i, msgpack.packb({"v": 1, "op": "status", "id": i})])
        codes = []
        while len(codes) < n and d.poll(10_000):
            codes.append(msgpack.unpackb(d.recv_multipart()[-1]).get("error", {}).get("code"))
        assert len(codes) == n and codes.count("rate_limited") >= n - 150, codes.count("rate_limited")
    finally:
        d.close()
    assert client.status()["protocol"] == 1  # another connection has its own bucket


def test_size_limit_is_per_message_not_per_frame(server, client):
    d = _dealer(server)
    try:
        d.send_multipart([b"x" * 60_000] * 20 + [msgpack.packb({"v": 1, "op": "status", "id": 1})])
        assert d.poll(10_000)
        body = msgpack.unpackb(d.recv_multipart()[-1])
        assert body["error"]["code"] == "too_large" and "1200" in body["error"]["message"]
    finally:
        d.close()
    before = client.status()["rejected"].get("too_large", 0)
    client.send_raw([b"y" * 40_000] * 3)
    wait_until(lambda: client.status()["rejected"].get("too_large", 0) == before + 1)


def test_caps_on_poses_keys_and_open_strokes_per_source(default_character, tmp_path):
    """In-process (small caps): save_pose / set_key beyond the cap get ``limit``; 64+
    pen-downs from one source cancel only that source's strokes."""
    import threading

    from service.client import Client
    from service.server import Endpoints, PosingServer, ServerOptions
    ctx = zmq.Context.instance()
    server = PosingServer(Endpoints.from_base("inproc://sx-caps"), context=ctx,
                          options=ServerOptions(max_poses=3, max_keys=4, max_open_strokes=8))
    server.add_character("default", default_character)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        c = Client(server.bound, timeout=10.0, context=ctx)
        for i in range(3):
            c.command("save_pose", name=f"p{i}")
        c.command("save_pose", name="p0")  # overwriting one is fine
        assert _code(c, "save_pose", name="p3").code == "limit"
        for i in range(4):
            c.command("set_key", time=float(i))
        assert _code(c, "set_key", time=9.0).code == "limit"
        assert len(c.request("list_poses")["poses"]) == 3
        # source A draws a stroke slowly while source B opens 20 strokes and never lifts
        good = stroke_events(default_character, strokes_per_canvas=1, samples=12, source="A")[:12]
        canvas = good[0]["canvas"]
        for e in good[:6]:
            c.request("event", event=e)
        for k in range(20):
            c.request("event", event={"kind": "sample", "t": 1.0 + k, "stroke": 100 + k, "phase": "down",
                                      "surface": "canvas", "canvas": canvas, "x": 0.5, "y": 0.5, "source": "B"})
        assert c.status()["counters"]["strokes_expired"] == 20 - 8
        for e in good[6:]:
            c.request("event", event=e)
        expected = offline_replay(default_character, good)[-1][1]
        np.testing.assert_array_equal(c.snapshot().positions, expected)  # A's stroke was never cancelled
        c.close()
    finally:
        server.stop()
        thread.join(timeout=10)
        server.close()


@pytest.mark.parametrize("attempt", range(4))
def test_events_behind_an_oversized_message_arrive(server, client, default_character, attempt):
    """120 valid events queued behind an over-1 MiB message on the same connection all
    arrive (the big one is rejected ``too_large`` and counted); repeated. All are numbered
    (``n``, the big one second): its number is never read, so it counts in ``events_lost``
    too."""
    events = stroke_events(default_character, strokes_per_canvas=1, samples=12, source=f"after-big-{attempt}")[:120]
    for e in events:
        e["t"] += 10_000.0 * (attempt + 1)
    ctx = zmq.Context.instance()
    push = ctx.socket(zmq.PUSH)
    push.setsockopt(zmq.LINGER, 10_000)
    push.connect(server.endpoints.events[0])
    st = client.status()
    before, big_before, lost_before = st["counters"]["accepted"], st["rejected"].get("too_large", 0), \
        st["counters"]["events_lost"]
    try:
        push.send(msgpack.packb(dict(events[0], n=0)))
        push.send(msgpack.packb({"kind": "sample", "source": f"after-big-{attempt}", "n": 1,
                                 "pad": b"\0" * (1536 * 1024)}))
        for n, e in enumerate(events[1:], 2):
            push.send(msgpack.packb(dict(e, n=n)))
    finally:
        push.close()
    wait_until(lambda: client.status()["counters"]["accepted"] >= before + len(events), timeout=30)
    st = client.status()
    assert st["counters"]["accepted"] == before + len(events)
    assert st["rejected"]["too_large"] == big_before + 1
    assert st["counters"]["events_lost"] == lost_before + 1


def _monitor_event(monitor, event, timeout_ms=30_000) -> None:
    """Read a socket monitor until ``event`` (e.g. ``zmq.EVENT_HANDSHAKE_SUCCEEDED``) comes."""
    from zmq.utils.monitor import recv_monitor_message
    while True:
        assert monitor.poll(timeout_ms), f"no {event!r} within {timeout_ms} ms"
        if recv_monitor_message(monitor)["event"] == event:
            return


def test_events_behind_a_frame_over_the_hard_limit_arrive_or_are_counted_lost(server, client,
                                                                              default_character):
    """A raw PUSH sends 60 numbered events, a frame over 4 MiB (ZMQ_MAXMSGSIZE: the server's
    libzmq drops the connection; the frame is numbered too), 60 more and, once its ZeroMQ has
    reconnected, one last: every number either arrived or is counted in ``events_lost``,
    exactly, and the loss is logged. Nothing is silent."""
    from service.protocol import HARD_MAX_MESSAGE
    source = "behind-a-huge-frame"
    events = stroke_events(default_character, strokes_per_canvas=1, samples=12, source=source)[:121]
    for e in events:
        e["t"] += 50_000.0
    ctx = zmq.Context.instance()
    push = ctx.socket(zmq.PUSH)
    push.setsockopt(zmq.LINGER, 10_000)
    monitor = push.get_monitor_socket(zmq.EVENT_DISCONNECTED | zmq.EVENT_HANDSHAKE_SUCCEEDED)
    push.connect(server.endpoints.events[0])
    sent = 0

    def send(d):
        nonlocal sent
        push.send(msgpack.packb(dict(d, n=sent)))
        sent += 1
    try:
        _monitor_event(monitor, zmq.EVENT_HANDSHAKE_SUCCEEDED)
        st0 = client.status()["counters"]
        for e in events[:60]:
            send(e)
        send({"kind": "command", "command": "reset", "t": events[59]["t"], "source": source,
              "pad": b"\0" * (HARD_MAX_MESSAGE + 1)})
        for e in events[60:120]:
            send(e)
        _monitor_event(monitor, zmq.EVENT_DISCONNECTED)         # the server dropped us ...
        _monitor_event(monitor, zmq.EVENT_HANDSHAKE_SUCCEEDED)  # ... and we are back
        send(events[120])
        counted = lambda st: (st["events"] - st0["events"]) + (st["events_lost"] - st0["events_lost"])  # noqa: E731
        wait_until(lambda: counted(client.status()["counters"]) >= sent, timeout=30)
        st = client.status()["counters"]
    finally:
        push.disable_monitor()
        monitor.close(0)
        push.close()
    received, lost = st["events"] - st0["events"], st["events_lost"] - st0["events_lost"]
    assert received + lost == sent == 122
    assert lost >= 1                  # at least the huge frame itself, which never arrives
    assert "events lost" in server.log() and source in server.log()


def test_the_client_refuses_a_frame_beyond_the_hard_limit(client):
    from service.protocol import HARD_MAX_MESSAGE
    with pytest.raises(ValueError, match="hard limit"):
        client.send_raw([b"z" * (HARD_MAX_MESSAGE + 1)])


def test_a_recording_goes_on_past_an_unpackable_looking_event(server, client, default_character, dirs):
    """``"stroke": 1e30`` is refused at validation (int64), so the recording never meets an
    event it cannot pack: every later event is in the file."""
    from recordings.format import RecordingReader
    client.record(True, "past-big.sxrec")
    events = stroke_events(default_character, strokes_per_canvas=1, samples=12, source="rec")[:12]
    for e in events:
        e["t"] += 50_000.0
    with pytest.raises(ServiceError) as e:
        client.request("event", event=dict(events[0], stroke=1e30))
    assert e.value.code == "invalid" and e.value.field == "stroke"
    for ev in events:
        client.request("event", event=ev)
    assert client.record(False)["recording"] is None
    got = [ev for _, ev in RecordingReader(dirs / "rec/past-big.sxrec").events()]
    assert len(got) == len(events) and got[-1].phase == "up"
    assert client.status()["counters"]["recording_errors"] == 0
