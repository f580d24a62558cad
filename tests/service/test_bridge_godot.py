"""The Godot example (``service/bridges/godot/``) in Godot 3 itself (Debian ``godot3-server``,
headless): the demo recording replayed through a real server and the VMC bridge poses the
example's Skeleton, built from the rig file ``sketchx bridge godot-rig`` writes; every frame's
bone global poses equal the server's published joint world positions and rotations.

VMC is UDP: when the game stalls longer than the kernel's socket buffer covers (about 200 kB,
a quarter of a second of this stream; a busy CI machine does that), datagrams are dropped. So
the test takes every frame Godot completed (all bones set since the previous frame), in
order, and finds it among the published frames, in order: each must equal one of them, and at
least 90 % of the frames, the last one among them, must have arrived whole."""
from __future__ import annotations

import json
import shutil
import sys

import numpy as np
import pytest

from core.quaternion import canonical
from core.transforms import JointFrames
from service.client import LocalServer
from sketchx.cli import main as sketchx
from tests.conftest import require_tools

from .server_helpers import ROOT, finish, offline_replay, start, wait_file
from .test_bridge_vmc import _free_udp_port

GODOT_DIR = ROOT / "service" / "bridges" / "godot"
DEMO = ROOT / "sketchx" / "data" / "demo_session.jsonl"


def _finish_text(proc, timeout=60.0):
    """(returncode, stdout, stderr) of a child whose output is not JSON lines."""
    proc.wait(timeout=timeout)
    out = []
    for f in (proc.out_file, proc.err_file):
        f.seek(0)
        out.append(f.read())
        f.close()
    return proc.returncode, out[0], out[1]


def test_godot_skeleton_follows_the_vmc_stream(default_character, tmp_path, capsys, monkeypatch):
    godot, = require_tools("godot3-server", why="the Godot example runs headless in it (Debian package godot3-server)")
    project = tmp_path / "godot"
    shutil.copytree(GODOT_DIR, project)
    assert sketchx(["bridge", "godot-rig", "--character", "default", "--out", str(project / "rig.json")]) == 0
    events = [json.loads(line) for line in DEMO.read_text().splitlines() if line.strip()]
    expected = offline_replay(default_character, events, rotations=True)
    want = [np.asarray(default_character.rig.rest_positions, dtype="<f4")] + [p for _, p, _ in expected]
    turns = [None] + [q for _, _, q in expected]             # the jaw is a hinge: it turns
    port = _free_udp_port()
    with monkeypatch.context() as m:              # Godot's user:// folders (start() copies os.environ)
        for k in ("XDG_DATA_HOME", "XDG_CONFIG_HOME", "XDG_CACHE_HOME"):
            m.setenv(k, str(tmp_path / "home" / k))
        game = start([godot, "--path", project, "-s", "headless_record.gd", "--", "--rig", project / "rig.json",
                      "--port", port, "--out", tmp_path / "godot-poses.jsonl", "--frames", len(want),
                      "--idle", 5, "--timeout", 30, "--ready", tmp_path / "godot.ready"])
    wait_file(tmp_path / "godot.ready", game)
    with LocalServer("--character", "default", "--publish-every-event") as server:
        ready = tmp_path / "server.ready"
        ready.write_text(json.dumps(server.ready) + "\n")
        bridge = start([sys.executable, "-m", "sketchx", "bridge", "vmc", "--server", ready,
                        "--target", f"127.0.0.1:{port}", "--count", len(expected), "--no-blend",
                        "--ready-file", tmp_path / "bridge.ready"])
        wait_file(tmp_path / "bridge.ready", bridge)
        replay = start([sys.executable, "-m", "sketchx", "replay", DEMO, "--character", "default",
                        "--publish", server.endpoints.events[0], "--realtime"])
        rc, out, err = _finish_text(replay)
        assert rc == 0, err
        rc, lines, err = finish(bridge)
        assert rc == 0, err
        assert lines[-1]["frames"] == len(want) and lines[-1]["gaps"] == 0
    rc, out, err = _finish_text(game)
    assert rc == 0, out + err
    (tmp_path / "godot-output.txt").write_text(out)
    frames = [json.loads(line) for line in (tmp_path / "godot-poses.jsonl").read_text().splitlines()]
    whole = [f for f in frames if f["complete"]]
    assert len(whole) >= 0.9 * len(want), f"{len(whole)} of {len(want)} frames arrived whole"
    names = default_character.rig.joint_names
    joint_frames = JointFrames.of_rig(default_character.rig)
    moved, k = 0.0, 0
    for frame in whole:                           # in order, each one a published frame, in order
        bones = np.array([frame["bones"][n] for n in names], dtype=np.float64)
        while k < len(want) and np.abs(bones[:, :3] - want[k]).max() > 1e-5:
            k += 1
        assert k < len(want), f"Godot frame {frame['frame']} is none of the published frames after the last match"
        positions = want[k]
        world_q = canonical(joint_frames.world_rotations(turns[k]))
        assert np.abs(bones[:, :3] - positions).max() <= 1e-5
        assert np.abs(canonical(bones[:, 3:]) - world_q).max() <= 1e-5
        moved = max(moved, float(np.abs(positions - want[0]).max()))
    assert np.abs(np.array([whole[-1]["bones"][n] for n in names])[:, :3] - want[-1]).max() <= 1e-5
    assert moved > 5e-3                           # the recording does move the face
    assert [f["frame"] for f in frames] == list(range(1, len(frames) + 1))
    assert np.all(np.diff([f["t"] for f in frames]) >= 0)
