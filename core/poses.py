"""Pose states: validation, left/right mirroring and copies (paper §5.1).

A *pose state* is what :meth:`core.posing.PosingSession.state` returns and
:meth:`~core.posing.PosingSession.load_state` applies -- a JSON-able dict::

    {"version": 1,
     "regions": {"brow_l": {"surface": "canvas",          # "canvas" | "mesh" | "billboard" | null (rest)
                            "canvas": "brow_l",           # canvas surface only
                            "d": [dx, dy, dz],            # the region's displacement (>= 0, metres)
                            "scale": 0.23,                # model size the pose was made at
                            "edit_points": [[x, y], ...]},  # canvas: the canvas's own [0, 1]^2
                 "nose": {"surface": "billboard", "d": [..], "scale": ..,
                          "edit_points": [[u, v, w], ...],  # mesh/billboard: normalised in B
                          "normal": [nx, ny, nz],          # billboard plane normal
                          "offset": [ox, oy, oz]},         # billboard displacement / scale
                 ...}}

Because edit points are normalised (in the canvas, or in B), the same state applied to another
character with the same region names lands in *that* character's deformation spaces
(retargeting). This module is the one place of the pose state: :func:`region_entry` writes a
region's entry (``PosingSession.state``), :func:`validate_state` checks a state where it enters
(``PosingSession.load_state``, pose and animation files), :func:`region_from_entry` reads a
checked entry into a region. It is pure: no file I/O (files are ``characters/posefile.py``).

Mirroring (a pose library's most asked-for tool): a region's twin is the region whose name
swaps the side token (``brow_l`` <-> ``brow_r``, ``eye.L`` <-> ``eye.R``). Regions list their
joints by increasing X, so the mirror of a region's edit points is ``u -> 1 - u`` on X with the
order reversed: the twin's first joint (smallest X) gets the mirror of the source's last point.
Canvas points flip x the same way for front views (other views: see :func:`mirror_region`).
A region with no twin (``nose``, ``jaw``) mirrors onto itself.
"""
from __future__ import annotations

import copy
import re

import numpy as np

from . import fields, mapping, stroke as st
from .errors import CoreError
from .nurbs import EPCurve
from .surfaces import DENSE_PER_SPAN, RegionState

#: Version of the pose state (``{"version": 1, "regions": ...}``); defined here only.
STATE_VERSION = 1
#: At most this many edit points per region in a pose state (a curve is resampled to the
#: region's joint count; more points than this say nothing a curve needs).
MAX_STATE_POINTS = 1024
SURFACES = ("canvas", "mesh", "billboard")
REGION_KEYS = ("surface", "canvas", "d", "scale", "edit_points", "normal", "offset")

_SIDE_SWAP = {"l": "r", "r": "l", "L": "R", "R": "L", "left": "right", "right": "left",
              "Left": "Right", "Right": "Left", "LEFT": "RIGHT", "RIGHT": "LEFT"}
_TOKEN = re.compile(r"([^_.\-]+)")


class PoseError(CoreError):
    """A pose state is malformed or does not fit a character (names the field)."""

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


# --------------------------------------------------------------------------- validation
# The fields are checked with the project's one set of validators (core/fields.py).
def _vector(value, field: str, *, nonnegative: bool = False) -> list:
    return list(fields.vector(value, field, nonnegative=nonnegative, error=PoseError))


def _number(value, field: str, *, positive: bool = False) -> float:
    return fields.number(value, field, positive=positive, error=PoseError)


def _points(eps, field: str, dim: int) -> list:
    return fields.points(eps, field, dim, max_count=MAX_STATE_POINTS, error=PoseError)


