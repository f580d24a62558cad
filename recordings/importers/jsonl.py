"""JSON lines of our own events (``docs/events.md``): one reader and one writer.

Each non-blank line is one event object (``event_from_dict`` validates it; extra fields are
kept out of the event but allowed). Lines starting with ``#`` are comments. An optional
``rt`` field is the receive time (written by ``sketchx recording export``); without it the
event's ``t`` is used.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

from core.errors import EventError
from core.events import event_from_dict

from ..errors import MalformedInput


def iter_jsonl(path):
    """Yield ``(rt, event)`` per line. Raises MalformedInput naming the line and field."""
    path = Path(path)
    try:
        f = open(path, "rb")
    except OSError as e:
        raise MalformedInput(path, None, None, f"cannot read ({e.strerror or e})") from None
    with f:
        for n, raw in enumerate(f, 1):
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as e:
                raise MalformedInput(path, n, None, f"not UTF-8 (byte {e.object[e.start]:#04x} at column "
                                     f"{e.start + 1})") from None
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            try:
                d = json.loads(s)
            except json.JSONDecodeError as e:
                raise MalformedInput(path, n, None, f"not JSON ({e.msg} at column {e.colno})") from None
            except RecursionError:
                raise MalformedInput(path, n, None, "not JSON (nested too deeply)") from None
            try:
                ev = event_from_dict(d)
            except EventError as e:
                raise MalformedInput(path, n, e.field, e.problem) from None
            rt = d.get("rt", ev.t)
            if isinstance(rt, bool) or not isinstance(rt, (int, float)) or not math.isfinite(rt) or rt < 0:
                raise MalformedInput(path, n, "rt", f"expected a time >= 0, got {rt!r:.40}")
            yield float(rt), ev


def read_jsonl(path) -> list:
    return list(iter_jsonl(path))


def unnamed_lines(path) -> int:
    """How many event lines of a JSON-lines file name no ``character`` (taken as ``default``)."""
    n = 0
    with open(path, "rb") as f:
        for raw in f:
            s = raw.strip()
            if s and not s.startswith(b"#") and b'"character"' not in s:
                n += 1
    return n


def write_jsonl(events, path) -> int:
    """Write ``(rt, event)`` pairs as JSON lines (with ``rt``); returns the count."""
    n = 0
    with open(path, "w", encoding="utf-8") as f:
        for rt, ev in events:
            d = ev.to_dict()
            d["rt"] = rt
            f.write(json.dumps(d) + "\n")
            n += 1
    return n
