"""A face added to a skinned body, exported (characters/bodyrig.py, characters/gltf_export.py), and
blendshape curves driving a glTF's ARKit-named morph targets (characters/gltf_curves.py).

The body is the MakeHuman base mesh (CC0, ``shared/assets/makehuman/base.obj``, its ``body``
group in metres) skinned here to a four-joint spine (hips, spine, neck, head) with a sway
animation: a body whose face is not rigged, as studios get them. The morph-target head is the
project's default head written as a plain glTF mesh with ARKit-named morph targets.
"""
from __future__ import annotations

import json

import numpy as np
import pygltflib
import pytest
import scipy.sparse

from characters import load_character
from characters.format import _write_npz, dumps, rig_to_dict, setup_to_dict
from characters.gltf_curves import frame_curves, read_curves_csv
from characters.gltf_build import build_gltf, glb_bytes
from characters.gltf_import import GltfDocument, read_gltf_skin
from characters.makehuman import read_base_obj
from characters.bodyrig import submesh
from core.blendshapes import ARKIT_NAMES
from core.character import Character, Rig, Setup
from core.events import event_from_dict
from recordings.session import play
from sketchx.cli import main
from sketchx.demo_session import DEMO_SESSION, load_demo_events

from .test_gltf_export import assert_valid, gltf_validator  # noqa: F401  (fixture)

JOINTS = ("hips", "spine", "neck", "head")
HEIGHTS = (0.95, 1.20, 1.35, 1.42)          # metres, on a 1.67 m body (the chin at 1.43)


@pytest.fixture(scope="module")
def body_glb(tmp_path_factory, shared_assets):
    """A skinned, animated MakeHuman body (see the module docstring)."""
    base = read_base_obj(shared_assets / "makehuman" / "base.obj")
    keep = np.zeros(len(base.vertices), bool)
    keep[np.unique(base.groups["body"])] = True
    v, f, _ = submesh(base.vertices * 0.1, base.groups["body"], keep)
    v = v - [0.0, v[:, 1].min(), 0.0]
    y = v[:, 1]
    w = np.zeros((len(v), len(JOINTS)))
    band = np.searchsorted(np.array(HEIGHTS[1:]), y)        # 0..3: hips, spine, neck, head
    w[np.arange(len(v)), band] = 1.0
    positions = np.array([[0.0, h, 0.0] for h in HEIGHTS])
    rig = Rig.from_positions(JOINTS, [-1, 0, 1, 2], positions)
    body = Character("mh-body", v, f, rig, scipy.sparse.csr_matrix(w), Setup("none", ()))
    times = np.linspace(0, 1, 11)
    sway = np.repeat(positions[None], len(times), axis=0)
    sway[:, 1:, 0] += 0.03 * np.sin(2 * np.pi * times)[:, None]      # the spine sways sideways
    out = tmp_path_factory.mktemp("body") / "mh-body.glb"
    out.write_bytes(glb_bytes(build_gltf(body, times, sway, animation_name="sway")))
    return out, w


@pytest.fixture(scope="module")
def body_face(body_glb, tmp_path_factory):
    path, _ = body_glb
    out = tmp_path_factory.mktemp("body-face")
    assert main(["character", "init", str(path), "--out", str(out)]) == 0
    return out / "mh-body.character.json"


def test_the_face_joins_the_body_skin_and_every_body_weight_is_kept(body_glb, body_face):
    path, w = body_glb
    doc = json.loads(body_face.read_text())
    assert doc["rig"]["from"] == "skin" and doc["rig"]["face"]["head"] == "head"
    c = load_character(body_face)
    skin = read_gltf_skin(path)
    assert c.rig.joint_names[:4] == JOINTS and len(c.rig) == 4 + 28
    assert np.array_equal(c.rig.parents[4:], np.full(28, 3))                 # under the head
    assert np.array_equal(c.rig.rest_world[:4], skin.rest_world)
    body = np.flatnonzero(w[:, 3] == 0)
    assert (c.weights[body][:, :4] != skin.weights[body]).nnz == 0            # off the head: unchanged
    assert c.weights[body][:, 4:].nnz == 0
    cw = c.weights.toarray()
    assert np.allclose(cw[:, :3], skin.weights.toarray()[:, :3])              # no body joint lost weight
    assert cw[:, 4:].sum() > 100                                              # the face took the head's
    # canvas strokes of the demo session move face joints, not body joints
    take = play([(e["t"], event_from_dict(e)) for e in load_demo_events()], c, drawn_on=load_character("default"))
    moved = np.linalg.norm(take.positions[-1] - c.rig.rest_positions, axis=1) > 1e-9
    assert take.result.poses > 100 and moved[4:].sum() >= 20 and not moved[:4].any()


