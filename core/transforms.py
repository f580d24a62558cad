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


class TransformError(ValueError):
    """Arrays of the wrong shape or values (names which and why)."""


# --------------------------------------------------------------------------- quaternions
def quat_from_matrix(m) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions x y z w, ``w >= 0``."""
    m = np.asarray(m, dtype=np.float64)
    t = np.trace(m, axis1=-2, axis2=-1)
    d = np.diagonal(m, axis1=-2, axis2=-1)
    # Shepperd's method: build from the largest of (w, x, y, z) for stability.
    cand = np.stack([1 + t, 1 + 2 * d[..., 0] - t, 1 + 2 * d[..., 1] - t, 1 + 2 * d[..., 2] - t], -1)
    k = np.argmax(cand, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-300)) * 2  # 4 * |largest|
    q = np.empty(m.shape[:-2] + (4,))
    a = m
    w_ = k == 0
    x_ = k == 1
    y_ = k == 2
    z_ = k == 3
    q[..., 3] = np.select([w_, x_, y_, z_], [s / 4, (a[..., 2, 1] - a[..., 1, 2]) / s,
                                              (a[..., 0, 2] - a[..., 2, 0]) / s, (a[..., 1, 0] - a[..., 0, 1]) / s])
    q[..., 0] = np.select([w_, x_, y_, z_], [(a[..., 2, 1] - a[..., 1, 2]) / s, s / 4,
                                              (a[..., 0, 1] + a[..., 1, 0]) / s, (a[..., 0, 2] + a[..., 2, 0]) / s])
    q[..., 1] = np.select([w_, x_, y_, z_], [(a[..., 0, 2] - a[..., 2, 0]) / s, (a[..., 0, 1] + a[..., 1, 0]) / s,
                                              s / 4, (a[..., 1, 2] + a[..., 2, 1]) / s])
    q[..., 2] = np.select([w_, x_, y_, z_], [(a[..., 1, 0] - a[..., 0, 1]) / s, (a[..., 0, 2] + a[..., 2, 0]) / s,
                                              (a[..., 1, 2] + a[..., 2, 1]) / s, s / 4])
    return canonical(q)


def quat_to_matrix(q) -> np.ndarray:
    """(..., 4) quaternions x y z w (normalised here) -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def quat_multiply(a, b) -> np.ndarray:
    """(..., 4) Hamilton products ``a * b`` (x y z w): rotate by b, then by a."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], -1)


def quat_conjugate(q) -> np.ndarray:
    """(..., 4) the inverse of unit quaternions."""
    q = np.array(q, dtype=np.float64)
    q[..., :3] *= -1
    return q


def quat_rotate(q, v) -> np.ndarray:
    """(..., 3) vectors ``v`` rotated by unit quaternions ``q`` (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, w = q[..., :3], q[..., 3:4]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def canonical(q) -> np.ndarray:
    """(..., 4) unit quaternions with ``w >= 0`` (q and -q are the same rotation)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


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
        raise TransformError(f"rest_world[{int(np.flatnonzero(bad)[0])}]: rest transform has a zero scale")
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
        self.rest_quat = quat_from_matrix(self.rest_rotation)       # (J, 4)
        self.child = np.flatnonzero(self.parents >= 0)
        self.parent_of_child = self.parents[self.child]
        self._parent_rest_t = np.ascontiguousarray(
            self.rest_rotation[self.parent_of_child].transpose(0, 2, 1))   # (C, 3, 3): R_p^-1
        q = self.rest_quat.copy()
        if len(self.child):
            q[self.child] = canonical(quat_multiply(quat_conjugate(self.rest_quat[self.parent_of_child]),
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
        return canonical(quat_multiply(q, self.rest_quat))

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
            inv = quat_conjugate(world[p])
            t[c] = quat_rotate(inv, x[c] - x[p])
            q[c] = canonical(quat_multiply(inv, world[c]))
        return t, q

    def world(self, positions, rotations=None) -> np.ndarray:
        """(J, 4, 4) world transforms of a pose (rotation ``W_j``, translation the position)."""
        x = np.asarray(positions, dtype=np.float64)
        m = np.tile(np.eye(4), (len(self), 1, 1))
        m[:, :3, :3] = quat_to_matrix(self.world_rotations(rotations))
        m[:, :3, 3] = x
        return m
