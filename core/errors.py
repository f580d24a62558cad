"""The project's one error base, and the core's error family. Every message names what was wrong.

:class:`SketchxError` is the base of every error the project raises on purpose; each part has
one family under it (``core``: :class:`CoreError`; ``devices.errors.DeviceError``;
``recordings.errors.RecordingError``; ``characters.errors.CharactersError``;
``service.errors.ServiceError``; ``sketchx.errors.CliError``). It sits here, on the bottom
floor, so that every part can import it. The command line catches it once.
"""


class SketchxError(Exception):
    """Base of every error the project raises on purpose (one family per part below it)."""


class CoreError(SketchxError, ValueError):
    """Base of every error the core raises (a ``ValueError``: bad values, shapes or names)."""


class CharacterError(CoreError):
    """A character, rig or setup is inconsistent (names the field and the value)."""


class EventError(CoreError):
    """An event failed validation at the boundary (names the field)."""

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


class StrokeError(CoreError):
    """A stroke was rejected; the pose is left as it was (names the stroke and the reason)."""

    def __init__(self, stroke, reason: str):
        self.stroke = stroke
        self.reason = reason
        super().__init__(f"stroke {stroke!r} rejected: {reason}")


class RegionError(CoreError):
    """An unknown region, canvas or edit point was named."""

