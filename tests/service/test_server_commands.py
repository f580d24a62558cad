"""The command socket of a real server: status, snapshot, poses and keys, reloading a
character (rig changed), recording on/off and a clean shutdown that closes the recording."""
from __future__ import annotations

import signal

import numpy as np
import pytest

from recordings.format import RecordingReader
from service.client import LocalServer, ServiceError
from service.protocol import RigChanged

from .server_helpers import offline_replay, push, stroke_events, wait_until, write_jsonl


@pytest.fixture(scope="module")
def server():
    """One server for the tests that pose their own character (no signal, no recording)."""
    with LocalServer("--character", "default") as s:
        yield s


def test_snapshot_describes_the_rig(server, default_character):
    # the first test of the module: "default" is as loaded
    c = server.client(timeout=10.0)
    st = c.status()
    assert st["protocol"] == 1 and st["epoch"] == server.epoch and st["pid"] == server.pid
    assert st["endpoints"] == server.ready["endpoints"]
    ch = st["characters"]["default"]
    assert ch["joints"] == 29 and ch["rig"] == default_character.rig_hash()[:16]
    assert ch["regions"] == [r.name for r in default_character.setup.regions]
    snap = c.snapshot("default")
    rig = default_character.rig
    assert snap.seq == 1 and snap.rig.joint_names == rig.joint_names
    assert snap.rig.parents == tuple(rig.parents.tolist())
    np.testing.assert_array_equal(snap.rig.rest_world, rig.rest_world.astype("<f4"))
    assert snap.rig.regions["brow_l"] == ("brow_l_inner", "brow_l_mid", "brow_l_outer")
    np.testing.assert_array_equal(snap.positions, rig.rest_positions.astype("<f4"))
    c.close()


def test_poses_keys_and_reload(server, default_character, tmp_path):
    events = stroke_events(default_character, strokes_per_canvas=1)
    c = server.client(timeout=10.0)
    before = c.status()["counters"].get("accepted", 0)
    push(server.endpoints, write_jsonl(tmp_path / "s.jsonl", events))
    wait_until(lambda: c.status()["counters"].get("accepted", 0) == before + len(events))
    posed = c.snapshot("default").positions
    assert c.command("save_pose", name="smile")["seq"] is None   # saves, moves nothing
    assert c.command("set_key", time=1.5)["seq"] is None
    listed = c.request("list_poses")
    assert (listed["poses"], listed["keys"]) == (["smile"], [1.5])
    assert c.command("reset")["seq"] > 0
    np.testing.assert_array_equal(c.snapshot("default").positions,
                                  default_character.rig.rest_positions.astype("<f4"))
    c.command("load_pose", name="smile")
    np.testing.assert_array_equal(c.snapshot("default").positions, posed)
    with pytest.raises(ServiceError, match="frown") as e:
        c.command("load_pose", name="frown")
    assert e.value.code == "rejected"
    state = c.request("state")["state"]
    assert set(state["regions"]) == {r.name for r in default_character.setup.regions}
    c.command("reset")
    assert c.request("load_state", character="default", state=state)["seq"] > 0
    np.testing.assert_array_equal(c.snapshot("default").positions, posed)

    sub = c.subscribe("default")
    seq = sub.snapshot("default").seq
    r = c.load_character("default", name="default")  # reload: the rig may have changed
    assert r["seq"] == seq + 1
    msg = sub.recv(timeout=10.0)
    assert isinstance(msg, RigChanged) and msg.seq == seq + 1
    assert sub.resyncs == 1 and sub.snapshot("default").seq == seq + 1
    np.testing.assert_array_equal(sub.positions("default"),
                                  default_character.rig.rest_positions.astype("<f4"))
    r2 = c.load_character("default", name="second")
    assert r2["character"] == "second" and "second" in c.status()["characters"]
    sub.close()
    c.close()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_recording_on_off_and_clean_shutdown(default_character, tmp_path, sig):
    events = stroke_events(default_character, strokes_per_canvas=1)
    half = len(events) // 2
    at_start, later = tmp_path / "start.sxrec", tmp_path / "later.sxrec"
    server = LocalServer("--character", "default", "--record", at_start, "--allow-record", tmp_path)
    try:
        c = server.client(timeout=10.0)
        assert c.status()["recording"] == str(at_start)
        push(server.endpoints, write_jsonl(tmp_path / "a.jsonl", events[:half]))
        wait_until(lambda: c.status()["counters"].get("accepted", 0) == half)
        assert c.record(False)["recording"] is None
        assert c.record(True, later)["recording"] == str(later)
        push(server.endpoints, write_jsonl(tmp_path / "b.jsonl", events[half:]))
        wait_until(lambda: c.status()["counters"].get("accepted", 0) == len(events))
        # each pusher numbers its events from 0 (n): the second one is a restart, nothing lost
        assert c.status()["counters"]["events_lost"] == 0
        last = c.snapshot("default").positions
        c.close()
    finally:
        rc = server.stop(sig)
    assert rc == 0, server.log()[-2000:]
    assert "recording closed" in server.log()
    for path, part in ((at_start, events[:half]), (later, events[half:])):
        reader = RecordingReader(path)
        assert "default" in reader.header.characters
        recorded = [ev.to_dict() for _, ev in reader.events()]
        assert reader.torn_tail is None
        assert recorded == [_canon(dict(e, n=i)) for i, e in enumerate(part)]  # with the sender's numbers
    # the two recordings, replayed one after the other, end on the server's last pose
    recorded = [ev.to_dict() for p in (at_start, later) for _, ev in RecordingReader(p).events()]
    np.testing.assert_array_equal(last, offline_replay(default_character, recorded)[-1][1])


def _canon(d):
    from core.events import event_from_dict
    return event_from_dict(d).to_dict()
