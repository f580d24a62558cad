"""glTF 2.0 import: meshes, skins and node hierarchies (``.glb`` and ``.gltf``) via pygltflib.

The one glTF reader of the project (import, and checking what ``gltf_build`` writes):

- :func:`read_gltf_skin` -- a skinned mesh: joints (the skin's ``joints`` list, in order),
  parents (nearest ancestor node that is also a joint), rest world transforms (the node
  hierarchy's default pose), skin weights (every ``JOINTS_n``/``WEIGHTS_n`` pair, any component
  type, normalised accessors decoded, rows normalised to sum to 1), and the rest mesh: the
  stored (bind) positions skinned to the default pose with the inverse bind matrices,
  ``v_rest = sum_j w_j G_j IBM_j v_bind``. For a file whose default pose is its bind pose
  (the usual case) that is the bind mesh placed in the world; in every case linear blend
  skinning with identity deltas about ``rest_world`` gives the rest mesh back exactly.
- :func:`read_gltf_mesh` -- every triangle primitive of the default scene, in world space
  (for a glTF without a skin, rigged from joints given in the manifest).
- :func:`read_joint_tracks` -- joint world positions per frame of a translation-animated skin
  (what an exported animation holds, as a viewer plays it).
- :class:`GltfDocument` -- the loaded document itself (accessors, nodes), for the export that
  keeps a source file's content.

Buffers may be the GLB binary chunk, base64 ``data:`` URIs or external files next to the
``.gltf``; accessors may be interleaved (``byteStride``) or sparse; primitives of every
mesh node using the skin are merged into one vertex/face list. Errors are
:class:`~characters.CharacterFileError` naming the file and the glTF field.
"""
from __future__ import annotations

import base64
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import scipy.sparse

from .errors import CharacterFileError

_COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
              5125: np.uint32, 5126: np.float32}
_NORMALISER = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0, 5125: 4294967295.0}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
TRIANGLES = 4


@dataclass(frozen=True)
class GltfSkin:
    """A skinned mesh read from a glTF file.

    Attributes
    ----------
    vertices : (V, 3) float64, the rest mesh in world space (see module docstring)
    faces : (F, 3) int64
    bind_vertices : (V, 3) float64, positions as stored in the file (bind space)
    joint_names : tuple of J str
    parents : (J,) int64, -1 for a root
    rest_world : (J, 4, 4) float64, joint world transforms in the default pose
    inverse_bind : (J, 4, 4) float64
    weights : (V, J) scipy.sparse.csr_matrix, rows sum to 1
    """

    vertices: np.ndarray
    faces: np.ndarray
    bind_vertices: np.ndarray
    joint_names: tuple
    parents: np.ndarray
    rest_world: np.ndarray
    inverse_bind: np.ndarray
    weights: scipy.sparse.csr_matrix


