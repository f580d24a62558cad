"""A seeded fuzz run against a real server process: hostile messages on both sockets,
interleaved with a valid session.

Every hostile message gets a documented rejection code (``docs/protocol.md``), none a
traceback or ``internal``; the valid events interleaved with them are all applied, and the
poses a subscriber receives are the offline replay's, frame for frame.

Hostile messages never address the character ``default`` (they name ``fuzz``, a second
copy, or junk), so only the valid session changes its pose.
"""
from __future__ import annotations

import math
import random

import msgpack
import numpy as np
import zmq

from service.client import LocalServer

from .server_helpers import offline_replay, stroke_events, take, wait_until

SEED = 14
N_EVENTS = 8000       # hostile messages on the events socket
N_REQUESTS = 3000     # hostile requests on the command socket

#: Every code the protocol documents (events and requests).
EVENT_CODES = {"too_large", "malformed", "invalid", "unknown_character", "out_of_order", "rejected", "limit"}
REQUEST_CODES = EVENT_CODES | {"version", "bad_request", "unknown_op", "rate_limited", "forbidden"}

DEEP = b"\x91" * 1000 + b"\xc0"             # a 1,000-deep nested array (msgpack bytes)


def _deep_map(key: str) -> bytes:
    """A map whose value under ``key`` is 1,000 arrays deep (the packer cannot build it)."""
    return b"\x81" + msgpack.packb(key) + DEEP


def _junk(rng):
    """A hostile value for any field."""
    pool = [None, True, False, 0, -1, 2 ** 63 - 1, 2 ** 64 - 1, -(2 ** 63), 1e30, -1e308, math.nan, math.inf,
            -math.inf, "", "x" * rng.randint(1, 300), "\u00e9\u4e2d\ud7ff", b"\x00\xff", [], [1, 2],
            [math.nan] * 3, [[[[1]]]], {"a": 1}, {1: 2}, msgpack.ExtType(5, b"xx"), 0.5, -0.5, 3]
    return rng.choice(pool)


def _hostile_event(rng, canvases) -> list:
    """Frames of one hostile message for the events socket."""
    kind = rng.random()
    if kind < 0.05:
        return [bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 40)))]
    if kind < 0.08:
        return [_deep_map("x")]
    if kind < 0.10:
        return [b"\xdd\xff\xff\xff\xff\x01", b"more"]                  # 4G-element array, cut; 2 frames
    if kind < 0.12:
        return [msgpack.packb(_junk(rng))]                              # not a map
    if kind < 0.13:
        return [msgpack.packb({"kind": "sample", "pad": "x" * 70_000, "character": "fuzz"})]  # > 64 KiB
    if kind < 0.14:
        return [msgpack.packb({"character": "fuzz"})] * rng.randint(2, 4)   # several frames
    ev = {"kind": rng.choice(["sample", "sample", "command", "other"]), "t": rng.uniform(0, 1e4),
          "character": rng.choice(["fuzz", "fuzz", "fuzz", "nobody"]), "source": f"fuzz-{rng.randint(0, 9)}",
          "stroke": rng.randint(-5, 10 ** 12), "phase": rng.choice(["down", "move", "up", "cancel"]),
          "surface": rng.choice(["canvas", "canvas", "mesh", "billboard"]), "canvas": rng.choice(canvases),
          "x": rng.uniform(-0.5, 1.5), "y": rng.uniform(-0.5, 1.5), "origin": [0, 0, 1], "direction": [0, 0, -1],
          "command": rng.choice(["set_displacement", "save_pose", "set_key", "reset", "nope", "move_edit_point"]),
          "region": rng.choice(["brow_l", "jaw", "nope"]), "d": [0.01, 0.01, 0.01], "name": "p", "time": 1.0,
          "index": 1}
    for _ in range(rng.randint(0, 3)):
        key = rng.choice(list(ev))
        if key == "character":
            ev[key] = rng.choice(["nobody", 5, None, ""])  # never "default" (None would mean it)
            if ev[key] is None:
                ev[key] = "fuzz"
        elif rng.random() < 0.2:
            del ev[key]
        else:
            ev[key] = _junk(rng)
    if rng.random() < 0.03:
        ev["pressure"] = 2 ** 64 - 1
    if rng.random() < 0.03:
        return [msgpack.packb({k: v for k, v in ev.items() if k != "x"})[:-1] + b"\x00"]  # damaged tail
    if rng.random() < 0.03:
        body = msgpack.packb(ev)
        # append one more key whose value is 1,000 deep (map header count + 1)
        n = body[0] & 0x0F if body[0] & 0xF0 == 0x80 else None
        if n is not None and n < 15:
            return [bytes([0x80 | (n + 1)]) + body[1:] + msgpack.packb("deep") + DEEP]
    return [msgpack.packb(ev, use_bin_type=True)]


