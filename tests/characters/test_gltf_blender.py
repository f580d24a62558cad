"""An exported animation loads in Blender: the glTF importer of ``bpy`` (Blender as a Python module).

``bpy`` exists for Python 3.11 only and pins numpy < 2, so it lives in an environment of its own
(the ``blender_python`` fixture: ``.cache/blender-venv``, made on first use) and Blender runs in
a process of its own (``tests/gltf/blender_load.py``): neither its numpy nor its process-global
state touch the project's environment. Without any Python 3.11 the tests are skipped.
Blender's importer turns glTF's Y-up into Z-up: glTF (x, y, z) is Blender (x, -z, y).

Blender's bones have no scale at rest: its importer re-skins a mesh whose joints are scaled into
a scale-free rest and then blends vertices shared by a scaled joint and another one wrongly, so
the exporter leaves rest scales out of the file (``characters.gltf_build.file_rig``); the scaled-rig
tests below are the regression tests for that.
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.character import Character, Rig
from characters.gltf_build import animation_positions
from characters.gltf_export import export_positions
from characters.gltf_build import animation_positions, skin_influences
from characters.gltf_import import read_joint_tracks
from tests.characters.test_gltf_export import (GLTF_DIR, assert_valid, gltf_data, gltf_validator,  # noqa: F401
                                            skinned_vertices, small_character, three_key_animation, wobble)

FPS = 24
BPY_PYTHON = (3, 11)
ROOT = Path(__file__).resolve().parents[2]
BLENDER_VENV = ROOT / ".cache" / "blender-venv"


def _python_311():
    """A Python 3.11 interpreter (bpy's wheels are cp311), or None."""
    if sys.version_info[:2] == BPY_PYTHON:
        return sys.executable
    return shutil.which("python3.11")


@pytest.fixture(scope="session")
def blender_python():
    """An interpreter that can ``import bpy``.

    bpy pins numpy < 2, so it does not go into the project's own environment: it gets a venv
    of its own, ``.cache/blender-venv`` (made once, ~20 s, reused), unless
    ``SKETCHX_BLENDER_PYTHON`` names one. Skipped only when no Python 3.11 exists here.
    """
    given = os.environ.get("SKETCHX_BLENDER_PYTHON")
    if given:
        return given
    py = BLENDER_VENV / "bin" / "python"
    check = [str(py), "-c", "import bpy"]
    if py.exists() and subprocess.run(check, capture_output=True, timeout=300).returncode == 0:
        return str(py)
    base = _python_311()
    if base is None:
        pytest.skip("bpy (Blender as a Python module) needs Python 3.11 (its wheels are cp311); none found")
    subprocess.run([base, "-m", "venv", "--clear", str(BLENDER_VENV)], check=True, timeout=300)
    r = subprocess.run([str(py), "-m", "pip", "install", "-q", "bpy"], capture_output=True, text=True,
                       timeout=1800)
    if r.returncode != 0:
        pytest.fail(f"pip install bpy into {BLENDER_VENV} failed: {r.stderr[-2000:]}")
    return str(py)


def to_blender(points):
    """glTF Y-up world coordinates -> Blender Z-up: (x, y, z) -> (x, -z, y)."""
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., 0], -p[..., 2], p[..., 1]], axis=-1)


def blender_load(python, path, vertices_out):
    """Run ``tests/gltf/blender_load.py`` on ``path`` in a process of its own (``python``:
    the :func:`blender_python` interpreter).

    Returns (report dict, {"rest": (V, 3), "posed": (V, 3)} Blender-space vertices)."""
    folder = Path(vertices_out).parent
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(folder / "blender-user"))   # not ~/.config/blender
    out = subprocess.run([python, str(GLTF_DIR / "blender_load.py"), str(path),
                          "--vertices-out", str(vertices_out)],
                         capture_output=True, text=True, timeout=300, cwd=folder, env=env)
    assert out.returncode == 0, out.stderr[-4000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])    # Blender logs to stdout before it
    with np.load(vertices_out) as data:
        return report, {k: data[k] for k in data.files}


def linear_blend(character, positions):
    """(V, 3): the mesh skinned with the four kept weights onto joint world positions (J, 3),
    hinged joints (the default head's jaw) turned as the export turns them."""
    import scipy.sparse

    from core.hinge import hinge_rotations
    from core.skinning import skin
    joints, weights = skin_influences(character.weights)
    rows = np.repeat(np.arange(len(joints)), joints.shape[1])
    kept = scipy.sparse.csr_matrix((weights.astype(np.float64).reshape(-1), (rows, joints.reshape(-1))),
                                   shape=character.weights.shape)
    four = Character(character.name, character.vertices, character.faces, character.rig, kept, character.setup)
    return skin(four, positions, hinge_rotations(character, positions))


@pytest.fixture(scope="module")
def blender_import(tmp_path_factory, blender_python):
    """The default character's three-key animation exported at 24 fps, imported by Blender.

    Returns (character, times, positions, report, vertices): what went in, the JSON report of
    ``blender_load.py`` and its ``rest``/``posed`` vertex arrays.
    """
    from characters import load_character
    character = load_character("default")
    anim, _ = three_key_animation(character)
    folder = tmp_path_factory.mktemp("blender")
    path = export_positions(folder / "anim.glb", character, *animation_positions(character, anim, FPS),
                            animation_name="sketchx-animation")
    times, positions = animation_positions(character, anim, FPS)
    report, vertices = blender_load(blender_python, path, folder / "vertices.npz")
    return character, times, positions, report, vertices


