"""glTF 2.0 skin import: the Khronos samples in shared/assets/gltf-skins, plus hand-built files.

Assets: RiggedSimple.glb, CesiumMan.glb (CC-BY 4.0, Cesium), Fox.glb (mesh CC0 PixelMannen,
rig CC-BY 4.0 tomkranis), SimpleSkin.gltf (CC0) -- licences beside the files.
"""
from __future__ import annotations

import base64
import json

import numpy as np
import pygltflib
import pytest

from core.skinning import skin, skin_matrices
from characters import CharacterFileError, load_character
from characters.gltf_import import read_gltf_mesh, read_gltf_skin

SAMPLES = {"RiggedSimple.glb": 2, "CesiumMan.glb": 19, "Fox.glb": 24, "SimpleSkin.gltf": 2}


@pytest.fixture(scope="module")
def samples(shared_assets):
    return {name: read_gltf_skin(shared_assets / "gltf-skins" / name) for name in SAMPLES}


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_joint_counts_and_hierarchy(samples, name):
    s = samples[name]
    assert len(s.joint_names) == SAMPLES[name] == len(set(s.joint_names))
    assert s.parents[0] == -1 and (s.parents >= -1).all() and (s.parents < len(s.joint_names)).all()
    assert s.weights.shape == (len(s.vertices), SAMPLES[name])
    assert s.faces.max() < len(s.vertices)


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_weights_sum_to_one(samples, name):
    w = samples[name].weights
    np.testing.assert_allclose(np.asarray(w.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert w.data.min() > 0


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_rest_pose_reproduces_the_bind_mesh(samples, name):
    """LBS at the node hierarchy's default pose (G_j IBM_j) maps the bind mesh to the rest mesh;
    in these files every G_j IBM_j is the same rigid transform (the default pose is the bind
    pose), so the rest mesh is the bind mesh moved rigidly -- and LBS with identity deltas about
    the rest transforms gives the rest mesh back."""
    s = samples[name]
    m = np.einsum("jab,jbc->jac", s.rest_world, s.inverse_bind)
    np.testing.assert_allclose(m, np.broadcast_to(m[0], m.shape), atol=1e-4)
    rot = m[0][:3, :3]
    np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-5)
    size = np.ptp(s.vertices, axis=0).max()
    np.testing.assert_allclose(s.vertices, s.bind_vertices @ rot.T + m[0][:3, 3], atol=1e-5 * size)


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_loaded_character_skins_back_to_its_rest_mesh(shared_assets, name):
    c = load_character(shared_assets / "gltf-skins" / name)
    assert len(c.rig) == SAMPLES[name]
    np.testing.assert_allclose(skin(c, c.rig.rest_positions), c.vertices, atol=1e-12)
    np.testing.assert_allclose(skin_matrices(c, np.tile(np.eye(4), (len(c.rig), 1, 1))), c.vertices, atol=1e-9)
    assert c.setup.regions == ()


def test_cesium_man_stands_up_y(samples):
    """CesiumMan's armature is Z-up inside a rotated node: the rest mesh must be Y-up (~1.5 m)."""
    lo, hi = samples["CesiumMan.glb"].vertices.min(axis=0), samples["CesiumMan.glb"].vertices.max(axis=0)
    assert hi[1] - lo[1] > 1.3 and hi[1] - lo[1] > 2 * (hi[0] - lo[0]) * 0.6
    assert abs(lo[1]) < 0.05


def test_manifest_rig_from_skin_with_a_setup(tmp_path, shared_assets):
    setup = {"format": "sketchx-setup", "version": 1, "name": "rope",
             "regions": [{"name": "rope", "joints": ["Bone", "Bone.001"], "displacement": [0.5, 0.5, 0.5]}],
             "canvases": [{"name": "rope", "region": "rope", "rect": [0, 0, 1, 1], "view": [0, 0, -1]}]}
    (tmp_path / "rope.setup.json").write_text(json.dumps(setup))
    mesh = (shared_assets / "gltf-skins" / "RiggedSimple.glb").resolve()
    manifest = {"format": "sketchx-character", "version": 1, "name": "rope", "mesh": {"path": str(mesh)},
                "rig": {"from": "skin"}, "weights": {"from": "skin"}, "setup": "rope.setup.json"}
    (tmp_path / "rope.character.json").write_text(json.dumps(manifest))
    c = load_character(tmp_path / "rope.character.json")
    assert c.setup.region("rope").joints == ("Bone", "Bone.001") and len(c.rig) == 2


# -- hand-built files: component types, normalisation, strides, buffers, primitives -----------

def _two_quads():
    """Two primitives (quads), 2 joints; returns the pieces and the expected arrays."""
    p0 = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float32)
    p1 = p0 + np.float32([0, 2, 0])
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint8)
    j = np.array([[0, 1, 0, 0]] * 4, np.uint8)
    w0 = np.array([[255, 0, 0, 0], [128, 127, 0, 0], [64, 64, 0, 0], [0, 255, 0, 0]], np.uint8)  # normalised ubyte
    w1 = np.array([[1.0, 0, 0, 0]] * 4, np.float32)
    return p0, p1, idx, j, w0, w1


