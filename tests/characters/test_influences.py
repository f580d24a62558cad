"""One set of skin weights, at most 4 joints a vertex (glTF's ``JOINTS_0``/``WEIGHTS_0``), made
once in the character: the studio, ``render``, the benchmarks and the export all skin with it,
so an exported glb skinned by anyone matches the server's skinning.

The exported file is read here with pygltflib and plain numpy -- accessors, node TRS, animation
channels, inverse bind matrices -- not with the project's glTF reader. The Lee Perry-Smith head
scan is CC-BY 3.0 (shared/assets/lee-perry-smith/LICENSE.txt).
"""
import numpy as np
import pygltflib
import pytest
from scipy.spatial.transform import Rotation

from characters.autoweights import MAX_INFLUENCES, limit_influences
from characters.expressions import EXPRESSIONS, pose_expression
from characters.gltf_export import export_positions
from core.posing import PosingSession
from core.skinning import skin

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


@pytest.fixture(scope="module")
def lee(lee_perry_smith_path):
    from characters.autorig import lee_perry_smith_character
    return lee_perry_smith_character(lee_perry_smith_path)


def test_limit_influences_keeps_the_largest_renormalised():
    w = np.array([[0.1, 0.2, 0.3, 0.15, 0.25], [0.5, 0.5, 0, 0, 0], [0.2, 0.2, 0.2, 0.2, 0.2]])
    got = limit_influences(w, 4).toarray()
    assert np.allclose(got[0], np.array([0, 0.2, 0.3, 0.15, 0.25]) / 0.9)
    assert np.array_equal(got[1], w[1])
    assert np.allclose(got[2], [0.25, 0.25, 0.25, 0.25, 0])       # ties: the lower joint index


@pytest.fixture(scope="module")
def makehuman(shared_assets):
    from characters.makehuman import makehuman_face
    d = shared_assets / "makehuman"
    if not (d / "base.obj").exists():
        pytest.skip(f"{d / 'base.obj'} missing")
    return makehuman_face(d)


def test_every_shipped_head_has_at_most_four_influences(default_character, lee, makehuman):
    for ch in (default_character, lee, makehuman):
        w = ch.weights.tocsr()
        assert np.diff(w.indptr).max() <= MAX_INFLUENCES, ch.name
        assert w.data.min() > 0, ch.name                                  # non-negative, no stored zeros
        np.testing.assert_allclose(np.asarray(w.sum(axis=1)).ravel(), 1.0, atol=1e-12, err_msg=ch.name)


def test_the_skin_around_each_joint_moves_with_it(lee):
    """The automatic weights' handle patches (``autoweights.HANDLE_SCALE``): every vertex within
    the patch radius of a joint's vertex, along the surface, follows that joint alone (weight
    exactly 1 after the 4-influence pruning): where the mesh is finer than the patch (the
    mouth corners, the lip line) the weight is flat there, not spiked at one vertex."""
    import scipy.sparse.csgraph
    from scipy.spatial import cKDTree

    from characters.autoweights import HANDLE_SCALE, edge_graph, joint_spacing

    for ch in (lee,):
        p, parents = ch.rig.rest_positions, ch.rig.parents
        radius = HANDLE_SCALE * joint_spacing(p, parents)
        graph = edge_graph(ch.vertices, ch.faces)
        w = ch.weights.tocsc()
        _, nearest = cKDTree(ch.vertices).query(p)
        sizes = []
        for j in np.flatnonzero(parents >= 0):
            g = scipy.sparse.csgraph.dijkstra(graph, indices=int(nearest[j]), limit=radius)
            patch = np.flatnonzero(g <= radius)
            col = w[:, j].toarray().ravel()
            np.testing.assert_array_equal(col[patch], 1.0, err_msg=f"{ch.name} {ch.rig.joint_names[j]}")
            sizes.append(len(patch))
        assert max(sizes) >= 3, ch.name               # somewhere a patch, not one vertex


