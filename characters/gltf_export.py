"""Writing skinned ``.glb`` files of poses and animations, keeping the source glTF document.

:func:`export_positions` writes a character's
poses; a character made from a glTF file is written from that file's document
(:func:`build_from_source`), any other one as a new document
(:func:`characters.gltf_build.build_gltf`).

Keeping the source: only the skin and the animation are new.

A character whose mesh is a glTF file (``"mesh": "head.glb"`` in its manifest, or a skinned
``.glb`` given directly) is exported from that file's own document: its materials, textures,
images, samplers, UVs, normals, tangents, morph targets, cameras, node names and node
hierarchy are kept as they are. What changes:

- every buffer becomes the one binary chunk of the ``.glb`` (external and ``data:`` buffers
  and images are embedded; bufferViews keep their contents);
- **rig from the source's skin** (``"rig": {"from": "skin"}``): the skin's joint nodes are the
  joints; the skin and its inverse bind matrices are kept; joint nodes written as ``matrix`` are
  rewritten as translation / rotation / scale (glTF animates TRS only);
- **rig given in the manifest** (a mesh that had no skin, e.g. the Lee Perry-Smith head): one new
  node per joint (named as the joints, the rig's hierarchy, roots added to the scene), and a skin
  per distinct world transform of the mesh nodes, whose inverse bind matrices include that
  transform (glTF ignores a skinned mesh node's own transform, the positions stay as stored);
- ``JOINTS_0`` / ``WEIGHTS_0`` of every primitive are the character's weights (4 largest per
  vertex), the primitives being those the importer read, in its order
  (:func:`characters.gltf_import.mesh_primitives`);
- the file's animations are replaced by one ``translation`` channel per joint node.
"""
from __future__ import annotations

import base64
import dataclasses
import mimetypes
from pathlib import Path
from urllib.parse import unquote

import numpy as np
import pygltflib
from scipy.spatial.transform import Rotation

from core.character import Character, Rig

from . import CharacterFileError
from files.atomic import write_bytes_atomic
from .gltf_build import (_FLOAT, _UBYTE, _USHORT, GENERATOR, ExportError, _Blob, add_rig_nodes, add_skin,
                          add_translation_animation, animation_positions, build_gltf, check_frames, file_rig,
                          glb_bytes, joint_local_frames, local_translations, pose_positions,
                          skin_influences)
from .gltf_import import GltfDocument, mesh_primitives
from .gltf_prune import prune_unused

GLTF_SUFFIXES = (".glb", ".gltf")


def source_gltf(character: Character):
    """The glTF file ``character``'s mesh was read from, or None (an OBJ, PLY, the default...)."""
    mesh = character.metadata.get("files", {}).get("mesh")
    if mesh and Path(mesh).suffix.lower() in GLTF_SUFFIXES and Path(mesh).is_file():
        return Path(mesh)
    return None


# --------------------------------------------------------------------------- the document
def _embed_buffers(doc: GltfDocument, blob: _Blob) -> None:
    """Every bufferView's bytes into ``blob`` (buffer 0); images with a URI become bufferViews."""
    gltf = doc.gltf
    for view in gltf.bufferViews:
        start = view.byteOffset or 0
        data = doc.buffers[view.buffer][start:start + view.byteLength]
        view.buffer, view.byteOffset = 0, blob.add_bytes(data)
    for i, image in enumerate(gltf.images or []):
        if image.uri is None:
            continue
        if image.uri.startswith("data:"):
            head, _, payload = image.uri.partition(",")
            data = base64.b64decode(payload)
            mime = head[5:].split(";")[0] or image.mimeType
        else:
            file = doc.path.parent / unquote(image.uri)
            if not file.is_file():
                raise CharacterFileError(doc.path, f"image file {str(file)!r} not found", f"images[{i}].uri")
            data = file.read_bytes()
            mime = image.mimeType or mimetypes.guess_type(file.name)[0]
        if mime not in ("image/png", "image/jpeg"):
            raise ExportError(f"{doc.path}: images[{i}]: cannot embed an image of type {mime!r}")
        gltf.bufferViews.append(pygltflib.BufferView(buffer=0, byteOffset=blob.add_bytes(data),
                                                     byteLength=len(data)))
        image.uri, image.bufferView, image.mimeType = None, len(gltf.bufferViews) - 1, mime
    gltf.buffers = []


