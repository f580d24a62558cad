"""Pose states: validation, twins, mirroring (core/poses.py)."""
import math

import numpy as np
import pytest

from core.character import Canvas, Region, Setup
from core.errors import CoreError
from core.poses import (PoseError, check_regions, mirror_region, mirror_region_pose,
                        mirror_state, side_of, twin_name, validate_state)


def close(a, b):
    return np.asarray(a).shape == np.asarray(b).shape and np.allclose(a, b, rtol=0, atol=1e-12)


def region(points, d=(0.01, 0.02, 0.0), surface="canvas", canvas="c", offset=None, normal=None):
    out = {"surface": surface, "d": list(d), "edit_points": [list(p) for p in points]}
    if surface == "canvas":
        out["canvas"] = canvas
    if offset is not None:
        out["offset"] = list(offset)
    if normal is not None:
        out["normal"] = list(normal)
    return out


def state(**regions):
    return {"version": 1, "regions": regions}


BROW_L = region([(0.1, 0.2), (0.5, 0.9), (0.8, 0.3)], canvas="brow_l")
NOSE = region([(0.2, 0.5, 0.5), (0.5, 0.4, 0.6), (0.7, 0.5, 0.5)], surface="billboard",
              offset=(0.1, 0.2, 0.3), normal=(0.6, 0.0, 0.8))


def test_validate_returns_clean_copy():
    raw = state(brow_l=BROW_L)
    clean = validate_state(raw)
    assert clean == raw
    clean["regions"]["brow_l"]["edit_points"][0][0] = 9.0
    assert raw["regions"]["brow_l"]["edit_points"][0][0] == 0.1


def test_validate_defaults_and_ints():
    clean = validate_state({"regions": {"jaw": {"surface": "mesh", "d": [0, 0, 0], "scale": 2,
                                                "edit_points": [[0, 1, 0], [1, 1, 1]]},
                                        "nose": {"surface": None, "d": [0, 0, 1], "scale": 0.5}}})
    jaw = clean["regions"]["jaw"]
    assert clean["version"] == 1
    assert jaw["surface"] == "mesh" and "canvas" not in jaw and jaw["scale"] == 2.0
    assert all(isinstance(x, float) for x in jaw["edit_points"][0] + jaw["d"])
    assert clean["regions"]["nose"] == {"surface": None, "d": [0.0, 0.0, 1.0], "scale": 0.5}
    assert validate_state(state(nose=NOSE))["regions"]["nose"] == NOSE


@pytest.mark.parametrize("bad, field", [
    (state(brow_l=region([(0.1, math.nan), (0, 0)])), "pose.regions.brow_l.edit_points[0][1]"),
    (state(brow_l=region([(0.1, 0.2)] * 3, d=(0.1, math.inf, 0))), "pose.regions.brow_l.d[1]"),
    (state(brow_l=region([(0.1, 0.2)] * 3, d=(-0.1, 0, 0))), "pose.regions.brow_l.d[0]"),
    (state(brow_l=region([(0.1, 0.2, 0.3)] * 3)), "pose.regions.brow_l.edit_points[0]"),     # canvas: 2D
    (state(nose=region([(0.1, 0.2)] * 3, surface="mesh")), "pose.regions.nose.edit_points[0]"),  # mesh: 3D
    (state(brow_l=region([(0.1, 0.2)])), "pose.regions.brow_l.edit_points"),
    (state(brow_l=region([(0.1, "x"), (0, 0)])), "pose.regions.brow_l.edit_points[0][1]"),
    (state(brow_l=region([(0.1, True), (0, 0)])), "pose.regions.brow_l.edit_points[0][1]"),
    (state(brow_l=region([(0.1, 0.2)] * 3, surface="paper")), "pose.regions.brow_l.surface"),
    (state(brow_l=region([(0.1, 0.2)] * 3, canvas=3)), "pose.regions.brow_l.canvas"),
    (state(nose={**NOSE, "offset": [0, math.nan, 0]}), "pose.regions.nose.offset[1]"),
    (state(nose={**NOSE, "normal": [0, 0, 0]}), "pose.regions.nose.normal"),
    (state(nose={**NOSE, "scale": 0}), "pose.regions.nose.scale"),
    (state(brow_l={**BROW_L, "colour": "red"}), "pose.regions.brow_l"),
    (state(brow_l={"surface": "canvas", "d": "abc", "edit_points": [[0, 0], [1, 1]]}), "pose.regions.brow_l.d"),
    (state(brow_l={**BROW_L, "scale": "abc"}), "pose.regions.brow_l.scale"),
    (state(brow_l=region([(0.1, 0.2)] * 1025)), "pose.regions.brow_l.edit_points"),
    (state(brow_l={"surface": "canvas", "d": [0, 0, 0]}), "pose.regions.brow_l.edit_points"),
    (state(brow_l=[1, 2]), "pose.regions.brow_l"),
    ({"version": 2, "regions": {}}, "pose.version"),
    ({"version": 1, "regions": [1]}, "pose.regions"),
    ([], "pose"),
])
def test_validate_names_the_field(bad, field):
    """The one validator of pose states: pose files, animation keys and ``load_state``."""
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


