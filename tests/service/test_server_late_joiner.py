"""Late joiners (the Clone pattern) and reconnects against a real server process."""
from __future__ import annotations

import socket

import numpy as np
import pytest

from service.client import Client, LocalServer

from .server_helpers import (finish_push, offline_replay, push, start_push, stroke_events, take, wait_until,
                             write_jsonl)


@pytest.fixture(scope="module")
def server():
    """One server for the tests below; each poses a character of its own (``load_character``),
    so its sequence numbers start afresh."""
    with LocalServer("--character", "default", "--publish-every-event") as s:
        yield s


def _own_character(c, name: str) -> int:
    """Load the default head as ``name``; returns the events accepted so far."""
    c.load_character("default", name=name)
    return c.status()["counters"].get("accepted", 0)


def test_late_joiner_gets_snapshot_then_only_newer_frames(server, default_character, tmp_path):
    events = stroke_events(default_character, name="late")
    half = len(events) // 2
    while events[half]["phase"] != "down":
        half += 1
    first, second = write_jsonl(tmp_path / "a.jsonl", events[:half]), write_jsonl(tmp_path / "b.jsonl", events[half:])
    expected = offline_replay(default_character, events)
    n_first = len(offline_replay(default_character, events[:half]))
    c = server.client(timeout=10.0)
    before = _own_character(c, "late")
    push(server.endpoints, first)
    wait_until(lambda: c.status()["counters"].get("accepted", 0) == before + half)
    sub = c.subscribe("late")  # joins late
    snap = sub.snapshot("late")
    assert snap.seq == 1 + n_first  # the rig-changed notice + one frame per pose
    np.testing.assert_array_equal(snap.positions, expected[n_first - 1][1])
    pusher = start_push(server.endpoints, second)
    frames = take(sub, len(expected) - n_first)
    finish_push(pusher)
    assert sub.recv(timeout=0.2) is None
    assert [f.seq for f in frames] == list(range(snap.seq + 1, snap.seq + 1 + len(expected) - n_first))
    for f, (changed, pos) in zip(frames, expected[n_first:]):
        assert f.changed == changed
        np.testing.assert_array_equal(f.positions, pos)
    assert sub.gaps == 0 and sub.resyncs == 0
    sub.close()
    c.close()


def test_subscriber_that_disconnects_mid_stream_recovers_through_the_snapshot(server, default_character, tmp_path):
    events = stroke_events(default_character, name="away")
    cut = len(events) // 3
    c = server.client(timeout=10.0)
    before = _own_character(c, "away")
    sub = c.subscribe("away")
    pusher = start_push(server.endpoints, write_jsonl(tmp_path / "a.jsonl", events[:cut]))
    got = take(sub, len(offline_replay(default_character, events[:cut])))
    finish_push(pusher)
    sub.close()  # gone mid-stream; the session goes on without it
    push(server.endpoints, write_jsonl(tmp_path / "b.jsonl", events[cut:2 * cut]))
    wait_until(lambda: c.status()["counters"].get("accepted", 0) == before + 2 * cut)
    sub = c.subscribe("away")  # back: snapshot first
    assert sub.snapshot("away").seq > got[-1].seq
    np.testing.assert_array_equal(sub.positions("away"),
                                  offline_replay(default_character, events[:2 * cut])[-1][1])
    pusher = start_push(server.endpoints, write_jsonl(tmp_path / "c.jsonl", events[2 * cut:]))
    n = len(offline_replay(default_character, events)) - len(offline_replay(default_character, events[:2 * cut]))
    frames = take(sub, n)
    finish_push(pusher)
    np.testing.assert_array_equal(frames[-1].positions, offline_replay(default_character, events)[-1][1])
    assert sub.gaps == 0
    sub.close()
    c.close()


def _free_base() -> str:
    """A base port whose next two are free too (the server binds PORT..PORT+2)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port > 65000:
            continue
        try:
            socks = []
            for p in (port, port + 1, port + 2):
                s = socket.socket()
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return f"tcp://127.0.0.1:{port}"
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise AssertionError("no three consecutive free ports")


def test_server_restart_is_detected_by_epoch_and_resynced(default_character, tmp_path):
    events = stroke_events(default_character)
    cut = len(events) // 2
    base = _free_base()
    server = LocalServer("--character", "default", "--publish-every-event", bind=base)
    try:
        c = Client(base, timeout=10.0)
        sub = c.subscribe("default")
        pusher = start_push(server.endpoints, write_jsonl(tmp_path / "a.jsonl", events[:cut]))
        before = take(sub, len(offline_replay(default_character, events[:cut])))
        finish_push(pusher)
        assert before[-1].epoch == server.epoch
        server.stop()
        server = LocalServer("--character", "default", "--publish-every-event", bind=base)  # same ports, new epoch
        assert server.epoch != before[-1].epoch
        later = events[cut:]
        pusher = start_push(server.endpoints, write_jsonl(tmp_path / "b.jsonl", later))
        final = offline_replay(default_character, later)[-1][1]
        # the first new-epoch frame triggers a snapshot; frames (or the snapshot's pose)
        # follow until the subscriber holds the server's final pose
        frames = []
        while not frames or not np.array_equal(frames[-1].positions, final):
            f = sub.recv(timeout=20.0)
            assert f is not None, f"stalled after {len(frames)} frames"
            frames.append(f)
        finish_push(pusher)
        assert all(f.epoch == server.epoch for f in frames)
        assert sub.resyncs >= 1 and sub.tracks["default"].epoch == server.epoch
        sub.close()
        c.close()
    finally:
        server.stop()
