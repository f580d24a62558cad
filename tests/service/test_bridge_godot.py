"""The Godot example (``service/bridges/godot/``) in Godot 3 itself (Debian ``godot3-server``,
headless): the demo recording replayed through a real server and the VMC bridge poses the
example's Skeleton, built from the rig file ``sketchx bridge godot-rig`` writes; every frame's
bone global poses equal the server's published joint world positions and rotations."""
from __future__ import annotations

import json
import os
import shutil
import sys

import numpy as np
import pytest

from core.quaternion import canonical
from core.transforms import JointFrames
from service.client import LocalServer
from sketchx.cli import main as sketchx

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


def test_godot_skeleton_follows_the_vmc_stream(default_character, tmp_path, capsys):
    godot = shutil.which("godot3-server")
    if godot is None:
        pytest.skip("godot3-server not installed (Debian package godot3-server; .ci/run installs it)")
    project = tmp_path / "godot"
    shutil.copytree(GODOT_DIR, project)
    assert sketchx(["bridge", "godot-rig", "--character", "default", "--out", str(project / "rig.json")]) == 0
    events = [json.loads(line) for line in DEMO.read_text().splitlines() if line.strip()]
    expected = offline_replay(default_character, events, rotations=True)
    want = [np.asarray(default_character.rig.rest_positions, dtype="<f4")] + [p for _, p, _ in expected]
    turns = [None] + [q for _, _, q in expected]             # the jaw is a hinge: it turns
    port = _free_udp_port()
    xdg = {k: str(tmp_path / "home" / k) for k in ("XDG_DATA_HOME", "XDG_CONFIG_HOME", "XDG_CACHE_HOME")}
    os.environ.update(xdg)                        # Godot's user:// folders (start() copies os.environ)
    try:
        game = start([godot, "--path", project, "-s", "headless_record.gd", "--", "--rig", project / "rig.json",
                      "--port", port, "--out", tmp_path / "godot-poses.jsonl", "--frames", len(want),
                      "--timeout", 30, "--ready", tmp_path / "godot.ready"])
    finally:
        for k in xdg:
            os.environ.pop(k)
    wait_file(tmp_path / "godot.ready", game)
    with LocalServer("--character", "default", "--publish-every-event") as server:
        ready = tmp_path / "server.ready"
        ready.write_text(json.dumps(server.ready) + "\n")
        bridge = start([sys.executable, "-m", "sketchx", "bridge", "vmc", "--server", ready,
                        "--target", f"127.0.0.1:{port}", "--count", len(expected),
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
    assert len(frames) == len(want)
    names = default_character.rig.joint_names
    joint_frames = JointFrames.of_rig(default_character.rig)
    moved = 0.0
    for frame, positions, turn in zip(frames, want, turns):
        bones = np.array([frame["bones"][n] for n in names], dtype=np.float64)
        world_q = canonical(joint_frames.world_rotations(turn))
        assert np.abs(bones[:, :3] - positions).max() <= 1e-5
        assert np.abs(canonical(bones[:, 3:]) - world_q).max() <= 1e-5
        moved = max(moved, float(np.abs(positions - want[0]).max()))
    assert moved > 5e-3                           # the recording does move the face
    assert [f["frame"] for f in frames] == list(range(1, len(want) + 1))