@pytest.mark.parametrize("name, side", [
    ("brow_l", "left"), ("brow_r", "right"), ("lid_l_outer", "left"), ("eye.R", "right"),
    ("cheek-left", "left"), ("Right.eye", "right"), ("nose", None), ("role", None), ("lip_lower", None),
])
def test_side_of_reads_the_side_token_twin_name_swaps(name, side):
    assert side_of(name) == side
    assert (side is None) == (twin_name(name) is None)


def test_mirror_region_pose_flips_x_and_reverses():
    m = mirror_region_pose(BROW_L)
    assert close(m["edit_points"], [[0.2, 0.3], [0.5, 0.9], [0.9, 0.2]])
    assert m["d"] == BROW_L["d"] and m["canvas"] == "brow_l"     # the canvas is mirror_region's business
    assert close(mirror_region_pose(m)["edit_points"], BROW_L["edit_points"])


def test_mirror_billboard_points_normal_and_offset():
    m = mirror_region_pose(NOSE)
    assert close(m["edit_points"], [[0.3, 0.5, 0.5], [0.5, 0.4, 0.6], [0.8, 0.5, 0.5]])
    assert m["offset"] == [-0.1, 0.2, 0.3] and m["normal"] == [-0.6, 0.0, 0.8]


def test_mirror_rest_region_is_rest():
    rest = {"surface": None, "d": [0.1, 0.0, 0.0]}
    assert mirror_region_pose(rest) == rest


def test_mirror_two_joint_region_with_three_edit_points():
    # a 2-joint region keeps 3 edit points; its joints take the first and the middle one
    pose = region([(0.1, 0.1), (0.4, 0.6), (0.9, 0.9)])
    m = mirror_region_pose(pose, joint_count=2)["edit_points"]
    assert len(m) == 3
    assert close(m[0], [0.6, 0.6])      # twin's joint 0 <- mirror of joint 1
    assert close(m[1], [0.9, 0.1])      # twin's joint 1 <- mirror of joint 0


def test_mirror_one_joint_region_keeps_middle():
    pose = region([(0.1, 0.1), (0.3, 0.6), (0.9, 0.9)])
    assert close(mirror_region_pose(pose, joint_count=1)["edit_points"][1], [0.7, 0.6])


def test_mirror_region_onto_twin_leaves_source():
    s = validate_state(state(brow_l=BROW_L))
    out = mirror_region(s, "brow_l")
    assert out["regions"]["brow_l"] == s["regions"]["brow_l"]
    assert out["regions"]["brow_r"]["canvas"] == "brow_r"
    assert out["regions"]["brow_r"]["edit_points"] == mirror_region_pose(BROW_L)["edit_points"]
    assert "brow_r" not in s["regions"]
    with pytest.raises(PoseError, match="not set in this pose"):
        mirror_region(s, "jaw")


def setup_with(views):
    """A setup with brow_l / brow_r canvases looking along the given views."""
    regions = (Region("brow_r", ("a", "b", "c")), Region("brow_l", ("d", "e", "f")), Region("jaw", ("g",)))
    canvases = tuple(Canvas(name, "brow_l" if name == "brow_l" else "brow_r", (0, 0, 1, 1), view=view)
                     for name, view in views.items())
    return Setup("s", regions, canvases)