def _trs(node) -> None:
    """Rewrite a node's ``matrix`` as translation / rotation / scale (ExportError on shear)."""
    if node.matrix is None:
        return
    m = np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T
    linear = m[:3, :3]
    scale = np.linalg.norm(linear, axis=0)
    if np.any(scale < 1e-12):
        raise ExportError(f"node {node.name!r}: matrix has a zero scale")
    rot = linear / scale
    if np.linalg.det(rot) < 0:
        scale[0], rot[:, 0] = -scale[0], -rot[:, 0]
    if np.abs(rot.T @ rot - np.eye(3)).max() > 1e-5:
        raise ExportError(f"node {node.name!r}: matrix has shear, which an animated node cannot hold")
    node.matrix = None
    node.translation = [float(x) for x in m[:3, 3]]
    node.rotation = [float(x) for x in Rotation.from_matrix(rot).as_quat()]
    node.scale = [float(x) for x in scale]


def node_translations(doc: GltfDocument, joint_nodes, positions) -> np.ndarray:
    """Local translations of ``joint_nodes`` that put them at world ``positions`` (F, J, 3),
    every node keeping its rest rotation and scale (the method moves joints by translation).

    Non-joint nodes between joints keep their local transforms and follow their parents.
    """
    positions = np.asarray(positions, dtype=np.float64)
    index = {int(n): k for k, n in enumerate(joint_nodes)}
    world_t = {}

    def at(n):                                   # (F, 3) world translation of node n per frame
        if n not in world_t:
            if n in index:
                world_t[n] = positions[:, index[n]]
            else:
                p = doc.parent.get(n)
                local = doc.local(n)[:3, 3]
                world_t[n] = (np.broadcast_to(doc.world[n][:3, 3], positions[:, 0].shape) if p is None
                              else at(p) + doc.world[p][:3, :3] @ local)
        return world_t[n]

    out = np.empty_like(positions)
    for n, k in index.items():
        p = doc.parent.get(n)
        out[:, k] = positions[:, k] if p is None else (at(n) - at(p)) @ np.linalg.inv(doc.world[p][:3, :3]).T
    return out


