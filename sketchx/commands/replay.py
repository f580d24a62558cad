"""``sketchx replay``: run a recording through the posing core and write the pose stream.

``REC`` is a recording or anything ``sketchx recording import`` reads (a ``.jsonl`` of our
events is accepted directly). Replay runs on a virtual clock: as fast as possible by
default, paced by the recorded times with ``--realtime`` (``--speed X``: X times faster).
The pose stream (``--format jsonl|msgpack``, default from the ``--out`` suffix) is
byte-identical for the same recording and character on any machine speed. Events the core
rejects are counted and reported, not fatal (``--strict`` makes them exit 1).
``--publish ENDPOINT`` pushes the events to a running server's events socket instead, each
addressed to ``--character``'s name (the name ``sketchx serve`` gives it: its manifest's).
"""
from __future__ import annotations

import sys

from .recording import add_import_options, load

NAME = "replay"
HELP = "replay a recording onto a character (deterministic pose stream) or into a server"


def add_arguments(p) -> None:
    p.add_argument("rec", help="recording (.sxrec), .jsonl events, evemu or hid-recorder file")
    p.add_argument("--character", default="default", help="\"default\" or a character path")
    p.add_argument("--out", default=None, help="pose stream to write ('-': stdout)")
    p.add_argument("--format", choices=("jsonl", "msgpack"), default=None,
                   help="pose stream format (default: msgpack for .msgpack/.mpk, else jsonl)")
    p.add_argument("--realtime", action="store_true", help="pace events by their recorded times")
    p.add_argument("--speed", type=float, default=None, help="pace X times faster than recorded")
    p.add_argument("--publish", metavar="ENDPOINT", default=None,
                   help="push the events to a server's events socket (e.g. tcp://127.0.0.1:5570)")
    p.add_argument("--strict", action="store_true", help="exit 1 if the core rejected any event")
    add_session_options(p)


def add_session_options(p) -> None:
    """Options of every command that reads a session (replay, export, render): its format, the
    character it was drawn on, the capture options of ``sketchx recording import``."""
    p.add_argument("--input-format", choices=("evemu", "hid-recorder", "jsonl", "sxrec"), default=None,
                   help="format of the session file (default: guessed from the content)")
    p.add_argument("--drawn-on", metavar="C0", default=None,
                   help="the character the session was drawn on ('default' or a character file): "
                        "its mesh and billboard strokes are retargeted from it through the pose state "
                        "(default: the character the recording names, when it is known)")
    p.add_argument("--map", action="append", default=[], metavar="A=B",
                   help="the session's region A is the character's region B (repeatable; adds to "
                        "the alias table of region names, docs/character-format.md)")
    add_paper_option(p)
    add_import_options(p)


def add_paper_option(p) -> None:
    """``--paper`` (replay, render, export, serve, demo): the paper's method as written."""
    p.add_argument("--paper", action="store_true",
                   help="pose by the paper's method as written: eq. 1 and the map M only (no "
                        "re-orientation, no reach limits, no hinges; docs/method.md)")


def session_options(args):
    """The :class:`core.posing.SessionOptions` a command's ``--paper`` asks for (None: defaults)."""
    from core.posing import PAPER
    return PAPER if getattr(args, "paper", False) else None


def add_take_options(p) -> None:
    """``--take NAME`` (a take a server recorded, recordings/takes.py) and ``--takes DIR``."""
    p.add_argument("--take", metavar="NAME", default=None,
                   help="a take recorded by sketchx serve (take_start / take_stop), by name")
    p.add_argument("--takes", metavar="DIR", default=None,
                   help="the takes folder (default $SKETCHX_TAKES_DIR or ~/.local/share/sketchx/takes)")


def take_file(args) -> str | None:
    """The recording of ``--take NAME``, or None without ``--take`` (CliError when missing)."""
    from recordings.errors import RecordingError
    from recordings.takes import default_takes_dir, find_take
    from ..errors import CliError
    if not getattr(args, "take", None):
        return None
    try:
        return str(find_take(args.takes or default_takes_dir(), args.take))
    except RecordingError as e:
        raise CliError(f"--take: {e}") from None


def region_map(args) -> dict:
    """``--map A=B ...`` as {A: B} (CliError on a malformed item)."""
    from core.errors import CoreError
    from core.regionnames import parse_map
    from ..errors import CliError
    try:
        return parse_map(getattr(args, "map", None))
    except CoreError as e:
        raise CliError(str(e)) from None


