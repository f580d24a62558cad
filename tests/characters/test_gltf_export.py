"""Skinned glTF export: validated by the Khronos glTF validator, re-read with pygltflib and trimesh.

The validator is the npm package ``gltf-validator``, installed into ``tests/gltf/node_modules``
(``npm install`` there; the fixture runs it when the folder is missing).
"""
import json
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest
import scipy.sparse
import trimesh
from scipy.spatial.transform import Rotation

from core.character import Canvas, Character, Region, Rig, Setup
from characters.gltf_build import (ExportError, build_gltf, local_translations, rest_local_trs,
                                    skin_influences)
from characters.gltf_import import GltfDocument, local_matrix, read_joint_tracks
from characters.gltf_export import export_positions
from tests.conftest import require_tools

GLTF_DIR = Path(__file__).resolve().parents[1] / "gltf"


def small_character(name="small", extra_joints=0):
    """An icosphere head with a 7-joint rig (a 2-deep chain, rotated and scaled rest transforms)
    and Gaussian skin weights; regions brow_r, brow_l (2 joints each, by increasing X) and jaw."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    names = ["head", "brow_r_outer", "brow_r_inner", "brow_l_inner", "brow_l_outer", "jaw", "chin"]
    parents = [-1, 0, 0, 0, 0, 0, 5]
    pos = [[0, 0, 0], [-0.06, 0.05, 0.07], [-0.02, 0.055, 0.09], [0.02, 0.055, 0.09],
           [0.06, 0.05, 0.07], [0, -0.03, 0.02], [0, -0.08, 0.06]]
    for k in range(extra_joints):                                   # a ring of extra joints
        a = 2 * np.pi * k / max(extra_joints, 1)
        names.append(f"extra{k}")
        parents.append(0)
        pos.append([0.09 * np.cos(a), -0.01, 0.09 * np.sin(a)])
    pos = np.array(pos, dtype=np.float64)
    rest = np.tile(np.eye(4), (len(names), 1, 1))
    rest[:, :3, 3] = pos
    rest[5, :3, :3] = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    rest[6, :3, :3] = Rotation.from_euler("xy", [10, -20], degrees=True).as_matrix() * 1.5
    rig = Rig(tuple(names), np.array(parents), rest)
    dist = np.linalg.norm(mesh.vertices[:, None] - pos[None], axis=2)
    w = np.exp(-(dist / 0.04) ** 2)
    w[:, 0] += 1e-3
    w /= w.sum(axis=1, keepdims=True)
    w[w < 1e-3] = 0.0
    w /= w.sum(axis=1, keepdims=True)
    setup = Setup("small-setup",
                  (Region("brow_r", names[1:3], [0.01] * 3), Region("brow_l", names[3:5], [0.01] * 3),
                   Region("jaw", ("jaw", "chin"), [0.02] * 3)),
                  (Canvas("brow_r", "brow_r", (0, .6, .5, 1)), Canvas("brow_l", "brow_l", (.5, .6, 1, 1)),
                   Canvas("jaw", "jaw", (.2, 0, .8, .4))))
    return Character(name, mesh.vertices, mesh.faces, rig, scipy.sparse.csr_matrix(w), setup)


def gltf_node(package: str, why: str) -> str:
    """``node``, with tests/gltf's npm packages installed (``package`` among them) on first use."""
    node, npm = require_tools("node", "npm", why=why)
    if not (GLTF_DIR / "node_modules" / package).is_dir():
        subprocess.run([npm, "install", "--no-audit", "--no-fund"], cwd=GLTF_DIR, check=True,
                       capture_output=True, timeout=240)
    return node


