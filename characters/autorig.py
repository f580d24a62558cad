"""Automatic face rig: the default character's 29-joint rig placed on any head mesh facing +Z.

:func:`auto_face_rig` (i) finds the face's **front box** on a depth map seen from +Z,
(ii) places each of the 28 region joints at a landmark given as a fraction of that box and
ray-casts it from the front onto the surface, (iii) puts the root joint ``head`` inside the
head behind the nose, (iv) computes automatic skin weights
(:mod:`~characters.autoweights`), and (v) builds the default's setup: the same 11
regions with the same ordered joints and the same canvas layout, the displacements d scaled
to the head's size. Poses made on the default character therefore apply to the result.

The front box (robust to busts, bald heads and face masks):

- the depth map is ray-cast on a ``DEPTH_MAP_RES``-square grid over the mesh's X/Y extent;
- the **nose tip** is the frontmost hit;
- the **face** is the connected set of pixels around the nose tip whose surface faces the
  viewer (normal z > ``MIN_FACING``) with no depth jump between neighbours (so the neck under
  the chin, the ears and the shoulders of a bust are cut off);
- horizontally the box is centred on the nose tip, half as wide as the face region;
  vertically it runs from the chin (the face region's lowest point) to as far above the nose
  tip as the chin is below it, so the nose tip sits at height 0.5. The top of the face region
  is not used: a forehead ends at the hairline or, on a bald head, far up the skull.
  Above the nose tip the box is stretched so the **nasion** (the first dip of the midline
  profile above the nose) sits at :data:`NASION`: upper faces differ more between heads than
  lower faces.

A landmark ``(fx, fy)`` is the point ``x = x_tip + fx * half_width``,
``y = y_chin + fy * height``; fractions were read off the MediaPipe canonical face's
published landmarks (brows, upper lids, alae, cheeks, lips, mouth corners, chin) and checked
on the Lee Perry-Smith scan.
"""
from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np
import scipy.ndimage
from scipy.spatial import cKDTree

from core.character import Canvas, Character, Region, Rig, Setup
from core.raycast import RayCaster

from .autoweights import auto_weights
from .default_head.setup import CANVASES, ENDS, REGIONS, SETUP_NAME, eye_centre, jaw_hinge, lid_hinges
from .errors import RigError

DEPTH_MAP_RES = 200
MIN_FACING = 0.5
#: A neighbour whose depth differs by more than this many pixel sizes is across a jump.
MAX_DEPTH_STEP = 3.0
#: The default setup's d values are in metres for a typical adult face, whose nose tip to
#: chin bottom is about this long; other heads get d scaled by their own nose-to-chin height.
HUMAN_NOSE_TO_CHIN = 0.07

#: The nasion's height in the front box of the reference faces (MediaPipe 0.71, Lee Perry-Smith
#: 0.745). A head whose nasion is elsewhere (in ``NASION_RANGE``) gets the box above the nose
#: tip stretched to match, so eyes and brows follow a long or short upper face.
NASION = 0.73
NASION_RANGE = (0.6, 1.0)

#: Region joint -> (fx, fy) in the front box; ``_l`` joints mirror their ``_r`` twin.
FACE_JOINT_LAYOUT = {
    "brow_r_outer": (-0.80, 0.78), "brow_r_mid": (-0.55, 0.81), "brow_r_inner": (-0.25, 0.80),
    "lid_r_outer": (-0.62, 0.685), "lid_r_mid": (-0.49, 0.692), "lid_r_inner": (-0.36, 0.686),
    "nose_r": (-0.25, 0.46), "nose_tip": (0.0, 0.50),
    "cheek_r_outer": (-0.72, 0.52), "cheek_r_inner": (-0.48, 0.47),
    "lip_upper_r": (-0.18, 0.33), "lip_upper_mid": (0.0, 0.325),
    "lip_lower_r": (-0.17, 0.235), "lip_lower_mid": (0.0, 0.225),
    "mouth_corner_r": (-0.37, 0.283), "jaw": (0.0, 0.07),
}
for _name, (_fx, _fy) in list(FACE_JOINT_LAYOUT.items()):
    if "_r" in _name:
        FACE_JOINT_LAYOUT[_name.replace("_r", "_l", 1)] = (-_fx, _fy)
