"""An exported animation loads in three.js: ``GLTFLoader`` under Node, run by ``tests/gltf/three_load.mjs``.

three.js (npm ``three``) is installed into ``tests/gltf/node_modules`` with the validator
(``npm install`` there; the fixture runs it when ``three`` is missing).
"""
import json
import subprocess

import numpy as np
import pytest

from characters.gltf_build import animation_positions, file_rig, joint_local_frames
from characters.gltf_build import animation_positions
from characters.gltf_export import export_positions
from tests.characters.test_gltf_export import GLTF_DIR, gltf_node, three_key_animation

FPS = 24


@pytest.fixture(scope="module")
def three_load():
    """``load(path, vertices=()) -> dict``: what three.js's GLTFLoader makes of a .glb."""
    node = gltf_node("three", "three.js loads the glTF files (tests/gltf)")

    def load(path, vertices=()):
        cmd = [node, str(GLTF_DIR / "three_load.mjs"), str(path)]
        if vertices:
            cmd += ["--vertices", ",".join(map(str, vertices))]
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)

    return load


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The default character with the three-key animation, exported at 24 fps, and what went in."""
    from characters import load_character
    character = load_character("default")
    anim, at_key = three_key_animation(character)
    path = export_positions(tmp_path_factory.mktemp("three") / "anim.glb", character,
                            *animation_positions(character, anim, FPS), animation_name="sketchx-animation")
    times, positions = animation_positions(character, anim, FPS)
    return character, path, times, positions, at_key


def test_three_js_loads_skinned_animation(exported, three_load):
    character, path, times, positions, at_key = exported
    rig = character.rig
    got = three_load(path)
    assert got["skinnedMeshes"] == 1
    assert got["bones"] == len(rig) == 29
    assert got["boneNames"] == list(rig.joint_names)
    assert got["clips"] == 1
    # a position track per joint, and a rotation track per joint the hinged jaw turns (the
    # lower lip it carries, the mouth corners that follow it)
    jaw = character.setup.hinges[0]
    turned = [n for n in rig.joint_names if n in ("jaw",) + jaw.carries + jaw.follows]
    assert got["tracks"] == 29 + len(turned) == 35
    assert got["trackNames"] == ([f"{name}.position" for name in rig.joint_names]
                                 + [f"{name}.quaternion" for name in turned])
    assert abs(got["duration"] - times[-1]) < 1e-6

    local, _ = joint_local_frames(character, file_rig(rig), positions)   # what the exporter writes
    assert sorted(got["positionTracks"]) == sorted(rig.joint_names)
    for j, name in enumerate(rig.joint_names):
        track = got["positionTracks"][name]
        assert track["times"] == len(times), name
        assert np.allclose(track["first"], local[0, j].astype(np.float32), rtol=0, atol=1e-7), name
        assert np.allclose(track["last"], local[-1, j].astype(np.float32), rtol=0, atol=1e-7), name
    moved = np.linalg.norm(local[-1] - local[0], axis=1)
    assert moved.max() > 1e-3                                      # the last frame is not the rest pose
    assert np.abs(positions[-1] - at_key[1.2]).max() < 1e-9        # and it is the last key's pose


def test_three_js_plays_the_clip_to_the_last_key(exported, three_load):
    """three.js's own evaluation (AnimationMixer, CPU skinning) lands on the exporter's last frame."""
    character, path, times, positions, _ = exported
    from .test_gltf_blender import linear_blend
    expected = linear_blend(character, positions[-1])             # four weights, the jaw turned
    moved = np.linalg.norm(expected - character.vertices, axis=1)
    sample = sorted(set(np.argsort(-moved)[:40].tolist()) | set(range(0, len(moved), 101)))
    assert moved[sample].max() > 1e-3                              # the sample includes moving vertices
    got = three_load(path, sample)
    heads = np.array([got["boneWorldAtEnd"][name] for name in character.rig.joint_names])
    assert np.abs(heads - positions[-1]).max() < 1e-6
    skinned = np.array(got["skinnedVerticesAtEnd"])
    assert skinned.shape == (len(sample), 3)
    assert np.abs(skinned - expected[sample]).max() < 1e-6
