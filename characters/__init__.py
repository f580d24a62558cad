"""Character files: the project's character format, importers and the built-in default.

``load_character(spec)`` is what every command that takes a character calls: ``spec`` is a
path to a character manifest (``*.character.json``), a skinned glTF, or the name
``default`` (the project's own generated head).
"""
from __future__ import annotations

import functools
from pathlib import Path

from core.character import Character

from .errors import CharacterFileError, CharactersError, ExportError, PoseFileError  # noqa: F401


@functools.lru_cache(maxsize=4)
def _default() -> Character:
    from .default_head import build_default_character
    return build_default_character()


def load_character(spec) -> Character:
    """Load a character by name (``default``) or path."""
    if str(spec) == "default":
        return _default()
    from .format import load_character_file
    return load_character_file(Path(spec))