def test_the_body_export_keeps_its_animation_and_no_unused_data(body_face, tmp_path, gltf_validator):
    out = tmp_path / "face.glb"
    assert main(["export", str(DEMO_SESSION), "--character", str(body_face), "--out", str(out)]) == 0
    report = gltf_validator(out)
    assert_valid(report)
    codes = [m["code"] for m in report["issues"]["messages"]]
    assert "UNUSED_OBJECT" not in codes, codes
    g = pygltflib.GLTF2().load(str(out))
    assert [a.name for a in g.animations] == ["sway", "demo_session"]
    names = [n.name for n in g.nodes]
    sway, face = g.animations
    body_nodes = {names.index(j) for j in JOINTS}
    assert {ch.target.node for ch in sway.channels} == body_nodes            # the body's tracks kept
    assert {names[ch.target.node] for ch in face.channels} <= set(load_character(body_face).rig.joint_names[4:])
    turned = {names[ch.target.node] for ch in face.channels if ch.target.path == "rotation"}
    assert "jaw" in turned                                                   # the hinged jaw turns
    head = g.nodes[names.index("head")]
    assert len(head.children) == 28 and len(g.skins[0].joints) == 32
    # at rest the new file skins exactly like the character (the face nodes' bind matrices)
    c = load_character(body_face)
    back = GltfDocument(out)
    assert np.allclose(read_gltf_skin(out).vertices, c.vertices, atol=1e-5)
    assert back.gltf.skins[0].joints[-1] == names.index(c.rig.joint_names[-1])


def _morph_head(tmp_path, c):
    """The default head as a plain glTF mesh with four morph targets, three of them ARKit-named,
    and a manifest using it (the default's rig, weights and setup)."""
    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0"))
    v = c.vertices.astype(np.float32)
    f = c.faces.astype(np.uint32).reshape(-1)
    deltas = {n: np.zeros_like(v) for n in ("jawOpen", "mouthSmileLeft", "browInnerUp", "custom")}
    deltas["jawOpen"][v[:, 1] < np.percentile(v[:, 1], 25), 1] = -0.01
    deltas["mouthSmileLeft"][v[:, 0] > 0, 1] = 0.002
    deltas["browInnerUp"][v[:, 1] > np.percentile(v[:, 1], 75), 1] = 0.003
    blobs = [v, f] + list(deltas.values())
    raw, offsets = b"", []
    for b in blobs:
        offsets.append(len(raw))
        raw += b.tobytes()
    for k, b in enumerate(blobs):
        gltf.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=offsets[k], byteLength=b.nbytes))
        acc = pygltflib.Accessor(bufferView=k, componentType=pygltflib.UNSIGNED_INT if k == 1 else pygltflib.FLOAT,
                                 count=len(b) if k != 1 else b.size, type="SCALAR" if k == 1 else "VEC3")
        if k != 1:
            acc.min, acc.max = b.min(axis=0).tolist(), b.max(axis=0).tolist()
        gltf.accessors.append(acc)
    prim = pygltflib.Primitive(attributes=pygltflib.Attributes(POSITION=0), indices=1,
                               targets=[pygltflib.Attributes(POSITION=2 + k) for k in range(4)])
    gltf.meshes.append(pygltflib.Mesh(name="head", primitives=[prim], weights=[0.0] * 4,
                                      extras={"targetNames": list(deltas)}))
    gltf.nodes.append(pygltflib.Node(name="head", mesh=0))
    gltf.scenes.append(pygltflib.Scene(nodes=[0]))
    gltf.scene = 0
    gltf.buffers.append(pygltflib.Buffer(byteLength=len(raw)))
    gltf.set_binary_blob(raw)
    glb = tmp_path / "arkit-head.glb"
    glb.write_bytes(glb_bytes(gltf))
    (tmp_path / "head.setup.json").write_text(dumps(setup_to_dict(c.setup)))
    _write_npz(tmp_path / "head.weights.npz", scipy.sparse.csr_matrix(c.weights), c.rig.joint_names)
    manifest = tmp_path / "arkit-head.character.json"
    manifest.write_text(json.dumps({"format": "sketchx-character", "version": 1, "name": "arkit-head",
                                    "mesh": {"path": glb.name}, "rig": rig_to_dict(c.rig),
                                    "weights": {"path": "head.weights.npz"}, "setup": "head.setup.json"}))
    return glb, manifest


