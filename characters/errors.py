"""One error family for the character pipeline. Every message names the file, field and problem."""
from __future__ import annotations

from core.errors import SketchxError


class CharactersError(SketchxError):
    """Base of every error the character pipeline raises."""


class _FileProblem(CharactersError):
    """A file of the pipeline is wrong: ``path``, optional ``field``, ``problem``."""

    def __init__(self, path, problem: str, field: str | None = None):
        self.path, self.field, self.problem = str(path), field, problem
        where = f"{path}: {field}: " if field else f"{path}: "
        super().__init__(where + problem)


class CharacterFileError(_FileProblem):
    """A character file could not be read: names the file, the field and the problem."""


class PoseFileError(_FileProblem):
    """A pose or animation file could not be read or does not fit: names file, field, problem."""


class ExportError(CharactersError, ValueError):
    """The character or the frames cannot be written as glTF (names what and why)."""


class RigError(CharactersError, ValueError):
    """A mesh cannot be rigged, weighted, drawn or built as asked (names what and why)."""
