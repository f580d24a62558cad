"""The MakeHuman base mesh and default rig (CC0, shared/assets/makehuman/LICENSE.ASSETS.md):
bone placement by VERTEX / CUBE / MEAN, and the face character built from its face bones."""
from __future__ import annotations

import json

import numpy as np
import pytest

from core.raycast import RayCaster
from characters import CharacterFileError
from characters.makehuman import (FACE_REGIONS, makehuman_face, place_bones, read_base_obj,
                                          read_rig_json)


@pytest.fixture(scope="module")
def mh_dir(shared_assets):
    return shared_assets / "makehuman"


@pytest.fixture(scope="module")
def base(mh_dir):
    return read_base_obj(mh_dir / "base.obj")


@pytest.fixture(scope="module")
def rig(mh_dir):
    return read_rig_json(mh_dir / "rig.default.json")


@pytest.fixture(scope="module")
def bones(base, rig):
    return place_bones(base, rig)


@pytest.fixture(scope="module")
def face(mh_dir):
    return makehuman_face(mh_dir)


def test_base_obj_groups(base):
    assert base.vertices.shape == (19158, 3)
    assert "body" in base.groups and "joint-l-eye" in base.groups
    assert sum(1 for g in base.groups if g.startswith("joint-")) > 100


def test_every_bone_is_placed_by_its_strategy(base, rig, bones):
    assert len(bones) == len(rig) == 163
    seen = set()
    for name, bone in rig.items():
        for end, k in (("head", 0), ("tail", 1)):
            spec, got = bone[end], bones[name][k]
            seen.add(spec["strategy"])
            if spec["strategy"] == "VERTEX":
                expect = base.vertices[spec["vertex_index"]]
            elif spec["strategy"] == "CUBE":
                expect = base.vertices[np.unique(base.groups[spec["cube_name"]])].mean(axis=0)
            else:
                expect = base.vertices[spec["vertex_indices"]].mean(axis=0)
            np.testing.assert_allclose(got, expect, err_msg=f"{name}.{end}")
    assert seen == {"VERTEX", "CUBE", "MEAN"}


def test_placed_skeleton_matches_the_blender_frame_up_to_a_similarity(rig, bones):
    """default_position is Blender's frame (Z up, metres) on another body shape: after the best
    rotation + scale + shift, every bone end is within a few percent of the figure's height."""
    P = np.array([bones[n][k] for n in rig for k in (0, 1)])
    D = np.array([rig[n][e]["default_position"] for n in rig for e in ("head", "tail")])
    A, B = P - P.mean(axis=0), D - D.mean(axis=0)
    U, S, Vt = np.linalg.svd(B.T @ A)
    R = U @ Vt
    scale = S.sum() / (A ** 2).sum()
    resid = np.linalg.norm(B - scale * A @ R.T, axis=1)
    height = np.ptp(D, axis=0).max()
    assert np.linalg.det(R) > 0
    assert np.median(resid) < 0.03 * height and resid.max() < 0.05 * height
    np.testing.assert_allclose(R @ [0, 1, 0], [0, 0, 1], atol=0.05)     # our Y up is Blender's Z up


def test_face_character_regions_and_joints(face, default_character):
    assert [r.name for r in face.setup.regions] == [r.name for r in default_character.setup.regions]
    assert [c.name for c in face.setup.canvases] == [c.name for c in default_character.setup.canvases]
    p = dict(zip(face.rig.joint_names, face.rig.rest_positions))
    for r in face.setup.regions:
        xs = [p[j][0] for j in r.joints]
        assert xs == sorted(xs), r.name
        assert r.joints == tuple(b for b, _ in FACE_REGIONS[r.name])
    assert face.rig.joint_names[0] == "head" and face.rig.parents[0] == -1
    # brows above lids above the nose above the lips above the jaw
    y = lambda region: np.mean([p[j][1] for j in face.setup.region(region).joints])  # noqa: E731
    order = ["brow_r", "lid_r", "nose", "lip_upper", "lip_lower", "jaw"]
    assert [y(r) for r in order] == sorted((y(r) for r in order), reverse=True)


def test_face_mesh_is_the_body_skin_above_the_neck(face, base):
    assert len(face.vertices) < len(base.vertices)
    assert face.vertices[:, 1].min() > face.metadata["neck_cut_y"]
    caster = RayCaster(face.vertices, face.faces)
    on = face.rig.rest_positions[1:]
    assert np.linalg.norm(caster.nearest(on)[0] - on, axis=1).max() < 1e-6 * face.scale
    np.testing.assert_allclose(np.asarray(face.weights.sum(axis=1)).ravel(), 1.0, atol=1e-9)


def test_a_pose_from_the_default_lands_in_the_makehuman_face(face, default_character):
    from core.posing import PosingSession

    src = PosingSession(default_character)
    regions = {r.name: {"surface": "canvas", "canvas": r.name,
                        "edit_points": [[0.2, 0.8], [0.5, 0.6], [0.8, 0.3]]} for r in default_character.setup.regions}
    src.load_state({"version": 1, "regions": regions})
    dst = PosingSession(face)
    dst.load_state(src.state())
    pos = dst.positions
    assert np.linalg.norm(pos - face.rig.rest_positions, axis=1).max() > 0
    for r in face.setup.regions:
        box = dst.deformation_space(r.name)
        idx = face.region_joint_indices(r.name)
        tol = 1e-9 * face.scale
        assert (pos[idx, :2] >= box[0][:2] - tol).all() and (pos[idx, :2] <= box[1][:2] + tol).all(), r.name


def test_bad_rig_json_names_the_bone(tmp_path, base, rig):
    broken = json.loads(json.dumps(rig))
    broken["jaw"]["tail"] = {"strategy": "CUBE", "cube_name": "joint-nowhere"}
    with pytest.raises(CharacterFileError) as e:
        place_bones(base, broken, "rig.json")
    assert e.value.field == "jaw.tail.cube_name" and "joint-nowhere" in e.value.problem
    broken["jaw"]["tail"] = {"strategy": "VERTEX", "vertex_index": 10 ** 6}
    with pytest.raises(CharacterFileError, match="out of range"):
        place_bones(base, broken, "rig.json")
    broken["jaw"]["tail"] = {"strategy": "SPIRAL"}
    with pytest.raises(CharacterFileError, match="unknown strategy"):
        place_bones(base, broken, "rig.json")