def test_curves_drive_arkit_named_morph_targets(tmp_path, default_character, gltf_validator):
    glb, manifest = _morph_head(tmp_path, default_character)
    assert_valid(gltf_validator(glb))
    out = tmp_path / "anim.glb"
    assert main(["export", str(DEMO_SESSION), "--character", str(manifest), "--out", str(out)]) == 0
    assert_valid(gltf_validator(out))
    assert not (tmp_path / "anim.curves.csv").exists()
    doc = GltfDocument(out)
    anim = doc.gltf.animations[0]
    weights = [ch for ch in anim.channels if ch.target.path == "weights"]
    assert len(weights) == 1 and doc.gltf.nodes[weights[0].target.node].mesh is not None
    sampler = anim.samplers[weights[0].sampler]
    times = doc.accessor(sampler.input)[:, 0]
    got = doc.accessor(sampler.output).reshape(len(times), 4)
    # the same curves as the joint tracks give, each target on its curve, 'custom' at 0
    from characters.gltf_import import read_joint_tracks
    tracks = read_joint_tracks(out)
    c = load_character(manifest)
    want = frame_curves(c, tracks.positions)
    for k, name in enumerate(("jawOpen", "mouthSmileLeft", "browInnerUp")):
        assert np.abs(got[:, k] - want[:, ARKIT_NAMES.index(name)]).max() < 1e-5, name
    assert np.all(got[:, 3] == 0) and got[:, :3].max() > 0.01


def test_threejs_plays_the_curves_on_the_morph_targets(tmp_path, default_character):
    """three.js's GLTFLoader + AnimationMixer (tests/gltf/three_load.mjs) drive the head's
    morph targets by the exported curves: at the clip's end each ARKit-named target's influence
    is its curve's last value."""
    import subprocess
    from .test_gltf_export import GLTF_DIR, gltf_node
    node = gltf_node("three", "three.js loads the glTF files (tests/gltf)")
    glb, manifest = _morph_head(tmp_path, default_character)
    out = tmp_path / "anim.glb"
    assert main(["export", str(DEMO_SESSION), "--character", str(manifest), "--out", str(out)]) == 0
    r = subprocess.run([node, str(GLTF_DIR / "three_load.mjs"), str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    seen = json.loads(r.stdout)
    assert any(n.endswith(".morphTargetInfluences") for n in seen["trackNames"])
    (mesh, influences), = seen["morphAtEnd"].items()
    from characters.gltf_import import read_joint_tracks
    last = frame_curves(load_character(manifest), read_joint_tracks(out).positions[-1:])[0]
    for name in ("jawOpen", "mouthSmileLeft", "browInnerUp"):
        assert influences[name] == pytest.approx(last[ARKIT_NAMES.index(name)], abs=1e-6), name
    assert influences["custom"] == 0


def test_without_morph_targets_the_curves_go_to_a_csv(tmp_path):
    out = tmp_path / "default.glb"
    assert main(["export", str(DEMO_SESSION), "--out", str(out)]) == 0
    times, curves = read_curves_csv(tmp_path / "default.curves.csv")
    from characters.gltf_import import read_joint_tracks
    tracks = read_joint_tracks(out)
    assert np.allclose(times, tracks.times, atol=1e-6)
    want = frame_curves(load_character("default"), tracks.positions)
    assert curves.shape == (len(times), 52) and np.abs(curves - want).max() < 1e-5
    assert curves.max() > 0.05


def test_a_body_export_drops_the_data_it_replaced(tmp_path, shared_assets, gltf_validator):
    """CesiumMan (CC-BY 4.0, Cesium) set up by its bones: the export replaces its weights and
    animation; the old accessors and bufferViews are not left in the file."""
    src = shared_assets / "gltf-skins" / "CesiumMan.glb"
    assert main(["character", "init", str(src), "--bones", "--out", str(tmp_path / "cm")]) == 0
    out = tmp_path / "cm.glb"
    from characters.gltf_export import export_positions
    c = load_character(tmp_path / "cm" / "CesiumMan.character.json")
    export_positions(out, c, [0.0, 1.0], np.stack([c.rig.rest_positions] * 2))
    report = gltf_validator(out)
    assert_valid(report)
    codes = [m["code"] for m in report["issues"]["messages"]]
    assert "UNUSED_OBJECT" not in codes, codes
    g = pygltflib.GLTF2().load(str(out))
    src_g = pygltflib.GLTF2().load(str(src))
    assert len(g.images) == len(src_g.images) and len(g.materials) == len(src_g.materials)
    assert out.stat().st_size < src.stat().st_size
