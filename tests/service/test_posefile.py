"""Pose and animation files: round trips, atomic writes, errors naming file and field."""
import json
import math
import os

import pytest

from core.animation import Animation
from service.posefile import (PoseFileError, check_animation_fits, check_pose_fits, read_animation, read_pose,
                              write_animation, write_bytes_atomic, write_pose)
from tests.service.test_gltf_export import small_character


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
