"""Takes: named recordings a running server makes between ``take_start`` and ``take_stop``.

A take is a recording of its own (``recordings.format``, ``docs/recording-format.md``) in the
takes folder, named ``<name>.sxrec``; its header's ``meta`` holds ``take`` (the name),
``started`` (the server's clock when it started, seconds since the Unix epoch) and ``writer``.
Every event the server accepts while the take runs goes into it (as into ``--record``'s file),
with the source times the events carry, so ``sketchx export --take NAME`` and ``sketchx render
--take NAME`` play it like any recording.

The folder is ``$SKETCHX_TAKES_DIR``, else ``takes/`` beside the server's library
(``characters.library.default_library``); ``sketchx serve --takes DIR`` and ``--takes DIR`` on
export / render set it. A take name is 1-64 letters, digits, ``_``, ``-`` or ``.`` (not
starting with ``.``): it is a file name.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

from .errors import RecordingError

SUFFIX = ".sxrec"
_NAME = re.compile(r"[A-Za-z0-9_\-][A-Za-z0-9_.\-]{0,63}")


def default_takes_dir() -> Path:
    """``$SKETCHX_TAKES_DIR``, else ``takes/`` beside the default library."""
    env = os.environ.get("SKETCHX_TAKES_DIR")
    if env:
        return Path(env)
    data = os.environ.get("XDG_DATA_HOME") or os.path.join(Path.home(), ".local", "share")
    return Path(data) / "sketchx" / "takes"


def check_name(name) -> str:
    """The take name, or RecordingError naming what is wrong with it."""
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise RecordingError(f"take name {str(name)[:80]!r}: expected 1-64 letters, digits, '_', '-' or '.' "
                             "(not starting with '.')")
    return name


def take_path(folder, name) -> Path:
    """Where take ``name`` lives in ``folder``."""
    return Path(folder) / f"{check_name(name)}{SUFFIX}"


def list_takes(folder) -> list:
    """Names of the takes in ``folder``, sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p.name[:-len(SUFFIX)] for p in folder.glob(f"*{SUFFIX}") if _NAME.fullmatch(p.name[:-len(SUFFIX)]))


def find_take(folder, name) -> Path:
    """The file of take ``name`` (RecordingError naming the takes there when it is missing)."""
    path = take_path(folder, name)
    if not path.is_file():
        have = list_takes(folder)
        raise RecordingError(f"no take {name!r} in {folder} (takes there: {', '.join(have) or 'none'})")
    return path
