"""ARKit's 52 blendshape curves computed from a pose: the face's joints -> named weights in [0, 1].

Faces driven by blendshapes (VRM avatars, VSeeFace, Warudo, MetaHuman-style and ARKit-driven
faces) take 52 named curves, not joints. :class:`BlendRig` reads a character's face regions
once (by the region alias table, :mod:`core.regionnames`, so any rig whose regions meet the
default's 11 has them) and :meth:`BlendRig.curves` turns joint positions (J, 3) into the 52
weights, in :data:`ARKIT_NAMES` order. Pure arithmetic: no I/O, the same bits every run.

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

import numpy as np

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
        j, pivot, axis, r0, sign, limit = self.hinge
        r = positions[j] - pivot
        r = r - axis * (axis @ r)
        angle = np.arctan2(axis @ np.cross(r0, r), r0 @ r)
        return sign * float(angle) / limit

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

    def _u(self, positions, group):
        """(u (n, 3) of the group's joints, their rest X - midline (n,)), or None."""
        if group not in self.groups:
            return None
        idx, d = self.groups[group]
        return (positions[idx] - self.rest[idx]) / d, self.rest[idx, 0] - self.mid_x

    def curves(self, positions) -> np.ndarray:
        """(52,) float64 weights in [0, 1], :data:`ARKIT_NAMES` order, for joint positions (J, 3)."""
        p = np.asarray(positions, dtype=np.float64)
        if p.shape != (self.n_joints, 3):
            raise ValueError(f"positions: expected ({self.n_joints}, 3), got {p.shape}")
        out = np.zeros(len(ARKIT_NAMES))

        def put(name, value):
            out[INDEX[name]] = value

        def mean(a):
            return float(np.mean(a)) if len(a) else 0.0

        for side, sign, brow, lid, cheek in (("Left", 1.0, "brow_l", "lid_l", "cheek_l"),
                                             ("Right", -1.0, "brow_r", "lid_r", "cheek_r")):
            b = self._u(p, brow)
            if b is not None:
                u, x = b
                put(f"browOuterUp{side}", u[np.argmax(np.abs(x)), _Y])
                put(f"browDown{side}", -mean(u[:, _Y]))
            lv = self._u(p, lid)
            if lv is not None:
                put(f"eyeBlink{side}", -mean(lv[0][:, _Y]))
                put(f"eyeWide{side}", mean(lv[0][:, _Y]))
            c = self._u(p, cheek)
            if c is not None:
                put(f"cheekSquint{side}", mean(c[0][:, _Y]))
                put(f"eyeSquint{side}", mean(c[0][:, _Y]))
        inner = [self._u(p, b) for b in ("brow_l", "brow_r")]
        inner = [u[np.argmin(np.abs(x)), _Y] for u, x in (v for v in inner if v is not None)]
        put("browInnerUp", mean(inner))
        cheeks = [self._u(p, c) for c in ("cheek_l", "cheek_r")]
        puff = [u[:, _X] * np.sign(x) for u, x in (v for v in cheeks if v is not None)]
        put("cheekPuff", mean(np.concatenate(puff)) if puff else 0.0)
        n = self._u(p, "nose")
        if n is not None:
            u, x = n
            put("noseSneerLeft", mean(u[x > 0, _Y]))
            put("noseSneerRight", mean(u[x < 0, _Y]))
        j = self._u(p, "jaw")
        jaw_open = 0.0
        if j is not None:
            u = j[0].mean(axis=0)
            jaw_open = self._hinge_open(p) if self.hinge is not None else -u[_Y]
            jaw_open = min(max(0.0, jaw_open), 1.0)
            put("jawOpen", jaw_open)
            put("jawLeft", u[_X])
            put("jawRight", -u[_X])
            put("jawForward", u[_Z])
        m = self._u(p, "mouth_corners")
        if m is not None:
            u, x = m
            for side, sel, out_sign in (("Left", x > 0, 1.0), ("Right", x < 0, -1.0)):
                if sel.any():
                    c = u[sel].mean(axis=0)
                    put(f"mouthSmile{side}", c[_Y])
                    put(f"mouthFrown{side}", -c[_Y])
                    put(f"mouthStretch{side}", out_sign * c[_X])
                    put(f"mouthDimple{side}", -c[_Z])
            put("mouthLeft", mean(u[:, _X]))
            put("mouthRight", -mean(u[:, _X]))
            put("mouthPucker", mean(-u[:, _X] * np.sign(x)))
        up, low = self._u(p, "lip_upper"), self._u(p, "lip_lower")
        lips = [v[0] for v in (up, low) if v is not None]
        if lips:
            put("mouthFunnel", mean(np.concatenate(lips)[:, _Z]))
        if up is not None:
            u, x = up
            put("mouthRollUpper", -mean(u[:, _Z]))
            middle = np.abs(x) <= np.abs(x).min() + 1e-12
            put("mouthShrugUpper", mean(u[middle, _Z]))
            put("mouthUpperUpLeft", mean(u[x > 0, _Y]))
            put("mouthUpperUpRight", mean(u[x < 0, _Y]))
        if low is not None:
            u, x = low
            put("mouthRollLower", -mean(u[:, _Z]))
            put("mouthShrugLower", mean(u[:, _Y]))
            put("mouthLowerDownLeft", -mean(u[x > 0, _Y]))
            put("mouthLowerDownRight", -mean(u[x < 0, _Y]))
        if up is not None and low is not None:
            (uu, ux), (lu, lx) = up, low
            put("mouthPressLeft", (mean(lu[lx > 0, _Y]) - mean(uu[ux > 0, _Y])) / 2)
            put("mouthPressRight", (mean(lu[lx < 0, _Y]) - mean(uu[ux < 0, _Y])) / 2)
            um = np.abs(ux) <= np.abs(ux).min() + 1e-12
            lm = np.abs(lx) <= np.abs(lx).min() + 1e-12
            gap = max(0.0, (mean(uu[um, _Y]) - mean(lu[lm, _Y])) / 2)
            if j is not None:
                put("mouthClose", jaw_open - gap)
        return np.clip(out, 0.0, 1.0)

    def named(self, positions) -> dict:
        """{ARKit name: weight} for joint positions (J, 3)."""
        return dict(zip(ARKIT_NAMES, (float(v) for v in self.curves(positions))))