class _Document:
    """A loaded glTF with its buffers decoded and node world transforms computed."""

    def __init__(self, path: Path, gltf=None):
        """``gltf``: an already loaded ``pygltflib.GLTF2`` (``path`` then only names it and
        locates external buffers)."""
        import pygltflib

        self.path = Path(path)
        if gltf is not None:
            self.gltf = gltf
        elif not self.path.is_file():
            raise CharacterFileError(self.path, "file not found")
        else:
            try:
                self.gltf = pygltflib.GLTF2().load(str(self.path))
            except Exception as e:  # pygltflib raises bare Exceptions / JSON errors
                raise CharacterFileError(self.path, f"not a readable glTF 2.0 file ({e})") from None
        if self.gltf is None:
            raise CharacterFileError(self.path, "not a readable glTF 2.0 file")
        self.buffers = [self._buffer(i, b) for i, b in enumerate(self.gltf.buffers)]
        self.parent = {}
        for i, n in enumerate(self.gltf.nodes):
            for c in n.children or []:
                self.parent[c] = i
        self.world = [None] * len(self.gltf.nodes)
        for i in range(len(self.gltf.nodes)):
            self._world(i)

    # -- buffers and accessors -------------------------------------------------------------

    def _buffer(self, i: int, b) -> bytes:
        field = f"buffers[{i}]"
        if b.uri is None:
            blob = self.gltf.binary_blob()
            if blob is None:
                raise CharacterFileError(self.path, "buffer without uri but no GLB binary chunk", field)
            return bytes(blob)
        if b.uri.startswith("data:"):
            head, _, payload = b.uri.partition(",")
            if ";base64" not in head:
                raise CharacterFileError(self.path, "data URI is not base64", field + ".uri")
            return base64.b64decode(payload)
        ext = self.path.parent / unquote(b.uri)
        if not ext.is_file():
            raise CharacterFileError(self.path, f"external buffer {str(ext)!r} not found", field + ".uri")
        return ext.read_bytes()

    def accessor(self, index: int, field: str = "accessor") -> np.ndarray:
        """(count, width) array of accessor ``index``; normalised integers become floats."""
        if index is None or not 0 <= index < len(self.gltf.accessors):
            raise CharacterFileError(self.path, f"accessor index {index} out of range", field)
        acc = self.gltf.accessors[index]
        where = f"accessors[{index}]"
        if acc.componentType not in _COMPONENT or acc.type not in _WIDTH:
            raise CharacterFileError(
                self.path, f"unsupported componentType {acc.componentType} / type {acc.type!r}", where)
        dtype = np.dtype(_COMPONENT[acc.componentType]).newbyteorder("<")
        width = _WIDTH[acc.type]
        if acc.bufferView is None:
            out = np.zeros((acc.count, width), dtype)
        else:
            out = self._view(acc.bufferView, acc.byteOffset or 0, acc.count, dtype, width, where)
        if acc.sparse is not None and acc.sparse.count:
            s = acc.sparse
            idt = np.dtype(_COMPONENT[s.indices.componentType]).newbyteorder("<")
            idx = self._view(s.indices.bufferView, s.indices.byteOffset or 0, s.count, idt, 1,
                             where + ".sparse.indices").reshape(-1).astype(np.int64)
            val = self._view(s.values.bufferView, s.values.byteOffset or 0, s.count, dtype, width,
                             where + ".sparse.values")
            if idx.size and (idx.min() < 0 or idx.max() >= acc.count):
                raise CharacterFileError(self.path, "sparse index out of range", where + ".sparse")
            out = out.copy()
            out[idx] = val
        if acc.normalized and acc.componentType in _NORMALISER:
            return np.maximum(out.astype(np.float64) / _NORMALISER[acc.componentType], -1.0)
        return out

    def _view(self, view_index, offset, count, dtype, width, where) -> np.ndarray:
        if not 0 <= view_index < len(self.gltf.bufferViews):
            raise CharacterFileError(self.path, f"bufferView {view_index} out of range", where)
        bv = self.gltf.bufferViews[view_index]
        data = self.buffers[bv.buffer]
        elem = dtype.itemsize * width
        stride = bv.byteStride or elem
        start = (bv.byteOffset or 0) + offset
        end = start + stride * (count - 1) + elem if count else start
        if end > (bv.byteOffset or 0) + bv.byteLength or end > len(data):
            raise CharacterFileError(
                self.path, f"data runs past the end of bufferView {view_index} "
                f"({end} > {min((bv.byteOffset or 0) + bv.byteLength, len(data))} bytes)", where)
        raw = np.frombuffer(data, dtype=np.uint8, count=end - start, offset=start)
        gather = np.arange(count)[:, None] * stride + np.arange(elem)[None, :]
        return raw[gather].copy().view(dtype).reshape(count, width)

    # -- nodes -----------------------------------------------------------------------------

    def _world(self, i: int) -> np.ndarray:
        if self.world[i] is None:
            local = local_matrix(self.gltf.nodes[i])
            p = self.parent.get(i)
            self.world[i] = local if p is None else self._world(p) @ local
        return self.world[i]

    def local(self, i: int) -> np.ndarray:
        """(4, 4) node ``i``'s local transform."""
        return local_matrix(self.gltf.nodes[i])

    def node_name(self, i: int) -> str:
        return self.gltf.nodes[i].name or f"node{i}"

    def scene_nodes(self) -> list:
        """Indices of every node reachable from the default scene (or all nodes)."""
        scenes = self.gltf.scenes or []
        if not scenes:
            return list(range(len(self.gltf.nodes)))
        scene = scenes[self.gltf.scene or 0]
        out, stack = [], list(scene.nodes or [])
        while stack:
            n = stack.pop()
            out.append(n)
            stack.extend(self.gltf.nodes[n].children or [])
        return sorted(out)

    def primitives(self, node_index: int):
        """Yield (field, primitive) for the triangle primitives of a mesh node."""
        mi = self.gltf.nodes[node_index].mesh
        for k, prim in enumerate(self.gltf.meshes[mi].primitives):
            field = f"meshes[{mi}].primitives[{k}]"
            mode = TRIANGLES if prim.mode is None else prim.mode
            if mode != TRIANGLES:
                raise CharacterFileError(self.path, f"mode {mode} not supported (triangles only)", field + ".mode")
            yield field, prim

    def triangles(self, field, prim, count) -> np.ndarray:
        if prim.indices is None:
            idx = np.arange(count, dtype=np.int64)
        else:
            idx = self.accessor(prim.indices, field + ".indices").reshape(-1).astype(np.int64)
        if idx.size % 3:
            raise CharacterFileError(self.path, f"{idx.size} indices is not a multiple of 3", field + ".indices")
        if idx.size and (idx.min() < 0 or idx.max() >= count):
            raise CharacterFileError(self.path, "vertex index out of range", field + ".indices")
        return idx.reshape(-1, 3)


