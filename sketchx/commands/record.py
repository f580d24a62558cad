"""``sketchx record``: capture events from any source into a recording.

``--source NAME[:PATH]`` picks a registered source (``hid``, ``evdev``, ``recorded``,
third-party ones); ``PATH`` is its ``path`` option, more options with ``--opt KEY=VALUE``.
Records until the source ends, ``--duration`` / ``--count`` is reached or Ctrl-C.
"""
from __future__ import annotations

import sys
import time

NAME = "record"
HELP = "capture events from a source (tablet, evdev pen, recording) into a recording file"


def add_arguments(p) -> None:
    p.add_argument("--source", required=True, metavar="NAME[:PATH]",
                   help="source name (see `sketchx devices`), optionally with its path")
    p.add_argument("--opt", action="append", default=[], metavar="KEY=VALUE",
                   help="a source option (repeatable), e.g. area=0,0,0.5,0.5")
    p.add_argument("--out", required=True, help="recording to write (.sxrec)")
    p.add_argument("--character", default=None,
                   help="character whose identity goes into the header (\"default\" or a path)")
    p.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    p.add_argument("--count", type=int, default=None, help="stop after this many events")
    p.add_argument("--fsync", action="store_true", help="fsync every record (survives power loss)")


def _options(args):
    from ..errors import CliError
    name, _, path = args.source.partition(":")
    opts = {}
    if path:
        opts["path"] = path
    for o in args.opt:
        k, sep, v = o.partition("=")
        if not sep or not k:
            raise CliError(f"--opt {o!r}: expected KEY=VALUE")
        opts[k.replace("-", "_")] = v
    return name, opts


def run(args) -> int:
    from devices.errors import DeviceError
    from devices.source import open_source
    from recordings.errors import RecordingError
    from recordings.format import Header, RecordingWriter

    from characters import load_character
    from ..errors import CliError
    name, opts = _options(args)
    character = load_character(args.character) if args.character else None
    src = open_source(name, **opts)
    n = 0
    deadline = None if args.duration is None else time.monotonic() + args.duration
    try:
        with src, RecordingWriter(args.out, Header.create(character, [src.describe()]),
                                  fsync=args.fsync) as w:
            timed = getattr(src, "poll_timed", None)
            while not src.ended:
                if deadline is not None and time.monotonic() >= deadline:
                    break
                batch = timed(0.05) if timed else [(None, e) for e in src.poll(0.05)]
                for rt, ev in batch:
                    w.write_event(ev, rt)
                    n += 1
                    if args.count is not None and n >= args.count:
                        break
                if args.count is not None and n >= args.count:
                    break
    except KeyboardInterrupt:
        pass
    except (DeviceError, RecordingError) as e:
        raise CliError(f"{e} ({n} events recorded in {args.out})") from None
    print(f"recorded {n} events to {args.out}", file=sys.stderr)
    return 0