def test_mirror_region_with_setup_front_and_side_canvases():
    s = validate_state(state(brow_l=BROW_L))
    front = setup_with({"brow_l": (0, 0, -1), "upper_r": (0, 0, -1)})
    out = mirror_region(s, "brow_l", front)
    assert out["regions"]["brow_r"]["canvas"] == "upper_r"
    assert close(out["regions"]["brow_r"]["edit_points"], mirror_region_pose(BROW_L)["edit_points"])
    # side views: the left brow's canvas looks along -X, its twin's along +X; x runs along -Z
    # and +Z, and the mirror keeps Z, so x flips there too (with a mirrored canvas x would stay)
    side = setup_with({"brow_l": (-1, 0, 0), "brow_r": (1, 0, 0)})
    assert close(mirror_region(s, "brow_l", side)["regions"]["brow_r"]["edit_points"],
                 mirror_region_pose(BROW_L)["edit_points"])
    same = setup_with({"brow_l": (-1, 0, 0), "brow_r": (-1, 0, 0)})
    assert close(mirror_region(s, "brow_l", same)["regions"]["brow_r"]["edit_points"], BROW_L["edit_points"][::-1])
    skew = setup_with({"brow_l": (0, 0, -1), "brow_r": (1, 0, -1)})
    with pytest.raises(PoseError, match="not the mirror image"):
        mirror_region(s, "brow_l", skew)
    with pytest.raises(PoseError, match="twin 'brow_r' is not a region"):
        mirror_region(s, "brow_l", Setup("t", (Region("brow_l", ("d",)),)))
    with pytest.raises(PoseError, match="has no canvas"):
        mirror_region(s, "brow_l", setup_with({"brow_l": (0, 0, -1)}))


def test_mirror_unpaired_region_in_place():
    jaw = region([(0.2, 0.5), (0.5, 0.4), (0.7, 0.5)], canvas="jaw")
    out = mirror_region(validate_state(state(jaw=jaw)), "jaw")
    assert close(out["regions"]["jaw"]["edit_points"], [[0.3, 0.5], [0.5, 0.4], [0.8, 0.5]])
    assert out["regions"]["jaw"]["canvas"] == "jaw"


def test_mirror_state_swaps_twins_and_is_an_involution():
    brow_r = region([(0.3, 0.3), (0.6, 0.5), (0.95, 0.4)], canvas="brow_r")
    s = validate_state(state(brow_l=BROW_L, brow_r=brow_r, nose=NOSE))
    m = mirror_state(s)
    assert m["regions"]["brow_r"]["edit_points"] == mirror_region_pose(BROW_L)["edit_points"]
    assert m["regions"]["brow_l"]["edit_points"] == mirror_region_pose(brow_r)["edit_points"]
    assert m["regions"]["nose"]["edit_points"] == mirror_region_pose(NOSE)["edit_points"]
    back = mirror_state(m)
    for name in s["regions"]:
        assert close(back["regions"][name]["edit_points"], s["regions"][name]["edit_points"])
        assert back["regions"][name].get("canvas") == s["regions"][name].get("canvas")


def test_an_entry_without_d_keeps_the_setup_displacement():
    from characters import load_character
    from core.posing import PosingSession
    session = PosingSession(load_character("default"))
    d0 = session.displacement("brow_l")
    session.load_state(state(brow_l={"surface": "canvas", "canvas": "brow_l",
                                     "edit_points": [[0.1, 0.5], [0.5, 0.9], [0.9, 0.5]]}))
    np.testing.assert_array_equal(session.displacement("brow_l"), d0)
    assert session.curve("brow_l") is not None


def test_load_state_checks_the_whole_state_before_changing_anything():
    from characters import load_character
    from core.posing import PosingSession
    session = PosingSession(load_character("default"))
    before = session.positions
    bad = state(brow_l=region([(0.1, 0.2)] * 3), brow_r={**BROW_L, "scale": "abc"})
    with pytest.raises(PoseError, match="pose.regions.brow_r.scale"):
        session.load_state(bad)
    np.testing.assert_array_equal(session.positions, before)
