"""Faces on body rigs (characters/bodyrig.py) through ``sketchx character init``: every body in
the shared assets gets a working face or a clear refusal.

Assets: CesiumMan.glb (CC-BY 4.0, Cesium), Fox.glb (CC0 mesh / CC-BY 4.0 rig, PixelMannen /
tomkranis), RiggedSimple.glb (CC-BY 4.0, Cesium), MakeHuman base.obj (CC0).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from characters import load_character
from characters.bodyrig import find_head_joint, name_words, split_head_weights
from characters.gltf_import import read_gltf_skin
from core.events import event_from_dict
from recordings.session import play
from sketchx.cli import main
from sketchx.demo_session import DEMO_SESSION, load_demo_events


def _init(capsys, mesh, out):
    rc = main(["character", "init", str(mesh), "--out", str(out)])
    cap = capsys.readouterr()
    return rc, cap.out + cap.err


@pytest.mark.parametrize("asset, words", [
    ("CesiumMan.glb", ["Skeleton_neck_joint_2", "no nose on the head's midline", "--joints"]),
    ("Fox.glb", ["b_Head_05", "muzzle", "--joints"]),
    ("RiggedSimple.glb", ["no head found", "Mixamo", "VRM", "Bone, Bone.001"]),
])
def test_a_body_without_a_human_face_is_refused_by_name(capsys, tmp_path, shared_assets, asset, words):
    rc, text = _init(capsys, shared_assets / "gltf-skins" / asset, tmp_path)
    assert rc != 0
    for w in words:
        assert w in text, text
    assert not list(tmp_path.iterdir())          # nothing written


def test_head_joints_are_found_by_the_conventions():
    for names, parents, head in [
        (["mixamorig:Hips", "mixamorig:Neck", "mixamorig:Head", "mixamorig:HeadTop_End"], [-1, 0, 1, 2], 2),
        (["J_Bip_C_Hips", "J_Bip_C_Neck", "J_Bip_C_Head"], [-1, 0, 1], 2),
        (["root", "neck01", "neck02", "arm"], [-1, 0, 1, 0], 2),
    ]:
        import scipy.sparse
        w = scipy.sparse.csr_matrix(np.eye(len(names)))
        assert find_head_joint(names, np.array(parents), w).index == head
    assert name_words("mixamorig:HeadTop_End") == ["mixamorig", "head", "top", "end"]


def test_split_head_weights_keeps_every_other_weight():
    import scipy.sparse
    w = scipy.sparse.csr_matrix(np.array([[1.0, 0.0], [0.25, 0.75], [0.0, 1.0]]))
    face = scipy.sparse.csr_matrix(np.array([[0.5, 0.5, 0.0], [0.2, 0.3, 0.5]]))   # vertices 1, 2
    out = split_head_weights(w, np.array([1, 2]), face, head=1, added=2).toarray()
    assert np.allclose(out.sum(axis=1), 1.0)
    assert np.allclose(out[0], [1.0, 0.0, 0.0, 0.0])
    assert np.allclose(out[1], [0.25, 0.375, 0.375, 0.0])
    assert np.allclose(out[2], [0.0, 0.2, 0.3, 0.5])


@pytest.fixture(scope="module")
def makehuman_body(tmp_path_factory, shared_assets):
    out = tmp_path_factory.mktemp("mh-body")
    assert main(["character", "init", str(shared_assets / "makehuman" / "base.obj"), "--out", str(out)]) == 0
    return load_character(out / "base.character.json")


def test_the_makehuman_body_gets_a_face_the_demo_session_moves(makehuman_body):
    c = makehuman_body
    assert [r.name for r in c.setup.regions] == [r.name for r in load_character("default").setup.regions]
    events = [(e["t"], event_from_dict(e)) for e in load_demo_events()]
    take = play(events, c, drawn_on=load_character("default"))
    assert take.result.poses > 100 and take.result.rejected == 0 and take.note is None
    moved = np.linalg.norm(take.positions[-1] - c.rig.rest_positions, axis=1) > 1e-9
    assert moved.sum() >= 20                                      # face joints, not the root
    assert not moved[c.rig.index("head")]
    # the face sits on the head: every face joint in the top seventh of the body
    y = c.vertices[:, 1]
    assert np.all(c.rig.rest_positions[1:, 1] > y.max() - np.ptp(y) / 7)
    # below the head nothing moves: those vertices hang on the root alone
    low = np.flatnonzero(y < y.max() - np.ptp(y) / 7)
    w = c.weights[low]
    assert np.allclose(w[:, 0].toarray(), 1.0)


def test_strict_replay_of_a_session_with_no_shared_region_fails(capsys, tmp_path, shared_assets):
    """A body whose regions are body bones (an old manifest): the demo session shares no region
    with it, which is an error (not "0 poses" and exit 0)."""
    rc, _ = _init(capsys, shared_assets / "gltf-skins" / "CesiumMan.glb", tmp_path)
    assert rc != 0
    from characters.autorig import propose_setup
    from characters.format import dumps, setup_to_dict
    s = read_gltf_skin(shared_assets / "gltf-skins" / "CesiumMan.glb")
    setup = propose_setup(s.joint_names, s.parents, s.rest_world[:, :3, 3], name="cm-setup")
    (tmp_path / "cm-setup.setup.json").write_text(dumps(setup_to_dict(setup)))
    (tmp_path / "cm.character.json").write_text(json.dumps({
        "format": "sketchx-character", "version": 1, "name": "cm",
        "mesh": {"path": str(shared_assets / "gltf-skins" / "CesiumMan.glb")}, "metres_per_unit": 1.0,
        "rig": {"from": "skin"}, "weights": {"from": "skin"}, "setup": "cm-setup.setup.json"}))
    rc = main(["replay", str(DEMO_SESSION), "--character", str(tmp_path / "cm.character.json"),
               "--out", str(tmp_path / "p.jsonl"), "--strict"])
    err = capsys.readouterr().err
    assert rc != 0
    assert "shares no region" in err and "--map" in err


def test_a_session_naming_no_character_says_it_is_taken_as_drawn_on_default(capsys, makehuman_body, tmp_path):
    """The bundled demo session's events name no character: played onto another character the
    command says it takes them as drawn on 'default' (and how to say otherwise)."""
    rc = main(["replay", str(DEMO_SESSION), "--character", str(makehuman_body.metadata["files"]["manifest"]),
               "--out", str(tmp_path / "p.jsonl"), "--strict"])
    err = capsys.readouterr().err
    assert rc == 0
    assert "468 events name no character: taken as drawn on 'default'" in err and "--drawn-on" in err


def test_a_skin_with_face_bones_gets_regions_from_them(tmp_path, capsys, default_character):
    """A skinned glTF whose head already has face bones (the default head as the project's
    export writes it): the regions come from those bones, named as the default's, and the
    demo session poses it."""
    from characters.gltf_export import export_positions
    glb = export_positions(tmp_path / "head.glb", default_character, [0.0], default_character.rig.rest_positions[None])
    rc, text = _init(capsys, glb, tmp_path / "out")
    assert rc == 0 and "the 28 face bones under 'head' kept" in text
    c = load_character(tmp_path / "out" / "head.character.json")
    assert [r.name for r in c.setup.regions] == [r.name for r in default_character.setup.regions]
    assert [r.joints for r in c.setup.regions] == [r.joints for r in default_character.setup.regions]
    take = play([(e["t"], event_from_dict(e)) for e in load_demo_events()], c, drawn_on=default_character)
    assert take.result.poses > 100 and take.note is None