ROOT = "head"
#: The jaw is a lone joint: its falloff covers the chin (fraction of the box height).
JAW_RADIUS = 0.09


class FaceBox:
    """The face's front box found on a depth map (see the module docstring).

    Attributes
    ----------
    nose_tip : (3,) float, the frontmost point
    chin_y, half_width, height : float
    upper_scale : float, vertical stretch of the box above the nose tip (1 = none)
    """

    def __init__(self, nose_tip, chin_y, half_width, height, upper_scale=1.0):
        self.nose_tip = np.asarray(nose_tip, dtype=np.float64)
        self.chin_y, self.half_width, self.height = float(chin_y), float(half_width), float(height)
        self.upper_scale = float(upper_scale)

    def point(self, fx: float, fy: float) -> np.ndarray:
        """(2,) x, y of the landmark fraction (fx, fy)."""
        if fy > 0.5:
            fy = 0.5 + (fy - 0.5) * self.upper_scale
        return np.array([self.nose_tip[0] + fx * self.half_width, self.chin_y + fy * self.height])

    def to_dict(self) -> dict:
        return {"nose_tip": self.nose_tip.tolist(), "chin_y": self.chin_y,
                "half_width": self.half_width, "height": self.height, "upper_scale": self.upper_scale}


def find_face_box(caster: RayCaster, res: int = DEPTH_MAP_RES) -> FaceBox:
    """Locate the face's front box of a head facing +Z."""
    lo, hi = caster.bounds
    span = float(max(hi[0] - lo[0], hi[1] - lo[1]))
    px = span / res
    xs = lo[0] + (np.arange(res) + 0.5) * px
    ys = lo[1] + (np.arange(res) + 0.5) * px
    X, Y = np.meshgrid(xs, ys)
    origins = np.stack([X.ravel(), Y.ravel(), np.full(X.size, hi[2] + span)], axis=1)
    points, faces = caster.cast(origins, np.tile([0.0, 0.0, -1.0], (len(origins), 1)))
    hit = faces >= 0
    if not hit.any():
        raise RigError("auto_face_rig: no surface seen from the front (+Z)")
    Z = np.where(hit, points[:, 2], np.nan).reshape(res, res)
    NZ = np.where(hit, caster.face_normals[np.maximum(faces, 0), 2], 0.0).reshape(res, res)
    ok = np.isfinite(Z) & (NZ > MIN_FACING)
    filled = np.nan_to_num(Z, nan=-1e30)
    jump_x = np.abs(np.diff(filled, axis=1)) > MAX_DEPTH_STEP * px
    jump_y = np.abs(np.diff(filled, axis=0)) > MAX_DEPTH_STEP * px
    edge = np.zeros_like(ok)
    edge[:, 1:] |= jump_x
    edge[:, :-1] |= jump_x
    edge[1:] |= jump_y
    edge[:-1] |= jump_y
    ok &= ~edge
    tip = np.unravel_index(np.argmax(np.where(np.isfinite(Z), Z, -np.inf)), Z.shape)
    labels, _ = scipy.ndimage.label(ok)
    if labels[tip] == 0:
        raise RigError("auto_face_rig: the frontmost point is not on a front-facing surface")
    iy, ix = np.nonzero(labels == labels[tip])
    nose = np.array([xs[tip[1]], ys[tip[0]], Z[tip]])
    chin = ys[iy].min() - 0.5 * px
    half = (xs[ix].max() - xs[ix].min() + px) / 2
    height = 2.0 * (nose[1] - chin)
    fy = _nasion_fraction(caster, nose, chin, height)
    upper = 1.0 if fy is None else (fy - 0.5) / (NASION - 0.5)
    return FaceBox(nose, chin, half, height, upper)


