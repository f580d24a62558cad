"""hid-recorder captures (``R:`` descriptor, ``N:`` name, ``I:`` bus vid pid, ``E:`` reports)
decoded through the tablet parsers.

Format (hid-tools): ``R: <len> <hex bytes>``, ``N: <name>``, ``P: <phys>``,
``I: <bus> <vid> <pid>`` (hex), ``D: <device index>``, and per report
``E: <sec>.<usec> <len> <hex bytes>``; ``#`` lines are comments. Only the reports of one
device (``device``, default the first) are decoded.

:func:`decode_reports` is the one decoding path of every raw-report capture (this format and
usbhid-dump): the parser is chosen by :func:`devices.hid.choose.capture_parser` (matching
table, vendor protocol, descriptor), its notes and -- when no pen event comes out -- the one-line
reason go into the stats (``notes``, ``empty_reason``).
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from devices.area import AreaMapping
from devices.errors import DeviceError
from devices.hid.choose import capture_parser
from devices.pen import PenStroker

from ..errors import MalformedInput


@dataclass
class HidRecording:
    """One device of a capture: ``reports`` is [(t seconds, bytes)]; ``vid`` / ``pid`` are
    None when the capture does not say (usbhid-dump)."""

    name: str = ""
    bus: int = 0
    vid: int | None = 0
    pid: int | None = 0
    descriptor: bytes = b""
    reports: list = field(default_factory=list)
    kind: str = "hid-recorder"
    repaired: dict = field(default_factory=dict)


def _hex_bytes(tokens, path, n, what):
    try:
        return bytes(int(t, 16) for t in tokens)
    except ValueError:
        raise MalformedInput(path, n, what, f"not hex bytes: {' '.join(tokens)[:60]!r}") from None


def check_time(t: float, path, n, what) -> float:
    """A time as the recording reader will accept it: a finite number, not negative (else
    MalformedInput naming line ``n`` and ``what``)."""
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
        raise MalformedInput(path, n, what, f"time {t!r} is not a finite time >= 0")
    return t


def read_hid_recording(path, device: int = 0) -> HidRecording:
    """Parse a hid-recorder file (the reports of device index ``device``)."""
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise MalformedInput(path, None, None, f"cannot read ({e.strerror or e})") from None
    devices, cur = {}, 0
    for n, line in enumerate(lines, 1):
        if not line.strip() or line.startswith("#"):
            continue
        tag, _, rest = line.partition(":")
        tokens = rest.split()
        rec = devices.setdefault(cur, HidRecording())
        if tag == "D":
            try:
                cur = int(tokens[0])
            except (IndexError, ValueError):
                raise MalformedInput(path, n, "D", f"expected a device index, got {rest.strip()!r}") from None
        elif tag == "R":
            if not tokens:
                raise MalformedInput(path, n, "R", "empty descriptor")
            data = _hex_bytes(tokens[1:], path, n, "R")
            if len(data) != int(tokens[0]):
                raise MalformedInput(path, n, "R", f"length {tokens[0]} but {len(data)} bytes")
            rec.descriptor = data
        elif tag == "N":
            rec.name = rest.strip()
        elif tag == "I":
            try:
                rec.bus, rec.vid, rec.pid = (int(t, 16) for t in tokens[:3])
            except ValueError:
                raise MalformedInput(path, n, "I", f"expected <bus> <vid> <pid> in hex, got {rest.strip()!r}") from None
        elif tag == "E":
            if len(tokens) < 2:
                raise MalformedInput(path, n, "E", "expected <sec.usec> <len> <bytes>")
            try:
                t, length = float(tokens[0]), int(tokens[1])
            except ValueError:
                raise MalformedInput(path, n, "E", f"bad time or length {tokens[:2]}") from None
            check_time(t, path, n, "E")
            data = _hex_bytes(tokens[2:], path, n, "E")
            if len(data) != length:
                raise MalformedInput(path, n, "E", f"length {length} but {len(data)} bytes")
            if rec.reports and t < rec.reports[-1][0]:
                raise MalformedInput(path, n, "E", f"time {t} goes backwards")
            rec.reports.append((t, data))
    if device not in devices or not devices[device].vid and not devices[device].reports:
        raise MalformedInput(path, None, "D", f"no device {device} in the file")
    return devices[device]


def _ids(counter) -> str:
    return ", ".join(f"{k}" if k is not None else "none" for k in sorted(counter, key=lambda k: (k is None, k or 0))) or "none"


def decode_reports(rec: HidRecording, path, *, area=None, keep_aspect=None, character="default"):
    """(events [(rt, event)], source description, stats) of a capture's reports."""
    try:
        parser, model = capture_parser(rec.vid, rec.pid, rec.descriptor, [d for _, d in rec.reports])
    except DeviceError as e:
        raise MalformedInput(path, None, "R", str(e)) from None
    mapping = AreaMapping(parser.x_range, parser.y_range, area=area, keep_aspect=keep_aspect)
    known = rec.vid is not None and rec.pid is not None
    sid = f"hid:{rec.vid:04x}:{rec.pid:04x}" if known else "hid:unknown"
    stroker = PenStroker(mapping, source=sid, character=character)
    events, pen, tips = [], 0, 0
    for t, data in rec.reports:
        r = parser.parse(data)
        if r is None:
            continue
        pen += 1
        tips += bool(r.tip and r.in_range)
        s = stroker.feed(r, t)
        if s is not None:
            events.append((t, s))
    if rec.reports:
        s = stroker.finish(rec.reports[-1][0])
        if s is not None:
            events.append((rec.reports[-1][0], s))
    desc = {"kind": rec.kind, "id": sid, "name": rec.name, "file": Path(path).name,
            "model": model.name if model else None, "parser": parser.name,
            "x_range": list(parser.x_range), "y_range": list(parser.y_range),
            "area": mapping.describe()["rect"]}
    seen = Counter(d[0] if d else None for _, d in rec.reports)
    stats = {"reports": len(rec.reports), "pen_reports": pen, "tip_reports": tips,
             "strokes": stroker.next_stroke - 1, "parser": parser.name,
             "report_ids_seen": {str(k): v for k, v in sorted(seen.items(), key=lambda kv: str(kv[0]))},
             "notes": list(getattr(parser, "notes", [])), **rec.repaired}
    if not events:
        described = getattr(parser, "report_ids", [getattr(parser, "report_id", None)])
        if not rec.reports:
            why = "the capture holds no reports"
        elif pen == 0:
            why = (f"no pen report: report ids seen {_ids(seen)}, the descriptor's pen reports "
                   f"{_ids(described)} (parser {parser.name})")
        elif tips == 0:
            why = f"no tip contact in the capture ({pen} pen reports, parser {parser.name})"
        else:
            why = f"{tips} tip reports gave no stroke (parser {parser.name})"
        stats["empty_reason"] = why
    return events, desc, stats


def import_hid_recorder(path, *, area=None, keep_aspect=None, character="default", device=0):
    """(events [(rt, event)], source description, stats) of a hid-recorder file."""
    rec = read_hid_recording(path, device)
    return decode_reports(rec, path, area=area, keep_aspect=keep_aspect, character=character)
