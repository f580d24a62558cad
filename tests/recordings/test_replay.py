"""Deterministic replay onto the default character; real evemu captures (MIT, Red Hat
evemu-devices) give byte-identical pose streams run after run."""
from __future__ import annotations

import io
import json
import subprocess
import sys

import msgpack
import numpy as np
import pytest

from core.events import event_from_dict
from recordings.importers.jsonl import read_jsonl
from recordings.replay import Pacer, PoseStreamWriter, json_floats, replay
from sketchx.cli import main

from .recording_helpers import read_events

EVEMU = ("tablets/evemu/Wacom-Cintiq-13HD-touch-Pen.events", "tablets/evemu/Wacom-Intuos4-6x9.stylus-drag.events")


@pytest.mark.parametrize("name", EVEMU)
def test_evemu_captures_replay_byte_identically(shared_assets, tmp_path, default_character, name):
    rec = tmp_path / "r.sxrec"
    assert main(["recording", "import", str(shared_assets / name), "--out", str(rec),
                 "--character", "default"]) == 0
    header, events, torn = read_events(rec)
    assert torn is None and header.characters["default"]["rig_hash"] == default_character.rig_hash()
    outs = []
    for i in range(2):
        out = tmp_path / f"poses{i}.jsonl"
        assert main(["replay", str(rec), "--character", "default", "--out", str(out)]) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]
    lines = [json.loads(l) for l in outs[0].decode().splitlines()]
    assert len(lines) > 10
    assert [l["seq"] for l in lines] == list(range(1, len(lines) + 1))
    names = set(default_character.rig.joint_names)
    rest = dict(zip(default_character.rig.joint_names, default_character.rig.rest_positions.tolist()))
    moved = set()
    for l in lines:
        assert list(l) == ["seq", "t", "character", "joints"] and l["character"] == "default"
        assert set(l["joints"]) == names and list(l["joints"]) == sorted(names)
        moved |= {j for j, p in l["joints"].items() if not np.allclose(p, rest[j])}
    assert moved                                  # the strokes did pose the face
    ts = [l["t"] for l in lines]
    assert ts == sorted(ts)


def test_jsonl_writer_matches_json_dumps_and_msgpack_carries_the_same(default_character):
    rng = np.random.default_rng(5)
    names = default_character.rig.joint_names
    buf_j, buf_m = io.BytesIO(), io.BytesIO()
    wj = PoseStreamWriter(buf_j, "jsonl", names, "default")
    wm = PoseStreamWriter(buf_m, "msgpack", names, "default")
    recs = []
    pos = rng.normal(size=(len(names), 3))
    for seq in range(1, 30):
        if seq % 3:                               # one joint moved (the writer's cache path)
            pos = pos.copy()
            pos[seq % len(names)] += rng.normal(size=3) * 10.0 ** rng.integers(-8, 3)
        else:                                     # everything moved
            pos = rng.normal(size=(len(names), 3)) * 10.0 ** rng.integers(-8, 3)
            pos[0, 0] = -0.0
        wj.write(seq, seq * 0.004, pos)
        wm.write(seq, seq * 0.004, pos)
        recs.append(wj.record(seq, seq * 0.004, pos))
    wj.flush()
    wm.flush()
    assert buf_j.getvalue().decode() == "".join(json.dumps(r) + "\n" for r in recs)
    assert list(msgpack.Unpacker(io.BytesIO(buf_m.getvalue()), raw=False)) == recs
    with pytest.raises(ValueError, match="pose format"):
        PoseStreamWriter(buf_j, "xml", names, "default")


def test_json_floats_is_json_dumps_byte_for_byte_at_every_magnitude():
    """The fast float text (orjson, repr where Python writes an exponent, NaN or an infinity)
    against json.dumps on random doubles of every magnitude, random bit patterns (NaNs too) and
    the switch-over points."""
    rng = np.random.default_rng(11)
    mags = rng.normal(size=60_000) * 10.0 ** rng.integers(-12, 20, size=60_000)
    bits = rng.integers(0, 2 ** 63, size=20_000, dtype=np.int64).view(np.float64)
    edges = [1e16, np.nextafter(1e16, 0), 1e-4, np.nextafter(1e-4, 0), 1e-5, 9.5e-5, -0.0, 0.0, 1.0,
             5e-324, 2.0 ** 53, 0.1 + 0.2, -1e-300, 1e300, 123456789.0, np.nan, np.inf, -np.inf]
    values = [float(v) for v in np.concatenate([mags, bits, edges])]
    for i in range(0, len(values), 3):
        row = values[i:i + 3]
        assert json_floats(row) == json.dumps(row).encode(), row


