"""The gestures the studio teaches give what they promise (README, docs/studio.md): a U drawn
left to right across **mouth_corners** lifts both corners alike (a smile), an arch across it
lowers both (a frown) -- on the default head, Lee Perry-Smith (CC-BY 3.0) and MakeHuman (CC0).
The mouth corners are a region whose two joints are the ends of a feature (``Region.ends``):
under the paper's rule (``--paper``: first and middle edit point) the same U pulls one corner to
the stroke's bottom -- the lopsided mouth the set-up avoids."""
import numpy as np
import pytest

from characters.expressions import expression_range
from core.events import StrokeSample
from core.posing import PAPER, PosingSession


def gesture(name, shape, n=40):
    x = np.linspace(0.1, 0.9, n)
    s = np.sin(np.pi * (x - 0.1) / 0.8)
    y = 0.9 - 0.8 * s if shape == "U" else 0.1 + 0.8 * s
    return [StrokeSample(t=i / 120, stroke=1, surface="canvas", character=name, canvas="mouth_corners",
                         x=float(a), y=float(b), phase="down" if i == 0 else "up" if i == n - 1 else "move")
            for i, (a, b) in enumerate(zip(x, y))]


def corners(session, shape):
    ch = session.character
    session.reset()
    for e in gesture(ch.name, shape):
        pose = session.apply(e)
    r, l = ch.region_joint_indices("mouth_corners")
    d = pose.positions - ch.rig.rest_positions
    return pose, d[r], d[l]


@pytest.mark.parametrize("shape", ["U", "arch"])
def test_a_u_smiles_and_an_arch_frowns_on_every_head(heads, shape):
    for ch in heads:
        pose, dr, dl = corners(PosingSession(ch), shape)
        sign = 1.0 if shape == "U" else -1.0
        rng = expression_range(ch, pose)
        assert sign * dr[1] > 0 and sign * dl[1] > 0, ch.name                 # both corners
        assert abs(dr[1] - dl[1]) <= 0.1 * max(abs(dr[1]), abs(dl[1])), ch.name   # alike
        assert dr[0] <= 1e-9 and dl[0] >= -1e-9, ch.name                      # neither pulled in
        assert rng["corners up" if shape == "U" else "corners down"] >= 4.0, (ch.name, rng)


def test_the_papers_rule_reads_the_same_u_as_left_end_bottom(default_character):
    pose, dr, dl = corners(PosingSession(default_character, PAPER), "U")
    assert dr[1] > 0 > dl[1]                 # one corner up, the other down to the U's bottom
    assert dl[0] < 0                         # and pulled in toward the middle


def test_ends_round_trips_through_the_setup_file_and_bad_values_name_the_field(tmp_path, default_character):
    import json

    from characters import CharacterFileError
    from characters.format import load_setup_file, setup_to_dict
    doc = setup_to_dict(default_character.setup)
    assert [r.get("ends", False) for r in doc["regions"]] == [r.name == "mouth_corners" for r in
                                                              default_character.setup.regions]
    path = tmp_path / "face.setup.json"
    path.write_text(json.dumps(doc))
    setup = load_setup_file(path)[0]
    assert [r.ends for r in setup.regions] == [r.ends for r in default_character.setup.regions]
    for k, bad in ((0, True), (9, "yes")):                       # brow_r has 3 joints; a string
        d = json.loads(json.dumps(doc))
        d["regions"][k]["ends"] = bad
        path.write_text(json.dumps(d))
        with pytest.raises(CharacterFileError) as e:
            load_setup_file(path)
        assert e.value.field == f"regions[{k}].ends"