def test_blender_imports_a_skinned_armature(blender_import):
    character, _, _, report, vertices = blender_import
    names = list(character.rig.joint_names)
    assert report["armatures"] == 1
    assert report["bones"] == len(names) == 29
    assert sorted(report["bone_names"]) == sorted(names)
    assert report["meshes"] == 1 and report["skinned_meshes"] == 1    # an Armature modifier on the armature
    assert len(report["vertex_groups"]) == 29 and sorted(report["vertex_groups"]) == sorted(names)
    assert np.abs(vertices["rest"] - to_blender(character.vertices)).max() < 1e-6


def test_blender_imports_the_action(blender_import):
    character, times, _, report, _ = blender_import
    assert report["actions"] == 1
    curves = report["fcurves"]
    location = {(path, index): keys for path, index, keys in curves if path.endswith(".location")}
    expected = {(f'pose.bones["{name}"].location', i) for name in character.rig.joint_names for i in range(3)}
    assert set(location) == expected                                   # translation curves for every bone
    assert set(location.values()) == {len(times)}
    assert report["frame_range"][0] == pytest.approx(0.0, abs=1e-6)
    assert report["frame_range"][1] == pytest.approx(times[-1] * report["fps"], abs=1e-4)


def test_blender_evaluates_the_last_frame(blender_import):
    """Bone heads and the skinned mesh at the last frame are the exporter's, in Blender's axes."""
    character, _, positions, report, vertices = blender_import
    names = character.rig.joint_names
    heads = np.array([report["bone_heads"][name] for name in names])
    assert np.abs(heads - to_blender(positions[-1])).max() < 1e-6          # float32 in the file
    moved = np.linalg.norm(positions[-1] - character.rig.rest_positions, axis=1)
    assert moved.max() > 1e-3                                          # the last frame is not the rest pose

    expected = linear_blend(character, positions[-1])
    assert vertices["posed"].shape == expected.shape
    assert np.abs(vertices["posed"] - to_blender(expected)).max() < 1e-6
    assert np.abs(expected - character.vertices).max() > 1e-3


def scaled_rig_character(kind):
    """``leaf``: the small test head, whose chin joint is scaled 1.5 (and rotated) relative to the
    jaw; ``root``: a centimetre rig, every rest transform scaled 0.01 and no joint scaled
    relative to its parent."""
    c = small_character(f"scaled-{kind}")
    rest = c.rig.rest_world.copy()
    if kind == "root":
        rest[6, :3, :3] /= 1.5
        rest[:, :3, :3] *= 0.01
    return Character(c.name, c.vertices, c.faces, Rig(c.rig.joint_names, c.rig.parents, rest), c.weights, c.setup)


def test_scaled_rest_is_left_out_of_the_file(tmp_path, gltf_validator):
    """The file's joints carry the rest rotations but no scale; positions and skinning are unchanged."""
    for kind in ("leaf", "root"):
        c = scaled_rig_character(kind)
        times = np.array([0.0, 0.5, 1.0])
        pos = wobble(c, times)
        path = export_positions(tmp_path / f"{kind}.glb", c, times, pos)
        assert_valid(gltf_validator(path))
        gltf, _ = gltf_data(path)
        joints = gltf.nodes[:len(c.rig)]
        assert all(n.scale is None for n in joints), kind
        assert joints[5].rotation is not None and joints[6].rotation is not None, kind   # rotations kept
        tracks = read_joint_tracks(path)
        assert np.abs(tracks.positions - pos).max() < 1e-6, kind
        assert np.abs(tracks.node_positions - c.rig.rest_positions).max() < 1e-7, kind
        for f in range(len(times)):
            assert np.abs(skinned_vertices(path, f) - linear_blend(c, pos[f])).max() < 1e-6, kind


@pytest.mark.parametrize("kind", ["leaf", "root"])
def test_blender_skins_a_scaled_rig_like_the_file(tmp_path, kind, blender_python):
    """Regression: with the rest scales in the file, Blender's rest mesh came out scaled about the
    chin (leaf: 14 mm off; root: 100 times the size) and the animated mesh wrong by as much as
    the animation moved it (leaf: 3 mm of 3.4 mm)."""
    c = scaled_rig_character(kind)
    times = np.array([0.0, 0.5, 1.0])
    pos = wobble(c, times)
    path = export_positions(tmp_path / "scaled.glb", c, times, pos)
    report, vertices = blender_load(blender_python, path, tmp_path / "vertices.npz")
    assert report["bones"] == len(c.rig) and report["skinned_meshes"] == 1
    heads = np.array([report["bone_heads"][name] for name in c.rig.joint_names])
    assert np.abs(heads - to_blender(pos[-1])).max() < 1e-6
    assert np.abs(vertices["rest"] - to_blender(c.vertices)).max() < 1e-6
    expected = linear_blend(c, pos[-1])
    assert np.abs(expected - c.vertices).max() > 1e-3
    assert np.abs(vertices["posed"] - to_blender(expected)).max() < 1e-6