def _session_lines():
    ev = [{"t": 0.0, "kind": "sample", "stroke": 1, "phase": "down", "surface": "canvas",
           "canvas": "no_such_canvas", "x": 0.1, "y": 0.5}]
    for i in range(12):
        ev.append({"t": 0.01 * (i + 1), "kind": "sample", "stroke": 2, "phase": "down" if i == 0 else "move",
                   "surface": "canvas", "canvas": "brow_l", "x": 0.1 + 0.07 * i, "y": 0.5 + 0.02 * i})
    ev.append({"t": 0.2, "kind": "sample", "stroke": 2, "phase": "up", "surface": "canvas",
               "canvas": "brow_l", "x": 0.95, "y": 0.75})
    ev.append({"t": 0.3, "kind": "command", "command": "set_displacement", "region": "jaw", "d": [0.01, 0.02, 0.0]})
    return ev


def test_rejected_events_are_counted_not_fatal(default_character, tmp_path, capsys):
    events = [(d["t"], event_from_dict(d)) for d in _session_lines()]
    res = replay(events, default_character, io.BytesIO())
    assert res.rejected >= 1 and res.poses >= 10 and res.events == len(events)
    assert "no_such_canvas" in res.rejections[0][2] or "RegionError" in res.rejections[0][2]
    p = tmp_path / "s.jsonl"
    p.write_text("".join(json.dumps(d) + "\n" for d in _session_lines()))
    assert main(["replay", str(p), "--out", str(tmp_path / "o.jsonl")]) == 0
    assert "rejected event 0" in capsys.readouterr().err
    assert main(["replay", str(p), "--out", str(tmp_path / "o.jsonl"), "--strict"]) == 1


def test_jsonl_and_msgpack_outputs_agree(default_character, tmp_path):
    p = tmp_path / "s.jsonl"
    p.write_text("".join(json.dumps(d) + "\n" for d in _session_lines()))
    assert main(["replay", str(p), "--out", str(tmp_path / "o.jsonl")]) == 0
    assert main(["replay", str(p), "--out", str(tmp_path / "o.msgpack")]) == 0
    js = [json.loads(l) for l in (tmp_path / "o.jsonl").read_text().splitlines()]
    mp = list(msgpack.Unpacker(open(tmp_path / "o.msgpack", "rb"), raw=False))
    assert js == mp and len(js) >= 10


def test_pacer_is_virtual_unless_realtime():
    slept = []
    now = [0.0]
    fast = Pacer(False, clock=lambda: now[0], sleep=slept.append)
    for rt in (0.0, 5.0, 10.0):
        fast.wait(rt)
    assert slept == []
    rt_pacer = Pacer(True, speed=2.0, clock=lambda: now[0], sleep=slept.append)
    rt_pacer.wait(1.0)
    rt_pacer.wait(3.0)
    assert slept == [1.0]                         # 2 s of recording at 2x
    with pytest.raises(ValueError, match="speed"):
        Pacer(True, speed=0)


def test_realtime_replay_gives_the_same_bytes(default_character, tmp_path):
    events = [(d["t"], event_from_dict(d)) for d in _session_lines()]
    a, b = io.BytesIO(), io.BytesIO()
    replay(events, default_character, a)
    replay(events, default_character, b, realtime=True, speed=50.0)
    assert a.getvalue() == b.getvalue()
    p = tmp_path / "s.jsonl"
    p.write_text("".join(json.dumps(d) + "\n" for d in _session_lines()))
    assert main(["replay", str(p), "--speed", "20", "--out", str(tmp_path / "o.jsonl")]) == 0
    assert (tmp_path / "o.jsonl").read_bytes() == a.getvalue()
    assert main(["replay", str(p), "--speed", "0", "--out", str(tmp_path / "o.jsonl")]) == 2


