"""Pose states: validation, left/right mirroring and copies (paper §5.1).

A *pose state* is what :meth:`core.posing.PosingSession.state` returns and
:meth:`~core.posing.PosingSession.load_state` applies -- a JSON-able dict::

    {"version": 1,
     "regions": {"brow_l": {"surface": "canvas",          # "canvas" | "mesh" | "billboard"
                            "canvas": "brow_l",           # or None
                            "d": [dx, dy, dz],            # the region's displacement (>= 0)
                            "edit_points": [[u, v, w], ...],  # normalised in the region's
                                                              # deformation space B (0..1 per axis)
                            "offset": [ox, oy, oz]},      # billboard displacement, normalised
                 ...}}

Because edit points are normalised in B, the same state applied to another character with the
same region names lands in *that* character's deformation spaces (retargeting). This module is
pure: no file I/O (files are ``service/posefile.py``).

Mirroring (a pose library's most asked-for tool): a region's twin is the region whose name
swaps the side token (``brow_l`` <-> ``brow_r``, ``eye.L`` <-> ``eye.R``). Regions list their
joints by increasing X, so the mirror of a region's edit points is ``u -> 1 - u`` on X with the
order reversed: the twin's first joint (smallest X) gets the mirror of the source's last point.
A region with no twin (``nose``, ``jaw``) mirrors onto itself.
"""
from __future__ import annotations

import copy
import math
import re

from .errors import CoreError

STATE_VERSION = 1
SURFACES = ("canvas", "mesh", "billboard")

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
def _vector(value, field: str, *, nonnegative: bool = False) -> list:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise PoseError(field, f"expected a list of 3 numbers, got {value!r}")
    out = []
    for k, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            raise PoseError(f"{field}[{k}]", f"expected a number, got {x!r}")
        x = float(x)
        if not math.isfinite(x):
            raise PoseError(f"{field}[{k}]", f"not a finite number ({x})")
        if nonnegative and x < 0:
            raise PoseError(f"{field}[{k}]", f"must be >= 0, got {x}")
        out.append(x)
    return out


def validate_region_pose(pose, field: str = "region") -> dict:
    """Check one region's entry of a pose state; return a clean copy (floats, lists).

    Raises
    ------
    PoseError
        naming ``field`` and the offending key/index.
    """
    if not isinstance(pose, dict):
        raise PoseError(field, f"expected an object, got {type(pose).__name__}")
    unknown = sorted(set(pose) - {"surface", "canvas", "d", "edit_points", "offset"})
    if unknown:
        raise PoseError(field, f"unknown keys {unknown}")
    surface = pose.get("surface", "canvas")
    if surface not in SURFACES:
        raise PoseError(f"{field}.surface", f"expected one of {list(SURFACES)}, got {surface!r}")
    canvas = pose.get("canvas")
    if canvas is not None and not isinstance(canvas, str):
        raise PoseError(f"{field}.canvas", f"expected a canvas name or null, got {canvas!r}")
    if "d" not in pose:
        raise PoseError(f"{field}.d", "missing")
    d = _vector(pose["d"], f"{field}.d", nonnegative=True)
    eps = pose.get("edit_points")
    if not isinstance(eps, (list, tuple)) or len(eps) == 0:
        raise PoseError(f"{field}.edit_points", f"expected a non-empty list of [u, v, w], got {eps!r}")
    points = [_vector(p, f"{field}.edit_points[{i}]") for i, p in enumerate(eps)]
    out = {"surface": surface, "canvas": canvas, "d": d, "edit_points": points}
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


def empty_state() -> dict:
    """A pose state with no region set (every region at rest)."""
    return {"version": STATE_VERSION, "regions": {}}


def copy_state(state: dict) -> dict:
    """A deep copy (pose states are plain JSON data)."""
    return copy.deepcopy(state)