def validate_region_pose(pose, field: str = "region") -> dict:
    """Check one region's entry of a pose state; return a clean copy (floats, lists).

    ``surface`` null means the region is at rest (only ``d`` and ``scale`` matter). Canvas
    edit points are 2D (the canvas's own [0, 1]^2); mesh and billboard ones 3D (normalised in B).
    Without ``d`` the region keeps its setup's displacement; without ``scale`` the pose is
    taken as made at the target's own size.

    Raises
    ------
    PoseError
        naming ``field`` and the offending key/index.
    """
    if not isinstance(pose, dict):
        raise PoseError(field, f"expected an object, got {type(pose).__name__}")
    unknown = sorted(set(pose) - set(REGION_KEYS))
    if unknown:
        raise PoseError(field, f"unknown keys {unknown} (known: {list(REGION_KEYS)})")
    surface = pose.get("surface")
    if surface is not None and surface not in SURFACES:
        raise PoseError(f"{field}.surface", f"expected one of {list(SURFACES)} or null, got {surface!r}")
    out = {"surface": surface}
    if pose.get("d") is not None:
        out["d"] = _vector(pose["d"], f"{field}.d", nonnegative=True)
    if pose.get("scale") is not None:
        out["scale"] = _number(pose["scale"], f"{field}.scale", positive=True)
    if surface is None:
        return out
    canvas = pose.get("canvas")
    if canvas is not None and not isinstance(canvas, str):
        raise PoseError(f"{field}.canvas", f"expected a canvas name or null, got {canvas!r}")
    if surface == "canvas":
        out["canvas"] = canvas
    if "edit_points" not in pose:
        raise PoseError(f"{field}.edit_points", "missing")
    out["edit_points"] = _points(pose["edit_points"], f"{field}.edit_points", 2 if surface == "canvas" else 3)
    if surface == "billboard":
        if pose.get("normal") is not None:
            normal = _vector(pose["normal"], f"{field}.normal")
            if not any(normal):
                raise PoseError(f"{field}.normal", "zero vector")
            out["normal"] = normal
        if pose.get("offset") is not None:
            out["offset"] = _vector(pose["offset"], f"{field}.offset")
    return out


def validate_state(state, field: str = "pose") -> dict:
    """Check a whole pose state; return a clean deep copy.

    Parameters
    ----------
    state : dict, ``{"version": 1, "regions": {name: region pose}}``
    field : str, the prefix error messages name (e.g. ``"keys[2].pose"``)
    """
    if not isinstance(state, dict):
        raise PoseError(field, f"expected an object, got {type(state).__name__}")
    version = state.get("version", STATE_VERSION)
    if version != STATE_VERSION:
        raise PoseError(f"{field}.version", f"unsupported version {version!r} (this build reads {STATE_VERSION})")
    regions = state.get("regions")
    if not isinstance(regions, dict):
        raise PoseError(f"{field}.regions", f"expected an object of region poses, got {regions!r}")
    clean = {}
    for name, pose in regions.items():
        if not isinstance(name, str) or not name:
            raise PoseError(f"{field}.regions", f"bad region name {name!r}")
        clean[name] = validate_region_pose(pose, f"{field}.regions.{name}")
    return {"version": STATE_VERSION, "regions": clean}


def check_regions(state: dict, region_names, field: str = "pose") -> None:
    """Raise :class:`PoseError` if ``state`` names a region not in ``region_names``."""
    have = set(region_names)
    missing = [r for r in state["regions"] if r not in have]
    if missing:
        raise PoseError(f"{field}.regions.{missing[0]}",
                        f"the character has no region {missing[0]!r} (it has {sorted(have)})")


def copy_state(state: dict) -> dict:
    """A deep copy (pose states are plain JSON data)."""
    return copy.deepcopy(state)


# --------------------------------------------------------------------------- session <-> state
def region_entry(m, s: RegionState, d: np.ndarray, scale: float) -> dict:
    """One region's entry of a pose state (what ``PosingSession.state`` writes).

    ``m`` : the region's ``RegionModel``; ``s`` : its committed ``RegionState``; ``d`` : (3,)
    its displacement; ``scale`` : the model size. Canvas edit points stay in canvas space;
    mesh and billboard ones are normalised in the deformation space B.
    """
    entry = {"surface": s.surface, "d": d.tolist(), "scale": scale}
    if s.surface is None:
        return entry
    box = mapping.deformation_space(m.box, d)
    if s.surface == "canvas":
        entry["canvas"] = s.canvas
        entry["edit_points"] = s.edit_points.tolist()
    elif s.surface == "mesh":
        entry["edit_points"] = mapping.normalise_in_box(s.edit_points, box).tolist()
    else:
        bb = s.billboard
        centre = (box[0] + box[1]) / 2
        uv = bb.in_plane(s.edit_points)
        mapped = centre + uv[:, 0:1] * bb.right + uv[:, 1:2] * bb.up
        entry["edit_points"] = mapping.normalise_in_box(mapped, box).tolist()
        entry["normal"] = bb.normal.tolist()
        entry["offset"] = (s.offset / scale).tolist()
    return entry


