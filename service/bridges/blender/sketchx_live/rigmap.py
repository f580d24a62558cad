"""Joints of the stream -> pose bones of an armature (``mathutils``).

The server speaks glTF axes (Y up); Blender is Z up, and its glTF importer maps glTF
``(x, y, z)`` to Blender ``(x, -z, y)``: the matrix :data:`AXES`. A joint's world transform
``[W_j | x_j]`` (from the ``trs/`` frame) becomes ``AXES @ [W_j | x_j] @ AXES⁻¹`` in Blender.

A bone need not have the joint's orientation (Blender's importer turns bones to point at their
children), so each matched bone keeps a constant offset ``C_b = J_rest⁻¹ @ bone_rest_world``
from the joint's rest transform; a pose puts the bone at ``J_pose @ C_b`` in the world. Bone
heads therefore sit exactly on the streamed joint positions. ``matrix_basis`` is computed from
the bones' rest matrices and parents directly (no depsgraph updates in between).

Joints are matched to bones by name: exactly, else ignoring case; a ``{joint: bone}`` mapping
overrides both.
"""
from mathutils import Matrix, Quaternion, Vector

#: glTF (Y up) -> Blender (Z up): (x, y, z) -> (x, -z, y).
AXES = Matrix(((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -1.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
AXES_INV = AXES.inverted()


def joint_matrix(position, rotation_xyzw) -> Matrix:
    """A joint's world transform in Blender's axes from glTF position and quaternion x y z w."""
    x, y, z, w = rotation_xyzw
    m = Matrix.Translation(Vector(position)) @ Quaternion((w, x, y, z)).to_matrix().to_4x4()
    return AXES @ m @ AXES_INV


def rest_world_rotations(parents, rest_local) -> list:
    """Joint world rest rotations (x y z w) composed from the snapshot's ``rest_local``."""
    out = [None] * len(parents)

    def world(j):
        if out[j] is None:
            x, y, z, w = rest_local[j][3:7]
            q = Quaternion((w, x, y, z))
            p = parents[j]
            out[j] = q if p < 0 else world(p) @ q
        return out[j]

    for j in range(len(parents)):
        world(j)
    return [(q.x, q.y, q.z, q.w) for q in out]


class BoneMap:
    """Which pose bone follows which joint, and the constant offsets between them.

    Parameters
    ----------
    armature : a Blender armature object
    snapshot : ``link.Snapshot`` (joint names, parents, rest positions, ``rest_local``)
    mapping : {joint name: bone name}, optional
    """

    def __init__(self, armature, snapshot, mapping=None):
        self.armature = armature
        self.joint_names = list(snapshot.joint_names)
        bones = armature.data.bones
        by_lower = {b.name.lower(): b.name for b in bones}
        mapping = dict(mapping or {})
        self.pairs = []                   # (joint index, bone name)
        self.unmatched = []
        for j, name in enumerate(snapshot.joint_names):
            bone = mapping.get(name) or (name if name in bones else by_lower.get(name.lower()))
            if bone is None or bone not in bones:
                self.unmatched.append(name)
            else:
                self.pairs.append((j, bone))
        rest_q = rest_world_rotations(snapshot.parents, snapshot.rest_local)
        world = armature.matrix_world
        self.offset = {}
        for j, bone in self.pairs:
            rest = joint_matrix(snapshot.rest_positions[j], rest_q[j])
            self.offset[bone] = rest.inverted() @ world @ bones[bone].matrix_local
        # parents first, so each bone's parent pose is known when its basis is computed
        depth = {b.name: len(b.parent_recursive) for b in bones}
        self.pairs.sort(key=lambda p: depth[p[1]])

    def targets(self, trs) -> dict:
        """{bone: armature-space pose matrix} for one frame's joint data."""
        inv = self.armature.matrix_world.inverted()
        return {bone: inv @ joint_matrix(trs[j][0:3], trs[j][3:7]) @ self.offset[bone] for j, bone in self.pairs}

    def bases(self, trs) -> dict:
        """{bone: matrix_basis} that put each mapped bone at its target (parents first)."""
        bones = self.armature.data.bones
        pose = self.targets(trs)
        out = {}
        for _, name in self.pairs:
            bone = bones[name]
            target = pose[name]
            if bone.parent is None:
                out[name] = bone.matrix_local.inverted() @ target
            else:
                parent_pose = pose.get(bone.parent.name)
                if parent_pose is None:
                    parent_pose = self.armature.pose.bones[bone.parent.name].matrix
                out[name] = (bone.matrix_local.inverted() @ bone.parent.matrix_local
                             @ parent_pose.inverted() @ target)
        return out

    def apply(self, trs) -> None:
        """Pose the armature with one frame."""
        pbones = self.armature.pose.bones
        for name, basis in self.bases(trs).items():
            pbones[name].matrix_basis = basis