def test_record_from_a_recorded_source_keeps_receive_times(tmp_path):
    p = tmp_path / "s.jsonl"
    p.write_text("".join(json.dumps(d) + "\n" for d in _session_lines()))
    rec = tmp_path / "r.sxrec"
    assert main(["record", "--source", f"recorded:{p}", "--out", str(rec), "--character", "default"]) == 0
    header, events, _ = read_events(rec)
    assert header.sources[0]["kind"] == "recorded"
    assert events == read_jsonl(p)
    assert main(["record", "--source", "nope", "--out", str(rec)]) == 2


def test_numbered_events_record_and_replay_to_the_same_bytes(default_character, tmp_path):
    """A session whose events carry their sender's numbers (``n``, as a live server records
    them), with a gap: recorded with the numbers, exported with them, and replayed to exactly
    the bytes of the same session without numbers."""
    plain = _session_lines()
    numbered = [dict(d, n=i if i < 5 else i + 3) for i, d in enumerate(plain)]
    outs = []
    for name, lines in (("plain", plain), ("numbered", numbered)):
        src, rec, out = tmp_path / f"{name}.jsonl", tmp_path / f"{name}.sxrec", tmp_path / f"{name}.poses.jsonl"
        src.write_text("".join(json.dumps(d) + "\n" for d in lines))
        assert main(["recording", "import", str(src), "--out", str(rec)]) == 0
        assert main(["replay", str(rec), "--character", "default", "--out", str(out)]) == 0
        outs.append(out.read_bytes())
        assert [e.n for _, e in read_events(rec)[1]] == [d.get("n") for d in lines]
        back = tmp_path / f"{name}.back.jsonl"
        assert main(["recording", "export", str(rec), "--out", str(back)]) == 0
        assert [json.loads(l).get("n") for l in back.read_text().splitlines()] == [d.get("n") for d in lines]
    assert outs[0] == outs[1] and outs[0]


def test_publish_pushes_event_maps_to_a_pull_socket(tmp_path):
    """... numbered anew (``n`` 0, 1, 2, ...: ``replay --publish`` is a new sender; the numbers
    a session holds are its original sender's)."""
    import zmq
    ctx = zmq.Context.instance()
    pull = ctx.socket(zmq.PULL)
    port = pull.bind_to_random_port("tcp://127.0.0.1")
    p = tmp_path / "s.jsonl"
    p.write_text("".join(json.dumps(dict(d, n=10 * i)) + "\n" for i, d in enumerate(_session_lines())))
    try:
        assert main(["replay", str(p), "--publish", f"tcp://127.0.0.1:{port}"]) == 0
        got = []
        while pull.poll(2000):
            got.append(msgpack.unpackb(pull.recv(), raw=False))
            if len(got) == len(_session_lines()):
                break
    finally:
        pull.close()
    assert [event_from_dict(d) for d in got] == [e for _, e in read_jsonl(p)]
    assert [d["n"] for d in got] == list(range(len(_session_lines())))


def test_replay_as_a_subprocess(tmp_path):
    p = tmp_path / "s.jsonl"
    p.write_text("".join(json.dumps(d) + "\n" for d in _session_lines()))
    r = subprocess.run([sys.executable, "-m", "sketchx.cli", "replay", str(p), "--out", "-"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith('{"seq": 1, "t": ') and "replay:" in r.stderr


def test_replaying_onto_another_setup_is_noted(default_character):
    from sketchx.commands.replay import identity_note
    mine = {"rig_hash": default_character.rig_hash(), "setup_hash": default_character.setup_hash()}
    assert identity_note({}, default_character) is None
    assert identity_note({"default": mine}, default_character) is None
    assert identity_note({"default": {"rig_hash": default_character.rig_hash()[:16]}}, default_character) is None
    assert "another setup" in identity_note({"bob": {**mine, "setup_hash": "0" * 64}}, default_character)
    assert "another rig" in identity_note({"bob": {"rig_hash": "ffff"}}, default_character)
