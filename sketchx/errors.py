"""The command line's error: a user-facing problem printed as one line, exit status 2."""
from __future__ import annotations

from core.errors import SketchxError


class CliError(SketchxError):
    """A user-facing error of a command (bad option, missing file): one line, exit status 2.

    Errors of the parts below (every :class:`~core.errors.SketchxError`) need no wrapping:
    ``sketchx.cli.main`` prints each the same way.
    """
