"""The skinned glTF 2.0 document builder: a new document of a character's poses and animations
(``.glb``), and the pieces an export from a source document shares (``characters.gltf_export``
writes the files). Files are read back with the one glTF reader, ``characters.gltf_import``
(``read_joint_tracks``).

What a file holds (everything in one binary buffer):

- the character's rest mesh: one primitive with ``POSITION`` (min/max), ``NORMAL`` (unit),
  ``JOINTS_0`` (``UNSIGNED_BYTE``, or ``UNSIGNED_SHORT`` past 256 joints) and ``WEIGHTS_0``
  (``FLOAT``): each vertex's 4 largest skin weights, renormalised to sum to 1;
- one node per joint, in rig order, with the rig's hierarchy and the rest pose as local
  translation / rotation (``local = parent_rest_world^-1 @ rest_world``), and a skin whose
  ``inverseBindMatrices`` are the inverse rest world transforms (bind pose = rest pose). The
  file's rest transforms are the rig's with their linear parts replaced by the nearest rotation
  (:func:`file_rig`): rest scales (and shears) are left out. The method moves joints by
  translation only, so the skinned mesh does not depend on them (``joint_world @ inverse_bind``
  is a pure translation either way), and Blender's glTF importer cannot hold a bind pose with
  scaled joints: it re-skins the mesh into a scale-free rest and blends vertices shared by a
  scaled joint and another one wrongly (tests/service/test_gltf_blender.py);
- one animation with a ``translation`` channel per joint, ``LINEAR``, sampled at the frame
  times (input accessor with min/max). The method moves joints by translation only, so each
  joint keeps its rest rotation and the local translation of joint j with parent p is
  ``A_p^-1 (x_j - x_p)``, A_p the linear part of p's rest world transform.

The mesh node is a root with no transform of its own (glTF ignores it for skinned meshes).
"""
from __future__ import annotations


import numpy as np
import pygltflib
import scipy.sparse
from scipy.spatial.transform import Rotation

from core.character import Character, Rig
from core.transforms import JointFrames, TransformError, rest_rotations

from .errors import ExportError

MAX_INFLUENCES = 4
GENERATOR = "sketch-express"

_FLOAT, _UBYTE, _USHORT, _UINT = (pygltflib.FLOAT, pygltflib.UNSIGNED_BYTE,
                                  pygltflib.UNSIGNED_SHORT, pygltflib.UNSIGNED_INT)
_NUMPY = {_FLOAT: np.float32, _UBYTE: np.uint8, _USHORT: np.uint16, _UINT: np.uint32}


# --------------------------------------------------------------------------- rig maths
def rest_local_trs(rig):
    """Each joint's rest transform relative to its parent, as glTF TRS.

    Returns
    -------
    translation : (J, 3) float64
    rotation : (J, 4) float64 unit quaternions, x y z w (glTF order)
    scale : (J, 3) float64
    """
    world = rig.rest_world
    parents = rig.parents
    local = world.copy()
    has_parent = parents >= 0
    local[has_parent] = np.linalg.inv(world[parents[has_parent]]) @ world[has_parent]
    linear = local[:, :3, :3]
    scale = np.linalg.norm(linear, axis=1)                         # column norms
    if np.any(scale < 1e-12):
        bad = int(np.flatnonzero((scale < 1e-12).any(axis=1))[0])
        raise ExportError(f"joint {rig.joint_names[bad]!r}: rest transform has a zero scale")
    rot = linear / scale[:, None, :]
    flip = np.linalg.det(rot) < 0
    scale[flip, 0] *= -1
    rot[flip, :, 0] *= -1
    err = np.abs(np.einsum("jik,jil->jkl", rot, rot) - np.eye(3)).max(axis=(1, 2))
    if np.any(err > 1e-5):
        bad = int(np.flatnonzero(err > 1e-5)[0])
        raise ExportError(f"joint {rig.joint_names[bad]!r}: rest transform relative to its parent "
                          "has shear, which glTF's translation/rotation/scale cannot hold")
    quat = Rotation.from_matrix(rot).as_quat()
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return local[:, :3, 3].copy(), quat, scale


