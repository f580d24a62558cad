"""Importers: real captures and hand-written sessions -> events, and the format guesser.

``import_file(path, fmt=None, character=None)`` returns an :class:`Imported`; ``fmt`` is one
of :data:`FORMATS` or guessed from the content (:func:`guess_format`). With a character,
layout strokes (tablets) are resolved onto its canvases and strokes that start outside every
canvas are dropped (counted in ``stats["dropped_strokes"]``).

Every import is checked against what the recording reader accepts (finite times >= 0, events
that validate): the importer never writes what its own reader would refuse. An import that
yields no events says why in ``stats["empty_reason"]`` (one line).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from devices.area import LayoutResolver

from core.errors import EventError
from core.events import event_from_dict

from ..errors import MalformedInput
from ..format import SIGNATURE, RecordingReader
from .evemu import import_evemu
from .hid_recorder import check_time, import_hid_recorder
from .jsonl import read_jsonl, unnamed_lines
from .usbhid_dump import HEADER as _USBHID_HEADER
from .usbhid_dump import import_usbhid_dump

FORMATS = ("sxrec", "jsonl", "evemu", "hid-recorder", "usbhid-dump")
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
        if _USBHID_HEADER.match(s):
            return "usbhid-dump"
        if s.startswith("{"):
            return "jsonl"
    raise MalformedInput(path, None, None, "unknown format (not a recording, JSON lines, evemu, "
                         "hid-recorder or usbhid-dump file); pass --format")


def _check_readable(path, events) -> None:
    """Raise MalformedInput for the first event the recording reader would refuse."""
    for i, (rt, ev) in enumerate(events):
        check_time(rt, path, None, f"event {i}")
        try:
            event_from_dict(ev.to_dict())
        except EventError as e:
            raise MalformedInput(path, None, f"event {i}", f"not a valid event ({e})") from None


def import_file(path, fmt: str | None = None, *, character=None, area=None, keep_aspect=None,
                absinfo=None, descriptor=None, interface=None, vid_pid=None) -> Imported:
    """Read ``path`` (format ``fmt`` or guessed) into events.

    ``area``, ``keep_aspect`` : tablet area mapping (tablet captures); ``absinfo`` : evemu
    axis ranges {code: AbsInfo} for files without ``A:`` lines; ``descriptor``,
    ``interface``, ``vid_pid`` : a usbhid-dump's descriptor file, interface and (vid, pid).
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
        elif fmt == "usbhid-dump":
            events, desc, stats = import_usbhid_dump(path, descriptor=descriptor, interface=interface,
                                                     vid_pid=vid_pid, **kw)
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
        if imp.events and not out and res.dropped_strokes:
            imp.stats["empty_reason"] = (f"all {res.dropped_strokes} strokes start outside every canvas "
                                         f"of {character.name!r}")
        imp.events = out
        imp.stats["dropped_strokes"] = res.dropped_strokes
    _check_readable(path, imp.events)
    imp.stats["events"] = len(imp.events)
    if not imp.events:
        imp.stats.setdefault("empty_reason", f"the {fmt} file holds no events")
    return imp
