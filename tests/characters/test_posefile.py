"""Pose and animation files: round trips, atomic writes, errors naming file and field."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.animation import Animation
from core.events import StrokeSample
from core.posing import PosingSession
from core.poses import validate_state
from sketchx.cli import main
from characters.posefile import (PoseFileError, check_animation_fits, check_pose_fits, read_animation, read_pose,
                              write_animation, write_bytes_atomic, write_pose)
from tests.characters.test_gltf_export import small_character


def brow(y):
    return {"surface": "canvas", "canvas": "brow_l", "d": [0.01, 0.01, 0.0], "scale": 0.3,
            "edit_points": [[0.2, y], [0.5, y + 0.2], [0.8, y + 0.1]]}


STATE = {"version": 1, "regions": {"brow_l": brow(0.3),
                                   "jaw": {"surface": "billboard", "d": [0.0, 0.02, 0.0],
                                           "edit_points": [[0.5, 0.1, 0.5], [0.5, 0.2, 0.6], [0.5, 0.3, 0.6]],
                                           "normal": [0.0, 0.0, 1.0], "offset": [0.0, -0.1, 0.2]},
                                   "brow_r": {"surface": None, "d": [0.01, 0.01, 0.0]}}}


def test_pose_round_trip_with_header(tmp_path):
    c = small_character()
    path = write_pose(tmp_path / "smile.pose.json", STATE, character=c)
    doc = json.loads(path.read_text())
    assert doc["format"] == "sketchx-pose" and doc["version"] == 1
    assert doc["setup"] == "small-setup" and doc["setup_hash"] == c.setup_hash() and doc["character"] == "small"
    back = read_pose(path)
    assert back.state == STATE
    assert (back.setup, back.setup_hash, back.character) == ("small-setup", c.setup_hash(), "small")
    assert [p.name for p in tmp_path.iterdir()] == ["smile.pose.json"]     # no temp file left


def test_animation_round_trip(tmp_path):
    anim = Animation([(1.0, {"regions": {"brow_l": brow(0.6)}}), (0.0, STATE)], fps=24, interpolation="smooth")
    path = write_animation(tmp_path / "a.anim.json", anim)
    doc = json.loads(path.read_text())
    assert doc["format"] == "sketchx-animation" and [k["time"] for k in doc["keys"]] == [0.0, 1.0]
    back = read_animation(path).animation
    assert (back.fps, back.interpolation) == (24.0, "smooth")
    assert [(k.time, k.pose) for k in back.keys] == [(k.time, k.pose) for k in anim.keys]
    assert back.state_at(0.5) == anim.state_at(0.5)


def write(tmp_path, doc, name="p.json"):
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return p


def pose_doc(**over):
    doc = {"format": "sketchx-pose", "version": 1, "setup": "small-setup", "regions": STATE["regions"]}
    doc.update(over)
    return doc


@pytest.mark.parametrize("doc, field, message", [
    ('{"format": "sketchx-pose", "version": 1, "regions": {', None, "malformed JSON"),
    ("[1, 2]", None, "expected a JSON object"),
    (pose_doc(format="sketchx-animation"), "format", "expected 'sketchx-pose'"),
    (pose_doc(version=7), "version", "unsupported version 7"),
    (pose_doc(setup=3), "setup", "expected a string"),
    ({"format": "sketchx-pose", "version": 1}, "regions", "missing"),
    (pose_doc(regions={"brow_l": {**brow(0.3), "edit_points": [[0.1, math.nan], [0, 0]]}}),
     "pose.regions.brow_l.edit_points[0][1]", "not a finite number"),
    (pose_doc(regions={"brow_l": {**brow(0.3), "d": [0, "x", 0]}}), "pose.regions.brow_l.d[1]", "expected a number"),
])
def test_bad_pose_files_name_file_and_field(tmp_path, doc, field, message):
    p = write(tmp_path, doc)
    with pytest.raises(PoseFileError) as e:
        read_pose(p)
    assert e.value.path == str(p) and e.value.field == field
    assert message in e.value.problem
    assert str(e.value).startswith(str(p))


def test_nan_written_by_another_tool_is_caught(tmp_path):
    # Python's json writes NaN as a bare token; the reader parses it and then names the field
    text = json.dumps(pose_doc(regions={"brow_l": {**brow(0.3), "d": [float("nan"), 0, 0]}}))
    assert "NaN" in text
    with pytest.raises(PoseFileError, match=r"pose\.regions\.brow_l\.d\[0\]: not a finite number"):
        read_pose(write(tmp_path, text))


def test_missing_file(tmp_path):
    with pytest.raises(PoseFileError, match="no such file"):
        read_pose(tmp_path / "nope.json")


def test_pose_naming_a_region_the_character_lacks(tmp_path):
    p = write(tmp_path, pose_doc(regions={**STATE["regions"], "tail": brow(0.1)}))
    state = read_pose(p).state
    with pytest.raises(PoseFileError) as e:
        check_pose_fits(p, state, small_character())
    assert e.value.field == "regions.tail" and "no region 'tail'" in e.value.problem
    check_pose_fits(p, STATE, small_character())


@pytest.mark.parametrize("keys, field", [
    ("nope", "keys"),
    ([{"time": 0}], "keys[0]"),
    ([{"time": -1, "pose": {"regions": {}}}], "keys[0].time"),
    ([{"time": 0, "pose": {"regions": {"brow_l": {**brow(0.3), "edit_points": [[0, None], [0, 0]]}}}}],
     "keys[0].pose.regions.brow_l.edit_points[0][1]"),
])
def test_bad_animation_files(tmp_path, keys, field):
    p = write(tmp_path, {"format": "sketchx-animation", "version": 1, "fps": 30, "keys": keys})
    with pytest.raises(PoseFileError) as e:
        read_animation(p)
    assert e.value.field == field and str(p) in str(e.value)


def test_animation_fps_and_interpolation_checked(tmp_path):
    base = {"format": "sketchx-animation", "version": 1, "keys": [{"time": 0, "pose": {"regions": {}}}]}
    with pytest.raises(PoseFileError, match="fps"):
        read_animation(write(tmp_path, {**base, "fps": 0}))
    with pytest.raises(PoseFileError, match="interpolation"):
        read_animation(write(tmp_path, {**base, "interpolation": "bezier"}))


def test_animation_key_with_unknown_region(tmp_path):
    anim = Animation([(0.0, STATE), (1.0, {"regions": {"ears": brow(0.2)}})])
    with pytest.raises(PoseFileError) as e:
        check_animation_fits("a.json", anim, small_character())
    assert e.value.field == "keys[1].pose.regions.ears"


def test_failed_write_leaves_old_file_and_no_temp(tmp_path, monkeypatch):
    p = write_pose(tmp_path / "p.json", STATE)
    before = p.read_bytes()
    bad = {"version": 1, "regions": {"brow_l": {**brow(0.3), "d": [math.nan, 0, 0]}}}
    with pytest.raises(PoseFileError, match="d\\[0\\]"):
        write_pose(p, bad)
    assert p.read_bytes() == before

    def disk_full(fd):
        raise OSError("disk full")

    monkeypatch.setattr(os, "fsync", disk_full)
    with pytest.raises(OSError, match="disk full"):
        write_bytes_atomic(p, b"half")
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["p.json"]


# ------------------------------------------------------------------ end to end on the default character
def canvas_stroke(canvas, xs, ys, stroke=1):
    n = len(xs)
    return [StrokeSample(t=i / 240, stroke=stroke, surface="canvas", canvas=canvas,
                         phase="down" if i == 0 else "up" if i == n - 1 else "move", x=float(x), y=float(y))
            for i, (x, y) in enumerate(zip(xs, ys))]


def mesh_stroke(points, stroke=50, view=(0.0, 0.0, -1.0)):
    v = np.asarray(view, dtype=float)
    n = len(points)
    return [StrokeSample(t=i / 240, stroke=stroke, surface="mesh",
                         phase="down" if i == 0 else "up" if i == n - 1 else "move",
                         origin=tuple(np.asarray(p) - v * 10.0), direction=tuple(v)) for i, p in enumerate(points)]


def run(session, events):
    for e in events:
        session.apply(e)
    return session


def sketch_expression(session):
    """Strokes on the brow, lid and lip canvases and one on the mesh (the jaw)."""
    c = session.character
    x = np.linspace(0.05, 0.95, 11)
    for k, region in enumerate(("brow_l", "brow_r", "lid_l", "lip_upper", "mouth_corners")):
        canvas = next(cv.name for cv in c.setup.canvases if cv.region == region)
        run(session, canvas_stroke(canvas, x, 0.5 + (0.3 - 0.1 * k) * np.sin(x * np.pi), stroke=k + 1))
    rest = c.rig.rest_positions[c.region_joint_indices("jaw")][0]
    pts = rest + np.linspace(-1, 1, 9)[:, None] * np.array([0.02, 0.0, 0.0]) * c.scale + [0, -0.01 * c.scale, 0]
    run(session, mesh_stroke(pts))
    return session


@pytest.fixture(scope="module")
def default_head():
    from characters import load_character
    return load_character("default")


def test_pose_sketched_saved_and_applied_again_gives_the_same_joints(tmp_path, default_head):
    session = sketch_expression(PosingSession(default_head))
    assert session.region_surface("jaw") == "mesh" and session.region_surface("brow_l") == "canvas"
    path = write_pose(tmp_path / "expr.pose.json", session.state(), character=default_head)
    pose = read_pose(path)
    check_pose_fits(path, pose.state, default_head)
    again = PosingSession(default_head).load_state(pose.state).positions
    np.testing.assert_allclose(again, session.positions, rtol=0, atol=1e-9)
    assert np.abs(session.positions - default_head.rig.rest_positions).max() > 1e-3   # it is posed


def test_mirrored_brow_pose_is_symmetric(default_head):
    from core.poses import mirror_region
    session = sketch_expression(PosingSession(default_head))
    mirrored = mirror_region(validate_state(session.state()), "brow_l", default_head.setup)
    after = PosingSession(default_head).load_state(mirrored).positions
    left = session.positions[default_head.region_joint_indices("brow_l")]
    right = after[default_head.region_joint_indices("brow_r")]
    np.testing.assert_allclose(right, (left * [-1.0, 1.0, 1.0])[::-1], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(after[default_head.region_joint_indices("brow_l")], left)


def test_cli_pose_apply_and_mirror(tmp_path, default_head, capsys):
    session = sketch_expression(PosingSession(default_head))
    pose = write_pose(tmp_path / "expr.pose.json", session.state(), character=default_head)
    out = tmp_path / "positions.json"
    assert main(["pose", "apply", str(pose), "--character", "default", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == "sketchx-positions" and doc["character"] == default_head.name
    got = np.array([j["position"] for j in doc["joints"]])
    assert [j["name"] for j in doc["joints"]] == list(default_head.rig.joint_names)
    np.testing.assert_allclose(got, session.positions, rtol=0, atol=1e-12)
    capsys.readouterr()
    assert main(["pose", "apply", str(pose)]) == 0
    table = capsys.readouterr().out.splitlines()
    assert len(table) == len(default_head.rig) and table[0].split()[0] == "head"

    mirrored = tmp_path / "mirror.pose.json"
    assert main(["pose", "mirror", str(pose), "--region", "brow_l", "--character", "default",
                 "--out", str(mirrored)]) == 0
    m = read_pose(mirrored).state
    assert m["regions"]["brow_r"]["canvas"] == "brow_r"
    assert main(["pose", "mirror", str(pose), "--out", str(tmp_path / "all.pose.json")]) == 0
    whole = read_pose(tmp_path / "all.pose.json").state
    assert whole["regions"]["lid_r"]["surface"] == "canvas" and whole["regions"]["lid_l"]["surface"] is None


def test_cli_pose_errors_name_file_and_field(tmp_path, capsys):
    bad = write(tmp_path, pose_doc(regions={"ears": brow(0.2)}), "ears.pose.json")
    assert main(["pose", "apply", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "regions.ears" in err and "no region 'ears'" in err
    broken = write(tmp_path, "{", "broken.pose.json")
    assert main(["pose", "mirror", str(broken), "--out", str(tmp_path / "x.json")]) == 2
    assert "malformed JSON" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()
    assert main(["pose", "mirror", str(write(tmp_path, pose_doc())), "--region", "nose",
                 "--out", str(tmp_path / "x.json")]) == 2
    assert "not set in this pose" in capsys.readouterr().err


def test_cli_pose_apply_as_a_real_process(tmp_path, default_head):
    session = sketch_expression(PosingSession(default_head))
    pose = write_pose(tmp_path / "expr.pose.json", session.state())
    out = subprocess.run([sys.executable, "-m", "sketchx.cli", "pose", "apply", str(pose), "--json"],
                         capture_output=True, text=True, timeout=120, cwd=Path(__file__).resolve().parents[2])
    assert out.returncode == 0, out.stderr
    got = np.array([j["position"] for j in json.loads(out.stdout)["joints"]])
    np.testing.assert_allclose(got, session.positions, rtol=0, atol=1e-12)


def test_the_documented_examples_read(tmp_path):
    """The pose and animation files shown in docs/poses-and-animation.md are valid."""
    import re
    doc = (Path(__file__).resolve().parents[2] / "docs" / "poses-and-animation.md").read_text()
    kinds = {}
    for block in re.findall(r"```json\n(.*?)```", doc, re.S):
        if '"sketchx-positions"' not in block:              # that one is shown shortened
            parsed = json.loads(block)
            kinds[parsed["format"]] = parsed
    assert set(kinds) == {"sketchx-pose", "sketchx-animation"}
    pose = read_pose(write(tmp_path, kinds["sketchx-pose"], "doc.pose.json")).state
    assert set(pose["regions"]) == {"brow_l", "nose", "jaw"}
    anim = read_animation(write(tmp_path, kinds["sketchx-animation"], "doc.anim.json")).animation
    assert len(anim.keys) == 3 and anim.interpolation == "smooth"
