"""ARKit's 52 blendshape curves computed from a pose: the face's joints -> named weights in [0, 1].

Faces driven by blendshapes (VRM avatars, VSeeFace, Warudo, MetaHuman-style and ARKit-driven
faces) take 52 named curves, not joints. :class:`BlendRig` reads a character's face regions
once (by the region alias table, :mod:`core.regionnames`, so any rig whose regions meet the
default's 11 has them) and :meth:`BlendRig.curves` turns joint positions (J, 3) into the 52
weights, in :data:`ARKIT_NAMES` order. Pure arithmetic: no I/O, the same bits every run.
Every rule but a hinged jaw's and ``mouthClose`` is a clipped linear function of the joints'
offsets from rest, so the rules become one sparse row each at load time and a pose's curves are
one compiled pass (:func:`_curves`, numba, about 2 us; ``benchmarks/bench_blendshapes.py``);
:meth:`BlendRig.curves_numpy` is the same in numpy, the reference it is tested against.

Each joint's motion is measured in its region's own deformation size: ``u = (p - rest) / d``
per axis (``d`` the region's displacement, :class:`core.character.Region`), so a joint pushed
to the edge of its deformation space gives 1. The character's left is +X (its right -X),
up +Y, forward +Z; a joint's side is its rest X against the face's midline (the mean rest X of
the region joints). ``+`` below is ``max(0, ·)``; every curve is clipped to [0, 1]; a curve
whose region the character lacks is 0.

| curve | rule (``u`` of the named joints; mean over them) |
|---|---|
| ``browInnerUp`` | +u_y of the innermost joint of each brow, mean of both |
| ``browOuterUpLeft`` / ``Right`` | +u_y of the outermost joint of that brow |
| ``browDownLeft`` / ``Right`` | +(-u_y) of that brow's joints |
| ``eyeBlinkLeft`` / ``Right`` | +(-u_y) of that lid's joints (the lid comes down) |
| ``eyeWideLeft`` / ``Right`` | +u_y of that lid's joints |
| ``eyeSquintLeft`` / ``Right``, ``cheekSquintLeft`` / ``Right`` | +u_y of that cheek's joints |
| ``cheekPuff`` | +(outward u_x) of both cheeks' joints |
| ``noseSneerLeft`` / ``Right`` | +u_y of the nose joints on that side |
| ``jawOpen`` | a hinged jaw (a setup hinge on the jaw joint): its turn about the hinge over the hinge's opening limit (the limit on the side that lowers the jaw); else +(-u_y) of the jaw joint |
| ``jawLeft`` / ``jawRight`` | +u_x / +(-u_x) of the jaw joint |
| ``jawForward`` | +u_z of the jaw joint |
| ``mouthSmileLeft`` / ``Right`` | +u_y of that mouth corner |
| ``mouthFrownLeft`` / ``Right`` | +(-u_y) of that mouth corner |
| ``mouthStretchLeft`` / ``Right`` | +(outward u_x) of that mouth corner |
| ``mouthDimpleLeft`` / ``Right`` | +(-u_z) of that mouth corner (pulled back) |
| ``mouthLeft`` / ``mouthRight`` | +u_x / +(-u_x) of the two corners' mean |
| ``mouthPucker`` | +(inward u_x) of the two corners, mean |
| ``mouthFunnel`` | +u_z of both lips' joints (pushed forward) |
| ``mouthRollUpper`` / ``Lower`` | +(-u_z) of that lip's joints (rolled in) |
| ``mouthShrugUpper`` | +u_z of the upper lip's middle joint(s) |
| ``mouthShrugLower`` | +u_y of the lower lip's joints |
| ``mouthUpperUpLeft`` / ``Right`` | +u_y of the upper lip's joints on that side |
| ``mouthLowerDownLeft`` / ``Right`` | +(-u_y) of the lower lip's joints on that side |
| ``mouthPressLeft`` / ``Right`` | +(u_y of the lower lip - u_y of the upper lip) / 2 on that side |
| ``mouthClose`` | +(jawOpen - lip gap), the lip gap being +(u_y upper - u_y lower) / 2 at the middle |
| ``eyeLook*`` (8), ``tongueOut`` | 0: the face rig has no eyeball or tongue joint |
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .regionnames import canonical_name

#: ARKit's 52 blendshape names, in Apple's ARFaceAnchor order (the wire and export order).
ARKIT_NAMES = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft",
    "eyeSquintLeft", "eyeWideLeft", "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight",
    "eyeLookOutRight", "eyeLookUpRight", "eyeSquintRight", "eyeWideRight", "jawForward", "jawLeft",
    "jawRight", "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight",
    "mouthSmileLeft", "mouthSmileRight", "mouthFrownLeft", "mouthFrownRight", "mouthDimpleLeft",
    "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight", "mouthRollLower", "mouthRollUpper",
    "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft", "mouthPressRight", "mouthLowerDownLeft",
    "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight", "browDownLeft", "browDownRight",
    "browInnerUp", "browOuterUpLeft", "browOuterUpRight", "cheekPuff", "cheekSquintLeft",
    "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut")
INDEX = {n: k for k, n in enumerate(ARKIT_NAMES)}
_JAW_OPEN, _MOUTH_CLOSE = INDEX["jawOpen"], INDEX["mouthClose"]
_X, _Y, _Z = 0, 1, 2


class BlendRig:
    """A character's face regions read for :meth:`curves` (built once, at load time).

    Parameters
    ----------
    character : core.character.Character
    """

    def __init__(self, character):
        rest = character.rig.rest_positions
        self.n_joints = len(rest)
        groups = {}
        for r in character.setup.regions:
            g = canonical_name(r.name)
            if g is not None and g not in groups:
                groups[g] = (np.array([character.rig.index(j) for j in r.joints], dtype=np.int64),
                             np.maximum(np.asarray(r.displacement, dtype=np.float64), 1e-12))
        self.groups = groups
        face = np.concatenate([idx for idx, _ in groups.values()]) if groups else np.zeros(0, np.int64)
        self.mid_x = float(rest[face, 0].mean()) if len(face) else 0.0
        self.rest = np.asarray(rest, dtype=np.float64)
        self.hinge = self._jaw_hinge(character)
        self._rows, self._gap = self._linear_rows()
        if self.hinge is not None:
            self._axis_x_r0 = np.cross(self.hinge[2], self.hinge[3])
        # the compiled form (one pass, no numpy call overhead): the rows as CSR over (p - rest)
        nz = [np.flatnonzero(r) for r in self._rows]
        self._indptr = np.cumsum([0] + [len(z) for z in nz]).astype(np.int64)
        self._indices = np.concatenate(nz).astype(np.int64) if nz else np.zeros(0, np.int64)
        self._data = np.concatenate([r[z] for r, z in zip(self._rows, nz)]) if nz else np.zeros(0)
        gz = np.flatnonzero(self._gap)
        self._gap_idx, self._gap_val = gz.astype(np.int64), self._gap[gz].copy()
        h = self.hinge
        self._hinge_args = ((h[0], h[1], self._axis_x_r0, h[3], h[4], h[5]) if h is not None else
                            (-1, np.zeros(3), np.zeros(3), np.zeros(3), 0.0, 1.0))
        #: which of the 52 curves this character has a region for (the others are always 0)
        self.driven = tuple(n for n in ARKIT_NAMES if self._drives(n))

    def _jaw_hinge(self, character):
        """(joint, pivot, axis, rest offset, opening sign, opening limit) of a hinge on the jaw
        group's joint, or None."""
        if "jaw" not in self.groups:
            return None
        jaw = set(int(j) for j in self.groups["jaw"][0])
        for h in getattr(character.setup, "hinges", ()):
            j = character.rig.index(h.joint)
            if j not in jaw:
                continue
            axis = np.asarray(h.axis, dtype=np.float64)
            r0 = self.rest[j] - h.pivot
            r0 = r0 - axis * (axis @ r0)
            if not np.linalg.norm(r0) > 1e-12:
                return None
            lowers = (np.cross(axis, r0))[1] < 0          # a small positive turn moves it down
            sign, limit = (1.0, h.limits[1]) if lowers else (-1.0, -h.limits[0])
            if not limit > 0:
                return None
            return j, np.asarray(h.pivot, dtype=np.float64), axis, r0, sign, float(limit)
        return None

    def _hinge_open(self, positions) -> float:
        """The jaw's turn about its hinge over the opening limit (the turn of the joint's offset
        from the pivot, both projected onto the plane across the axis)."""
        j, pivot, axis, r0, sign, limit = self.hinge
        r = positions[j] - pivot
        # axis . (r0 x r) = r . (axis x r0), precomputed; the axis part of r drops out of both
        angle = math.atan2(float(r @ self._axis_x_r0), float(r @ r0))
        return sign * angle / limit

    def _drives(self, name: str) -> bool:
        need = {"brow": ("brow_l", "brow_r"), "eyeBlink": ("lid_l", "lid_r"), "eyeWide": ("lid_l", "lid_r"),
                "eyeSquint": ("cheek_l", "cheek_r"), "cheek": ("cheek_l", "cheek_r"), "nose": ("nose",),
                "jaw": ("jaw",), "mouthSmile": ("mouth_corners",), "mouthFrown": ("mouth_corners",),
                "mouthStretch": ("mouth_corners",), "mouthDimple": ("mouth_corners",),
                "mouthLeft": ("mouth_corners",), "mouthRight": ("mouth_corners",),
                "mouthPucker": ("mouth_corners",), "mouthFunnel": ("lip_upper", "lip_lower"),
                "mouthRoll": ("lip_upper", "lip_lower"), "mouthShrug": ("lip_upper", "lip_lower"),
                "mouthUpperUp": ("lip_upper",), "mouthLowerDown": ("lip_lower",),
                "mouthPress": ("lip_upper", "lip_lower"), "mouthClose": ("jaw", "lip_upper", "lip_lower")}
        for prefix, regions in need.items():
            if name.startswith(prefix):
                return any(r in self.groups for r in regions)
        return False

    def _linear_rows(self):
        """(52, J, 3) coefficients: each curve's value before clipping is ``sum(A * (p - rest))``
        (every rule but a hinged jawOpen and mouthClose is such a sum), and the (J, 3) lip gap."""
        A = np.zeros((len(ARKIT_NAMES), self.n_joints, 3))
        gap = np.zeros((self.n_joints, 3))

        def joints(group, keep=None):
            """[(joint, d, x - midline)] of a group (``keep(x)``: which of them)."""
            if group not in self.groups:
                return []
            idx, d = self.groups[group]
            out = [(int(j), d, float(self.rest[j, 0] - self.mid_x)) for j in idx]
            return [t for t in out if keep is None or keep(t[2])]

        def mean(target, members, axis, sign=1.0, each=None):
            """``target`` += sign * mean over ``members`` of u[axis] (times ``each(x)``)."""
            for j, d, x in members:
                target[j, axis] += sign * (each(x) if each else 1.0) / (len(members) * d[axis])

        left, right = (lambda x: x > 0), (lambda x: x < 0)
        for side, brow, lid, cheek in (("Left", "brow_l", "lid_l", "cheek_l"),
                                       ("Right", "brow_r", "lid_r", "cheek_r")):
            b = joints(brow)
            if b:
                mean(A[INDEX[f"browOuterUp{side}"]], [max(b, key=lambda t: abs(t[2]))], _Y)
                mean(A[INDEX[f"browDown{side}"]], b, _Y, -1.0)
            mean(A[INDEX[f"eyeBlink{side}"]], joints(lid), _Y, -1.0)
            mean(A[INDEX[f"eyeWide{side}"]], joints(lid), _Y)
            mean(A[INDEX[f"cheekSquint{side}"]], joints(cheek), _Y)
            mean(A[INDEX[f"eyeSquint{side}"]], joints(cheek), _Y)
        brows = [b for b in (joints("brow_l"), joints("brow_r")) if b]
        for b in brows:
            j, d, x = min(b, key=lambda t: abs(t[2]))
            A[INDEX["browInnerUp"], j, _Y] += 1.0 / (len(brows) * d[_Y])
        mean(A[INDEX["cheekPuff"]], joints("cheek_l") + joints("cheek_r"), _X, each=np.sign)
        mean(A[INDEX["noseSneerLeft"]], joints("nose", left), _Y)
        mean(A[INDEX["noseSneerRight"]], joints("nose", right), _Y)
        jaw = joints("jaw")
        mean(A[INDEX["jawOpen"]], jaw, _Y, -1.0)
        mean(A[INDEX["jawLeft"]], jaw, _X)
        mean(A[INDEX["jawRight"]], jaw, _X, -1.0)
        mean(A[INDEX["jawForward"]], jaw, _Z)
        for side, keep, out_sign in (("Left", left, 1.0), ("Right", right, -1.0)):
            c = joints("mouth_corners", keep)
            mean(A[INDEX[f"mouthSmile{side}"]], c, _Y)
            mean(A[INDEX[f"mouthFrown{side}"]], c, _Y, -1.0)
            mean(A[INDEX[f"mouthStretch{side}"]], c, _X, out_sign)
            mean(A[INDEX[f"mouthDimple{side}"]], c, _Z, -1.0)
        corners = joints("mouth_corners")
        mean(A[INDEX["mouthLeft"]], corners, _X)
        mean(A[INDEX["mouthRight"]], corners, _X, -1.0)
        mean(A[INDEX["mouthPucker"]], corners, _X, -1.0, each=np.sign)
        up, low = joints("lip_upper"), joints("lip_lower")
        mean(A[INDEX["mouthFunnel"]], up + low, _Z)
        mean(A[INDEX["mouthRollUpper"]], up, _Z, -1.0)
        mean(A[INDEX["mouthRollLower"]], low, _Z, -1.0)
        middle = lambda m: [t for t in m if abs(t[2]) <= min(abs(u[2]) for u in m) + 1e-12]  # noqa: E731
        if up:
            mean(A[INDEX["mouthShrugUpper"]], middle(up), _Z)
        mean(A[INDEX["mouthShrugLower"]], low, _Y)
        for side, keep in (("Left", left), ("Right", right)):
            mean(A[INDEX[f"mouthUpperUp{side}"]], [t for t in up if keep(t[2])], _Y)
            mean(A[INDEX[f"mouthLowerDown{side}"]], [t for t in low if keep(t[2])], _Y, -1.0)
            if up and low:
                mean(A[INDEX[f"mouthPress{side}"]], [t for t in low if keep(t[2])], _Y, 0.5)
                mean(A[INDEX[f"mouthPress{side}"]], [t for t in up if keep(t[2])], _Y, -0.5)
        self.has_close = bool(up and low and jaw)
        if self.has_close:
            mean(gap, middle(up), _Y, 0.5)
            mean(gap, middle(low), _Y, -0.5)
        return A.reshape(len(ARKIT_NAMES), -1), gap.reshape(-1)

    def curves(self, positions) -> np.ndarray:
        """(52,) float64 weights in [0, 1], :data:`ARKIT_NAMES` order, for joint positions (J, 3)
        (the compiled :func:`_curves`; :meth:`curves_numpy` is the same rules in numpy)."""
        p = np.ascontiguousarray(positions, dtype=np.float64)
        if p.shape != (self.n_joints, 3):
            raise ValueError(f"positions: expected ({self.n_joints}, 3), got {p.shape}")
        out = np.empty(len(ARKIT_NAMES))
        j, pivot, axr0, r0, sign, limit = self._hinge_args
        _curves(p, self.rest, self._indptr, self._indices, self._data, self._gap_idx, self._gap_val,
                j, pivot, axr0, r0, sign, limit, self.has_close, out)
        return out

    def curves_numpy(self, positions) -> np.ndarray:
        """:meth:`curves` in numpy (the reference the compiled form is tested against)."""
        p = np.asarray(positions, dtype=np.float64)
        if p.shape != (self.n_joints, 3):
            raise ValueError(f"positions: expected ({self.n_joints}, 3), got {p.shape}")
        delta = (p - self.rest).reshape(-1)
        out = self._rows @ delta
        if self.hinge is not None:
            out[_JAW_OPEN] = self._hinge_open(p)
        if self.has_close:
            jaw_open = min(max(float(out[_JAW_OPEN]), 0.0), 1.0)
            out[_MOUTH_CLOSE] = jaw_open - max(0.0, float(self._gap @ delta))
        np.clip(out, 0.0, 1.0, out=out)
        return out

    def named(self, positions) -> dict:
        """{ARKit name: weight} for joint positions (J, 3)."""
        return dict(zip(ARKIT_NAMES, (float(v) for v in self.curves(positions))))


