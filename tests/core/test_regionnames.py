"""Region names that meet (core/regionnames.py): the alias table, --map, the shared-region rule."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from core.errors import CoreError
from core.regionnames import (ALIASES, canonical_name, canonical_setup, check_shared, match_regions,
                              parse_map)


def test_every_alias_names_its_group():
    for group, names in ALIASES.items():
        assert canonical_name(group) == group
        for n in names:
            assert canonical_name(n) == group, n


@pytest.mark.parametrize("name, group", [
    ("upper_lip", "lip_upper"), ("LowerLip", "lip_lower"), ("mouth_cornerss", "mouth_corners"),
    ("mouth_corner", "mouth_corners"), ("eyebrow_left", "brow_l"), ("brow.R", "brow_r"),
    ("chin", "jaw"), ("cheek_1_l", "cheek_l"), ("lid_l", "lid_l")])
def test_names_meet_by_their_words(name, group):
    assert canonical_name(name) == group


def test_unrelated_names_meet_nothing():
    for n in ("leg_joint_1_l", "arm", "tail", "lips", "node_1_r"):
        assert canonical_name(n) is None, n


def test_match_explicit_then_same_then_aliases():
    m = match_regions(["lip_upper", "lip_lower", "jaw", "brow_r", "tail"],
                      ["upper_lip", "lower_lip", "chin", "xx"], {"brow_r": "xx"})
    assert m == {"brow_r": "xx", "lip_upper": "upper_lip", "lip_lower": "lower_lip", "jaw": "chin"}
    assert check_shared(["lip_upper", "tail"], ["upper_lip"], {"lip_upper": "upper_lip"}, "s") == ["tail"]
    with pytest.raises(CoreError, match="shares no region.*--map"):
        check_shared(["brow_r"], ["leg"], {}, "the session")
    with pytest.raises(CoreError, match="'nope' is not a region of the character"):
        match_regions(["jaw"], ["chin"], {"jaw": "nope"})
    with pytest.raises(CoreError, match="expected A=B"):
        parse_map(["jaw"])


def test_proposed_names_come_out_as_the_group_names(default_character):
    s = default_character.setup
    odd_names = {"mouth_corners": "mouth_cornerss", "lip_upper": "upper_lip"}
    odd = dataclasses.replace(s, regions=tuple(
        dataclasses.replace(r, name=odd_names.get(r.name, r.name)) for r in s.regions),
        canvases=tuple(dataclasses.replace(c, region=odd_names.get(c.region, c.region)) for c in s.canvases))
    back = canonical_setup(odd)
    assert [r.name for r in back.regions] == [r.name for r in s.regions]
    assert [c.region for c in back.canvases] == [c.region for c in s.canvases]


def test_a_rig_calling_the_lips_upper_lip_gets_the_lip_strokes(default_character):
    """The issue's case: regions upper_lip / lower_lip on the rig, the session's lip_upper /
    lip_lower strokes land on them (every joint the default moves moves here too)."""
    from core.events import event_from_dict
    from recordings.session import play
    from sketchx.demo_session import load_demo_events
    c = default_character
    rename = {"lip_upper": "upper_lip", "lip_lower": "lower_lip"}
    setup = dataclasses.replace(c.setup, regions=tuple(
        dataclasses.replace(r, name=rename.get(r.name, r.name)) for r in c.setup.regions),
        canvases=tuple(dataclasses.replace(cv, region=rename.get(cv.region, cv.region)) for cv in c.setup.canvases))
    other = dataclasses.replace(c, name="renamed", setup=setup, vertices=c.vertices + 0.0)
    events = [(e["t"], event_from_dict(e)) for e in load_demo_events()]
    own = play(events, c)
    moved_own = np.linalg.norm(own.positions[-1] - c.rig.rest_positions, axis=1) > 1e-9
    take = play(events, other, drawn_on=c)
    moved = np.linalg.norm(take.positions[-1] - c.rig.rest_positions, axis=1) > 1e-9
    assert take.note is None
    assert moved.sum() == moved_own.sum()
    assert np.allclose(take.positions[-1], own.positions[-1], atol=1e-9)


def test_init_does_not_double_a_plural(tmp_path, capsys):
    """``mouth_corners_r`` / ``mouth_corners_l`` once gave a region ``mouth_cornerss``."""
    import json
    from sketchx.cli import main
    joints = {"joints": [{"name": "skull", "parent": None, "position": [0, 0, -2]},
                         {"name": "mouth_corners_r", "parent": "skull", "position": [-2.5, -4.3, 4.3]},
                         {"name": "mouth_corners_l", "parent": "skull", "position": [2.5, -4.3, 4.3]},
                         {"name": "eyes_r", "parent": "skull", "position": [-3, 3, 4]},
                         {"name": "eyes_l", "parent": "skull", "position": [3, 3, 4]}]}
    (tmp_path / "j.json").write_text(json.dumps(joints))
    from characters.autorig import propose_setup
    import numpy as np
    names = [j["name"] for j in joints["joints"]]
    setup = propose_setup(names, np.array([-1, 0, 0, 0, 0]), np.array([j["position"] for j in joints["joints"]], float))
    assert sorted(r.name for r in setup.regions) == ["eyes", "mouth_corners"]


def test_a_pose_file_meets_a_rig_by_the_alias_table(tmp_path, default_character):
    """A pose made on the default (lip_upper) applies to a rig calling it upper_lip."""
    from characters.posefile import PoseFileError, fit_pose
    from core.posing import PosingSession
    rename = {"lip_upper": "upper_lip"}
    c = default_character
    setup = dataclasses.replace(c.setup, regions=tuple(
        dataclasses.replace(r, name=rename.get(r.name, r.name)) for r in c.setup.regions),
        canvases=tuple(dataclasses.replace(cv, region=rename.get(cv.region, cv.region)) for cv in c.setup.canvases))
    other = dataclasses.replace(c, name="renamed", setup=setup)
    s = PosingSession(c)
    s.load_state({"regions": {"lip_upper": {"surface": "canvas", "canvas": "lip_upper", "d": [0.005, 0.006, 0.004],
                                            "edit_points": [[0.1, 0.7], [0.5, 0.9], [0.9, 0.7]]}}})
    state = s.state(["lip_upper"])
    fitted = fit_pose("p.json", state, other)
    assert list(fitted["regions"]) == ["upper_lip"]
    moved = PosingSession(other).load_state(fitted).positions
    assert np.allclose(moved, s.pose().positions)
    with pytest.raises(PoseFileError, match="tail"):
        fit_pose("p.json", {**state, "regions": {"tail": state["regions"]["lip_upper"]}}, other)
