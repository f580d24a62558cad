"""Every message of service/protocol.py round-trips and rejects what does not follow docs/protocol.md."""
from __future__ import annotations

import struct

import msgpack
import numpy as np
import pytest

from service import protocol as P
from service.server import Endpoints


def _frame(joints=29, seed=0):
    pos = np.random.default_rng(seed).normal(size=(joints, 3))
    return P.PoseFrame("default", 7, 42, 1.25, 1.7e9, ("brow_l", "jaw"), "0123456789abcdef", pos), pos


def test_pose_frame_round_trip_and_layout():
    f, pos = _frame()
    frames = f.encode()
    assert frames[0] == b"pose/default"
    h = msgpack.unpackb(frames[1])
    assert h == {"v": 1, "type": "pose", "character": "default", "seq": 7, "epoch": 42, "t": 1.25,
                 "ts": 1.7e9, "changed": ["brow_l", "jaw"], "joints": 29, "rig": "0123456789abcdef",
                 "layout": "p3", "units": 1.0}
    # joint data: little-endian float32, x y z per joint, rig order
    assert len(frames[2]) == 29 * 12
    assert struct.unpack_from("<3f", frames[2], 12 * 5) == tuple(np.float32(pos[5]).tolist())
    g = P.decode_update(frames)
    assert isinstance(g, P.PoseFrame)
    assert (g.character, g.seq, g.epoch, g.t, g.ts, g.changed, g.rig) == \
        ("default", 7, 42, 1.25, 1.7e9, ("brow_l", "jaw"), "0123456789abcdef")
    np.testing.assert_array_equal(g.positions, pos.astype("<f4"))
    assert g.units == 1.0
    scaled = P.PoseFrame("default", 8, 42, 1.5, 1.7e9, ("jaw",), "0123456789abcdef", pos, units=0.1)
    assert P.decode_update(scaled.encode()).units == 0.1            # metres per character unit


def test_rig_changed_round_trip():
    r = P.RigChanged("twin", 3, 42, 1.7e9, 29, "00ff00ff00ff00ff")
    g = P.decode_update(r.encode())
    assert isinstance(g, P.RigChanged) and (g.character, g.seq, g.joints, g.rig) == ("twin", 3, 29, "00ff00ff00ff00ff")


@pytest.mark.parametrize("mutate, field", [
    (lambda fr: fr[:2], "update"),
    (lambda fr: [fr[0], b"\xc1", fr[2]], "header"),
    (lambda fr: [b"pose/other", fr[1], fr[2]], "topic"),
    (lambda fr: [fr[0], fr[1], fr[2][:-4]], "joint data"),
    (lambda fr: [fr[0], P.pack({**msgpack.unpackb(fr[1]), "v": 2}), fr[2]], "header.v"),
    (lambda fr: [fr[0], P.pack({**msgpack.unpackb(fr[1]), "type": "x"}), fr[2]], "header.type"),
    (lambda fr: [fr[0], P.pack({**msgpack.unpackb(fr[1]), "layout": "q7"}), fr[2]], "header.layout"),
    (lambda fr: [fr[0], P.pack({k: v for k, v in msgpack.unpackb(fr[1]).items() if k != "seq"}), fr[2]],
     "header.seq"),
    (lambda fr: [fr[0], P.pack({**msgpack.unpackb(fr[1]), "changed": 5}), fr[2]], "header.changed"),
    (lambda fr: [fr[0], P.pack({**msgpack.unpackb(fr[1]), "character": 5}), fr[2]], "header.character"),
])
def test_bad_updates_name_the_field(mutate, field):
    f, _ = _frame()
    with pytest.raises(P.ProtocolError) as e:
        P.decode_update(mutate(f.encode()))
    assert e.value.field == field


def test_rig_description_and_snapshot_round_trip(default_character):
    rig = P.RigDescription.of_character(default_character)
    assert rig.rig == default_character.rig_hash()[:16]
    pos = default_character.rig.rest_positions
    snap = P.Snapshot("default", 12, 42, rig, 3.5, pos)
    m = msgpack.unpackb(P.pack(snap.to_map()))
    # rest transforms: J x 16 float32, row-major: translation at 3, 7, 11
    rest = np.frombuffer(m["rig"]["rest"], dtype="<f4").reshape(-1, 16)
    np.testing.assert_array_equal(rest[:, [3, 7, 11]], pos.astype("<f4"))
    back = P.Snapshot.from_map(m)
    assert back.seq == 12 and back.rig.joint_names == default_character.rig.joint_names
    assert back.rig.parents == tuple(default_character.rig.parents.tolist())
    assert back.rig.regions["jaw"] == ("jaw",)
    np.testing.assert_array_equal(back.positions, pos.astype("<f4"))
    m["positions"] = m["positions"][:-1]
    with pytest.raises(P.ProtocolError, match="snapshot.positions"):
        P.Snapshot.from_map(m)


def test_request_and_reply_envelopes():
    env = [b"\x00id", b""]
    frames = env + P.Request.encode("status", id=9)
    envelope, raw = P.Request.split(frames)
    req = P.Request.decode_body(envelope, raw)
    assert req.op == "status" and req.body["id"] == 9 and req.envelope == env
    ok = P.Reply.ok(env, 9, answer=1)
    assert ok[:2] == env and P.Reply.decode(ok) == {"v": 1, "id": 9, "ok": True, "answer": 1}
    err = P.Reply.decode(P.Reply.error(env, "bad_request", "no", "op", 9))
    assert err["error"] == {"code": "bad_request", "field": "op", "message": "no"}


@pytest.mark.parametrize("raw, code, field", [
    (b"\xc1", "malformed", "request"),
    (P.pack([1, 2]), "malformed", "request"),
    (P.pack({"v": 1}), "bad_request", "op"),
    (P.pack({"v": 1, "op": 5}), "bad_request", "op"),
    (P.pack({"v": 3, "op": "status"}), "version", "v"),
])
def test_bad_requests(raw, code, field):
    with pytest.raises(P.ProtocolError) as e:
        P.Request.decode_body([b"id"], raw)
    assert (e.value.code, e.value.field) == (code, field)


def test_event_message_is_one_msgpack_map():
    frames = P.EventMessage.encode({"kind": "sample", "t": 0.5})
    assert len(frames) == 1 and P.EventMessage.decode(frames) == {"kind": "sample", "t": 0.5}
    with pytest.raises(P.ProtocolError):
        P.EventMessage.decode([b"a", b"b"])


def test_endpoints_from_base():
    e = Endpoints.from_base("tcp://127.0.0.1:5570")
    assert (e.events, e.commands, e.poses) == (["tcp://127.0.0.1:5570"], ["tcp://127.0.0.1:5571"],
                                                ["tcp://127.0.0.1:5572"])
    assert Endpoints.from_base("ipc:///tmp/sx").poses == ["ipc:///tmp/sx-poses"]
    assert Endpoints.from_base("tcp://127.0.0.1:*").events == ["tcp://127.0.0.1:*"]
    with pytest.raises(ValueError, match="udp://x"):
        Endpoints.from_base("udp://x")