def _build(tmp_path, *, external=False, data_uri=False, skin=True, ushort=False):
    p0, p1, idx, j, w0, w1 = _two_quads()
    if ushort:  # normalised UNSIGNED_SHORT weights instead of UNSIGNED_BYTE
        w0 = (w0.astype(np.uint32) * 257).astype(np.uint16)
    # primitive 0: POSITION and JOINTS_0 interleaved in one view with a 16-byte stride
    inter = np.zeros(4, dtype=[("p", "<f4", 3), ("j", "u1", 4)])
    inter["p"], inter["j"] = p0, j
    ibm = np.tile(np.eye(4, dtype=np.float32), (2, 1, 1))
    ibm[1, 3, 1] = -1.0  # column-major storage: translation (0, -1, 0) in the last column
    chunks = [inter.tobytes(), w0.tobytes(), p1.tobytes(), j.tobytes(), w1.tobytes(), idx.tobytes() + b"\0\0",
              ibm.tobytes()]
    offsets = np.cumsum([0] + [len(c) for c in chunks])
    blob = b"".join(chunks)
    views = [pygltflib.BufferView(buffer=0, byteOffset=int(offsets[0]), byteLength=len(chunks[0]), byteStride=16)]
    views += [pygltflib.BufferView(buffer=0, byteOffset=int(offsets[k]), byteLength=len(chunks[k]))
              for k in range(1, len(chunks))]
    A = pygltflib.Accessor
    accessors = [
        A(bufferView=0, byteOffset=0, componentType=5126, count=4, type="VEC3", min=[0, 0, 0], max=[1, 1, 0]),
        A(bufferView=0, byteOffset=12, componentType=5121, count=4, type="VEC4"),
        A(bufferView=1, componentType=5123 if ushort else 5121, normalized=True, count=4, type="VEC4"),
        A(bufferView=2, componentType=5126, count=4, type="VEC3", min=[0, 2, 0], max=[1, 3, 0]),
        A(bufferView=3, componentType=5121, count=4, type="VEC4"),
        A(bufferView=4, componentType=5126, count=4, type="VEC4"),
        A(bufferView=5, componentType=5121, count=6, type="SCALAR"),
        A(bufferView=6, componentType=5126, count=2, type="MAT4"),
    ]
    attrs0 = pygltflib.Attributes(POSITION=0, JOINTS_0=1 if skin else None, WEIGHTS_0=2 if skin else None)
    attrs1 = pygltflib.Attributes(POSITION=3, JOINTS_0=4 if skin else None, WEIGHTS_0=5 if skin else None)
    mesh = pygltflib.Mesh(primitives=[pygltflib.Primitive(attributes=attrs0, indices=6),
                                      pygltflib.Primitive(attributes=attrs1, indices=6)])
    nodes = [pygltflib.Node(mesh=0, skin=0 if skin else None),
             pygltflib.Node(name="root", children=[2], translation=[0, 0, 0]),
             pygltflib.Node(name="tip", translation=[0, 1, 0])]
    g = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0"), scenes=[pygltflib.Scene(nodes=[0, 1])], scene=0,
                        nodes=nodes, meshes=[mesh], accessors=accessors, bufferViews=views,
                        skins=[pygltflib.Skin(joints=[1, 2], inverseBindMatrices=7)] if skin else [])
    if external:
        (tmp_path / "quads.bin").write_bytes(blob)
        g.buffers = [pygltflib.Buffer(byteLength=len(blob), uri="quads.bin")]
        path = tmp_path / "quads.gltf"
        g.save_json(str(path))
    elif data_uri:
        g.buffers = [pygltflib.Buffer(byteLength=len(blob),
                                      uri="data:application/octet-stream;base64," + base64.b64encode(blob).decode())]
        path = tmp_path / "quads_embedded.gltf"
        g.save_json(str(path))
    else:
        g.buffers = [pygltflib.Buffer(byteLength=len(blob))]
        g.set_binary_blob(blob)
        path = tmp_path / "quads.glb"
        g.save_binary(str(path))
    return path


