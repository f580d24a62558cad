"""Importers: real captures and hand-written sessions -> events, and the format guesser.

``import_file(path, fmt=None, character=None)`` returns an :class:`Imported`; ``fmt`` is one
of :data:`FORMATS` or guessed from the content (:func:`guess_format`). With a character,
layout strokes (tablets) are resolved onto its canvases and strokes that start outside every
canvas are dropped (counted in ``stats["dropped_strokes"]``).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from devices.area import LayoutResolver

from ..errors import MalformedInput
from ..format import SIGNATURE, RecordingReader
from .evemu import import_evemu
from .hid_recorder import import_hid_recorder
from .jsonl import read_jsonl, unnamed_lines

FORMATS = ("sxrec", "jsonl", "evemu", "hid-recorder")
_EVEMU_E = re.compile(r"^E:\s+\d+\.\d+\s+[0-9a-fA-F]{4}\s+[0-9a-fA-F]{4}\s+-?\d+")
_HID_E = re.compile(r"^E:\s+\d+\.\d+\s+\d+(\s+[0-9a-fA-F]{2})*\s*$")


@dataclass
class Imported:
    events: list                      # [(rt, event)]
    sources: list                     # source descriptions for the recording header
    stats: dict = field(default_factory=dict)
    characters: dict = field(default_factory=dict)  # identities when the input carries them


def guess_format(path) -> str:
    """One of FORMATS from the file's content (MalformedInput when it is none of them)."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(65536)
    except OSError as e:
        raise MalformedInput(path, None, None, f"cannot read ({e.strerror or e})") from None
    if head.startswith(SIGNATURE):
        return "sxrec"
    text = head.decode("utf-8", errors="replace")
    for line in text.splitlines():
        s = line.strip()
        if not s:
            continue
        if s.startswith("# EVEMU") or _EVEMU_E.match(s):
            return "evemu"
        if s.startswith("R:") or _HID_E.match(s):
            return "hid-recorder"
        if s.startswith("{"):
            return "jsonl"
    raise MalformedInput(path, None, None, "unknown format (not a recording, JSON lines, evemu or "
                         "hid-recorder file); pass --format")


def import_file(path, fmt: str | None = None, *, character=None, area=None, keep_aspect=None,
                absinfo=None) -> Imported:
    """Read ``path`` (format ``fmt`` or guessed) into events.

    ``area``, ``keep_aspect`` : tablet area mapping (tablet captures); ``absinfo`` : evemu
    axis ranges {code: AbsInfo} for files without ``A:`` lines.
    """
    fmt = fmt or guess_format(path)
    if fmt not in FORMATS:
        raise MalformedInput(path, None, "format", f"{fmt!r} is not one of {list(FORMATS)}")
    cname = character.name if character is not None else "default"
    if fmt == "sxrec":
        r = RecordingReader(path)
        events = list(r.events())
        imp = Imported(events, r.header.sources, {"torn_tail": str(r.torn_tail) if r.torn_tail else None},
                       dict(r.header.characters))
    elif fmt == "jsonl":
        imp = Imported(read_jsonl(path), [{"kind": "jsonl", "id": "jsonl", "file": Path(path).name}])
        imp.stats["unnamed_character"] = unnamed_lines(path)    # events taken as drawn on 'default'
    else:
        kw = dict(area=area, keep_aspect=keep_aspect, character=cname)
        if fmt == "evemu":
            events, desc, stats = import_evemu(path, absinfo=absinfo, **kw)
        else:
            events, desc, stats = import_hid_recorder(path, **kw)
        imp = Imported(events, [desc], stats)
    imp.stats["format"] = fmt
    if character is not None:
        res = LayoutResolver(character.setup)
        out = []
        for rt, ev in imp.events:
            ev = res.feed(ev)
            if ev is not None:
                out.append((rt, ev))
        imp.events = out
        imp.stats["dropped_strokes"] = res.dropped_strokes
    imp.stats["events"] = len(imp.events)
    return imp
