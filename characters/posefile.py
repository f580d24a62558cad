"""Pose files and animation files: one reader and one writer each, side by side.

Pose file (``*.pose.json``)::

    {"format": "sketchx-pose", "version": 1,
     "setup": "default-face",                 # the setup's name (informative)
     "setup_hash": "3f2a...",                 # Character.setup_hash() of the character it was made on
     "character": "default",                  # optional, informative
     "regions": {"brow_l": {"surface": "canvas", "canvas": "brow_l", "d": [..],
                            "edit_points": [[u, v, w], ...], "offset": [..]}, ...}}

Animation file (``*.anim.json``)::

    {"format": "sketchx-animation", "version": 1, "setup": ..., "setup_hash": ...,
     "fps": 30, "interpolation": "linear" | "smooth",
     "keys": [{"time": 0.0, "pose": {"regions": {...}}}, ...]}

The region entries are the posing session's pose state (:mod:`core.poses`). A pose applies to
any character that has the regions it names (retargeting); a different ``setup_hash`` is not an
error. Errors are :class:`PoseFileError` naming the file, the field and the problem. Writes go
to a temporary file in the same folder, renamed over the target: nothing is half-written.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from core.animation import Animation
from core.poses import PoseError, STATE_VERSION, check_regions, validate_state
from files.atomic import write_bytes_atomic
from .errors import PoseFileError
from .jsonfile import read_json_object

POSE_FORMAT = "sketchx-pose"
ANIMATION_FORMAT = "sketchx-animation"
FILE_VERSION = 1


@dataclass(frozen=True, kw_only=True)
class _Origin:
    """Where a pose or animation was made: the setup (name and hash) and the character."""

    setup: str | None = None
    setup_hash: str | None = None
    character: str | None = None

    @classmethod
    def _of(cls, doc: dict) -> dict:
        return {k: doc.get(k) for k in ("setup", "setup_hash", "character")}


@dataclass(frozen=True)
class PoseFile(_Origin):
    """A pose file's content: the validated pose ``state`` plus where it came from."""

    state: dict


@dataclass(frozen=True)
class AnimationFile(_Origin):
    """An animation file's content."""

    animation: Animation


# --------------------------------------------------------------------------- common
def _load_json(path: Path) -> dict:
    return read_json_object(path, PoseFileError)


def _check_header(path, doc: dict, fmt: str) -> None:
    if doc.get("format") != fmt:
        raise PoseFileError(path, f"expected {fmt!r}, got {doc.get('format')!r}", "format")
    if doc.get("version") != FILE_VERSION:
        raise PoseFileError(path, f"unsupported version {doc.get('version')!r} (this build reads {FILE_VERSION})",
                            "version")
    for key in ("setup", "setup_hash", "character"):
        if doc.get(key) is not None and not isinstance(doc[key], str):
            raise PoseFileError(path, f"expected a string, got {doc[key]!r}", key)


def _write_json_atomic(path, doc: dict) -> Path:
    """Write ``doc`` to ``path`` via a temporary file in the same folder and a rename."""
    path = Path(path)
    try:
        text = _NUMBER_LIST.sub(_one_line, json.dumps(doc, indent=1, allow_nan=False)) + "\n"
    except ValueError as e:
        raise PoseFileError(path, f"cannot write: {e}") from None
    write_bytes_atomic(path, text.encode("utf-8"))
    return path


_NUMBER_LIST = re.compile(r"\[\s*(-?[\d.eE+-]+(?:,\s*-?[\d.eE+-]+)*)\s*\]")


def _one_line(match) -> str:
    """A list of numbers on one line: ``[0.1, 0.2]`` (files stay short and diffable)."""
    return "[" + ", ".join(x.strip() for x in match.group(1).split(",")) + "]"


def _header(fmt: str, setup, setup_hash, character) -> dict:
    doc = {"format": fmt, "version": FILE_VERSION}
    for key, value in (("setup", setup), ("setup_hash", setup_hash), ("character", character)):
        if value is not None:
            doc[key] = str(value)
    return doc


def _file_state(state: dict, path, field: str) -> dict:
    try:
        return validate_state(state, field)
    except PoseError as e:
        raise PoseFileError(path, e.problem, e.field) from None