@pytest.mark.parametrize("kind", ["glb", "external", "data_uri"])
def test_hand_built_skin_every_buffer_kind(tmp_path, kind):
    path = _build(tmp_path, external=kind == "external", data_uri=kind == "data_uri")
    s = read_gltf_skin(path)
    p0, p1, idx, j, w0, w1 = _two_quads()
    assert s.joint_names == ("root", "tip") and s.parents.tolist() == [-1, 0]
    np.testing.assert_allclose(s.rest_world[1][:3, 3], [0, 1, 0])
    # two primitives merged, the second's indices offset by the first's vertex count
    np.testing.assert_array_equal(s.faces, np.concatenate([idx.reshape(-1, 3), idx.reshape(-1, 3) + 4]))
    np.testing.assert_allclose(s.bind_vertices, np.concatenate([p0, p1]))
    # normalised ubyte weights decoded and rows normalised ([64, 64] -> [0.5, 0.5])
    w = s.weights.toarray()
    np.testing.assert_allclose(w[:4], [[1, 0], [128 / 255, 127 / 255], [0.5, 0.5], [0, 1]], atol=1e-12)
    np.testing.assert_allclose(w[4:], [[1, 0]] * 4)
    # default pose == bind pose here (IBM of 'tip' undoes its translation): rest == bind
    np.testing.assert_allclose(s.vertices, s.bind_vertices, atol=1e-6)


def test_normalised_ushort_weights(tmp_path):
    s = read_gltf_skin(_build(tmp_path, ushort=True))
    np.testing.assert_allclose(s.weights.toarray()[:4], [[1, 0], [128 / 255, 127 / 255], [0.5, 0.5], [0, 1]],
                               atol=1e-12)


def test_unskinned_gltf_reads_as_a_mesh_but_not_as_a_skin(tmp_path):
    path = _build(tmp_path, skin=False)
    v, f = read_gltf_mesh(path)
    assert v.shape == (8, 3) and f.shape == (4, 3)
    with pytest.raises(CharacterFileError) as e:
        read_gltf_skin(path)
    assert e.value.field == "skins" and "weights" in e.value.problem


def test_missing_external_buffer(tmp_path):
    path = _build(tmp_path, external=True)
    (tmp_path / "quads.bin").unlink()
    with pytest.raises(CharacterFileError) as e:
        read_gltf_skin(path)
    assert e.value.field == "buffers[0].uri" and "quads.bin" in e.value.problem


def test_truncated_buffer_is_named(tmp_path):
    path = _build(tmp_path, external=True)
    data = (tmp_path / "quads.bin").read_bytes()
    (tmp_path / "quads.bin").write_bytes(data[:40])
    with pytest.raises(CharacterFileError) as e:
        read_gltf_skin(path)
    assert "accessors[" in e.value.field and "past the end" in e.value.problem


def test_not_a_gltf(tmp_path):
    p = tmp_path / "x.glb"
    p.write_bytes(b"definitely not glTF")
    with pytest.raises(CharacterFileError) as e:
        read_gltf_skin(p)
    assert e.value.path == str(p)
