"""``sketchx serve``, ``watch`` and ``proxy`` as real processes, and their user errors in-process."""
from __future__ import annotations

import json
import sys

import numpy as np
import zmq

from sketchx.cli import main
from service.client import Client, LocalServer
from service.protocol import decode_update

from tests.service.server_helpers import (finish, finish_push, local_servers, offline_replay, start, start_push,
                                          stroke_events, take, wait_file, wait_output, write_jsonl)


def test_serve_user_errors_are_one_line(capsys, tmp_path):
    assert main(["serve", "--bind", "udp://127.0.0.1:1"]) == 2
    assert "udp://127.0.0.1:1" in capsys.readouterr().err
    assert main(["serve", "--bind", "tcp://127.0.0.1:*", "-c", str(tmp_path / "none.character.json")]) == 2
    assert "none.character.json" in capsys.readouterr().err
    assert main(["serve", "--bind", "tcp://127.0.0.1:*", "-c", "default", "-c", "default"]) == 2
    assert "NAME=SPEC" in capsys.readouterr().err


def test_watch_prints_rate_latency_and_changed_regions(default_character, tmp_path):
    events = stroke_events(default_character, strokes_per_canvas=1)
    n = len(offline_replay(default_character, events))
    with LocalServer("-c", "default", "--publish-every-event") as server:
        watch = start([sys.executable, "-m", "sketchx.cli", "watch", "--poses", server.endpoints.poses[0],
                       "--commands", server.endpoints.commands[0], "--json", "--interval", "0.25",
                       "--count", n, "--duration", 60])
        wait_output(watch, "joints")  # subscribed, snapshot taken
        pusher = start_push(server.endpoints, write_jsonl(tmp_path / "s.jsonl", events), rate=480.0)
        finish_push(pusher)
        rc = watch.wait(timeout=60)
        out = wait_output(watch, "#").splitlines()
    assert rc == 0
    assert out[0].startswith("# default: 29 joints, rig ")
    reports = [json.loads(x) for x in out[1:]]
    assert sum(r["frames"] for r in reports) == n
    assert all(r["character"] == "default" and r["rate_hz"] > 0 and r["latency_p50_ms"] >= 0 for r in reports)
    changed = set().union(*(r["changed"] for r in reports))
    assert changed == {c.region for c in default_character.setup.canvases}
    assert reports[-1]["gaps"] == 0


def test_proxy_forwards_poses_snapshots_and_events(default_character, tmp_path):
    events = stroke_events(default_character, strokes_per_canvas=1)
    expected = offline_replay(default_character, events)
    with local_servers(("-c", "default", "--heartbeat", "0.1", "--publish-every-event"),
                       ("-c", "other=default", "--heartbeat", "0.1", "--publish-every-event")) as (a, b):
        proxy = start([sys.executable, "-m", "sketchx.cli", "proxy",
                       "--poses-upstream", a.endpoints.poses[0], "--poses-upstream", b.endpoints.poses[0],
                       "--commands-upstream", a.endpoints.commands[0], "--events-upstream", a.endpoints.events[0],
                       "--bind", "tcp://127.0.0.1:*", "--ready-file", tmp_path / "proxy.json"])
        try:
            wait_file(tmp_path / "proxy.json", proxy)
            front = json.loads((tmp_path / "proxy.json").read_text())["endpoints"]
            # poses of both servers fan in (heartbeats show the path is up)
            raw = zmq.Context.instance().socket(zmq.SUB)
            raw.setsockopt(zmq.LINGER, 0)
            raw.setsockopt(zmq.SUBSCRIBE, b"pose/")
            raw.connect(front["poses"][0])
            seen = set()
            while seen != {"default", "other"}:
                assert raw.poll(10_000), f"only {seen} through the proxy"
                seen.add(decode_update(raw.recv_multipart()).character)
            # a subscriber and a pusher that only know the proxy
            c = Client(front, timeout=10.0)
            sub = c.subscribe("default")
            assert sub.snapshot("default").rig.joint_names == default_character.rig.joint_names
            pusher = start_push(c.endpoints, write_jsonl(tmp_path / "s.jsonl", events))
            frames = take(sub, len(expected))
            finish_push(pusher)
            for f, (changed, pos) in zip(frames, expected):
                np.testing.assert_array_equal(f.positions, pos)
            assert sub.gaps == 0 and c.status()["epoch"] == a.epoch
            raw.close()
            sub.close()
            c.close()
        finally:
            proxy.terminate()
            rc, _, err = finish(proxy, timeout=20)
        assert rc == 0, err

