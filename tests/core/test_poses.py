"""Pose states: validation, twins, mirroring (core/poses.py)."""
import math

import numpy as np
import pytest

from core.errors import CoreError
from core.poses import (PoseError, check_regions, merge_states, mirror_region, mirror_region_pose,
                        mirror_state, twin_name, validate_state)


def close(a, b):
    return np.asarray(a).shape == np.asarray(b).shape and np.allclose(a, b, rtol=0, atol=1e-12)


def region(points, d=(0.01, 0.02, 0.0), surface="canvas", canvas="c", offset=None):
    out = {"surface": surface, "canvas": canvas, "d": list(d), "edit_points": [list(p) for p in points]}
    if offset is not None:
        out["offset"] = list(offset)
    return out


def state(**regions):
    return {"version": 1, "regions": regions}


BROW_L = region([(0.1, 0.2, 0.5), (0.5, 0.9, 0.4), (0.8, 0.3, 0.6)], canvas="brow_l")


def test_validate_returns_clean_copy():
    raw = state(brow_l=BROW_L)
    clean = validate_state(raw)
    assert clean == raw
    clean["regions"]["brow_l"]["edit_points"][0][0] = 9.0
    assert raw["regions"]["brow_l"]["edit_points"][0][0] == 0.1


def test_validate_defaults_and_ints():
    clean = validate_state({"regions": {"jaw": {"d": [0, 0, 0], "edit_points": [[0, 1, 0]]}}})
    jaw = clean["regions"]["jaw"]
    assert clean["version"] == 1
    assert jaw["surface"] == "canvas" and jaw["canvas"] is None
    assert all(isinstance(x, float) for x in jaw["edit_points"][0] + jaw["d"])


@pytest.mark.parametrize("bad, field", [
    (state(brow_l=region([(0.1, math.nan, 0.5)])), "pose.regions.brow_l.edit_points[0][1]"),
    (state(brow_l=region([(0.1, 0.2, 0.5)], d=(0.1, math.inf, 0))), "pose.regions.brow_l.d[1]"),
    (state(brow_l=region([(0.1, 0.2, 0.5)], d=(-0.1, 0, 0))), "pose.regions.brow_l.d[0]"),
    (state(brow_l=region([(0.1, 0.2)])), "pose.regions.brow_l.edit_points[0]"),
    (state(brow_l=region([])), "pose.regions.brow_l.edit_points"),
    (state(brow_l=region([(0.1, "x", 0.5)])), "pose.regions.brow_l.edit_points[0][1]"),
    (state(brow_l=region([(0.1, True, 0.5)])), "pose.regions.brow_l.edit_points[0][1]"),
    (state(brow_l=region([(0.1, 0.2, 0.5)], surface="paper")), "pose.regions.brow_l.surface"),
    (state(brow_l=region([(0.1, 0.2, 0.5)], canvas=3)), "pose.regions.brow_l.canvas"),
    (state(brow_l=region([(0.1, 0.2, 0.5)], offset=(0, math.nan, 0))), "pose.regions.brow_l.offset[1]"),
    (state(brow_l={**BROW_L, "colour": "red"}), "pose.regions.brow_l"),
    (state(brow_l={"edit_points": [[0, 0, 0]]}), "pose.regions.brow_l.d"),
    (state(brow_l=[1, 2]), "pose.regions.brow_l"),
    ({"version": 2, "regions": {}}, "pose.version"),
    ({"version": 1, "regions": [1]}, "pose.regions"),
    ([], "pose"),
])
def test_validate_names_the_field(bad, field):
    with pytest.raises(PoseError) as e:
        validate_state(bad)
    assert e.value.field == field
    assert isinstance(e.value, CoreError)
    assert str(e.value).startswith(field + ":")


def test_check_regions_names_the_missing_region():
    clean = validate_state(state(brow_l=BROW_L, tail=BROW_L))
    check_regions(clean, ["brow_l", "tail", "jaw"])
    with pytest.raises(PoseError, match="no region 'tail'") as e:
        check_regions(clean, ["brow_l", "jaw"])
    assert e.value.field == "pose.regions.tail"


@pytest.mark.parametrize("name, twin", [
    ("brow_l", "brow_r"), ("brow_r", "brow_l"), ("lid_r_outer", "lid_l_outer"), ("eye.L", "eye.R"),
    ("cheek-left", "cheek-right"), ("mouth_corner_l", "mouth_corner_r"),
    ("nose", None), ("jaw", None), ("lip_lower", None), ("role", None), ("l", "r"),
])
def test_twin_name(name, twin):
    assert twin_name(name) == twin


