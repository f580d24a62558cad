"""Events that queue up are applied in order, each recorded, and each changed character is
published once per batch with its latest pose; ``--publish-every-event`` keeps one frame per
event. The queue is made real by stopping the server process (SIGSTOP) while a burst is
pushed, then letting it go (SIGCONT)."""
from __future__ import annotations

import os
import signal
from pathlib import Path

import numpy as np
import pytest

from core.events import event_from_dict
from core.posing import PosingSession, retarget
from recordings.format import RecordingReader
from service.client import LocalServer

from .server_helpers import offline_replay, stroke_events, take, wait_until

pytestmark = pytest.mark.skipif(not (hasattr(signal, "SIGSTOP") and Path("/proc/net/tcp").exists()),
                                reason="needs SIGSTOP/SIGCONT and /proc/net/tcp (Linux)")


def _wire_bytes(frames) -> int:
    """The bytes of one message on a ZMTP 3 connection: per frame a flags byte, its size
    (1 byte, or 8 above 255) and its body."""
    return sum(1 + (1 if len(f) <= 255 else 8) + len(f) for f in map(memoryview, frames))


def _received_unread(port: int) -> int:
    """Bytes the kernel holds, received and not yet read, on the established TCP connections
    whose local end is 127.0.0.1:``port`` (``/proc/net/tcp``'s rx_queue)."""
    total = 0
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, _, state, queues = line.split()[1:5]
        if state == "01" and local == f"0100007F:{port:04X}":
            total += int(queues.split(":")[1], 16)
    return total


def _stopped(pid: int) -> bool:
    """Every thread of process ``pid`` is stopped (SIGSTOP is delivered asynchronously)."""
    tasks = Path(f"/proc/{pid}/task")
    return all((t / "stat").read_text().rsplit(")", 1)[1].split()[0] == "T" for t in tasks.iterdir())


def _burst(server, client, events) -> None:
    """Push ``events`` while the server is stopped, so that they are queued when it resumes
    (the first one goes before, so the events connection is up): the server is let go once
    the kernel holds every byte of them in the server's receive buffer."""
    client.send_event(events[0])
    wait_until(lambda: client.status()["counters"].get("events", 0) == 1, timeout=30)
    port = int(server.endpoints.events[0].rsplit(":", 1)[1])
    sent = []
    send_raw = client.send_raw
    client.send_raw = lambda frames: (sent.append(_wire_bytes(frames)), send_raw(frames))
    os.kill(server.pid, signal.SIGSTOP)
    try:
        wait_until(lambda: _stopped(server.pid), timeout=30, interval=0.01)
        before = _received_unread(port)
        for e in events[1:]:
            client.send_event(e)
        wait_until(lambda: _received_unread(port) >= before + sum(sent), timeout=30, interval=0.01)
    finally:
        del client.send_raw
        os.kill(server.pid, signal.SIGCONT)


def test_queued_events_publish_each_character_once_per_batch(default_character, tmp_path):
    events = stroke_events(default_character, strokes_per_canvas=2)
    expected = offline_replay(default_character, events)
    driver, follower = PosingSession(default_character), PosingSession(default_character)
    for d in events:
        pose = driver.apply(event_from_dict(d))
        if pose is not None:
            retarget(driver, follower, pose.changed)
    twin_final = follower.positions.astype("<f4")
    with LocalServer("-c", "default", "-c", "twin=default", "--follow", "--heartbeat", "0",
                     "--allow-record", tmp_path) as server:
        c = server.client(timeout=10.0)
        c.record(True, str(tmp_path / "burst.sxrec"))
        sub = c.subscribe(["default", "twin"])
        start = {n: sub.snapshot(n).seq for n in ("default", "twin")}
        _burst(server, c, events)
        wait_until(lambda: c.status()["counters"].get("accepted", 0) == len(events), timeout=60)
        c.record(False)
        final = {n: c.snapshot(n) for n in ("default", "twin")}
        frames = take(sub, sum(final[n].seq - start[n] for n in final))
        status = c.status()
        sub.close()
        c.close()
    lead = [f for f in frames if f.character == "default"]
    twin = [f for f in frames if f.character == "twin"]
    # fewer frames than poses, and seq stays contiguous per character: no gap to resync on
    assert 0 < len(lead) < len(expected) // 2
    assert [f.seq for f in lead] == list(range(start["default"] + 1, final["default"].seq + 1))
    assert [f.seq for f in twin] == list(range(start["twin"] + 1, final["twin"].seq + 1))
    assert sub.gaps == 0
    # the latest pose, the same as offline replay; a frame names every region its batch moved
    np.testing.assert_array_equal(lead[-1].positions, expected[-1][1])
    np.testing.assert_array_equal(final["default"].positions, expected[-1][1])
    np.testing.assert_array_equal(twin[-1].positions, twin_final)
    assert lead[-1].t == events[-1]["t"]
    assert set().union(*(f.changed for f in lead)) == {r for ch, _ in expected for r in ch}
    # every event applied and recorded, in order
    assert status["counters"]["accepted"] == len(events)
    assert status["counters"]["published"] == len(lead) + len(twin) + 2   # + the two rig notices
    assert status["processing_us"]["events"] == len(events)
    got = [e.to_dict() for _, e in RecordingReader(tmp_path / "burst.sxrec").events()]
    assert got == [event_from_dict(dict(d, n=i)).to_dict() for i, d in enumerate(events)]  # numbered by the client
    assert status["counters"]["events_lost"] == 0


def test_publish_every_event_sends_one_frame_per_pose(default_character, tmp_path):
    events = stroke_events(default_character, strokes_per_canvas=1)
    expected = offline_replay(default_character, events)
    with LocalServer("-c", "default", "--publish-every-event", "--heartbeat", "0") as server:
        c = server.client(timeout=10.0)
        sub = c.subscribe("default")
        seq0 = sub.snapshot("default").seq
        _burst(server, c, events)
        frames = take(sub, len(expected))
        assert c.snapshot("default").seq == seq0 + len(expected)
        sub.close()
        c.close()
    assert [f.seq for f in frames] == list(range(seq0 + 1, seq0 + 1 + len(expected)))
    for f, (changed, pos) in zip(frames, expected):
        assert f.changed == changed
        np.testing.assert_array_equal(f.positions, pos)