def _nasion_fraction(caster: RayCaster, nose, chin_y, height, samples=121, window=5):
    """Box height fraction of the nasion -- the first local minimum of depth on the midline
    profile above the nose tip -- or None when the profile has none in ``NASION_RANGE``."""
    ys = np.linspace(nose[1], nose[1] + 0.6 * height, samples)
    origins = np.column_stack([np.full(samples, nose[0]), ys, np.full(samples, caster.bounds[1][2] + caster.scale)])
    z = caster.cast(origins, np.tile([0.0, 0.0, -1.0], (samples, 1)))[0][:, 2]
    for i in range(window, samples - window):
        win = z[i - window:i + window + 1]
        if np.isfinite(win).all() and z[i] == win.min() and z[i] < nose[2]:
            fy = (ys[i] - chin_y) / height
            if NASION_RANGE[0] <= fy <= NASION_RANGE[1]:
                return float(fy)
    return None


def place_face_joints(caster: RayCaster, box: FaceBox, layout: dict) -> dict:
    """{joint: (3,) position}: each landmark ray-cast from the front onto the surface."""
    names = list(layout)
    xy = np.array([box.point(*layout[n]) for n in names])
    z0 = caster.bounds[1][2] + caster.scale
    origins = np.column_stack([xy, np.full(len(xy), z0)])
    points, faces = caster.cast(origins, np.tile([0.0, 0.0, -1.0], (len(xy), 1)))
    miss = faces < 0
    if miss.any():
        # A hole in the scan: take the nearest surface point to the landmark at nose depth.
        q = np.column_stack([xy[miss], np.full(miss.sum(), box.nose_tip[2])])
        points[miss] = caster.nearest(q)[0]
    return {n: points[i] for i, n in enumerate(names)}


def round_d(d) -> np.ndarray:
    """d rounded to 3 significant digits (a value for people to read and edit)."""
    return np.array([float(f"{x:.3g}") for x in np.asarray(d, dtype=np.float64)])


#: The jaw's pivot relative to the nose tip, in nose-to-chin heights: a little below the tip
#: and behind it, where the temporomandibular joints sit in front of the ears.
JAW_PIVOT_BELOW, JAW_PIVOT_BEHIND = 0.1, 1.25


def jaw_pivot(box: "FaceBox") -> np.ndarray:
    """(3,) the jaw hinge's pivot for a front box."""
    nose_to_chin = box.height / 2
    return box.nose_tip - np.array([0.0, JAW_PIVOT_BELOW, JAW_PIVOT_BEHIND]) * nose_to_chin


def face_setup(scale: float, name: str = SETUP_NAME, pivot=None, eyes=None) -> Setup:
    """The default's setup (11 regions, its canvas layout) with d scaled by ``scale``, the
    jaw hinged about ``pivot`` (no hinge when None) and each lid of ``eyes`` ({lid region: its
    eye's centre}) about its eye's centre."""
    regions = tuple(Region(r, joints, round_d(np.asarray(d) * scale), r in ENDS) for r, (joints, d) in REGIONS.items())
    canvases = tuple(Canvas(c, region, rect, view, (0.0, 1.0, 0.0))
                     for c, (region, rect, view) in CANVASES.items())
    hinges = () if pivot is None else (jaw_hinge(pivot),)
    hinges += tuple(h for r, c in (eyes or {}).items() for h in lid_hinges(REGIONS[r][0], c))
    return Setup(name, regions, canvases, hinges)


