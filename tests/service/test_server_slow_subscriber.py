"""A subscriber that does not read never stalls the server or the other subscribers; it
sees its losses as gaps and catches up with latest-only reads."""
from __future__ import annotations

import json

import numpy as np
import zmq

from service.client import LocalServer

from .server_helpers import (SUBSCRIBER, finish, offline_replay, push, start_python, stroke_events,
                             wait_file, wait_until, write_jsonl)


def test_slow_subscriber_drops_alone_and_recovers_latest_only(default_character, tmp_path):
    events = stroke_events(default_character, strokes_per_canvas=12)
    expected = offline_replay(default_character, events)
    path = write_jsonl(tmp_path / "burst.jsonl", events)
    with LocalServer("--character", "default", "--pub-hwm", "1500", "--pub-sndbuf", "8192", "--publish-every-event") as server:
        c = server.client(timeout=10.0)
        # the slow one: tiny queues, and it reads nothing until the burst is over
        slow = c.subscribe("default", latest_only=True, rcvhwm=2,
                           sockopts={zmq.RCVBUF: 2048})
        fast = start_python(SUBSCRIBER, json.dumps(server.endpoints.to_map()), "default",
                            len(expected), tmp_path / "fast.ready")
        wait_file(tmp_path / "fast.ready", fast)
        # paced like a few fast tablets: the healthy subscriber keeps up, the slow one not
        assert push(server.endpoints, path, rate=1500.0) == len(events)
        wait_until(lambda: c.status()["counters"].get("accepted", 0) == len(events), timeout=60)
        rc, lines, err = finish(fast)
        assert rc == 0, (len(lines), len(expected), lines[-1]["gaps"], err)
        frames = lines[1:]
        assert len(frames) == len(expected)
        assert frames[-1]["gaps"] == 0
        np.testing.assert_array_equal(np.array(frames[-1]["positions"], dtype="<f4"), expected[-1][1])
        # now the slow subscriber reads: the newest pose, with its losses counted
        final = c.snapshot("default")
        got = []
        while not got or got[-1].seq < final.seq:
            f = slow.recv(timeout=10.0)
            assert f is not None, f"stalled at {got[-1].seq if got else None} of {final.seq}"
            got.append(f)
        np.testing.assert_array_equal(got[-1].positions, expected[-1][1])
        assert slow.gaps > 0
        assert len(got) < len(expected) // 2
        slow.close()
        c.close()