@njit(cache=True, nogil=True)
def _curves(p, rest, indptr, indices, data, gap_idx, gap_val, hinge_joint, pivot, axis_x_r0, r0,
            sign, limit, has_close, out):
    """The 52 curves into ``out``: the linear rows (CSR over the flattened ``p - rest``), a
    hinged jaw's turn, mouthClose, clipped to [0, 1] (see :class:`BlendRig`)."""
    for k in range(out.shape[0]):
        acc = 0.0
        for n in range(indptr[k], indptr[k + 1]):
            i = indices[n]
            acc += data[n] * (p[i // 3, i % 3] - rest[i // 3, i % 3])
        out[k] = acc
    if hinge_joint >= 0:
        rx = p[hinge_joint, 0] - pivot[0]
        ry = p[hinge_joint, 1] - pivot[1]
        rz = p[hinge_joint, 2] - pivot[2]
        y = rx * axis_x_r0[0] + ry * axis_x_r0[1] + rz * axis_x_r0[2]
        x = rx * r0[0] + ry * r0[1] + rz * r0[2]
        out[_JAW_OPEN] = sign * math.atan2(y, x) / limit
    if has_close:
        jaw = min(max(out[_JAW_OPEN], 0.0), 1.0)
        g = 0.0
        for n in range(gap_idx.shape[0]):
            i = gap_idx[n]
            g += gap_val[n] * (p[i // 3, i % 3] - rest[i // 3, i % 3])
        out[_MOUTH_CLOSE] = jaw - max(0.0, g)
    for k in range(out.shape[0]):
        if not out[k] > 0.0:            # (and -0.0, NaN) -> 0
            out[k] = 0.0
        elif out[k] > 1.0:
            out[k] = 1.0