def auto_face_rig(vertices, faces, name: str, *, joint_layout: dict | None = None,
                  method: str | None = None) -> Character:
    """Rig a head mesh facing +Z with the default character's 29-joint face rig.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    name : character name
    joint_layout : {joint: (fx, fy)} overriding entries of :data:`FACE_JOINT_LAYOUT`

    Returns
    -------
    Character with joints ``head`` + the 28 region joints (rig order: ``head``, then the
    regions' joints in setup order), automatic weights and the default's setup (same region
    and canvas names; d scaled by nose-to-chin height / :data:`HUMAN_NOSE_TO_CHIN`; the setup is
    named ``<name>-face`` because its d differ from the default's).
    ``metadata["face_box"]`` records the front box.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    layout = dict(FACE_JOINT_LAYOUT)
    for k, val in (joint_layout or {}).items():
        if k not in layout:
            raise RigError(f"joint_layout: unknown joint {k!r} (the face rig has {sorted(layout)})")
        layout[k] = (float(val[0]), float(val[1]))
    caster = RayCaster(v, f)
    box = find_face_box(caster)
    placed = place_face_joints(caster, box, layout)
    order = [j for joints, _ in REGIONS.values() for j in joints]
    root = box.nose_tip - np.array([0.0, 0.0, 0.75 * box.height])
    names = [ROOT] + order
    positions = np.stack([root] + [placed[j] for j in order])
    parents = np.array([-1] + [0] * len(order))
    rig = Rig.from_positions(names, parents, positions)
    weights = auto_weights(v, f, positions, parents, names=names,
                           radii={"jaw": JAW_RADIUS * box.height}, **({"method": method} if method else {}))
    scale = (box.height / 2) / HUMAN_NOSE_TO_CHIN
    eyes = {r: eye_centre(placed[REGIONS[r][0][1]], scale) for r in ("lid_r", "lid_l")}
    return Character(name, v, f, rig, weights, face_setup(scale, f"{name}-face", jaw_pivot(box), eyes),
                     {"face_box": box.to_dict(), "rigged_by": "auto_face_rig"})


@functools.lru_cache(maxsize=2)
def _lee_perry_smith(path: str) -> Character:
    from .mesh_import import read_mesh
    v, f = read_mesh(path)
    c = auto_face_rig(v, f, "lee-perry-smith")
    c.metadata["files"] = {"mesh": path}
    return c


def lee_perry_smith_character(path) -> Character:
    """The Lee Perry-Smith head (``shared/assets/lee-perry-smith/LeePerrySmith.glb``, CC-BY 3.0)
    rigged by :func:`auto_face_rig`; cached per path (characters are immutable)."""
    return _lee_perry_smith(str(Path(path).resolve()))


# --------------------------------------------------------------------------------------------
# proposing a setup for any joints (``sketchx character init --joints``)
# --------------------------------------------------------------------------------------------

_SIDE_TOKENS = {"l": "l", "r": "r", "left": "l", "right": "r"}
#: Name tokens that say where a joint sits inside its region, not which region it is in.
_POSITION_TOKENS = {"outer", "inner", "mid", "middle", "center", "centre", "tip", "end", "root"}
#: Joints in one row are at most this many typical joint spacings apart in height.
ROW_GAP = 1.5


def _tokens(name: str) -> tuple:
    """Side ('l', 'r' or '') and base-name tokens of a joint name such as ``brow_l_outer``,
    ``levator03.L``, ``joint-r-eye`` or ``LeftCheek2``."""
    s = re.sub(r"([a-z])([A-Z])", r"\1_\2", name)
    parts = [p for p in re.split(r"[^A-Za-z0-9]+", s) if p]
    side, base = "", []
    for p in parts:
        low = p.lower()
        if low in _SIDE_TOKENS and not side:
            side = _SIDE_TOKENS[low]
        elif low in _POSITION_TOKENS:
            continue
        else:
            low = low.rstrip("0123456789")
            if low:
                base.append(low)
    return side, "_".join(base) or "joint"


def propose_setup(names, parents, positions, name: str = "proposed") -> Setup:
    """Regions and canvases for a rig, from joint names and positions.

    Joints with a parent of -1 (roots) get no region. The others are grouped by base name
    (side and position words and digits dropped: ``brow_l_outer`` -> ``brow``); a group splits
    into rows by height (a gap over ``ROW_GAP`` typical spacings) and each row by side -- from
    the name (``_l``, ``.R``, ``left``) or else from X relative to the roots' mean X (+X is the
    character's left). A base with a centre joint keeps its sides together (``nose_r``,
    ``nose_tip``, ``nose_l`` -> ``nose``); a base with one joint per side becomes one pair region
    (``mouth_corner_r/l`` -> ``mouth_corners``, whose two joints follow a stroke's two ends:
    ``Region.ends``). Joints in a region are ordered by increasing X.
    d starts at 0.4 typical spacings plus a tenth of the region's extent per axis; each region
    gets a front canvas at its place in the face (X/Y of the joints mapped into [0, 1]^2).
    """
    positions = np.asarray(positions, dtype=np.float64)
    parents = np.asarray(parents)
    body = [i for i in range(len(names)) if parents[i] >= 0] or list(range(len(names)))
    roots = [i for i in range(len(names)) if parents[i] < 0]
    mid_x = positions[roots, 0].mean() if roots else np.median(positions[body, 0])
    pts = positions[body]
    if len(body) > 1:
        spacing = float(np.median(cKDTree(pts).query(pts, k=2)[0][:, 1]))
    else:
        spacing = 1.0
    spacing = max(spacing, 1e-9)
    side_of = {}
    groups: dict = {}
    for i in body:
        side, base = _tokens(names[i])
        if not side and abs(positions[i, 0] - mid_x) > 0.5 * spacing:
            side = "l" if positions[i, 0] > mid_x else "r"
        side_of[i] = side
        groups.setdefault(base, []).append(i)
    proposals = []
    for base, members in groups.items():
        members.sort(key=lambda i: positions[i, 1])
        rows, row = [], [members[0]]
        for i in members[1:]:
            if positions[i, 1] - positions[row[-1], 1] > ROW_GAP * spacing:
                rows.append(row)
                row = []
            row.append(i)
        rows.append(row)
        for k, row in enumerate(rows):
            rname = base if len(rows) == 1 else f"{base}_{k + 1}"
            by_side = {s: [i for i in row if side_of[i] == s] for s in ("r", "", "l")}
            if by_side[""] or (len(by_side["r"]) <= 1 and len(by_side["l"]) <= 1):
                pair = bool(not by_side[""] and by_side["r"] and by_side["l"])
                proposals.append((rname + ("s" if pair and not rname.endswith("s") else ""), row, pair))
            else:
                proposals += [(f"{rname}_{s}", by_side[s], False) for s in ("r", "l") if by_side[s]]
    lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
    span = np.where(hi - lo > 0, hi - lo, 1.0)
    regions, canvases = [], []
    for rname, idx, pair in proposals:
        idx = sorted(idx, key=lambda i: positions[i, 0])
        p = positions[idx]
        extent = np.ptp(p, axis=0)
        d = round_d(0.4 * spacing + 0.1 * extent)
        regions.append(Region(rname, tuple(names[i] for i in idx), d, pair))
        a = 0.06 + 0.88 * (p[:, :2].min(axis=0) - lo) / span
        b = 0.06 + 0.88 * (p[:, :2].max(axis=0) - lo) / span
        pad = 0.04
        rect = tuple(round(float(x), 3) for x in
                     (max(a[0] - pad, 0.0), max(a[1] - pad, 0.0), min(b[0] + pad, 1.0), min(b[1] + pad, 1.0)))
        canvases.append(Canvas(rname, rname, rect, (0.0, 0.0, -1.0), (0.0, 1.0, 0.0)))
    return Setup(name, tuple(regions), tuple(canvases))
