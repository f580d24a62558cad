"""Character files: the project's character format, importers and the built-in default.

``load_character(spec)`` is what every command that takes a character calls: ``spec`` is a
path to a character manifest (``*.character.json``), a skinned glTF, or the name
``default`` (the project's own generated head).
"""
from __future__ import annotations

import functools
from pathlib import Path

from core.character import Character


class CharacterFileError(Exception):
    """A character file could not be read: names the file, the field and the problem."""

    def __init__(self, path, problem: str, field: str | None = None):
        self.path, self.field, self.problem = str(path), field, problem
        where = f"{path}: {field}: " if field else f"{path}: "
        super().__init__(where + problem)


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
