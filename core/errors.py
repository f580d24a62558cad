"""One error family for the core. Every message names what was wrong."""


class CoreError(ValueError):
    """Base of every error the core raises."""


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
