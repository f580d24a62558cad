"""``sketchx replay``: run a recording through the posing core and write the pose stream.

``REC`` is a recording or anything ``sketchx recording import`` reads (a ``.jsonl`` of our
events is accepted directly). Replay runs on a virtual clock: as fast as possible by
default, paced by the recorded times with ``--realtime`` (``--speed X``: X times faster).
The pose stream (``--format jsonl|msgpack``, default from the ``--out`` suffix) is
byte-identical for the same recording and character on any machine speed. Events the core
rejects are counted and reported, not fatal (``--strict`` makes them exit 1).
``--publish ENDPOINT`` pushes the events to a running server's events socket instead.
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
    p.add_argument("--input-format", choices=("evemu", "hid-recorder", "jsonl", "sxrec"), default=None,
                   help="format of REC (default: guessed from the content)")
    p.add_argument("--realtime", action="store_true", help="pace events by their recorded times")
    p.add_argument("--speed", type=float, default=None, help="pace X times faster than recorded")
    p.add_argument("--publish", metavar="ENDPOINT", default=None,
                   help="push the events to a server's events socket (e.g. tcp://127.0.0.1:5570)")
    p.add_argument("--strict", action="store_true", help="exit 1 if the core rejected any event")
    add_import_options(p)


def _publish(events, endpoint, pacer) -> int:
    import zmq

    from service.protocol import EventMessage
    ctx = zmq.Context.instance()
    s = ctx.socket(zmq.PUSH)
    s.setsockopt(zmq.LINGER, 5000)
    s.setsockopt(zmq.SNDTIMEO, 10000)
    s.connect(endpoint)
    n = 0
    try:
        for rt, ev in events:
            pacer.wait(rt)
            EventMessage.send(s, ev)
            n += 1
    except zmq.Again:
        raise TimeoutError(f"{endpoint}: not accepting events (is the server running?); {n} sent") from None
    finally:
        s.close()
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
    from recordings.replay import Pacer, replay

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
    if args.publish:
        n = _publish(imp.events, args.publish, pacer)
        print(f"published {n} events to {args.publish}", file=sys.stderr)
        return 0
    if args.out is None:
        raise CliError("--out is required (or --publish)")
    fmt = args.format or ("msgpack" if str(args.out).endswith((".msgpack", ".mpk")) else "jsonl")
    out = sys.stdout.buffer if args.out == "-" else open(args.out, "wb")
    try:
        res = replay(imp.events, character, out, fmt=fmt, pacer=pacer)
    finally:
        if out is not sys.stdout.buffer:
            out.close()
        else:
            out.flush()
    print(f"replay: {res.summary()}", file=sys.stderr)
    for i, rt, msg in res.rejections:
        print(f"  rejected event {i} (rt {rt:.3f}): {msg}", file=sys.stderr)
    if res.rejected > len(res.rejections):
        print(f"  ... and {res.rejected - len(res.rejections)} more", file=sys.stderr)
    return 1 if args.strict and res.rejected else 0