#: The loaded document (buffers decoded, node world transforms), for the source-keeping export.
GltfDocument = _Document


def mesh_primitives(doc: _Document, skin: int | None = None, skinned: bool = False):
    """``[(node, field, primitive), ...]``: the triangle primitives the readers merge, in their
    order -- every mesh node of the default scene (:func:`read_gltf_mesh`), or with ``skinned``
    the mesh nodes using the skin (:func:`read_gltf_skin`)."""
    if skinned:
        nodes = _skinned_nodes(doc, skin)[1]
    else:
        nodes = [n for n in doc.scene_nodes() if doc.gltf.nodes[n].mesh is not None]
    return [(n, field, prim) for n in nodes for field, prim in doc.primitives(n)]


def local_matrix(node, translation=None) -> np.ndarray:
    """(4, 4) local transform of a glTF node (``matrix``, or T R S); ``translation`` (an
    animation sample) replaces the node's own."""
    if node.matrix is not None and translation is None:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T  # column-major
    m = np.eye(4)
    if node.rotation is not None:
        x, y, z, w = (float(c) for c in node.rotation)
        n = np.sqrt(x * x + y * y + z * z + w * w) or 1.0
        x, y, z, w = x / n, y / n, z / n, w / n
        m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    if node.scale is not None:
        m[:3, :3] = m[:3, :3] * np.asarray(node.scale, dtype=np.float64)[None, :]
    if translation is not None:
        m[:3, 3] = translation
    elif node.translation is not None:
        m[:3, 3] = node.translation
    return m


def _transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def read_gltf_mesh(path) -> tuple:
    """Every triangle primitive of the default scene, merged, in world space.

    Returns
    -------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    """
    doc = _Document(path)
    verts, faces, base = [], [], 0
    for n, field, prim in mesh_primitives(doc):
        p = doc.accessor(prim.attributes.POSITION, field + ".attributes.POSITION").astype(np.float64)
        verts.append(_transform(p, doc.world[n]))
        faces.append(doc.triangles(field, prim, len(p)) + base)
        base += len(p)
    if not verts:
        raise CharacterFileError(doc.path, "no mesh with triangles in the default scene", "meshes")
    return np.concatenate(verts), np.concatenate(faces)


