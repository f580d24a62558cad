"""CurveZMQ with a real handshake on loopback (CURVE forced by giving the server keys):
an authorised key connects and gets poses, an unknown key and no key get nothing."""
from __future__ import annotations

import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest
import zmq

from service.client import Client, LocalServer
from service.curve import ClientKeys
from service.errors import CurveRefused
from sketchx.cli import main

from .server_helpers import offline_replay, start_python, stroke_events, take, wait_until


@pytest.fixture(scope="module")
def keys(curve_keys):
    return curve_keys


@pytest.fixture(scope="module")
def server(keys):
    with LocalServer("--character", "default", "--curve-secret", keys / "server.key_secret",
                     "--curve-clients", keys / "clients", "--publish-every-event") as s:
        yield s


def test_keys_are_written_once(keys, capsys):
    assert (keys / "alice.key_secret").stat().st_mode & 0o077 == 0
    assert main(["keys", "alice", "--dir", str(keys)]) == 2
    assert "exists" in capsys.readouterr().err


def test_an_authorised_key_connects_and_gets_poses(server, keys, default_character, tmp_path):
    alice = ClientKeys.load(keys / "server.key", keys / "alice.key_secret")
    events = stroke_events(default_character, strokes_per_canvas=1, samples=12)[:24]
    expected = offline_replay(default_character, events)
    with Client(server.endpoints, timeout=10.0, curve=alice) as c:
        assert c.status()["curve"] is True
        sub = c.subscribe("default")
        for e in events:
            c.send_event(e)
        frames = take(sub, len(expected))
        for f, (_, pos) in zip(frames, expected):
            np.testing.assert_array_equal(f.positions, pos)
        wait_until(lambda: c.status()["counters"]["events"] >= len(events))  # none still in flight
        sub.close()


@pytest.mark.parametrize("who", ["mallory", "no key"])
def test_an_unknown_key_gets_nothing(server, keys, default_character, who):
    curve = ClientKeys.load(keys / "server.key", keys / "mallory.key_secret") if who == "mallory" else None
    ctx = zmq.Context.instance()
    sub = ctx.socket(zmq.SUB)
    push = ctx.socket(zmq.PUSH)
    for s in (sub, push):
        s.setsockopt(zmq.LINGER, 0)
        if curve is not None:
            curve.apply(s)
    sub.setsockopt(zmq.SUBSCRIBE, b"")
    sub.connect(server.endpoints.poses[0])
    push.connect(server.endpoints.events[0])
    alice = Client(server.endpoints, timeout=10.0,
                   curve=ClientKeys.load(keys / "server.key", keys / "alice.key_secret"))
    try:
        before = alice.status()["counters"]
        # a refused key fails at once, naming the reason (a wait would end only at the timeout)
        stranger = Client(server.endpoints, timeout=30.0 if curve is not None else 1.0, curve=curve)
        with pytest.raises(TimeoutError) as refused:
            stranger.status()
        stranger.close()
        if curve is not None:
            assert isinstance(refused.value, CurveRefused), refused.value
            assert "refused this client's CURVE key" in str(refused.value)
        ev = stroke_events(default_character, strokes_per_canvas=1, samples=12, source="stranger")[0]
        try:  # the failed handshake may drop the pipe between poll and send: either way, not delivered
            push.send(msgpack.packb(ev), zmq.NOBLOCK) if push.poll(0, zmq.POLLOUT) else None
        except zmq.Again:
            pass
        # alice makes poses happen; the stranger's SUB sees none of them (nor heartbeats)
        for e in stroke_events(default_character, strokes_per_canvas=1, samples=12, source=f"a-{who}")[:12]:
            e["t"] += 500.0
            alice.send_event(e)
        wait_until(lambda: alice.status()["counters"]["accepted"] >= before["accepted"] + 12)
        assert not sub.poll(1500)
        assert alice.status()["counters"]["events"] == before["events"] + 12  # nothing from the stranger
    finally:
        alice.close()
        sub.close()
        push.close()


def test_watch_takes_keys(server, keys, default_character):
    """``sketchx watch`` as a real process with the client's keys."""
    watch = start_python("import sys; from sketchx.cli import main; sys.exit(main(sys.argv[1:]))", "watch",
                         "--poses", server.endpoints.poses[0], "--commands", server.endpoints.commands[0],
                         "--character", "default", "--count", "5", "--json", "--duration", "60",
                         "--server-key", keys / "server.key", "--client-key", keys / "alice.key_secret")
    alice = Client(server.endpoints, timeout=10.0,
                   curve=ClientKeys.load(keys / "server.key", keys / "alice.key_secret"))
    try:
        events = stroke_events(default_character, strokes_per_canvas=1, samples=12, source="w")[:12]
        t = 0.0
        for _ in range(30):  # until watch has its snapshot and counts frames
            for e in events:
                alice.send_event(dict(e, t=e["t"] + 1000.0 + t))
            t += 1.0
            try:
                watch.wait(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                pass
    finally:
        alice.close()
    watch.wait(timeout=30)
    watch.out_file.seek(0)
    out = watch.out_file.read()
    assert watch.returncode == 0, out
    assert '"character": "default"' in out


def test_binding_beyond_loopback_needs_keys_or_insecure(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sketchx", "serve", "--bind", "tcp://0.0.0.0:*"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2 and "not a loopback address" in r.stderr and "--insecure" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_the_node_client_takes_keys(server, keys, default_character):
    from .server_helpers import finish, start
    from .test_server_replay import NODE_DIR, _node_modules
    _node_modules()
    node = start(["node", NODE_DIR / "subscriber.mjs", "--poses", server.endpoints.poses[0], "--commands",
                  server.endpoints.commands[0], "--count", "3", "--timeout-ms", "20000",
                  "--server-key", keys / "server.key", "--client-key", keys / "alice.key_secret"])
    alice = Client(server.endpoints, timeout=10.0, curve=ClientKeys.load(keys / "server.key", keys / "alice.key_secret"))
    try:
        events = stroke_events(default_character, strokes_per_canvas=1, samples=12, source="node")[:12]
        for k in range(40):
            if node.poll() is not None:
                break
            for e in events:
                alice.send_event(dict(e, t=e["t"] + 2000.0 + k))
            time.sleep(0.25)
    finally:
        alice.close()
    rc, lines, err = finish(node, timeout=60)
    assert rc == 0, err
    assert "snapshot" in lines[0] and len(lines) == 4


def test_the_proxy_takes_keys_upstream(server, keys, tmp_path):
    """A proxy holding an authorised key forwards a keyless loopback client's requests to
    the CURVE server."""
    from .server_helpers import start, wait_file
    ready = tmp_path / "proxy.json"
    proxy = start([sys.executable, "-m", "sketchx", "proxy", "--events-upstream", server.endpoints.events[0], "--commands-upstream", server.endpoints.commands[0],
                   "--poses-upstream", server.endpoints.poses[0], "--bind", "tcp://127.0.0.1:*",
                   "--ready-file", ready, "--server-key", keys / "server.key", "--client-key", keys / "alice.key_secret"])
    try:
        wait_file(ready, proxy)
        import json
        wait_until(lambda: ready.read_text().endswith("\n"), timeout=30)  # written, not just created
        front = json.loads(ready.read_text())["endpoints"]
        with Client(front, timeout=10.0) as c:
            assert c.status()["curve"] is True
    finally:
        proxy.terminate()
        proxy.wait(timeout=20)
