"""A pose library on disk: saved poses and keys that outlive the server.

A folder of the project's own files (``docs/poses-and-animation.md``)::

    LIBRARY/poses/NAME.pose.json          one pose file per saved pose (save_pose NAME)
    LIBRARY/keys/CHARACTER.anim.json      the keys set on a character (set_key / delete_key)

Poses are shared by every character the library serves (a pose retargets onto any character
with its regions); keys belong to one character (by its name). Names become file names with
every character outside ``A-Z a-z 0-9 _ - .`` (and a leading ``.``) percent-encoded, so any
pose name round-trips and none escapes the folder. Every write is atomic (temporary file,
rename: :mod:`files.atomic`); a file that cannot be read is reported and skipped.

The posing server calls :meth:`PoseLibrary.restore` when it loads a character and
:meth:`PoseLibrary.after_command` after each command it applied (``sketchx serve --library``).
"""
from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote, unquote

from core.animation import Animation

from .errors import CharactersError, PoseFileError
from .posefile import read_animation, read_pose, write_animation, write_pose

log = logging.getLogger("sketchx.library")

POSE_SUFFIX = ".pose.json"
KEYS_SUFFIX = ".anim.json"
_SAFE = "-_."


def file_stem(name: str) -> str:
    """A pose or character name as a file name (reversible with :func:`name_of`)."""
    stem = quote(name, safe=_SAFE)
    return "%2E" + stem[1:] if stem.startswith(".") else stem


def name_of(stem: str) -> str:
    return unquote(stem)


def default_library(recording=None) -> Path:
    """Where ``sketchx serve`` keeps its library unless told: beside the recording
    (``REC.library/`` next to ``REC.sxrec``), else ``$XDG_DATA_HOME/sketchx/library``
    (``~/.local/share/sketchx/library``)."""
    if recording:
        rec = Path(recording)
        return rec.parent / f"{rec.stem}.library"
    data = os.environ.get("XDG_DATA_HOME") or os.path.join(Path.home(), ".local", "share")
    return Path(data) / "sketchx" / "library"


@dataclass(frozen=True)
class LibraryPose:
    """One pose of a library: its name, file and content."""

    name: str
    path: Path
    state: dict
    setup: str | None
    character: str | None


class PoseLibrary:
    """A library folder (created on first write)."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.poses_dir = self.folder / "poses"
        self.keys_dir = self.folder / "keys"
        self.problems: list = []            # "file: why" of files that could not be read

    # ------------------------------------------------------------------ reading
    def poses(self) -> list:
        """Every readable pose, by name (bad files are skipped and listed in ``problems``)."""
        out = []
        for path in sorted(self.poses_dir.glob("*" + POSE_SUFFIX)):
            try:
                pose = read_pose(path)
            except PoseFileError as e:
                self._problem(str(e))
                continue
            out.append(LibraryPose(name_of(path.name[:-len(POSE_SUFFIX)]), path, pose.state,
                                   pose.setup, pose.character))
        return sorted(out, key=lambda p: p.name)

    def keys_path(self, character: str) -> Path:
        return self.keys_dir / (file_stem(character) + KEYS_SUFFIX)

    def keys(self, character: str) -> dict:
        """``{time: state}`` of the keys kept for ``character`` (empty when none)."""
        path = self.keys_path(character)
        if not path.is_file():
            return {}
        try:
            anim = read_animation(path).animation
        except PoseFileError as e:
            self._problem(str(e))
            return {}
        return {float(k.time): k.pose for k in anim.keys}

    def key_files(self) -> dict:
        """``{character: path}`` of every keys file."""
        return {name_of(p.name[:-len(KEYS_SUFFIX)]): p for p in sorted(self.keys_dir.glob("*" + KEYS_SUFFIX))}

    def _problem(self, message: str) -> None:
        self.problems.append(message)
        log.warning("library: skipped %s", message)

    # ------------------------------------------------------------------ the server's hooks
    def restore(self, character: str, session) -> tuple:
        """Load the library into a freshly made posing session of ``character``: the poses whose
        regions it has go into ``session.saved_poses``, its keys into ``session.keys``.
        Returns ``(poses loaded, keys loaded)``."""
        regions = set(session.regions)
        n = 0
        for pose in self.poses():
            if set(pose.state["regions"]) <= regions:
                session.saved_poses[pose.name] = pose.state
                n += 1
        keys = {t: s for t, s in self.keys(character).items() if set(s["regions"]) <= regions}
        session.keys.update(keys)
        return n, len(keys)

    def after_command(self, event, character: str, session, sessions=None) -> None:
        """Write what a command applied to ``session`` (of ``character``) changed: ``save_pose``
        writes the pose file (and gives the pose to the other ``sessions`` {name: session} whose
        regions fit), ``set_key`` / ``delete_key`` rewrite the character's keys file."""
        command = getattr(event, "command", None)
        if command == "save_pose":
            name = event.args["name"]
            state = session.saved_poses[name]
            self.poses_dir.mkdir(parents=True, exist_ok=True)
            write_pose(self.poses_dir / (file_stem(name) + POSE_SUFFIX), state, character=session.character)
            for other in (sessions or {}).values():
                if other is not session and set(state["regions"]) <= set(other.regions):
                    other.saved_poses[name] = state
        elif command in ("set_key", "delete_key"):
            self.write_keys(character, session)

    def write_keys(self, character: str, session) -> None:
        path = self.keys_path(character)
        if not session.keys:
            path.unlink(missing_ok=True)
            return
        self.keys_dir.mkdir(parents=True, exist_ok=True)
        write_animation(path, Animation.from_session_keys(session.keys), character=session.character)


def open_library(folder) -> PoseLibrary:
    """A :class:`PoseLibrary` on ``folder``; refuses a path that exists and is not a folder."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise LibraryError(f"{folder}: not a folder (the pose library is a folder)")
    return PoseLibrary(folder)


class LibraryError(CharactersError):
    """The library folder cannot be used."""


__all__ = ["PoseLibrary", "LibraryPose", "LibraryError", "open_library", "default_library", "file_stem",
           "name_of"]