OPS = ["status", "snapshot", "event", "state", "load_state", "list_poses", "load_character", "follow", "record",
       "save_pose", "load_pose", "set_key", "delete_key", "reset", "set_displacement", "clear_region",
       "move_edit_point", "set_billboard", "nope", "", 7, None]


def _hostile_request(rng) -> list:
    """Frames of one hostile request (DEALER side: [extra envelope frames..., body])."""
    kind = rng.random()
    extra = [b"hop%d" % rng.randint(0, 9)] * rng.randint(0, 2) if rng.random() < 0.1 else []
    if kind < 0.05:
        return extra + [bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 30)))]
    if kind < 0.08:
        return extra + [b"\x83\xa1v\x01\xa2op\xa6status\xa2id" + DEEP]   # id 1,000 deep
    if kind < 0.10:
        return extra + [_deep_map("op")]
    if kind < 0.11:
        return extra + [b"x" * 10_000] * 10                                  # 100 kB in 10 frames
    body = {"v": rng.choice([1] * 12 + [2, "1", None]), "op": rng.choice(OPS), "id": rng.randint(0, 10 ** 6),
            "character": rng.choice(["fuzz", "fuzz", "nobody", 123, None, ["fuzz"]])}
    if body["character"] is None:
        body["character"] = "fuzz"
    op = body["op"]
    if op == "load_state":
        region = rng.choice(["brow_l", "jaw", "mouth_corner_l", "nope", 5])
        entry = rng.choice([{"d": "abc"}, {"scale": "x"}, {"edit_points": "abc", "surface": "canvas"},
                            {"surface": "canvas", "edit_points": [[0.1, 0.2]] * 2000},
                            {"surface": "mesh", "edit_points": [[0, 0, 0], [1, 1, 1], [2, 2]]},
                            {"surface": "billboard", "edit_points": [[0.5] * 3] * 4, "normal": "up"},
                            {"surface": ["canvas"]}, {"d": [1e308, 1e308, 1e308]}, 7, None])
        body["state"] = rng.choice([{"regions": {region: entry}}, {"regions": 5}, "abc", None, [1]])
    elif op == "event":
        body["event"] = rng.choice([{"kind": "sample", "t": 1.0, "character": "fuzz", "stroke": 1e30,
                                     "phase": "down", "surface": "canvas", "canvas": "brow_l", "x": 0.5, "y": 0.5},
                                    {"kind": "command", "command": "reset", "t": 1.0, "character": "fuzz"},
                                    5, "x", None, {"character": "fuzz"}])
    elif op == "load_character":
        body["spec"] = rng.choice(["/etc/passwd", "/dev/zero", "../x.character.json", 5, "", "/tmp"])
        body["name"] = rng.choice(["x" * 100, "a/b", 5, "fuzz2"])
    elif op == "follow":
        body["leader"] = rng.choice(["fuzz", "nobody", 5, None])
    elif op == "record":
        body["on"] = rng.choice([True, False, "yes"])
        body["path"] = rng.choice(["/tmp/x.sxrec", "/dev/null", 5, "../../x"])
    for _ in range(rng.randint(0, 3)):
        key = rng.choice(["region", "d", "name", "time", "index", "x", "y", "t", "source", "point", "normal",
                          "position"])
        body[key] = _junk(rng)
    if rng.random() < 0.1:
        body["t"] = rng.choice([-1.0, math.nan, 1e300])
    return extra + [msgpack.packb(body, use_bin_type=True)]