def file_rig(rig: Rig) -> Rig:
    """The rig as an exported file holds it: each rest transform's position and the rotation
    nearest to its linear part (polar decomposition); scale, shear and reflection left out.

    Joint world positions, and the skinning of translation-only poses, are the same on both rigs.
    """
    try:
        rotation = rest_rotations(rig.rest_world)     # the rest rotations of trs/ frames too
    except TransformError as e:
        raise ExportError(f"joint {rig.joint_names[e.joint]!r}: rest transform has a zero scale") from None
    rest = np.tile(np.eye(4), (len(rig), 1, 1))
    rest[:, :3, :3] = rotation
    rest[:, :3, 3] = rig.rest_world[:, :3, 3]
    return Rig(rig.joint_names, rig.parents, rest)


def local_translations(rig, positions) -> np.ndarray:
    """Joint world positions -> glTF local translations (rest rotations kept).

    Parameters
    ----------
    positions : (F, J, 3) or (J, 3) float, joint world positions per frame, rig order

    Returns
    -------
    (F, J, 3) or (J, 3) float64
    """
    positions = np.asarray(positions, dtype=np.float64)
    single = positions.ndim == 2
    pos = positions[None] if single else positions
    if pos.ndim != 3 or pos.shape[1:] != (len(rig), 3):
        raise ExportError(f"positions: expected (F, {len(rig)}, 3), got {positions.shape}")
    parents = rig.parents
    out = pos.copy()
    child = np.flatnonzero(parents >= 0)
    if len(child):
        inv = np.linalg.inv(rig.rest_world[parents[child], :3, :3])          # (C, 3, 3)
        delta = pos[:, child] - pos[:, parents[child]]                       # (F, C, 3)
        out[:, child] = np.einsum("cij,fcj->fci", inv, delta)
    return out[0] if single else out


def joint_local_frames(character: Character, rig: Rig, positions):
    """Local (parent-relative) translations (F, J, 3) and rotations (F, J, 4) or None of joint
    world positions (F, J, 3) for the file rig ``rig`` (:func:`file_rig`). Rotations come from
    the character's hinges (:func:`core.hinge.hinge_rotations`; None without hinges: the
    joints keep their rest rotations)."""
    from core.hinge import hinge_rotations
    positions = np.asarray(positions, dtype=np.float64)
    turns = hinge_rotations(character, positions)
    if turns is None:
        return local_translations(rig, positions), None
    frames = JointFrames.of_rig(rig)
    t = np.empty_like(positions)
    q = np.empty(positions.shape[:-1] + (4,))
    for f in range(len(positions)):
        t[f], q[f] = frames.local(positions[f], turns[f])
    return t, q