@pytest.fixture(scope="session")
def gltf_validator():
    """``validate(path) -> report`` with the Khronos validator (npm ``gltf-validator``)."""
    node = gltf_node("gltf-validator", "the Khronos glTF validator runs on Node (tests/gltf)")

    def validate(*paths):
        out = subprocess.run([node, str(GLTF_DIR / "validate.mjs"), *map(str, paths)], capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        reports = json.loads(out.stdout)
        return reports[str(paths[0])] if len(paths) == 1 else reports

    return validate


def assert_valid(report):
    errors = [m for m in report["issues"]["messages"] if m["severity"] == 0]
    assert report["issues"]["numErrors"] == 0, json.dumps(errors, indent=1)[:4000]


def wobble(character, times):
    """(F, J, 3) positions: every joint but the root moves on its own path."""
    rest = character.rig.rest_positions
    J = len(rest)
    phase = np.arange(J)[None, :, None] * np.array([0.3, 0.7, 1.1])
    move = 0.01 * np.sin(6 * np.asarray(times)[:, None, None] + phase)
    move[:, 0] = 0.0
    return rest[None] + move


def compose_world(rig, translations):
    """World transforms from rest rotations/scales and the given local translations (J, 3)."""
    _, quat, scale = rest_local_trs(rig)
    local = np.tile(np.eye(4), (len(rig), 1, 1))
    local[:, :3, :3] = Rotation.from_quat(quat).as_matrix() * scale[:, None, :]
    local[:, :3, 3] = translations
    world = np.zeros_like(local)
    done = [False] * len(rig)

    def get(j):
        if not done[j]:
            p = rig.parents[j]
            world[j] = local[j] if p < 0 else get(p) @ local[j]
            done[j] = True
        return world[j]

    for j in range(len(rig)):
        get(j)
    return world


def test_rest_trs_reproduces_rest_world():
    rig = small_character().rig
    t, _, scale = rest_local_trs(rig)
    assert np.allclose(compose_world(rig, t), rig.rest_world, atol=1e-12)
    assert np.allclose(scale[6], 1.5)


def test_local_translations_reproduce_world_positions():
    c = small_character()
    pos = wobble(c, np.linspace(0, 1, 5))
    local = local_translations(c.rig, pos)
    for f in range(len(pos)):
        world = compose_world(c.rig, local[f])
        assert np.allclose(world[:, :3, 3], pos[f], atol=1e-12)
        assert np.allclose(world[:, :3, :3], c.rig.rest_world[:, :3, :3], atol=1e-12)   # rotations kept
    assert np.allclose(local_translations(c.rig, pos[0]), local[0])


def test_shear_is_refused():
    c = small_character()
    rest = c.rig.rest_world.copy()
    rest[1, 0, 1] = 0.5
    rig = Rig(c.rig.joint_names, c.rig.parents, rest)
    with pytest.raises(ExportError, match="brow_r_outer.*shear"):
        rest_local_trs(rig)


def test_skin_influences_top4_renormalised():
    w = np.array([[0.4, 0.1, 0.2, 0.05, 0.25, 0.0],
                  [0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
                  [0.0, 0.5, 0.0, 0.0, 0.0, 0.5]])
    joints, values = skin_influences(scipy.sparse.csr_matrix(w))
    assert joints[0].tolist() == [0, 4, 2, 1]
    assert np.allclose(values[0], np.array([0.4, 0.25, 0.2, 0.1]) / 0.95, atol=1e-7)
    assert joints[1].tolist() == [2, 0, 0, 0] and values[1].tolist() == [1.0, 0.0, 0.0, 0.0]
    assert sorted(joints[2, :2].tolist()) == [1, 5] and values[2, 2:].tolist() == [0.0, 0.0]
    assert values.dtype == np.float32
    assert np.all(values.sum(axis=1, dtype=np.float32) == np.float32(1.0))
    j2, v2 = skin_influences(scipy.sparse.csr_matrix([[0.3, 0.7]]))           # fewer joints than 4
    assert j2.tolist() == [[1, 0, 0, 0]] and np.allclose(v2, [[0.7, 0.3, 0, 0]])


def gltf_data(path):
    """(the loaded glTF, accessor index -> array), read by the project's one glTF reader."""
    doc = GltfDocument(path)
    return doc.gltf, doc.accessor


def skinned_vertices(path, frame):
    """The mesh as a glTF viewer skins it at animation frame ``frame`` (from the file alone)."""
    gltf, acc = gltf_data(path)
    prim = gltf.meshes[0].primitives[0]
    v = acc(prim.attributes.POSITION).astype(np.float64)
    joints = acc(prim.attributes.JOINTS_0).astype(np.int64)
    weights = acc(prim.attributes.WEIGHTS_0).astype(np.float64)
    ibm = acc(gltf.skins[0].inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    # joint world matrices at the frame: rotation/scale from the nodes, translation from the tracks
    parent = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}
    anim = gltf.animations[0]
    local_t = {ch.target.node: acc(anim.samplers[ch.sampler].output)[frame] for ch in anim.channels}

    def world(i):
        m = local_matrix(gltf.nodes[i], local_t.get(i))
        return m if i not in parent else world(parent[i]) @ m

    mats = np.array([world(j) @ ibm[k] for k, j in enumerate(gltf.skins[0].joints)])
    vh = np.c_[v, np.ones(len(v))]
    out = np.zeros_like(v)
    for k in range(joints.shape[1]):
        out += weights[:, k:k + 1] * np.einsum("vij,vj->vi", mats[joints[:, k]], vh)[:, :3]
    return out


def test_export_validates_and_reads_back(tmp_path, gltf_validator):
    c = small_character()
    times = np.linspace(0.0, 2.0, 21)
    pos = wobble(c, times)
    path = export_positions(tmp_path / "wobble.glb", c, times, pos)
    assert_valid(gltf_validator(path))

    tracks = read_joint_tracks(path)
    assert tracks.joint_names == c.rig.joint_names
    assert tracks.channels == len(c.rig)
    assert np.allclose(tracks.times, times, atol=1e-6)
    assert np.abs(tracks.positions - pos).max() < 1e-6            # float32 in the file
    assert np.abs(tracks.node_positions - c.rig.rest_positions).max() < 1e-7

    gltf, acc = gltf_data(path)
    prim = gltf.meshes[0].primitives[0]
    assert gltf.accessors[prim.attributes.JOINTS_0].componentType == pygltflib.UNSIGNED_BYTE
    assert gltf.accessors[prim.attributes.WEIGHTS_0].componentType == pygltflib.FLOAT
    assert len(acc(prim.indices)) == 3 * len(c.faces)
    normals = acc(prim.attributes.NORMAL)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-6)
    sampler = gltf.animations[0].samplers[0]
    assert sampler.interpolation == "LINEAR"
    assert gltf.accessors[sampler.input].min == [0.0] and gltf.accessors[sampler.input].max == [2.0]
    assert [n.name for n in gltf.nodes[:len(c.rig)]] == list(c.rig.joint_names)
    assert gltf.nodes[0].children == [1, 2, 3, 4, 5] and gltf.nodes[5].children == [6]

    loaded = trimesh.load(path, force="mesh", process=False)      # a generic reader sees the rest mesh
    assert loaded.vertices.shape == c.vertices.shape
    assert np.allclose(loaded.vertices, c.vertices, atol=1e-6)


def test_skinning_in_the_file_matches_linear_blend_of_translations(tmp_path):
    """A viewer's skinning (joint world @ inverse bind) gives rest + sum w (x_j - r_j)."""
    c = small_character()
    times = np.array([0.0, 0.5, 1.0])
    pos = wobble(c, times)
    path = export_positions(tmp_path / "w.glb", c, times, pos)
    joints, weights = skin_influences(c.weights)
    for f in range(len(times)):
        expected = c.vertices + np.einsum("vk,vkc->vc", weights.astype(np.float64),
                                          (pos[f] - c.rig.rest_positions)[joints])
        assert np.abs(skinned_vertices(path, f) - expected).max() < 1e-6


def test_many_joints_use_unsigned_short(tmp_path, gltf_validator):
    c = small_character("many", extra_joints=300)
    times = np.array([0.0, 1.0])
    path = export_positions(tmp_path / "many.glb", c, times, wobble(c, times))
    assert_valid(gltf_validator(path))
    gltf, _ = gltf_data(path)
    prim = gltf.meshes[0].primitives[0]
    assert gltf.accessors[prim.attributes.JOINTS_0].componentType == pygltflib.UNSIGNED_SHORT
    assert len(gltf.animations[0].channels) == 307


def test_single_frame_with_posed_nodes(tmp_path, gltf_validator):
    c = small_character()
    pos = wobble(c, [0.3])
    path = export_positions(tmp_path / "one.glb", c, [0.0], pos, node_positions=pos[0])
    assert_valid(gltf_validator(path))
    tracks = read_joint_tracks(path)
    assert np.abs(tracks.node_positions - pos[0]).max() < 1e-7
    assert np.abs(tracks.positions[0] - pos[0]).max() < 1e-6


@pytest.mark.parametrize("times, fix, match", [
    ([0.0, 0.0], None, "strictly increasing"),
    ([1.0, 0.5], None, "strictly increasing"),
    ([-1.0, 0.5], None, ">= 0"),
    ([0.0, 1.0], "nan", "finite"),
    ([0.0, 1.0], "shape", "expected"),
])
def test_bad_frames_refused(tmp_path, times, fix, match):
    c = small_character()
    pos = wobble(c, times)
    if fix == "nan":
        pos[1, 2, 0] = np.nan
    if fix == "shape":
        pos = pos[:, :3]
    with pytest.raises(ExportError, match=match):
        build_gltf(c, times, pos)
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------ end to end on the default character
@pytest.fixture(scope="module")
def default_head():
    from characters import load_character
    return load_character("default")


def three_key_animation(character, interpolation="linear"):
    """Keys set in a session: rest at 0 s, brows raised at 0.5 s, brows lowered and jaw open at 1.2 s.
    Returns the animation and the joint positions the session had at each key."""
    from core.animation import Animation
    from core.events import Command
    from core.posing import PosingSession
    from tests.characters.test_posefile import canvas_stroke, run
    s = PosingSession(character)
    canvas = {c.region: c.name for c in reversed(character.setup.canvases)}
    x = np.linspace(0.05, 0.95, 11)
    at_key = {}
    s.apply(Command(t=0, command="set_key", args={"time": 0.0}))
    at_key[0.0] = s.positions
    for k, region in enumerate(("brow_l", "brow_r")):
        run(s, canvas_stroke(canvas[region], x, 0.6 + 0.3 * np.sin(x * np.pi), stroke=k + 1))
    s.apply(Command(t=1, command="set_key", args={"time": 0.5}))
    at_key[0.5] = s.positions
    for k, region in enumerate(("brow_l", "brow_r", "jaw")):
        run(s, canvas_stroke(canvas[region], x, 0.4 - 0.3 * np.sin(x * np.pi), stroke=k + 10))
    s.apply(Command(t=2, command="set_key", args={"time": 1.2}))
    at_key[1.2] = s.positions
    return Animation.from_session_keys(s.keys, fps=30, interpolation=interpolation), at_key


@pytest.mark.parametrize("interpolation", ["linear", "smooth"])
def test_three_key_animation_exports_validates_and_reads_back(tmp_path, default_head, gltf_validator, interpolation):
    from characters.gltf_build import animation_positions
    from characters.gltf_export import export_positions
    from characters.posefile import read_animation, write_animation
    anim, at_key = three_key_animation(default_head, interpolation)
    anim_path = write_animation(tmp_path / "three.anim.json", anim, character=default_head)
    anim = read_animation(anim_path).animation
    path = export_positions(tmp_path / "three.glb", default_head, *animation_positions(default_head, anim, 24),
                            animation_name="sketchx-animation")
    assert_valid(gltf_validator(path))

    tracks = read_joint_tracks(path)
    assert tracks.channels == len(default_head.rig) == 29
    assert len(tracks.times) == len(anim.frame_times(24)) == 30       # 0 .. 1.2 s at 24 fps, last key included
    for t, positions in at_key.items():
        f = int(np.argmin(np.abs(tracks.times - t)))
        assert abs(tracks.times[f] - t) < 1e-6
        assert np.abs(tracks.positions[f] - positions).max() < 1e-6   # the keys' poses, to float32
    # between keys the brows move continuously from rest (no jump at the rest key)
    brow = default_head.region_joint_indices("brow_l")
    steps = np.linalg.norm(np.diff(tracks.positions[:, brow], axis=0), axis=2).max(axis=1)
    keys = [at_key[t] for t in sorted(at_key)]
    span = max(np.linalg.norm(b[brow] - a[brow], axis=1).max() for a, b in zip(keys, keys[1:]))
    assert span > 1e-3 and steps.max() < span / 4
    loaded = trimesh.load(path, force="mesh", process=False)
    assert len(loaded.vertices) == len(default_head.vertices)


def test_cli_export_animation_and_pose(tmp_path, default_head, gltf_validator, capsys):
    from characters.posefile import write_animation, write_pose
    from sketchx.cli import main
    anim, at_key = three_key_animation(default_head)
    anim_path = write_animation(tmp_path / "three.anim.json", anim)
    out = tmp_path / "anim.glb"
    assert main(["export", str(anim_path), "--character", "default", "--out", str(out), "--fps", "10"]) == 0
    assert "13 frames at 10 fps" in capsys.readouterr().err
    pose_path = write_pose(tmp_path / "p.pose.json", anim.keys[-1].pose)
    one = tmp_path / "pose.glb"
    assert main(["export", "--pose", str(pose_path), "--out", str(one)]) == 0
    reports = gltf_validator(out, one)
    for report in reports.values():
        assert_valid(report)
    tracks = read_joint_tracks(one)
    assert np.abs(tracks.node_positions - at_key[1.2]).max() < 1e-6    # the nodes hold the pose
    assert len(read_joint_tracks(out).times) == 13

    capsys.readouterr()
    assert main(["export", "--out", str(tmp_path / "x.glb")]) == 2
    assert "exactly one" in capsys.readouterr().err
    assert main(["export", str(anim_path), "--out", str(tmp_path / "x.gltf")]) == 2
    assert main(["export", str(anim_path), "--out", str(tmp_path / "x.glb"), "--fps", "0"]) == 2
    bad = tmp_path / "bad.anim.json"
    bad.write_text(json.dumps({"format": "sketchx-animation", "version": 1, "fps": 30,
                               "keys": [{"time": 0, "pose": {"regions": {"tail": {"surface": None, "d": [0, 0, 0]}}}}]}))
    capsys.readouterr()
    assert main(["export", str(bad), "--out", str(tmp_path / "x.glb")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "keys[0].pose.regions.tail" in err
    assert not (tmp_path / "x.glb").exists()


def test_real_rigs_export_and_validate(tmp_path, shared_assets, lee_perry_smith_path, gltf_validator):
    """The Khronos sample skins (CesiumMan, Fox, RiggedSimple: CC-BY 4.0; SimpleSkin: CC0; Fox mesh
    CC0) and the Lee Perry-Smith head (CC-BY 3.0), imported, moved and exported again: rest
    rotations and scales of real rigs survive, the validator finds no error, the file's own
    skinning matches the project's."""
    from characters import load_character
    from characters.autorig import lee_perry_smith_character
    skins = sorted((shared_assets / "gltf-skins").glob("*.gl*"))
    assert len(skins) == 4
    characters = [load_character(p) for p in skins] + [lee_perry_smith_character(lee_perry_smith_path)]
    paths = {}
    for c in characters:
        times = np.array([0.0, 0.25, 1.0])
        pos = c.rig.rest_positions[None] + 0.01 * c.scale * np.sin(
            3 * times[:, None, None] + np.arange(len(c.rig))[None, :, None] + [0.0, 1.0, 2.0])
        paths[c.name] = path = export_positions(tmp_path / f"{c.name}.glb", c, times, pos)
        tracks = read_joint_tracks(path)
        assert tracks.channels == len(c.rig), c.name
        assert np.abs(tracks.positions - pos).max() < 1e-6 * c.scale, c.name
        assert np.abs(tracks.node_positions - c.rig.rest_positions).max() < 1e-6 * c.scale, c.name
        joints, weights = skin_influences(c.weights)
        expected = c.vertices + np.einsum("vk,vkc->vc", weights.astype(np.float64),
                                          (pos[2] - c.rig.rest_positions)[joints])
        assert np.abs(skinned_vertices(path, 2) - expected).max() < 1e-5 * c.scale, c.name
    reports = gltf_validator(*paths.values())
    for name, path in paths.items():
        assert_valid(reports[str(path)])


def test_cli_export_as_a_real_process(tmp_path, default_head, gltf_validator):
    import subprocess
    import sys
    from characters.posefile import write_animation
    anim, _ = three_key_animation(default_head)
    anim_path = write_animation(tmp_path / "three.anim.json", anim)
    out = tmp_path / "anim.glb"
    run = subprocess.run([sys.executable, "-m", "sketchx.cli", "export", str(anim_path), "--out", str(out)],
                         capture_output=True, text=True, timeout=120, cwd=Path(__file__).resolve().parents[2])
    assert run.returncode == 0, run.stderr
    assert f"wrote {out}" in run.stderr and "37 frames at 30 fps" in run.stderr
    assert_valid(gltf_validator(out))