def test_hostile_messages_on_both_sockets_change_nothing_but_their_counters(default_character, tmp_path):
    rng = random.Random(SEED)
    canvases = [c.name for c in default_character.setup.canvases]
    valid = stroke_events(default_character, strokes_per_canvas=2, samples=16, source="valid")
    expected = offline_replay(default_character, valid)
    log = tmp_path / "server.log"
    with LocalServer("--character", "default", "--character", "fuzz=default", "--command-rate", "1000000",
                     "--stroke-timeout", "3600", "--publish-every-event", log_path=log) as server:
        c = server.client(timeout=20.0)
        sub = c.subscribe("default", rcvhwm=0)
        ctx = zmq.Context.instance()
        push = ctx.socket(zmq.PUSH)
        push.setsockopt(zmq.LINGER, 5000)
        push.setsockopt(zmq.SNDHWM, 0)
        push.connect(server.endpoints.events[0])
        dealer = ctx.socket(zmq.DEALER)
        dealer.setsockopt(zmq.LINGER, 0)
        dealer.setsockopt(zmq.RCVHWM, 0)
        dealer.setsockopt(zmq.SNDHWM, 0)
        dealer.connect(server.endpoints.commands[0])
        replies, sent_requests, sent_events = [], 0, 0
        valid_at = sorted(rng.sample(range(N_EVENTS + len(valid)), len(valid)))
        vi = 0
        try:
            for i in range(N_EVENTS + len(valid)):
                if vi < len(valid) and valid_at[vi] == i:
                    push.send(msgpack.packb(valid[vi]))
                    vi += 1
                else:
                    push.send_multipart(_hostile_event(rng, canvases))
                sent_events += 1
                if i % 3 == 0 and sent_requests < N_REQUESTS:
                    dealer.send_multipart(_hostile_request(rng))
                    sent_requests += 1
                while dealer.poll(0):
                    replies.append(dealer.recv_multipart())
            while sent_requests < N_REQUESTS:
                dealer.send_multipart(_hostile_request(rng))
                sent_requests += 1
            assert vi == len(valid)
            frames = take(sub, len(expected), timeout=30.0, character="default")
            while len(replies) < sent_requests and dealer.poll(20_000):
                replies.append(dealer.recv_multipart())
            wait_until(lambda: c.status()["counters"]["events"] >= sent_events, timeout=30)
            status = c.status()
        finally:
            push.close()
            dealer.close()
        # every valid event applied, in order: the live poses are the offline replay's
        assert [f.changed for f in frames] == [ch for ch, _ in expected]
        for f, (_, pos) in zip(frames, expected):
            np.testing.assert_array_equal(f.positions, pos)
        np.testing.assert_array_equal(c.snapshot("default").positions, expected[-1][1])
        assert sub.gaps == 0
        # every request answered with ok or a documented code; none internal
        assert len(replies) == sent_requests
        codes = {}
        for r in replies:
            body = msgpack.unpackb(r[-1], raw=False, strict_map_key=False)
            code = body["error"]["code"] if not body["ok"] else "ok"
            codes[code] = codes.get(code, 0) + 1
        assert set(codes) - {"ok"} <= REQUEST_CODES, codes
        assert set(status["rejected"]) <= EVENT_CODES, status["rejected"]
        assert set(status["request_errors"]) <= REQUEST_CODES, status["request_errors"]
        assert status["counters"]["events"] == sent_events
        assert sum(status["rejected"].values()) > N_EVENTS // 2       # most hostile events were refused
        assert codes.get("malformed") and codes.get("bad_request") and codes.get("too_large")
        assert server.proc.poll() is None
        sub.close()
        c.close()
    text = log.read_text()
    assert "Traceback" not in text and "internal" not in text, text[-3000:]
