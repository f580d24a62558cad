"""Hinge joints: a joint whose stroke drives a rotation (beyond the paper; e.g. a jaw).

The paper moves joints only. A hinge (declared in the setup: :class:`core.character.Hinge`)
turns its joint about a fixed **pivot** and **axis**: whatever surface the stroke is on, the
joint's target position (from the map M, the ray cast, the reach limits) is projected onto
the circle the joint's rest position describes about the axis, the angle

    θ = atan2(a · (u0 × u), u0 · u),   u0 = rest − pivot, u = target − pivot (both ⟂ a)

is clamped to the hinge's limits, and the joint goes to ``pivot + R(θ)(rest − pivot)``: the
chin follows the stroke on an arc. The joint's rotation is R(θ) (world from rest), and the
joints it **carries** (the lower lip on a jaw) are turned with it about the pivot, each from
the position its own region gives it, and share the rotation. Skinning then rotates the
vertices these joints weigh (``core.skinning.skin``), so the lips part.
"""
from __future__ import annotations

import math

import numpy as np

from . import kernels


#: A position within this fraction of the radius of a hinge's circle is on its arc.
ON_ARC = 1e-4


class HingeModel:
    """Load-time data of one hinge.

    Parameters
    ----------
    joint : int, rig index of the hinge joint
    rest : (3,) its rest position
    pivot, axis : (3,) the hinge line (axis of unit length)
    limits : (lo, hi) radians
    carried : (k,) int, rig indices of the carried joints
    reach : float, the largest distance the joint may travel from rest (inf: none)
    """

    def __init__(self, joint, rest, pivot, axis, limits, carried, reach=math.inf, carried_rest=None,
                 carried_reach=None, follows=(), follow=0.0):
        self.joint = int(joint)
        self.pivot = np.asarray(pivot, dtype=np.float64)
        a = np.asarray(axis, dtype=np.float64)
        self.axis = a / np.linalg.norm(a)
        self.rest = np.asarray(rest, dtype=np.float64)
        u0 = self.rest - self.pivot
        u0 = u0 - self.axis * float(u0 @ self.axis)
        self.radius = float(np.linalg.norm(u0))
        self._axial = float((self.rest - self.pivot) @ self.axis)
        if self.radius <= 0:
            raise ValueError("hinge: the joint lies on its own axis")
        self.e1 = u0 / self.radius
        self.e2 = np.cross(self.axis, self.e1)
        lo, hi = float(limits[0]), float(limits[1])
        if math.isfinite(reach) and reach < 2 * self.radius:
            turn = 2.0 * math.asin(reach / (2 * self.radius))
            lo, hi = max(lo, -turn), min(hi, turn)
        self.limits = (lo, hi)
        self.carried = np.asarray(carried, dtype=np.int64)
        #: The joints that turn by ``follow`` of its angle (``core.character.Hinge.follows``).
        self.follows = np.asarray(follows, dtype=np.int64).reshape(-1)
        self.follow = float(follow)
        #: The joints a turn moves: the hinge joint, the joints it carries, the joints following it.
        self.moved = np.concatenate([[self.joint], self.carried, self.follows]).astype(np.int64)
        self._k_turned = 1 + len(self.carried)           # rows of ``moved`` the kernel turns
        self._alone = len(self.moved) == 1
        k = len(self.carried)
        self.carried_rest = (np.zeros((k, 3)) if carried_rest is None
                             else np.asarray(carried_rest, dtype=np.float64).reshape(k, 3))
        self.carried_reach = (np.full(k, np.inf) if carried_reach is None
                              else np.asarray(carried_reach, dtype=np.float64).reshape(k))
        self._e1 = tuple(float(x) for x in self.e1)
        self._e2 = tuple(float(x) for x in self.e2)
        self._c = tuple(float(x) for x in self.pivot)
        # the same as owned, writable arrays for the compiled turn (core.kernels)
        self._k = dict(pivot=np.array(self.pivot), axis=np.array(self.axis), e1=np.array(self.e1),
                       e2=np.array(self.e2), rest=np.array(self.rest).reshape(1, 3))
        self._carried_rest = np.array(self.carried_rest)
        self._carried_reach = np.array(self.carried_reach)
        self._limited = bool(np.isfinite(self.carried_reach).any())

    def angle_of(self, p) -> float:
        """The hinge angle of a position (its projection on the hinge's circle)."""
        dx, dy, dz = float(p[0]) - self._c[0], float(p[1]) - self._c[1], float(p[2]) - self._c[2]
        e1, e2 = self._e1, self._e2
        return math.atan2(dx * e2[0] + dy * e2[1] + dz * e2[2], dx * e1[0] + dy * e1[1] + dz * e1[2])

    def on_arc(self, p) -> bool:
        """Whether p lies on the joint's circle about the axis (within ``ON_ARC`` × radius)."""
        d = np.asarray(p, dtype=np.float64) - self.pivot
        axial = float(d @ self.axis) - self._axial
        radial = float(np.linalg.norm(d - self.axis * float(d @ self.axis))) - self.radius
        return abs(axial) <= ON_ARC * self.radius and abs(radial) <= ON_ARC * self.radius

    def at(self, theta: float) -> np.ndarray:
        """(3,) the joint's position at angle θ."""
        return self.rotate(theta, self._k["rest"])[0]

    def rotate(self, theta: float, points) -> np.ndarray:
        """(n, 3) points turned by θ about the hinge line (``core.kernels.hinge_rotate``: the
        rotation matrix of :func:`core.quaternion.to_matrix`)."""
        pts = np.array(points, dtype=np.float64).reshape(-1, 3)
        out = np.empty_like(pts)
        kernels.hinge_rotate(pts, self._k["pivot"], self._k["axis"], float(theta), out)
        return out

    def quaternion(self, theta: float) -> np.ndarray:
        """(4,) x y z w: the rotation by θ about the axis (``core.quaternion.from_axis_angle``)."""
        h = 0.5 * float(theta)
        s = math.sin(h)
        return np.array([self.axis[0] * s, self.axis[1] * s, self.axis[2] * s, math.cos(h)])

    # A pose's turn of the joints a hinge moves -- the joint's, then the carried joints',
    # then the following joints' -- is ``core.kernels.pose_turns`` (its rule in numpy:
    # ``core.reference.hinge.carrier_turn`` / ``set_turn``): θ the joint's angle (none under
    # 1e-12); the carried joints' reach holds θ back -- no carried joint moves further than the
    # reach its own region has left (its reach minus how far its own stroke took it from rest),
    # but always at least a fifth of its reach (a lip drawn down does not lock the jaw); to
    # first order in θ a joint at p moves by θ·|axis × (p − pivot)| -- and the following joints
    # turn by ``follow`` of θ, each with that share's quaternion.