def build_from_source(character: Character, source, times, positions, *, node_positions=None,
                      animation_name: str = "sketchx") -> pygltflib.GLTF2:
    """The source glTF document of ``character`` with its skin and animation (see the module
    docstring); ``times``, ``positions``, ``node_positions`` as for
    :func:`characters.gltf_build.build_gltf`."""
    times, positions = check_frames(times, positions, len(character.rig))
    from_skin = character.metadata.get("rig_from") == "skin"
    doc = GltfDocument(source)
    parts = mesh_primitives(doc, skin=character.metadata.get("skin") if from_skin else None,
                            skinned=from_skin)
    count = sum(doc.gltf.accessors[prim.attributes.POSITION].count for _, _, prim in parts)
    if count != len(character.vertices):
        raise ExportError(f"{source}: the file's meshes have {count} vertices, the character "
                          f"{len(character.vertices)}: not the mesh this character was made from")
    gltf = doc.gltf
    blob = _Blob(gltf)
    _embed_buffers(doc, blob)
    added = list(character.metadata.get("added_joints") or []) if from_skin else []
    if not added:              # a face added to a body: the body's own animations are kept
        gltf.animations = []
    gltf.asset.generator = f"{GENERATOR} (from {gltf.asset.generator or Path(source).name})"

    rig = character.rig
    animated = None
    if from_skin:
        skin = gltf.nodes[parts[0][0]].skin
        joint_nodes = list(gltf.skins[skin].joints)
        for n in joint_nodes:
            _trs(gltf.nodes[n])
        skins = {n: skin for n, _, _ in parts}
        body = len(joint_nodes)
        frames, turns = node_translations(doc, joint_nodes, positions[:, :body]), None
        if node_positions is not None:
            for n, t in zip(joint_nodes, node_translations(doc, joint_nodes, np.asarray(node_positions)[None, :body])[0]):
                gltf.nodes[n].translation = [float(x) for x in t]
        if added:
            new_nodes, new_frames = _add_face_nodes(doc, blob, skin, joint_nodes, rig, positions, node_positions)
            joint_nodes = joint_nodes + new_nodes
            frames, turns = new_frames, _face_turns(doc, joint_nodes, rig, character, positions, body)
            animated = new_nodes
    else:
        rig = file_rig(rig)
        joint_nodes, roots = add_rig_nodes(gltf, rig, node_positions, character)
        scene = gltf.scenes[gltf.scene or 0] if gltf.scenes else None
        if scene is None:
            gltf.scenes = [pygltflib.Scene(nodes=[r for r in range(len(gltf.nodes)) if r not in doc.parent])]
            gltf.scene = 0
        else:
            scene.nodes = list(scene.nodes or []) + roots
        skins, by_matrix = {}, {}
        for n, _, _ in parts:
            key = np.round(doc.world[n], 12).tobytes()
            if key not in by_matrix:
                by_matrix[key] = add_skin(gltf, blob, rig, joint_nodes, roots,
                                          f"{character.name}-rig" + (f"-{len(by_matrix)}" if by_matrix else ""),
                                          mesh_world=doc.world[n])
            skins[n] = by_matrix[key]
        frames, turns = joint_local_frames(character, rig, positions)

    joints, weights = skin_influences(character.weights)
    joint_type = _UBYTE if len(rig) <= 256 else _USHORT
    base, used = 0, set()
    for n in dict.fromkeys(n for n, _, _ in parts):          # mesh nodes in the importer's order
        node = gltf.nodes[n]
        if node.mesh in used:                     # one mesh used by two nodes: this one gets a copy
            mesh = gltf.meshes[node.mesh]
            gltf.meshes.append(pygltflib.Mesh(
                name=mesh.name, weights=mesh.weights, extras=mesh.extras,
                primitives=[pygltflib.Primitive(**{**vars(p), "attributes": pygltflib.Attributes(**vars(p.attributes))})
                            for p in mesh.primitives]))
            node.mesh = len(gltf.meshes) - 1
        used.add(node.mesh)
        for prim in gltf.meshes[node.mesh].primitives:
            attrs = prim.attributes
            size = gltf.accessors[attrs.POSITION].count
            attrs.JOINTS_0 = blob.add(joints[base:base + size], joint_type, "VEC4", pygltflib.ARRAY_BUFFER)
            attrs.WEIGHTS_0 = blob.add(weights[base:base + size], _FLOAT, "VEC4", pygltflib.ARRAY_BUFFER)
            for k in range(1, 8):                 # the character's weights replace every set
                for name in (f"JOINTS_{k}", f"WEIGHTS_{k}"):
                    if getattr(attrs, name, None) is not None:
                        setattr(attrs, name, None)
            base += size
        node.skin = skins[n]

    add_translation_animation(gltf, blob, animated or joint_nodes, times, frames, animation_name, turns)
    gltf.set_binary_blob(blob.finish())
    prune_unused(gltf)                # the replaced weights, bind matrices and animations
    return gltf