# --------------------------------------------------------------------------- poses
def read_pose(path) -> PoseFile:
    """Read and validate a pose file (not yet against a character: see :func:`check_pose_fits`)."""
    doc = _load_json(path)
    _check_header(path, doc, POSE_FORMAT)
    if "regions" not in doc:
        raise PoseFileError(path, "missing", "regions")
    state = _file_state({"version": STATE_VERSION, "regions": doc["regions"]}, path, "pose")
    return PoseFile(state, **_Origin._of(doc))


def write_pose(path, state: dict, *, character=None) -> Path:
    """Write a pose state; ``character`` (a :class:`~core.character.Character`) fills the header."""
    state = _file_state(state, path, "pose")
    doc = _header(POSE_FORMAT, *_origin(character))
    doc["regions"] = state["regions"]
    return _write_json_atomic(path, doc)


def _origin(character):
    if character is None:
        return None, None, None
    return character.setup.name, character.setup_hash(), character.name


def check_pose_fits(path, state: dict, character, field: str = "regions") -> None:
    """Raise :class:`PoseFileError` if ``state`` names a region ``character`` lacks."""
    try:
        check_regions(state, [r.name for r in character.setup.regions], "pose")
    except PoseError as e:
        name = e.field.split(".", 2)[-1]
        raise PoseFileError(path, e.problem, f"{field}.{name}") from None


def fit_pose(path, state: dict, character, region_map=None) -> dict:
    """``state`` with its regions renamed onto ``character``'s where the names differ but meet
    (the alias table and ``region_map``, {pose region: character region}: :mod:`core.regionnames`),
    then checked (:func:`check_pose_fits`: a region that meets none is an error)."""
    from core.errors import CoreError
    from core.regionnames import match_regions
    names = [r.name for r in character.setup.regions]
    regions = state.get("regions", {}) if isinstance(state, dict) else {}
    try:
        mapping = match_regions(list(regions), names, region_map)
    except CoreError as e:
        raise PoseFileError(path, str(e), "regions") from None
    if any(mapping.get(k, k) != k for k in regions):
        state = dict(state, regions={mapping.get(k, k): v for k, v in regions.items()})
    check_pose_fits(path, state, character)
    return state


# --------------------------------------------------------------------------- animations
def read_animation(path) -> AnimationFile:
    """Read and validate an animation file."""
    doc = _load_json(path)
    _check_header(path, doc, ANIMATION_FORMAT)
    keys = doc.get("keys")
    if not isinstance(keys, list):
        raise PoseFileError(path, f"expected a list of {{time, pose}}, got {keys!r}", "keys")
    pairs = []
    for i, k in enumerate(keys):
        if not isinstance(k, dict) or "time" not in k or "pose" not in k:
            raise PoseFileError(path, "expected an object with 'time' and 'pose'", f"keys[{i}]")
        pose = k["pose"]
        if isinstance(pose, dict) and "version" not in pose:
            pose = {"version": STATE_VERSION, **pose}
        pairs.append((k["time"], pose))
    try:
        anim = Animation(tuple(pairs), fps=doc.get("fps", 30.0),
                         interpolation=doc.get("interpolation", "linear"))
    except PoseError as e:
        raise PoseFileError(path, e.problem, e.field) from None
    return AnimationFile(anim, **_Origin._of(doc))


def write_animation(path, animation: Animation, *, character=None) -> Path:
    """Write an animation (keys in time order)."""
    doc = _header(ANIMATION_FORMAT, *_origin(character))
    doc["fps"] = animation.fps
    doc["interpolation"] = animation.interpolation
    doc["keys"] = [{"time": k.time, "pose": {"regions": k.pose["regions"]}} for k in animation.keys]
    return _write_json_atomic(path, doc)


def check_animation_fits(path, animation: Animation, character) -> None:
    """Raise :class:`PoseFileError` if a key names a region ``character`` lacks."""
    for i, k in enumerate(animation.keys):
        check_pose_fits(path, k.pose, character, f"keys[{i}].pose.regions")


__all__ = ["PoseFileError", "PoseFile", "AnimationFile", "read_pose", "write_pose", "read_animation",
           "write_animation", "check_pose_fits", "fit_pose", "check_animation_fits", "write_bytes_atomic"]