class HingeSet:
    """Hinges that each move only their own joint (a lid's three), turned as one unit: each
    joint's angle and quaternion (the identity for a joint not turned;
    ``core.reference.hinge.set_turn``), in one check and one turn per unit, not per joint
    (:class:`PoseTurns`).

    Parameters
    ----------
    models : list of :class:`HingeModel` with nothing carried or following
    """

    def __init__(self, models):
        self.models = list(models)
        self.moved = np.array([m.joint for m in self.models], dtype=np.int64)


def hinge_models(character) -> list:
    """The character's hinges as :class:`HingeModel` (no limits: for reading poses)."""
    rest = character.rig.rest_positions
    out = []
    for h in character.setup.hinges:
        j = character.rig.index(h.joint)
        out.append(HingeModel(j, rest[j], h.pivot, h.axis, (-math.pi, math.pi),
                              [character.rig.index(k) for k in h.carries],
                              follows=[character.rig.index(k) for k in h.follows], follow=h.follow))
    return out


def hinge_rotations(character, positions):
    """World-from-rest rotations (..., J, 4) that the character's hinges give joint positions
    (..., J, 3) -- each hinge joint's angle on its arc, shared by the joints it carries -- or
    None when the character has no hinges. Exports use it: a pose's positions determine its
    rotations. A hinge joint off its arc (further than ``ON_ARC`` × its radius: positions not
    made by a hinge, e.g. the paper's translation-only method) gets no rotation."""
    models = hinge_models(character)
    if not models:
        return None
    p = np.asarray(positions, dtype=np.float64)
    flat = p.reshape(-1, p.shape[-2], 3)
    q = np.zeros(flat.shape[:2] + (4,))
    q[..., 3] = 1.0
    for f, frame in enumerate(flat):
        for h in models:
            if not h.on_arc(frame[h.joint]):
                continue
            theta = h.angle_of(frame[h.joint])
            if abs(theta) > 1e-12:
                q[f, h.joint] = q[f, h.carried] = h.quaternion(theta)
                if len(h.follows):
                    q[f, h.follows] = h.quaternion(h.follow * theta)
    return q.reshape(p.shape[:-1] + (4,))