def region_from_entry(m, entry: dict, scale: float, caster, canvases) -> tuple:
    """(d, RegionState) of one region from a *validated* entry (:func:`validate_region_pose`),
    mapped into this character's deformation space (retargeting).

    ``m`` : the region's ``RegionModel``; ``scale`` : this character's model size (d and a
    billboard's offset are scaled by the ratio of the sizes); ``caster`` : its ``RayCaster``
    (mesh points go back onto its surface); ``canvases`` : names of its canvases for this
    region (a canvas entry naming another canvas, or none, takes the first).
    """
    d = np.asarray(entry["d"], dtype=np.float64) if "d" in entry else m.default_d
    ratio = scale / entry.get("scale", scale)
    d = d * ratio if ratio != 1.0 else d
    surface = entry["surface"]
    if surface is None:
        return d, RegionState()
    ep = np.asarray(entry["edit_points"], dtype=np.float64)
    if len(ep) != m.count:                   # another rig: resample the curve (eq. 1 on it)
        ep = st.edit_points(EPCurve(ep).sample(DENSE_PER_SPAN * (len(ep) - 1) + 1), m.count)
    if surface == "canvas":
        canvas = entry.get("canvas")
        if canvas not in canvases:
            if not canvases:
                raise PoseError(f"pose.regions.{m.name}", "the character has no canvas for this region")
            canvas = canvases[0]
        return d, RegionState("canvas", canvas, ep)
    box = mapping.deformation_space(m.box, d)
    world = mapping.denormalise_in_box(ep, box)
    if surface == "mesh":
        return d, RegionState("mesh", None, caster.nearest(world)[0])
    centre = (box[0] + box[1]) / 2
    bb = mapping.BillboardFrame(centre, np.asarray(entry.get("normal", [0.0, 0.0, 1.0]), dtype=np.float64))
    on_plane = world - np.outer((world - centre) @ bb.normal, bb.normal)
    offset = np.asarray(entry.get("offset", [0.0, 0.0, 0.0]), dtype=np.float64) * scale
    mid = st.lerp(on_plane, np.array([(len(on_plane) - 1) / 2]))[0]
    return d, RegionState("billboard", None, on_plane, bb, offset, mid)


# --------------------------------------------------------------------------- mirroring
def twin_name(name: str):
    """The left/right twin of a region, joint or canvas name, or None if it names no side.

    Side tokens are separated by ``_``, ``.`` or ``-``: ``brow_l`` -> ``brow_r``,
    ``lid_r_outer`` -> ``lid_l_outer``, ``eye.L`` -> ``eye.R``, ``cheek-left`` -> ``cheek-right``.
    """
    parts = _TOKEN.split(name)
    swapped = [(_SIDE_SWAP.get(p, p) if i % 2 else p) for i, p in enumerate(parts)]
    out = "".join(swapped)
    return None if out == name else out


def side_of(name: str):
    """``"left"`` or ``"right"``: the side a region, joint or canvas name names (its first side
    token, as :func:`twin_name` reads them), or None. The studio page's Mirror L->R / R->L take
    the regions of a side by it (``/api/character``'s ``side``)."""
    for i, p in enumerate(_TOKEN.split(name)):
        if i % 2 and p in _SIDE_SWAP:
            return "left" if p.lower() in ("l", "left") else "right"
    return None


def _canvas_flips(source, twin) -> tuple:
    """(flip x, flip y) taking a point on ``source``'s canvas to the X-mirrored point on ``twin``'s.

    Canvas x runs along ``right = view x up``, y along ``up``; mirroring negates world X. An axis
    flips (c -> 1 - c) when the twin's axis points against the mirrored source axis.
    """
    if source is None or twin is None:
        return True, False                                   # front views: x flips, y stays
    mirror = np.array([-1.0, 1.0, 1.0])
    flips = []
    for a, b in ((source.right, twin.right), (source.up, twin.up)):
        c = float(np.dot(np.asarray(b), mirror * np.asarray(a)))
        if abs(abs(c) - 1.0) > 1e-6:
            raise PoseError(f"canvas {twin.name!r}",
                            f"is not the mirror image of canvas {source.name!r} (axes not aligned)")
        flips.append(c < 0)
    return tuple(flips)


