"""The Blender add-on ``sketchx_live`` in Blender itself (PyPI ``bpy``, headless, in the
project's own bpy environment: ``tests/characters/test_gltf_blender.py``). The installable zip
(``sketchx bridge blender-addon``) is installed and enabled, its operator installs pyzmq and
msgpack into Blender's Python, the default character exported as glTF is imported, the add-on
connects to a real server, a recorded session is pushed through the server, and after every
frame the armature's bone heads equal the published joints (≤ 1e-5 m); the bake writes one key
per scene frame holding the newest pose; Disconnect + Connect applies the snapshot again."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import zipfile

import numpy as np
import pytest

from characters.format import save_character
from characters.gltf_export import export_positions
from core.errors import CoreError
from core.events import event_from_dict
from core.posing import PosingSession
from service.client import LocalServer
from sketchx.cli import main as sketchx
from tests.characters.test_gltf_blender import blender_python, to_blender  # noqa: F401  (fixture)

from .server_helpers import ROOT, push, stroke_events, wait_until, write_jsonl

SCRIPT = ROOT / "tests" / "service" / "blender_live.py"
#: Where the add-on's operator installs pyzmq and msgpack for the test's Blender (kept between runs).
DEPS = ROOT / ".cache" / "blender-addon-deps"


def timed_replay(character, events):
    """[(t, positions (J, 3) float32)] for every event that produced a pose."""
    session = PosingSession(character)
    out = []
    for d in events:
        try:
            pose = session.apply(event_from_dict(d))
        except CoreError:
            continue
        if pose is not None:
            out.append((pose.t, np.asarray(pose.positions, dtype="<f4")))
    return out


def test_addon_zip_holds_the_package(tmp_path):
    assert sketchx(["bridge", "blender-addon", "--out", str(tmp_path / "sketchx_live.zip")]) == 0
    with zipfile.ZipFile(tmp_path / "sketchx_live.zip") as z:
        names = z.namelist()
    assert "sketchx_live/__init__.py" in names and "sketchx_live/link.py" in names
    assert all(n.startswith("sketchx_live/") and n.endswith(".py") for n in names)


@pytest.mark.parametrize("units", [1.0, 0.025], ids=["metres", "units-of-2.5cm"])
def test_blender_addon_follows_the_stream_and_bakes(blender_python, default_character, tmp_path, units):  # noqa: F811
    """With ``units`` 0.025 the character's unit is 2.5 cm: the glb is in metres (glTF), so the
    bones must sit at the streamed positions times the frames' ``units``."""
    zip_path = tmp_path / "sketchx_live.zip"
    assert sketchx(["bridge", "blender-addon", "--out", str(zip_path)]) == 0
    character, spec = default_character, "default"
    if units != 1.0:
        character = dataclasses.replace(default_character, metres_per_unit=units)
        spec = f"default={save_character(character, tmp_path / 'scaled')}"
    rest = default_character.rig.rest_positions
    # the file's one-frame animation is not the server's pose: were it left assigned, a frame change
    # would put the bones there
    glb = export_positions(tmp_path / "default.glb", character, [0.0], rest[None] + 0.005)
    events = stroke_events(default_character, strokes_per_canvas=1, samples=6)
    session = write_jsonl(tmp_path / "strokes.jsonl", events)
    expected = timed_replay(default_character, events)
    names = list(default_character.rig.joint_names)
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "blender-user"))
    with LocalServer("--character", spec, "--publish-every-event") as server:
        ready = tmp_path / "server.ready"
        ready.write_text(json.dumps(server.ready) + "\n")
        ready_blender = tmp_path / "blender.ready"
        proc = subprocess.Popen([blender_python, str(SCRIPT), "--addon", str(zip_path), "--glb", str(glb),
                                 "--server", str(ready), "--frames", str(len(expected)), "--ready", str(ready_blender),
                                 "--out", str(tmp_path / "report.json"), "--deps", str(DEPS),
                                 "--quiet", str(tmp_path / "blender.quiet")],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env)
        try:
            wait_until(lambda: ready_blender.exists() or proc.poll() is not None, timeout=300)
            assert proc.poll() is None, proc.communicate()[1][-4000:]
            assert push(server.endpoints, session, rate=500) == len(events)
            wait_until(lambda: (tmp_path / "blender.quiet").exists() or proc.poll() is not None, timeout=120)
            server.stop()                                  # the server goes away: the add-on says so
            out, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    assert proc.returncode == 0, err[-4000:]
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["bones"] == names and report["unmatched"] == []
    assert "pyzmq" in report["deps"] or "already importable" in report["deps"]
    assert report["unassigned"] is not None and report["action_after_connect"] is None   # the file's animation
    rest = rest * units                                   # metres, from here on
    expected = [(t, p * units) for t, p in expected]
    assert np.abs(np.array(report["snapshot_heads"]) - to_blender(rest)).max() <= 1e-5

    # live: frame by frame, the armature's heads are the published joints
    frames = np.array(report["frames"])
    assert frames.shape == (len(expected), len(names), 3) and report["gaps"] == 0
    for got, (_, positions) in zip(frames, expected):
        assert np.abs(got - to_blender(positions)).max() <= 1e-5
    assert np.allclose(report["times"], [t for t, _ in expected])
    assert np.abs(frames[-1] - to_blender(rest)).max() > 1e-3 * units    # the session moved the face

    # bake: one key per scene frame; frame k holds the newest pose at k / fps after the first
    bake = report["bake"]
    fps, start = bake["fps"], bake["frame_start"]
    stream = [(0.0, np.asarray(rest, dtype="<f4"))] + expected             # recording began at the snapshot
    t0 = stream[0][0]
    count = int(np.floor((stream[-1][0] - t0) * fps + 1e-6)) + 1
    assert bake["key_frames"] == [float(start + k) for k in range(count)]
    paths = {(p, i) for p, i, _ in bake["fcurves"]}
    assert paths == ({(f'pose.bones["{n}"].location', i) for n in names for i in range(3)}
                     | {(f'pose.bones["{n}"].rotation_quaternion', i) for n in names for i in range(4)})
    assert {n for _, _, n in bake["fcurves"]} == {count}
    for k, got in enumerate(bake["heads"]):
        held = [p for t, p in stream if t - t0 <= k / fps + 1e-9][-1]
        assert np.abs(np.array(got) - to_blender(held)).max() <= 1e-5, k

    # reconnect: the snapshot (the server's current pose: the last frame) is applied again
    assert np.abs(np.array(report["rest_heads"]) - to_blender(rest)).max() <= 1e-5
    assert np.abs(np.array(report["reconnect_heads"]) - to_blender(expected[-1][1])).max() <= 1e-5
    assert report["reconnect_seq"] == report["seqs"][-1]
    assert "has said nothing" in report["quiet_status"] and "reconnecting" in report["quiet_status"]