def region_table(models) -> tuple:
    """(rows (h,) int64, table (h, ``kernels.hinge.RH_COLUMNS``)) of a region's hinges
    [(row in the region, :class:`HingeModel`)]: what ``kernels.hinged_rows`` places."""
    from .kernels import hinge as kh
    table = np.empty((len(models), kh.RH_COLUMNS))
    for t, (_, h) in zip(table, models):
        t[kh.RH_PIVOT:kh.RH_PIVOT + 3], t[kh.RH_AXIS:kh.RH_AXIS + 3] = h.pivot, h.axis
        t[kh.RH_E1:kh.RH_E1 + 3], t[kh.RH_E2:kh.RH_E2 + 3] = h.e1, h.e2
        t[kh.RH_REST:kh.RH_REST + 3], t[kh.RH_LO], t[kh.RH_HI] = h.rest, h.limits[0], h.limits[1]
    return np.array([i for i, _ in models], dtype=np.int64), table


class PoseTurns:
    """A pose's hinge units (:class:`HingeModel` that carry or lead joints, :class:`HingeSet`)
    packed for ``kernels.pose_turns`` (the tables of ``core.kernels.hinge``), with their kept
    turns and the rotations they give
    (``rot``, (J, 4): the identity but for the turned units' joints).

    Parameters
    ----------
    units : list of HingeModel / HingeSet, in the order they turn
    joints : int, the rig's joint count
    limited : bool, the carried joints' reach holds a carrier's turn back (the session's limits)
    """

    def __init__(self, units, joints: int, limited: bool):
        from .kernels import hinge as kh
        moved = [int(j) for u in units for j in u.moved]
        if len(set(moved)) != len(moved):
            raise ValueError("hinge units: a joint is moved by two units")
        self.units = np.zeros((len(units), kh.PU_COLUMNS), dtype=np.int64)
        self.moved = np.array(moved, dtype=np.int64)
        self.rows = np.zeros((len(moved), kh.PR_ALL))      # the rows' data, then their state
        self.rot = np.zeros((int(joints), 4))
        self.rot[:, 3] = 1.0
        s = 0
        for u, unit in zip(self.units, units):
            e = s + len(unit.moved)
            u[kh.PU_START], u[kh.PU_END] = s, e
            models = unit.models if isinstance(unit, HingeSet) else [unit] * (e - s)
            for r, h in zip(self.rows[s:e], models):
                r[kh.PR_PIVOT:kh.PR_PIVOT + 3], r[kh.PR_AXIS:kh.PR_AXIS + 3] = h.pivot, h.axis
                r[kh.PR_E1:kh.PR_E1 + 3], r[kh.PR_E2:kh.PR_E2 + 3] = h.e1, h.e2
            if isinstance(unit, HingeSet) or unit._alone:
                u[kh.PU_KIND] = kh.UNIT_SET
            else:
                u[kh.PU_KIND], u[kh.PU_TURNED] = kh.UNIT_CARRIER, unit._k_turned
                u[kh.PU_LIMITED] = int(limited and unit._limited)
                n = unit._k_turned
                self.rows[s + 1:s + n, kh.PR_CREST:kh.PR_CREST + 3] = unit._carried_rest
                self.rows[s + 1:s + n, kh.PR_CREACH] = unit._carried_reach
                self.rows[s, kh.PR_REST:kh.PR_REST + 3] = unit.rest
                self.rows[s, kh.PR_FOLLOW] = unit.follow
            s = e

    def args(self) -> tuple:
        """The arguments of ``kernels.pose_turns`` after the positions."""
        return self.units, self.moved, self.rows, self.rot