def _accessor(gltf, blob, index):
    a = gltf.accessors[index]
    view = gltf.bufferViews[a.bufferView]
    dtype = np.dtype(_COMPONENTS[a.componentType]).newbyteorder("<")
    width = _WIDTH[a.type]
    start = (view.byteOffset or 0) + (a.byteOffset or 0)
    stride = view.byteStride or dtype.itemsize * width
    rows = [np.frombuffer(blob, dtype, width, start + i * stride) for i in range(a.count)] if \
        stride != dtype.itemsize * width else \
        [np.frombuffer(blob, dtype, a.count * width, start)]
    return np.concatenate(rows).reshape(a.count, width)


def _node_matrix(node, t=None, r=None):
    if node.matrix:
        m = np.array(node.matrix, dtype=np.float64).reshape(4, 4).T
        if t is None and r is None:
            return m
    m = np.eye(4)
    rot = r if r is not None else (node.rotation or [0, 0, 0, 1])
    scale = node.scale or [1, 1, 1]
    m[:3, :3] = Rotation.from_quat(rot).as_matrix() * np.asarray(scale)
    m[:3, 3] = t if t is not None else (node.translation or [0, 0, 0])
    return m


def skinned_at_last_frame(path) -> np.ndarray:
    """The first skinned mesh as any glTF viewer skins it at the animation's last keyframe."""
    gltf = pygltflib.GLTF2().load(str(path))
    blob = gltf.binary_blob()
    mesh_node = next(n for n in gltf.nodes if n.skin is not None)
    prim = gltf.meshes[mesh_node.mesh].primitives[0]
    v = _accessor(gltf, blob, prim.attributes.POSITION).astype(np.float64)
    joints = _accessor(gltf, blob, prim.attributes.JOINTS_0).astype(np.int64)
    weights = _accessor(gltf, blob, prim.attributes.WEIGHTS_0).astype(np.float64)
    assert getattr(prim.attributes, "JOINTS_1", None) is None           # one set of 4
    skin_ = gltf.skins[mesh_node.skin]
    ibm = _accessor(gltf, blob, skin_.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    t, r = {}, {}
    for ch in gltf.animations[0].channels:
        out = _accessor(gltf, blob, gltf.animations[0].samplers[ch.sampler].output).astype(np.float64)
        (t if ch.target.path == "translation" else r)[ch.target.node] = out[-1]
    parent = {c: i for i, n in enumerate(gltf.nodes) for c in (n.children or [])}

    def world(i):
        m = _node_matrix(gltf.nodes[i], t.get(i), r.get(i))
        return m if i not in parent else world(parent[i]) @ m

    mats = np.array([world(j) @ ibm[k] for k, j in enumerate(skin_.joints)])
    vh = np.c_[v, np.ones(len(v))]
    out = np.zeros_like(v)
    for k in range(joints.shape[1]):
        out += weights[:, k:k + 1] * np.einsum("vij,vj->vi", mats[joints[:, k]], vh)[:, :3]
    return out


@pytest.mark.parametrize("head", ["default", "lee"])
@pytest.mark.parametrize("expression", ["smile", "jaw open"])
def test_the_exported_glb_skinned_independently_matches_the_server(tmp_path, default_character, lee,
                                                                    head, expression):
    ch = default_character if head == "default" else lee
    pose = pose_expression(PosingSession(ch), EXPRESSIONS[expression])
    server = skin(ch, pose.positions, pose.rotations)          # what the studio and render show
    times = np.array([0.0, 1.0])
    positions = np.stack([ch.rig.rest_positions, pose.positions])
    path = export_positions(tmp_path / "pose.glb", ch, times, positions)
    viewer = skinned_at_last_frame(path) * ch.metres_per_unit
    moved = np.linalg.norm(server - ch.vertices, axis=1).max()
    assert moved > 0.01 * ch.scale                                 # the pose moves the face
    assert np.abs(viewer - server * ch.metres_per_unit).max() <= 1e-5 * moved * ch.metres_per_unit + 1e-6 * ch.scale