def mirror_region_pose(pose: dict, joint_count: int | None = None, flips=(True, False)) -> dict:
    """The X-mirror of one region's pose, for its twin region.

    Mesh and billboard points (normalised in B): ``u -> 1 - u``; canvas points: ``x -> 1 - x``
    (or as ``flips`` says for canvases that are not front views); the order is reversed so
    the twin's joints, also listed by increasing X, get the mirrored points. Billboard
    ``normal`` and ``offset`` have their x negated; d and scale stay.

    Parameters
    ----------
    pose : dict, a validated region pose
    joint_count : int, optional
        The twin's joint count t. A region with 1 or 2 joints keeps 3 edit points (§4 eq. 1:
        one joint uses the middle point, two joints the first and the middle); for t = 2 the
        two driving points are mirrored and swapped and the curve completed through them.
        Without it every point is taken to drive a joint.
    flips : (bool, bool), canvas x / y flips (see ``_canvas_flips``)
    """
    out = copy.deepcopy(pose)
    if pose.get("surface") is None:
        return out
    if pose["surface"] == "canvas":
        fx, fy = flips
        pts = [[1.0 - p[0] if fx else p[0], 1.0 - p[1] if fy else p[1]] for p in pose["edit_points"]]
    else:
        pts = [[1.0 - p[0], p[1], p[2]] for p in pose["edit_points"]]
    n = len(pts)
    if joint_count == 2 and n >= 3:           # joints use points 0 and (n-1)//2
        out["edit_points"] = _two_joint_curve(pts[(n - 1) // 2], pts[0], n)
    else:
        out["edit_points"] = pts[::-1]        # (t = 1 keeps the middle point in the middle)
    for key in ("offset", "normal"):
        if key in out:
            out[key] = [-out[key][0], out[key][1], out[key][2]]
    return out


def _two_joint_curve(first, middle, n: int) -> list:
    """n points on the straight line through ``first`` (index 0) and ``middle`` (index (n-1)//2)."""
    mid = (n - 1) // 2
    return [[first[k] + (middle[k] - first[k]) * i / mid for k in range(len(first))] for i in range(n)]


def mirror_region(state: dict, region: str, setup=None, field: str = "pose") -> dict:
    """Copy ``region``'s pose, mirrored, onto its twin (or onto itself if it has no twin).

    Parameters
    ----------
    state : dict, a validated pose state
    region : str, the source region (must be set in ``state``)
    setup : core.character.Setup, optional
        Gives the twin's joint count and canvas (and the canvases' axes). Without it, canvases
        are taken as front views and canvas names have their side token swapped.

    Returns
    -------
    dict : a new state; ``region`` itself is unchanged unless it has no twin.
    """
    if region not in state["regions"]:
        raise PoseError(f"{field}.regions.{region}",
                        f"not set in this pose (it sets {sorted(state['regions'])})")
    target = twin_name(region) or region
    pose = state["regions"][region]
    count, flips, canvas = None, (True, False), None
    if pose.get("surface") == "canvas" and pose.get("canvas"):
        canvas = twin_name(pose["canvas"]) or pose["canvas"]
    if setup is not None:
        names = [r.name for r in setup.regions]
        if target not in names:
            raise PoseError(f"{field}.regions.{region}", f"its twin {target!r} is not a region of setup {setup.name!r}")
        count = len(setup.region(target).joints)
        if pose.get("surface") == "canvas":
            source = next((c for c in setup.canvases if c.name == pose.get("canvas")), None)
            twins = [c for c in setup.canvases if c.region == target]
            twin = next((c for c in twins if c.name == canvas), twins[0] if twins else None)
            if twin is None:
                raise PoseError(f"{field}.regions.{region}.canvas", f"region {target!r} has no canvas")
            flips, canvas = _canvas_flips(source, twin), twin.name
    mirrored = mirror_region_pose(pose, count, flips)
    if mirrored.get("surface") == "canvas":
        mirrored["canvas"] = canvas
    out = copy_state(state)
    out["regions"][target] = mirrored
    return out


def mirror_state(state: dict, setup=None) -> dict:
    """The whole pose mirrored: twins swap their mirrored poses, unpaired regions mirror in place.

    A region whose twin is not set in ``state`` is dropped from the result (it is at rest in
    the mirror image, as its twin was).
    """
    out = {"version": STATE_VERSION, "regions": {}}
    for name in state["regions"]:
        target = twin_name(name) or name
        out["regions"][target] = mirror_region(state, name, setup)["regions"][target]
    return out
