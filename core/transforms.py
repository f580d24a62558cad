"""Joint transforms: world positions (+ optional world rotations) -> parent-relative TRS.

What engine skeletons consume is each joint's transform relative to its parent (glTF's node
``translation`` / ``rotation``, Godot's and Unity's local bone transforms). The method moves
joints by translation, and hinge joints (a jaw) may also turn; a pose says where each joint
is (world positions) and, optionally, how it turned (``Pose.rotations``: world-from-rest
rotations). This module turns that into local transforms, with the conventions of the glTF
export's joint nodes (``docs/protocol.md`` §Local transforms):

- a joint's **rest rotation** is the rotation nearest to the linear part of its rest world
  transform (polar decomposition): rest scale and shear are left out, as in the exported file;
- its **world rotation** in a pose is ``W_j = Q_j * R_j`` (``Q_j`` the pose's world-from-rest
  rotation, identity when the pose has none; ``R_j`` the rest rotation);
- its **local transform** relative to its parent p: translation ``W_p^-1 (x_j - x_p)``,
  rotation ``W_p^-1 * W_j``; a root's local transform is its world transform. Scale is 1.

Quaternions are ``(x, y, z, w)`` (glTF order), unit, with ``w >= 0``. Pure numpy.
"""
from __future__ import annotations

import numpy as np

from .errors import CoreError
from .quaternion import canonical, conjugate, from_matrix, multiply, rotate, to_matrix


class TransformError(CoreError):
    """Arrays of the wrong shape or values (names which and why); ``joint``: the index of the
    joint at fault, when there is one."""

    def __init__(self, message: str, joint: int | None = None):
        super().__init__(message)
        self.joint = joint


# --------------------------------------------------------------------------- rig
def rest_rotations(rest_world) -> np.ndarray:
    """(J, 3, 3): the proper rotation nearest to each rest transform's linear part.

    Parameters
    ----------
    rest_world : (J, 4, 4) float, world rest transforms (column vectors)

    Raises :class:`TransformError` naming the first joint whose rest transform has a zero scale.
    """
    rest = np.asarray(rest_world, dtype=np.float64)
    if rest.ndim != 3 or rest.shape[1:] != (4, 4):
        raise TransformError(f"rest_world: expected (J, 4, 4), got {rest.shape}")
    u, sv, vt = np.linalg.svd(rest[:, :3, :3])
    bad = sv[:, -1] < 1e-12 * np.maximum(sv[:, 0], 1e-300)
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise TransformError(f"rest_world[{j}]: rest transform has a zero scale", j)
    u[:, :, 2] *= np.sign(np.linalg.det(u @ vt))[:, None]
    return u @ vt


class JointFrames:
    """A rig's hierarchy and rest rotations, derived once at load; poses -> transforms.

    Parameters
    ----------
    parents : (J,) int, parent index per joint, -1 for a root
    rest_world : (J, 4, 4) float, world rest transforms
    """

    def __init__(self, parents, rest_world):
        self.parents = np.asarray(parents, dtype=np.int64).reshape(-1)
        J = len(self.parents)
        rest = np.asarray(rest_world, dtype=np.float64)
        if rest.shape != (J, 4, 4):
            raise TransformError(f"rest_world: expected ({J}, 4, 4), got {rest.shape}")
        if np.any(self.parents < -1) or np.any(self.parents >= J):
            raise TransformError("parents: index out of range")
        self.rest_rotation = rest_rotations(rest)                   # (J, 3, 3)
        self.rest_quat = from_matrix(self.rest_rotation)       # (J, 4)
        self.child = np.flatnonzero(self.parents >= 0)
        self.parent_of_child = self.parents[self.child]
        self._parent_rest_t = np.ascontiguousarray(
            self.rest_rotation[self.parent_of_child].transpose(0, 2, 1))   # (C, 3, 3): R_p^-1
        q = self.rest_quat.copy()
        if len(self.child):
            q[self.child] = canonical(multiply(conjugate(self.rest_quat[self.parent_of_child]),
                                                    self.rest_quat[self.child]))
        self._rest_local_q = q
        self.rest_positions = rest[:, :3, 3].copy()
        self.rest_local = self.local(self.rest_positions)           # (translations, rotations)

    @classmethod
    def of_rig(cls, rig) -> "JointFrames":
        """From a ``core.character.Rig`` (or anything with ``parents`` and ``rest_world``)."""
        return cls(rig.parents, rig.rest_world)

    def __len__(self) -> int:
        return len(self.parents)

    def world_rotations(self, rotations=None) -> np.ndarray:
        """(J, 4): each joint's world rotation ``Q_j * R_j``.

        ``rotations`` : (J, 4) world-from-rest quaternions x y z w, or None (all identity).
        """
        if rotations is None:
            return self.rest_quat.copy()
        q = np.asarray(rotations, dtype=np.float64)
        if q.shape != (len(self), 4) or not np.all(np.isfinite(q)):
            raise TransformError(f"rotations: expected ({len(self)}, 4) finite, got {q.shape}")
        n = np.linalg.norm(q, axis=1)
        if np.any(n < 1e-9):
            raise TransformError(f"rotations[{int(np.flatnonzero(n < 1e-9)[0])}]: zero quaternion")
        return canonical(multiply(q, self.rest_quat))

    def local(self, positions, rotations=None):
        """Parent-relative transforms of a pose.

        Parameters
        ----------
        positions : (J, 3) float, joint world positions, rig order
        rotations : (J, 4) float or None, world-from-rest rotations (x y z w)

        Returns
        -------
        translations : (J, 3) float64, in the parent's frame (roots: world)
        rotations : (J, 4) float64 unit quaternions x y z w, ``w >= 0``
        """
        x = np.asarray(positions, dtype=np.float64)
        if x.shape != (len(self), 3):
            raise TransformError(f"positions: expected ({len(self)}, 3), got {x.shape}")
        t = x.copy()
        c, p = self.child, self.parent_of_child
        if rotations is None:  # the method's translation-only poses: rest rotations throughout
            if len(c):
                t[c] = np.einsum("cij,cj->ci", self._parent_rest_t, x[c] - x[p])
            return t, self._rest_local_q.copy()
        world = self.world_rotations(rotations)
        q = world.copy()
        if len(c):
            inv = conjugate(world[p])
            t[c] = rotate(inv, x[c] - x[p])
            q[c] = canonical(multiply(inv, world[c]))
        return t, q

    def world(self, positions, rotations=None) -> np.ndarray:
        """(J, 4, 4) world transforms of a pose (rotation ``W_j``, translation the position)."""
        x = np.asarray(positions, dtype=np.float64)
        m = np.tile(np.eye(4), (len(self), 1, 1))
        m[:, :3, :3] = to_matrix(self.world_rotations(rotations))
        m[:, :3, 3] = x
        return m