def test_mirror_region_pose_flips_x_and_reverses():
    m = mirror_region_pose(BROW_L)
    assert close(m["edit_points"], [[0.2, 0.3, 0.6], [0.5, 0.9, 0.4], [0.9, 0.2, 0.5]])
    assert m["d"] == BROW_L["d"]
    assert close(mirror_region_pose(m)["edit_points"], BROW_L["edit_points"])


def test_mirror_negates_billboard_offset_x():
    pose = region([(0.2, 0.5, 0.5)] * 3, surface="billboard", offset=(0.1, 0.2, 0.3))
    assert mirror_region_pose(pose)["offset"] == [-0.1, 0.2, 0.3]


def test_mirror_two_joint_region_with_three_edit_points():
    # a 2-joint region keeps 3 edit points; its joints take the first and the middle one
    pose = region([(0.1, 0.1, 0.5), (0.4, 0.6, 0.5), (0.9, 0.9, 0.5)])
    m = mirror_region_pose(pose, joint_count=2)["edit_points"]
    assert len(m) == 3
    assert m[0] == pytest.approx([0.6, 0.6, 0.5])      # twin's joint 0 <- mirror of joint 1
    assert m[1] == pytest.approx([0.9, 0.1, 0.5])      # twin's joint 1 <- mirror of joint 0


def test_mirror_one_joint_region_keeps_middle():
    pose = region([(0.1, 0.1, 0.5), (0.3, 0.6, 0.2), (0.9, 0.9, 0.5)])
    assert mirror_region_pose(pose, joint_count=1)["edit_points"][1] == pytest.approx([0.7, 0.6, 0.2])


def test_mirror_region_onto_twin_leaves_source():
    s = validate_state(state(brow_l=BROW_L))
    out = mirror_region(s, "brow_l")
    assert out["regions"]["brow_l"] == s["regions"]["brow_l"]
    assert out["regions"]["brow_r"]["canvas"] == "brow_r"
    assert out["regions"]["brow_r"]["edit_points"] == mirror_region_pose(BROW_L)["edit_points"]
    assert "brow_r" not in s["regions"]


def test_mirror_region_uses_the_setup_canvas_and_checks_twin():
    s = validate_state(state(brow_l=BROW_L))
    out = mirror_region(s, "brow_l", joint_counts={"brow_l": 3, "brow_r": 3}, canvases={"brow_r": "upper_face_r"})
    assert out["regions"]["brow_r"]["canvas"] == "upper_face_r"
    with pytest.raises(PoseError, match="twin 'brow_r' is not a region"):
        mirror_region(s, "brow_l", joint_counts={"brow_l": 3})
    with pytest.raises(PoseError, match="not set in this pose"):
        mirror_region(s, "jaw")


def test_mirror_unpaired_region_in_place():
    nose = region([(0.2, 0.5, 0.5), (0.5, 0.4, 0.6), (0.7, 0.5, 0.5)], canvas="nose")
    out = mirror_region(validate_state(state(nose=nose)), "nose")
    assert close(out["regions"]["nose"]["edit_points"], [[0.3, 0.5, 0.5], [0.5, 0.4, 0.6], [0.8, 0.5, 0.5]])


def test_mirror_state_swaps_twins_and_is_an_involution():
    brow_r = region([(0.3, 0.3, 0.3), (0.6, 0.5, 0.3), (0.95, 0.4, 0.3)], canvas="brow_r")
    jaw = region([(0.4, 0.2, 0.5)] * 3, canvas="jaw")
    s = validate_state(state(brow_l=BROW_L, brow_r=brow_r, jaw=jaw))
    m = mirror_state(s)
    assert m["regions"]["brow_r"]["edit_points"] == mirror_region_pose(BROW_L)["edit_points"]
    assert m["regions"]["brow_l"]["edit_points"] == mirror_region_pose(brow_r)["edit_points"]
    assert m["regions"]["jaw"]["edit_points"][0] == pytest.approx([0.6, 0.2, 0.5])
    back = mirror_state(m)
    for name in s["regions"]:
        assert close(back["regions"][name]["edit_points"], s["regions"][name]["edit_points"])
        assert back["regions"][name]["canvas"] == s["regions"][name]["canvas"]


def test_merge_states():
    a = validate_state(state(brow_l=BROW_L))
    b = validate_state(state(jaw=region([(0.5, 0.5, 0.5)])))
    m = merge_states(a, b)
    assert set(m["regions"]) == {"brow_l", "jaw"} and set(a["regions"]) == {"brow_l"}