def _skinned_nodes(doc: _Document, skin) -> tuple:
    nodes = [i for i, n in enumerate(doc.gltf.nodes) if n.mesh is not None and n.skin is not None]
    if not nodes:
        raise CharacterFileError(
            doc.path, "no skinned mesh (no node has both 'mesh' and 'skin'); give the joints in "
            "the manifest's rig and use \"weights\": \"auto\"", "skins")
    if skin is None:
        skin = doc.gltf.nodes[nodes[0]].skin
    if not 0 <= skin < len(doc.gltf.skins):
        raise CharacterFileError(doc.path, f"skin {skin} out of range (file has {len(doc.gltf.skins)})", "skins")
    return skin, [i for i in nodes if doc.gltf.nodes[i].skin == skin]


def _unique_names(names: list) -> tuple:
    seen, out = {}, []
    for n in names:
        k = seen.get(n, 0)
        seen[n] = k + 1
        out.append(n if k == 0 else f"{n}.{k}")
    return tuple(out)


def read_gltf_skin(path, *, skin: int | None = None) -> GltfSkin:
    """Read a skinned mesh (the first skin used by a mesh node unless ``skin`` is given)."""
    doc = _Document(path)
    skin, nodes = _skinned_nodes(doc, skin)
    sk = doc.gltf.skins[skin]
    joints = list(sk.joints or [])
    if not joints:
        raise CharacterFileError(doc.path, "skin has no joints", f"skins[{skin}].joints")
    J = len(joints)
    if sk.inverseBindMatrices is None:
        ibm = np.tile(np.eye(4), (J, 1, 1))
    else:
        raw = doc.accessor(sk.inverseBindMatrices, f"skins[{skin}].inverseBindMatrices")
        if raw.shape != (J, 16):
            raise CharacterFileError(doc.path, f"expected {J} MAT4, got {raw.shape}",
                                     f"skins[{skin}].inverseBindMatrices")
        ibm = raw.astype(np.float64).reshape(J, 4, 4).transpose(0, 2, 1)
    rest_world = np.stack([doc.world[j] for j in joints])
    jset = {j: k for k, j in enumerate(joints)}
    parents = []
    for j in joints:
        p = doc.parent.get(j)
        while p is not None and p not in jset:
            p = doc.parent.get(p)
        parents.append(-1 if p is None else jset[p])
    skinning = np.einsum("jab,jbc->jac", rest_world, ibm)

    bind, rest, faces, rows, cols, vals, base = [], [], [], [], [], [], 0
    for n in nodes:
        for field, prim in doc.primitives(n):
            a = prim.attributes
            p = doc.accessor(a.POSITION, field + ".attributes.POSITION").astype(np.float64)
            pairs = []
            for k in range(8):
                jk, wk = getattr(a, f"JOINTS_{k}", None), getattr(a, f"WEIGHTS_{k}", None)
                if jk is None and wk is None:
                    break
                if jk is None or wk is None:
                    raise CharacterFileError(doc.path, f"JOINTS_{k} and WEIGHTS_{k} must come together",
                                             field + ".attributes")
                ji = doc.accessor(jk, f"{field}.attributes.JOINTS_{k}").astype(np.int64)
                wi = doc.accessor(wk, f"{field}.attributes.WEIGHTS_{k}").astype(np.float64)
                if len(ji) != len(p) or len(wi) != len(p):
                    raise CharacterFileError(doc.path, "joint/weight count differs from POSITION count",
                                             f"{field}.attributes.JOINTS_{k}")
                pairs.append((ji, wi))
            if not pairs:
                raise CharacterFileError(doc.path, "skinned primitive without JOINTS_0/WEIGHTS_0",
                                         field + ".attributes")
            ji = np.concatenate([q[0] for q in pairs], axis=1)
            wi = np.concatenate([q[1] for q in pairs], axis=1)
            used = wi > 0
            if np.any(ji[used] >= J) or np.any(ji[used] < 0):
                raise CharacterFileError(doc.path, f"joint index out of range (skin has {J} joints)",
                                         field + ".attributes.JOINTS_0")
            r = np.repeat(np.arange(len(p)) + base, ji.shape[1]).reshape(ji.shape)
            rows.append(r[used]), cols.append(ji[used]), vals.append(wi[used])
            faces.append(doc.triangles(field, prim, len(p)) + base)
            bind.append(p)
            base += len(p)
    bind = np.concatenate(bind)
    w = scipy.sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                shape=(len(bind), J))
    w.sum_duplicates()
    sums = np.asarray(w.sum(axis=1)).reshape(-1)
    zero = np.flatnonzero(sums <= 1e-12)
    if len(zero):
        raise CharacterFileError(doc.path, f"{len(zero)} vertices have no skin weight "
                                 f"(first: vertex {int(zero[0])})", "WEIGHTS_0")
    w = scipy.sparse.diags(1.0 / sums) @ w
    w = scipy.sparse.csr_matrix(w)
    rest = _skin(bind, w, skinning)
    return GltfSkin(vertices=rest, faces=np.concatenate(faces), bind_vertices=bind,
                    joint_names=_unique_names([doc.node_name(j) for j in joints]),
                    parents=np.asarray(parents, dtype=np.int64), rest_world=rest_world,
                    inverse_bind=ibm, weights=w)