def _add_face_nodes(doc: GltfDocument, blob: _Blob, skin: int, joint_nodes, rig: Rig, positions,
                    node_positions=None):
    """Nodes for the joints a face added to a body's skin (``characters/bodyrig.py``): each a
    child of its parent joint's node at its rest position, appended to the skin with the inverse
    bind matrix that makes it skin like its parent at rest (``IBM = G^-1 G_parent IBM_parent``).
    Returns (the new node indices, their local translations (F, K, 3) per frame)."""
    gltf = doc.gltf
    body = len(joint_nodes)
    sk = gltf.skins[skin]
    if sk.inverseBindMatrices is None:
        ibm = np.tile(np.eye(4), (body, 1, 1))
    else:
        ibm = doc.accessor(sk.inverseBindMatrices).astype(np.float64).reshape(body, 4, 4).transpose(0, 2, 1)
    new_nodes, new_ibm, frames = [], [], []
    positions = np.asarray(positions, dtype=np.float64)
    for k in range(body, len(rig)):
        p = int(rig.parents[k])
        if not 0 <= p < body:
            raise ExportError(f"joint {rig.joint_names[k]!r}: an added joint must hang on a joint of the skin")
        pn = joint_nodes[p]
        parent_world = doc.world[pn]
        rest = rig.rest_world[k, :3, 3]
        local = np.linalg.inv(parent_world) @ np.append(rest, 1.0)
        node = pygltflib.Node(name=rig.joint_names[k], translation=[float(x) for x in local[:3]])
        gltf.nodes.append(node)
        n = len(gltf.nodes) - 1
        gltf.nodes[pn].children = list(gltf.nodes[pn].children or []) + [n]
        world = parent_world.copy()
        world[:3, 3] = rest
        new_ibm.append(np.linalg.inv(world) @ parent_world @ ibm[p])
        inv_linear = np.linalg.inv(parent_world[:3, :3])
        frames.append((positions[:, k] - positions[:, p]) @ inv_linear.T)
        if node_positions is not None:
            npos = np.asarray(node_positions, dtype=np.float64)
            node.translation = [float(x) for x in inv_linear @ (npos[k] - npos[p])]
        new_nodes.append(n)
    all_ibm = np.concatenate([ibm, np.stack(new_ibm)])
    sk.joints = list(joint_nodes) + new_nodes
    sk.inverseBindMatrices = blob.add(all_ibm.transpose(0, 2, 1).reshape(len(all_ibm), 16), _FLOAT, "MAT4")
    return new_nodes, np.stack(frames, axis=1)


def _face_turns(doc: GltfDocument, joint_nodes, rig: Rig, character: Character, positions, body: int):
    """Local rotations (F, K, 4) of the added face nodes that the face's hinges turn (the jaw),
    or None: a node whose rest world rotation is its parent's, turned in the world by Q, has
    the local rotation ``R_parent^-1 Q R_parent``."""
    from core.hinge import hinge_rotations
    q = hinge_rotations(character, positions)
    if q is None:
        return None
    q = q[:, body:]
    if np.allclose(q[..., :3], 0.0, atol=1e-15):
        return None
    out = np.empty_like(q)
    for k in range(body, len(rig)):
        parent = doc.world[joint_nodes[int(rig.parents[k])]][:3, :3]
        r = Rotation.from_matrix(parent / np.linalg.norm(parent, axis=0))
        out[:, k - body] = (r.inv() * Rotation.from_quat(q[:, k - body]) * r).as_quat()
    return out


# --------------------------------------------------------------------------- writing files
def build(character: Character, times, positions, **kwargs) -> pygltflib.GLTF2:
    """The glTF document of ``character`` animated through ``positions``: from its source glTF
    when it has one (:func:`build_from_source`), else a new one (:func:`build_gltf`), in metres
    (a character of ``metres_per_unit`` s is scaled by s: glTF's unit is the metre)."""
    source = source_gltf(character)
    if source is not None:                        # glTF characters are metres already
        return build_from_source(character, source, times, positions, **kwargs)
    s = character.metres_per_unit
    if s != 1.0:                                  # glTF is metres: scale the mesh, rig and frames
        rest = character.rig.rest_world.copy()
        rest[:, :3, 3] *= s
        character = dataclasses.replace(character, vertices=character.vertices * s, metres_per_unit=1.0,
                                        rig=Rig(character.rig.joint_names, character.rig.parents, rest))
        positions = np.asarray(positions, dtype=np.float64) * s
        if kwargs.get("node_positions") is not None:
            kwargs["node_positions"] = np.asarray(kwargs["node_positions"], dtype=np.float64) * s
    return build_gltf(character, times, positions, **kwargs)


def export_positions(path, character: Character, times, positions, **kwargs) -> Path:
    """Build (see :func:`build`) and write a .glb atomically (temp file + rename)."""
    return write_bytes_atomic(path, glb_bytes(build(character, times, positions, **kwargs)))


__all__ = ["source_gltf", "build_from_source", "node_translations", "build", "export_positions"]
