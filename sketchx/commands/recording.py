"""``sketchx recording import|export|info``: convert captures to and from recordings.

- ``import SRC --out REC``: an evemu, hid-recorder, usbhid-dump (with ``--descriptor RD``),
  JSON-lines file (or a recording) into a recording; the format is guessed from the content
  unless ``--format`` says it. With ``--character`` tablet strokes are resolved onto its
  canvases and its identity goes into the header. The decoding notes (vendor protocol, ranges
  learnt from the data) are printed one per line. An import with no events writes nothing and
  exits with status 1 after one line saying why, unless ``--allow-empty``.
- ``export REC --out FILE.jsonl``: a recording (or any importable file) as JSON lines.
- ``info REC``: the header, the counts and a torn tail, if any.
"""
from __future__ import annotations

import json
import sys

NAME = "recording"
HELP = "import captures (evemu, hid-recorder, usbhid-dump, jsonl) into recordings; export them as JSON lines"

AXES = {"x": 0x00, "y": 0x01, "pressure": 0x18, "tilt_x": 0x1A, "tilt_y": 0x1B}


def add_import_options(p) -> None:
    """Options shared with ``sketchx replay`` for reading captures."""
    p.add_argument("--area", default=None, metavar="X0,Y0,X1,Y1",
                   help="tablet sub-area (fractions of the tablet, y down) mapped onto the canvas layout")
    p.add_argument("--keep-aspect", dest="keep_aspect", action="store_true", default=None,
                   help="shrink the area to the layout's aspect (default: only with --area)")
    p.add_argument("--no-keep-aspect", dest="keep_aspect", action="store_false")
    p.add_argument("--axes", default=None, metavar="NAME=MIN:MAX,...",
                   help="evemu axis ranges for files without A: lines, e.g. x=0:44704,y=0:27940,pressure=0:2047")


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION")
    sub.required = True
    imp = sub.add_parser("import", help="a capture -> a recording")
    imp.add_argument("src")
    imp.add_argument("--out", required=True, help="recording to write (.sxrec)")
    imp.add_argument("--format", choices=("evemu", "hid-recorder", "usbhid-dump", "jsonl", "sxrec"),
                     default=None, help="input format (default: guessed from the content)")
    imp.add_argument("--descriptor", default=None, metavar="RD",
                     help="usbhid-dump: the report descriptor (hex text, as usbhid-dump writes it)")
    imp.add_argument("--interface", type=int, default=None,
                     help="usbhid-dump: the interface whose reports to decode (default: the descriptor's)")
    imp.add_argument("--vid-pid", dest="vid_pid", default=None, metavar="VID:PID",
                     help="usbhid-dump: the device's vendor and product id in hex (picks the vendor protocol)")
    imp.add_argument("--allow-empty", dest="allow_empty", action="store_true",
                     help="write the recording even when the capture gives no events (exit 0)")
    imp.add_argument("--character", default=None, help="\"default\" or a character path")
    add_import_options(imp)
    exp = sub.add_parser("export", help="a recording -> JSON lines")
    exp.add_argument("rec")
    exp.add_argument("--out", required=True, help="JSON-lines file to write ('-': stdout)")
    info = sub.add_parser("info", help="print a recording's header and counts")
    info.add_argument("rec")


def parse_axes(text):
    from devices.evdev_decode import AbsInfo

    from ..errors import CliError
    if not text:
        return None
    out = {}
    for part in text.split(","):
        k, sep, rng = part.partition("=")
        lo, sep2, hi = rng.partition(":")
        if k.strip() not in AXES or not sep or not sep2:
            raise CliError(f"--axes {part!r}: expected NAME=MIN:MAX with NAME one of {sorted(AXES)}")
        try:
            out[AXES[k.strip()]] = AbsInfo(int(lo), int(hi))
        except ValueError:
            raise CliError(f"--axes {part!r}: MIN and MAX must be integers") from None
    return out


def load(path, fmt=None, character=None, args=None):
    """Import ``path`` with the capture options of ``args`` (a device or recording error
    on bad input)."""
    from devices.area import parse_area
    from recordings.importers import import_file

    kw = {}
    if args is not None:
        kw = dict(area=parse_area(args.area), keep_aspect=args.keep_aspect, absinfo=parse_axes(args.axes))
        for k in ("descriptor", "interface"):
            if getattr(args, k, None) is not None:
                kw[k] = getattr(args, k)
        if getattr(args, "vid_pid", None):
            kw["vid_pid"] = parse_vid_pid(args.vid_pid)
    return import_file(path, fmt, character=character, **kw)


def parse_vid_pid(text):
    from ..errors import CliError
    v, sep, p = text.partition(":")
    try:
        vid, pid = int(v, 16), int(p, 16)
    except ValueError:
        vid = pid = -1
    if not sep or not (0 <= vid <= 0xFFFF and 0 <= pid <= 0xFFFF):
        raise CliError(f"--vid-pid {text!r}: expected VID:PID in hex, e.g. 256c:006e")
    return vid, pid


def _write_recording(path, header, events) -> int:
    from recordings.format import RecordingWriter
    with RecordingWriter(path, header) as w:
        for rt, ev in events:
            w.write_event(ev, rt)
    return len(events)


def run(args) -> int:
    from recordings.format import Header, RecordingReader, character_identity
    from recordings.importers.jsonl import write_jsonl

    from files.atomic import write_whole

    from characters import load_character
    if args.action == "import":
        character = load_character(args.character) if args.character else None
        imp = load(args.src, args.format, character, args)
        for note in imp.stats.get("notes") or ():
            print(f"recording import: note: {note}", file=sys.stderr)
        if not imp.events and not args.allow_empty:
            print(f"recording import: {args.src}: no events: {imp.stats.get('empty_reason')} "
                  f"(nothing written; --allow-empty writes an empty recording)", file=sys.stderr)
            return 1
        chars = dict(imp.characters)
        if character is not None:
            chars[character.name] = character_identity(character)
        header = Header.create(sources=imp.sources, characters=chars,
                               meta={"imported_from": str(args.src), "stats": imp.stats})
        write_whole(args.out, lambda tmp: _write_recording(tmp, header, imp.events))
        extra = f", {imp.stats['dropped_strokes']} strokes outside every canvas dropped" \
            if imp.stats.get("dropped_strokes") else ""
        print(f"imported {len(imp.events)} events ({imp.stats['format']}) to {args.out}{extra}",
              file=sys.stderr)
    elif args.action == "export":
        imp = load(args.rec)
        if args.out == "-":
            n = write_jsonl(imp.events, "/dev/stdout")
        else:
            n = write_whole(args.out, lambda tmp: write_jsonl(imp.events, tmp))
        print(f"exported {n} events to {args.out}", file=sys.stderr)
        if imp.stats.get("torn_tail"):
            print(f"recording export: note: {args.rec}: {imp.stats['torn_tail']} (a cut file: every "
                  "complete record before it was exported)", file=sys.stderr)
    else:
        r = RecordingReader(args.rec)
        kinds = {}
        for rec in r:
            kinds[rec.type] = kinds.get(rec.type, 0) + 1
        print(json.dumps({"header": r.header.to_dict(), "records": kinds,
                          "torn_tail": str(r.torn_tail) if r.torn_tail else None}, indent=2))
    return 0
