"""``sketchx``: the command line. ``main(argv) -> int``; tests call it directly.

Each subcommand lives in its own module under ``sketchx/commands/`` and provides
``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from core.errors import SketchxError

from .errors import CliError  # noqa: F401  (commands raise it; kept importable from here)

#: Subcommand modules, in the order ``sketchx --help`` lists them.
SUBCOMMANDS = [
    "sketchx.commands.demo",
    "sketchx.commands.serve",
    "sketchx.commands.studio",
    "sketchx.commands.watch",
    "sketchx.commands.proxy",
    "sketchx.commands.keys",
    "sketchx.commands.character",
    "sketchx.commands.pose",
    "sketchx.commands.export",
    "sketchx.commands.render",
    "sketchx.commands.devices",
    "sketchx.commands.record",
    "sketchx.commands.recording",
    "sketchx.commands.replay",
    "sketchx.commands.bridge",
]


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors on one line (and a pointer to --help)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sketchx",
        description="sketch-express: a posing server for facial animation by sketching.")
    from sketchx import __version__
    parser.add_argument("--version", action="version", version=f"sketchx {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for modname in SUBCOMMANDS:
        mod = importlib.import_module(modname)
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (SketchxError, OSError) as e:   # every part's errors, the CLI's own among them
        msg = str(e) or type(e).__name__
        print(f"sketchx {args.command}: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