def _skin(points: np.ndarray, weights: scipy.sparse.csr_matrix, matrices: np.ndarray) -> np.ndarray:
    """Linear blend skinning: (V, 3) points, (V, J) weights, (J, 4, 4) matrices -> (V, 3)."""
    out = np.zeros_like(points)
    coo = weights.tocoo()
    for j in np.unique(coo.col):
        sel = coo.col == j
        v = coo.row[sel]
        out[v] += coo.data[sel, None] * _transform(points[v], matrices[j])
    return out


@dataclass(frozen=True)
class JointTracks:
    """What :func:`read_joint_tracks` finds in a skinned, translation-animated glTF."""

    joint_names: tuple
    times: np.ndarray          # (F,)
    positions: np.ndarray      # (F, J, 3) joint world positions at each input time
    node_positions: np.ndarray  # (J, 3) world positions from the nodes alone (no animation)
    channels: int


def read_joint_tracks(path, skin: int = 0, animation: int = 0) -> JointTracks:
    """Joint world positions per animation input time (translation channels, and rotation
    channels -- hinged joints -- sampled at the same times; others ignored)."""
    from core.quaternion import to_matrix
    doc = _Document(path)
    gltf = doc.gltf
    joints = gltf.skins[skin].joints
    anim = gltf.animations[animation] if gltf.animations else None
    tracks, turns, times = {}, {}, np.zeros(1)
    if anim is not None:
        for k, ch in enumerate(anim.channels):
            if ch.target.path in ("translation", "rotation"):
                sampler = anim.samplers[ch.sampler]
                field = f"animations[{animation}].samplers[{ch.sampler}]"
                out = doc.accessor(sampler.output, field + ".output").astype(np.float64)
                if ch.target.path == "translation":
                    times = doc.accessor(sampler.input, field + ".input")[:, 0].astype(np.float64)
                    tracks[ch.target.node] = out
                else:
                    turns[ch.target.node] = out

    def world(i, frame):
        t = None if frame is None or i not in tracks else tracks[i][frame]
        m = local_matrix(gltf.nodes[i], t)
        if frame is not None and i in turns:
            scale = np.asarray(gltf.nodes[i].scale if gltf.nodes[i].scale is not None else (1.0, 1.0, 1.0))
            m[:3, :3] = to_matrix(turns[i][min(frame, len(turns[i]) - 1)]) * scale[None, :]
        return m if i not in doc.parent else world(doc.parent[i], frame) @ m

    frames = [np.array([world(j, f)[:3, 3] for j in joints]) for f in range(len(times))]
    return JointTracks(tuple(gltf.nodes[j].name for j in joints), times, np.stack(frames),
                       np.array([world(j, None)[:3, 3] for j in joints]), len(tracks))