def skin_influences(weights, max_influences: int = MAX_INFLUENCES):
    """The largest ``max_influences`` weights per vertex, renormalised.

    Parameters
    ----------
    weights : (V, J) sparse or dense float, rows sum to 1

    Returns
    -------
    joints : (V, k) int64, padded with joint 0 at weight 0
    values : (V, k) float32, rows sum to 1 (in float32), sorted descending
    """
    w = scipy.sparse.csr_matrix(weights)
    count, n_joints = w.shape
    k = max_influences
    joints = np.zeros((count, k), dtype=np.int64)
    values = np.zeros((count, k), dtype=np.float64)
    chunk = max(1, 4_000_000 // max(n_joints, 1))
    for start in range(0, count, chunk):
        dense = w[start:start + chunk].toarray()
        if n_joints < k:
            dense = np.pad(dense, ((0, 0), (0, k - n_joints)))
        top = np.argsort(-dense, axis=1, kind="stable")[:, :k]
        val = np.take_along_axis(dense, top, axis=1)
        top[val <= 0] = 0
        joints[start:start + chunk] = top
        values[start:start + chunk] = np.where(val > 0, val, 0.0)
    sums = values.sum(axis=1, keepdims=True)
    if np.any(sums <= 0):
        raise ExportError(f"weights: vertex {int(np.flatnonzero(sums <= 0)[0])} has no skin weight")
    out = (values / sums).astype(np.float32)
    out[:, 0] = np.float32(1.0) - out[:, 1:].sum(axis=1, dtype=np.float32)
    return joints, out


def vertex_normals(vertices, faces) -> np.ndarray:
    """(V, 3) float32 unit area-weighted vertex normals; (0, 0, 1) where none can be found."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    n = np.zeros_like(v)
    for c in range(3):
        np.add.at(n, f[:, c], fn)
    length = np.linalg.norm(n, axis=1)
    n[length < 1e-20] = (0.0, 0.0, 1.0)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n32 = n.astype(np.float32)
    return n32 / np.linalg.norm(n32, axis=1, keepdims=True)


# --------------------------------------------------------------------------- writer
class _Blob:
    """Appends arrays to one binary buffer, making a bufferView and an accessor for each."""

    def __init__(self, gltf: pygltflib.GLTF2):
        self.gltf = gltf
        self.parts = []
        self.size = 0

    def add_bytes(self, raw: bytes) -> int:
        """Append raw bytes (4-byte aligned); returns their offset in the buffer."""
        pad = (-self.size) % 4
        if pad:
            self.parts.append(b"\0" * pad)
            self.size += pad
        offset = self.size
        self.parts.append(bytes(raw))
        self.size += len(raw)
        return offset

    def add(self, array, component: int, kind: str, target=None, minmax: bool = False) -> int:
        data = np.ascontiguousarray(array, dtype=_NUMPY[component])
        count = data.shape[0]
        raw = data.tobytes()
        view = pygltflib.BufferView(buffer=0, byteOffset=self.add_bytes(raw), byteLength=len(raw), target=target)
        self.gltf.bufferViews.append(view)
        acc = pygltflib.Accessor(bufferView=len(self.gltf.bufferViews) - 1, componentType=component,
                                 count=count, type=kind)
        if minmax:
            flat = data.reshape(count, -1)
            acc.min = [float(x) for x in flat.min(axis=0)]
            acc.max = [float(x) for x in flat.max(axis=0)]
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1

    def finish(self) -> bytes:
        pad = (-self.size) % 4
        blob = b"".join(self.parts) + b"\0" * pad
        self.gltf.buffers.append(pygltflib.Buffer(byteLength=len(blob)))
        return blob


def build_gltf(character: Character, times, positions, *, node_positions=None,
               animation_name: str = "sketchx") -> pygltflib.GLTF2:
    """A skinned glTF of ``character`` animated through ``positions``.

    Parameters
    ----------
    times : (F,) float, strictly increasing, >= 0 (seconds)
    positions : (F, J, 3) float, joint world positions per frame, rig order
    node_positions : (J, 3) float, optional; the joint nodes' own (unanimated) pose.
        Default: the rest pose.
    """
    rig = file_rig(character.rig)
    times, positions = check_frames(times, positions, len(rig))

    gltf = pygltflib.GLTF2(asset=pygltflib.Asset(version="2.0", generator=GENERATOR))
    blob = _Blob(gltf)
    count = len(character.vertices)
    index_type = _USHORT if count < 65535 else _UINT
    primitive = pygltflib.Primitive(
        attributes=pygltflib.Attributes(
            POSITION=blob.add(character.vertices, _FLOAT, "VEC3", pygltflib.ARRAY_BUFFER, minmax=True),
            NORMAL=blob.add(vertex_normals(character.vertices, character.faces), _FLOAT, "VEC3",
                            pygltflib.ARRAY_BUFFER)),
        indices=blob.add(character.faces.reshape(-1), index_type, "SCALAR", pygltflib.ELEMENT_ARRAY_BUFFER),
        mode=pygltflib.TRIANGLES)
    joints, weights = skin_influences(character.weights)
    primitive.attributes.JOINTS_0 = blob.add(joints, _UBYTE if len(rig) <= 256 else _USHORT, "VEC4",
                                             pygltflib.ARRAY_BUFFER)
    primitive.attributes.WEIGHTS_0 = blob.add(weights, _FLOAT, "VEC4", pygltflib.ARRAY_BUFFER)
    gltf.meshes.append(pygltflib.Mesh(name=character.name, primitives=[primitive]))

    joint_nodes, roots = add_rig_nodes(gltf, rig, node_positions, character)
    add_skin(gltf, blob, rig, joint_nodes, roots, f"{character.name}-rig")
    gltf.nodes.append(pygltflib.Node(name=character.name, mesh=0, skin=0))
    gltf.scenes.append(pygltflib.Scene(name=character.name, nodes=roots + [len(gltf.nodes) - 1]))
    gltf.scene = 0

    translations, rotations = joint_local_frames(character, rig, positions)
    add_translation_animation(gltf, blob, list(range(len(rig))), times, translations, animation_name,
                              rotations)
    gltf.set_binary_blob(blob.finish())
    return gltf


def add_rig_nodes(gltf, rig: Rig, node_positions=None, character=None):
    """Append one node per joint of ``rig`` (a :func:`file_rig`), in rig order, with its hierarchy
    and rest local TRS (translations from ``node_positions`` (J, 3) when given, and rotations
    too where the ``character``'s hinges turn joints at those positions).

    Returns
    -------
    joint_nodes : list of J node indices, rig order
    roots : the node indices of the rig's roots
    """
    base = len(gltf.nodes)
    translation, rotation, scale = rest_local_trs(rig)
    if node_positions is not None:
        if character is None:
            translation = local_translations(rig, node_positions)
        else:
            t, q = joint_local_frames(character, rig, np.asarray(node_positions, dtype=np.float64)[None])
            translation = t[0]
            if q is not None:
                rotation = q[0]
    children = [[] for _ in range(len(rig))]
    for j, p in enumerate(rig.parents):
        if p >= 0:
            children[p].append(base + j)
    for j, name in enumerate(rig.joint_names):
        node = pygltflib.Node(name=name, translation=[float(x) for x in translation[j]])
        if not np.allclose(rotation[j], (0, 0, 0, 1), atol=1e-12):
            node.rotation = [float(x) for x in rotation[j]]
        if not np.allclose(scale[j], 1.0, atol=1e-12):
            node.scale = [float(x) for x in scale[j]]
        if children[j]:
            node.children = children[j]
        gltf.nodes.append(node)
    return [base + j for j in range(len(rig))], [base + j for j, p in enumerate(rig.parents) if p < 0]


def add_skin(gltf, blob: _Blob, rig: Rig, joint_nodes, roots, name: str, mesh_world=None) -> int:
    """Append a skin over ``joint_nodes`` whose inverse bind matrices are the inverse rest world
    transforms (times ``mesh_world``, the skinned mesh node's world transform, when its stored
    positions are not world positions). Returns the skin's index."""
    inverse = np.linalg.inv(rig.rest_world)
    if mesh_world is not None:
        inverse = inverse @ np.asarray(mesh_world, dtype=np.float64)
    ibm = inverse.transpose(0, 2, 1).reshape(len(rig), 16)           # column-major
    skin = pygltflib.Skin(name=name, joints=[int(n) for n in joint_nodes],
                          inverseBindMatrices=blob.add(ibm, _FLOAT, "MAT4"))
    if len(roots) == 1:
        skin.skeleton = int(roots[0])
    gltf.skins.append(skin)
    return len(gltf.skins) - 1


def check_frames(times, positions, joints: int):
    """Validate frame times (F,) and joint positions (F, J, 3); returns them as float64 arrays."""
    times = np.asarray(times, dtype=np.float64).reshape(-1)
    positions = np.asarray(positions, dtype=np.float64)
    if positions.shape != (len(times), joints, 3):
        raise ExportError(f"positions: expected ({len(times)}, {joints}, 3), got {positions.shape}")
    if not np.all(np.isfinite(positions)):
        raise ExportError("positions: not all finite")
    if len(times) == 0 or not np.all(np.isfinite(times)) or times[0] < 0 or np.any(np.diff(times) <= 0):
        raise ExportError("times: expected a non-empty, strictly increasing list of times >= 0")
    if len(np.unique(times.astype(np.float32))) != len(times):
        raise ExportError("times: frames too close together to tell apart in 32-bit floats")
    return times, positions


def add_translation_animation(gltf, blob: _Blob, nodes, times, translations, name: str,
                              rotations=None) -> None:
    """One animation: a ``LINEAR`` translation channel per node of ``nodes`` (J,), sampled at
    ``times`` (F,) with ``translations`` (F, J, 3) local translations; one shared input. With
    ``rotations`` (F, J, 4) local quaternions x y z w (hinged joints), a ``LINEAR`` (slerp)
    rotation channel too for every joint whose rotation changes over the frames."""
    time_acc = blob.add(times, _FLOAT, "SCALAR", minmax=True)
    animation = pygltflib.Animation(name=name)
    for k, node in enumerate(nodes):
        out = blob.add(translations[:, k], _FLOAT, "VEC3")
        animation.samplers.append(pygltflib.AnimationSampler(input=time_acc, output=out, interpolation="LINEAR"))
        animation.channels.append(pygltflib.AnimationChannel(
            sampler=len(animation.samplers) - 1, target=pygltflib.AnimationChannelTarget(node=int(node), path="translation")))
    if rotations is not None:
        for k, node in enumerate(nodes):
            q = rotations[:, k]
            if np.abs(q - q[0]).max() <= 1e-12 and len(q) > 1:
                continue
            out = blob.add(q, _FLOAT, "VEC4")
            animation.samplers.append(pygltflib.AnimationSampler(input=time_acc, output=out, interpolation="LINEAR"))
            animation.channels.append(pygltflib.AnimationChannel(
                sampler=len(animation.samplers) - 1,
                target=pygltflib.AnimationChannelTarget(node=int(node), path="rotation")))
    gltf.animations.append(animation)


def glb_bytes(gltf: pygltflib.GLTF2) -> bytes:
    """The .glb container bytes of a built glTF."""
    data = gltf.save_to_bytes()
    return b"".join(data) if isinstance(data, (list, tuple)) else bytes(data)


# --------------------------------------------------------------------------- from poses
def pose_positions(character: Character, states, session=None, stop=None) -> np.ndarray:
    """(F, J, 3) joint world positions of pose states applied to ``character`` (retargeting).

    Each state is applied from rest, so a region a state leaves out is at rest in that frame.
    ``stop``: a callable asked before each frame; when it returns True the work ends with
    :class:`InterruptedError` (a server whose client went away).
    """
    from core.posing import PosingSession
    session = session or PosingSession(character)
    out = []
    for state in states:
        if stop is not None and stop():
            raise InterruptedError(f"stopped after {len(out)} frames")
        session.reset()
        out.append(np.array(session.load_state(state).positions, dtype=np.float64))
    return np.stack(out) if out else np.zeros((0, len(character.rig), 3))


def animation_positions(character: Character, animation, fps: float | None = None, stop=None):
    """``(times (F,), positions (F, J, 3))``: ``animation`` played on ``character`` at ``fps``.

    Regions at rest in a key interpolate to and from rest on this character
    (:func:`core.animation.session_rest`). ``stop``: as for :func:`pose_positions`.
    """
    from core.animation import session_rest
    from core.posing import PosingSession
    session = PosingSession(character)
    playing = animation.with_rest(session_rest(session))
    times = playing.frame_times(fps)
    return times, pose_positions(character, (playing.state_at(t) for t in times), session, stop)