def merge_states(base: dict, over: dict) -> dict:
    """``base`` with the regions of ``over`` replacing its own (both validated states)."""
    out = copy_state(base)
    out["regions"].update(copy.deepcopy(over["regions"]))
    return out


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


def mirror_region_pose(pose: dict, joint_count: int | None = None) -> dict:
    """The X-mirror of one region's pose (``u -> 1 - u``, order reversed; offset x negated).

    Parameters
    ----------
    pose : dict, a validated region pose
    joint_count : int, optional
        The region's joint count t. When a region has fewer joints than edit points (a
        region with 1 or 2 joints still keeps 3 edit points, §4 eq. 1: one joint uses the
        middle point, two joints the first and the middle), the points that drive joints are
        mirrored and reversed, and the curve is completed so the same points drive the
        twin's joints. Without it every point is taken to drive a joint.
    """
    pts = [[1.0 - p[0], p[1], p[2]] for p in pose["edit_points"]]
    n = len(pts)
    if joint_count is None or joint_count >= n or joint_count >= 3:
        mirrored = pts[::-1]
    elif joint_count == 1:
        mirrored = pts[::-1]           # the middle point stays the middle point
    else:                              # t == 2 of n >= 3 points: joints use points 0 and n//2
        a, b = pts[(n - 1) // 2], pts[0]        # new joint 0 <- old joint 1, new joint 1 <- old joint 0
        mirrored = _two_joint_curve(a, b, n)
    out = copy.deepcopy(pose)
    out["edit_points"] = mirrored
    if "offset" in out:
        out["offset"] = [-out["offset"][0], out["offset"][1], out["offset"][2]]
    return out


def _two_joint_curve(first, middle, n: int) -> list:
    """n points on the straight line through ``first`` (index 0) and ``middle`` (index mid)."""
    mid = (n - 1) // 2
    return [[first[k] + (middle[k] - first[k]) * i / mid for k in range(3)] for i in range(n)]


def mirror_region(state: dict, region: str, *, joint_counts=None, canvases=None,
                  field: str = "pose") -> dict:
    """Copy ``region``'s pose, mirrored, onto its twin (or onto itself if it has no twin).

    Parameters
    ----------
    state : dict, a validated pose state
    region : str, the source region (must be set in ``state``)
    joint_counts : mapping region -> joint count, optional (see :func:`mirror_region_pose`)
    canvases : mapping region -> canvas name, optional; the twin's canvas. Without it the
        canvas name's side token is swapped.

    Returns
    -------
    dict : a new state; ``region`` itself is unchanged unless it has no twin.
    """
    if region not in state["regions"]:
        raise PoseError(f"{field}.regions.{region}",
                        f"not set in this pose (it sets {sorted(state['regions'])})")
    target = twin_name(region) or region
    if joint_counts is not None and target not in joint_counts:
        raise PoseError(f"{field}.regions.{region}", f"its twin {target!r} is not a region of the character")
    count = None if joint_counts is None else int(joint_counts[target])
    pose = mirror_region_pose(state["regions"][region], count)
    if canvases is not None and target in canvases:
        pose["canvas"] = canvases[target]
    elif pose.get("canvas"):
        pose["canvas"] = twin_name(pose["canvas"]) or pose["canvas"]
    out = copy_state(state)
    out["regions"][target] = pose
    return out


def mirror_state(state: dict, *, joint_counts=None, canvases=None) -> dict:
    """The whole pose mirrored: twins swap their mirrored poses, unpaired regions mirror in place.

    A region whose twin is not set in ``state`` leaves its mirror on the twin and the region
    itself is dropped (it is at rest in the mirror image, as the twin was).
    """
    out = {"version": STATE_VERSION, "regions": {}}
    for name in state["regions"]:
        mirrored = mirror_region(state, name, joint_counts=joint_counts, canvases=canvases)
        target = twin_name(name) or name
        out["regions"][target] = mirrored["regions"][target]
    return out
