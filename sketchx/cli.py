"""``sketchx``: the command line. ``main(argv) -> int``; tests call it directly.

Each subcommand lives in its own module, ``sketchx.commands.<name>``, which provides ``NAME``,
``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``. Only the command that runs is
imported (a command's module may load numpy, scipy, numba, aiohttp, ...): ``sketchx --help``
lists the commands from :data:`COMMANDS` alone (``tests/sketchx/test_cli.py`` holds each
module's ``NAME`` and ``HELP`` to its row).
"""
from __future__ import annotations

import argparse
import importlib
import sys

from core.errors import SketchxError

from .errors import CliError  # noqa: F401  (commands raise it; kept importable from here)

#: ``(name, one-line help)`` of every subcommand, in the order ``sketchx --help`` lists them;
#: the command's module is ``sketchx.commands.<name>``.
COMMANDS = [
    ("demo", "run the posing server on the default character and replay the bundled demo session"),
    ("serve", "run the posing server (ZeroMQ: events in, commands, poses out)"),
    ("studio", "the sketching studio: the posing server and its web page (open the URL and draw)"),
    ("watch", "subscribe to a posing server and print live rate, latency and changed regions"),
    ("proxy", "forward poses (XSUB/XPUB), commands/snapshots (ROUTER/DEALER) and events between hosts"),
    ("keys", "make CurveZMQ key pairs (server and clients) for sketchx serve/watch/proxy"),
    ("character", "check, show or set up a character (manifest, glTF or 'default')"),
    ("pose", "apply a pose file to a character, or mirror a region's pose onto its twin"),
    ("export", "write a session, an animation or a pose on a character as a skinned glTF (.glb)"),
    ("render", "draw a character in a pose (PNG), or redraw the documentation's pictures (--docs)"),
    ("devices", "list pen tablets (VID:PID, interface, usage page, parser, permissions) and sources"),
    ("record", "capture events from a source (tablet, evdev pen, recording) into a recording file"),
    ("recording", "import captures (evemu, hid-recorder, usbhid-dump, jsonl) into recordings; export them as JSON lines"),
    ("replay", "replay a recording onto a character (deterministic pose stream) or into a server"),
    ("bridge", "stream poses into other tools: VMC/OSC (Unity, VSeeFace, Godot); build the Blender add-on"),
]


def command_module(name: str) -> str:
    """The module that implements subcommand ``name``."""
    return f"sketchx.commands.{name}"


class _Parser(argparse.ArgumentParser):
    """argparse with usage errors on one line (and a pointer to --help)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _command_in(argv: list[str]) -> str | None:
    """The subcommand ``argv`` names: its first word that is not an option (the top level has
    only flags: ``--help``, ``--version``)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``sketchx``, with the options of subcommand ``command`` (its module
    imported); the other subcommands are listed by name and help only."""
    parser = _Parser(
        prog="sketchx",
        description="sketch-express: a posing server for facial animation by sketching.")
    from sketchx import __version__
    parser.add_argument("--version", action="version", version=f"sketchx {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, help in COMMANDS:
        if name != command:
            sub.add_parser(name, help=help)
            continue
        mod = importlib.import_module(command_module(name))
        p = sub.add_parser(name, help=help, description=getattr(mod, "DESCRIPTION", help))
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_in(argv))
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