def drawn_on_character(args, imp, target):
    """The character ``imp``'s events were drawn on when it is not ``target`` (else None).

    ``--drawn-on`` says it; otherwise the recording's header identity or the events' character
    name is compared with ``target`` and the built-in default. A session with mesh or billboard
    strokes drawn on a character that cannot be told is refused (naming the strokes)."""
    from characters import load_character
    from recordings.format import character_identity
    from recordings.session import check_world_strokes
    from ..errors import CliError
    if args.drawn_on:
        return load_character(args.drawn_on)
    names = sorted({ev.character for _, ev in imp.events})
    if not names:
        return None
    name = names[0]
    if len(names) > 1:
        label = getattr(args, "source", None) or getattr(args, "rec", "the session")
        raise CliError(f"{label}: the session poses several characters {names}; record or import "
                       "one at a time")
    ident = imp.characters.get(name) if isinstance(imp.characters, dict) else None
    mine = character_identity(target)
    if ident:
        same = all(ident.get(k) in (None, v) for k, v in mine.items())
    else:
        same = name == target.name
    if same:
        return None
    if name == "default":
        if imp.stats.get("unnamed_character") and not args.drawn_on:
            print(f"note: {imp.stats['unnamed_character']} events name no character: taken as drawn on "
                  f"'default' and retargeted onto {target.name!r} (give --drawn-on C0 if they were drawn "
                  "on another)", file=sys.stderr)
        default = load_character("default")
        if not ident or all(ident.get(k) in (None, v) for k, v in character_identity(default).items()):
            return default
    check_world_strokes(imp.events, name, target.name)
    return None


def _publish(events, endpoint, pacer, character: str | None = None) -> int:
    """Push the events to a running server's events socket, numbered anew (``n``: this is a
    new sender; numbers a recording holds are its original sender's), each addressed to
    ``character`` (the server's name for it) when given."""
    import dataclasses
    from service.client import Client, Endpoints
    client = Client(Endpoints(events=[endpoint]), timeout=10.0)
    n = 0
    try:
        for rt, ev in events:
            pacer.wait(rt)
            if character is not None and ev.character != character:
                ev = dataclasses.replace(ev, character=character)
            client.send_event(ev)
            n += 1
    except TimeoutError:
        raise TimeoutError(f"{endpoint}: not accepting events (is the server running?); {n} sent") from None
    finally:
        client.close()
    return n


def identity_note(recorded: dict, character) -> str | None:
    """A warning when the recording was made on a character with another setup or rig."""
    if not recorded:
        return None
    setup, rig = character.setup_hash(), character.rig_hash()
    for name, ident in recorded.items():
        if not isinstance(ident, dict):
            continue
        if ident.get("setup_hash") not in (None, setup):
            return (f"recorded on {name!r} with another setup; canvases and regions are matched "
                    "by name (events naming unknown ones are rejected)")
        if ident.get("setup_hash") is None and not rig.startswith(str(ident.get("rig_hash", rig))):
            return f"recorded on {name!r} with another rig"
    return None


def run(args) -> int:
    from core.errors import CoreError
    from recordings.replay import Pacer, replay
    from recordings.session import dropped_note, session_for

    from characters import load_character
    from ..errors import CliError
    if args.speed is not None and not args.speed > 0:
        raise CliError(f"--speed {args.speed}: must be > 0")
    realtime = args.realtime or args.speed is not None
    pacer = Pacer(realtime, args.speed or 1.0)
    character = load_character(args.character)
    imp = load(args.rec, args.input_format, character, args)
    note = identity_note(imp.characters, character)
    if note:
        print(f"replay: note: {note}", file=sys.stderr)
    drawn_on = drawn_on_character(args, imp, character)
    if drawn_on is not None:
        print(f"replay: retargeting from {drawn_on.name!r} (the character the session was drawn on)",
              file=sys.stderr)
    if imp.stats.get("torn_tail"):
        print(f"replay: note: {args.rec}: {imp.stats['torn_tail']} (a cut file: replaying every "
              "complete record before it)", file=sys.stderr)
    if args.publish:
        n = _publish(imp.events, args.publish, pacer, character.name)
        print(f"published {n} events to {args.publish} as character {character.name!r}", file=sys.stderr)
        return 0
    if args.out is None:
        raise CliError("--out is required (or --publish)")
    fmt = args.format or ("msgpack" if str(args.out).endswith((".msgpack", ".mpk")) else "jsonl")
    out = sys.stdout.buffer if args.out == "-" else open(args.out, "wb")
    try:
        session = session_for(character, drawn_on, session_options(args), region_map(args))
    except CoreError as e:
        out.close() if out is not sys.stdout.buffer else None
        raise CliError(f"{args.rec}: {e}") from None
    try:
        res = replay(imp.events, character, out, fmt=fmt, pacer=pacer, session=session)
    finally:
        if out is not sys.stdout.buffer:
            out.close()
        else:
            out.flush()
    print(f"replay: {res.summary()}", file=sys.stderr)
    note = dropped_note(session)
    if note:
        print(f"replay: note: {note}", file=sys.stderr)
    if res.poses == 0 and imp.events:
        print(f"replay: {'error' if args.strict else 'warning'}: {len(imp.events)} events gave no pose "
              f"on {character.name!r}", file=sys.stderr)
        if args.strict:
            return 1
    for i, rt, msg in res.rejections:
        print(f"  rejected event {i} (rt {rt:.3f}): {msg}", file=sys.stderr)
    if res.rejected > len(res.rejections):
        print(f"  ... and {res.rejected - len(res.rejections)} more", file=sys.stderr)
    return 1 if args.strict and res.rejected else 0
