"""Browser pointer events (mouse, pen, touch) -> stroke samples.

The service's UI connection hands each pointer event, as the page serialised it, to
:meth:`BrowserSource.feed`. The message (documented in ``docs/events.md``)::

    {"type": "pointerdown" | "pointermove" | "pointerup" | "pointercancel",
     "pointerId": 1, "pointerType": "mouse" | "pen" | "touch", "timeStamp": 1234.5,  # ms
     "x": 0.25, "y": 0.5, "pressure": 0.7, "tiltX": 0, "tiltY": 0,
     "surface": "canvas", "canvas": "mouth",          # or "layout": true, or a mesh /
     "coalesced": [{"x": .., "y": .., "pressure": .., "tiltX": .., "tiltY": .., "timeStamp": ..}, ..],
     "character": "default"}                          # billboard ray: "origin", "direction"
                                                      # or the camera form "px", "py", "camera"

``x``, ``y`` are already in the surface's coordinates (the page knows its canvases). A
``pointermove`` with ``coalesced`` samples gives one ``move`` per coalesced sample (the
list from ``getCoalescedEvents()`` includes the dispatched event itself). Moves of a
pointer that is not down (hover) give nothing. A mouse has no pressure: it draws with 1.0.
Every sample goes through :func:`core.events.event_from_dict`, so a bad message is refused
with the field named and never reaches the core.
"""
from __future__ import annotations

import collections

from core.errors import EventError
from core.events import event_from_dict

from .errors import BrowserEventError
from .source import Source

PHASE = {"pointerdown": "down", "pointermove": "move", "pointerup": "up", "pointercancel": "cancel"}
POINTER_TYPES = ("mouse", "pen", "touch")
SURFACE_KEYS = ("surface", "canvas", "layout", "origin", "direction", "billboard", "camera", "region")
#: Per-sample keys of a mesh/billboard ray: the world ray or the camera form (pixel + camera).
RAY_KEYS = ("origin", "direction", "billboard", "px", "py", "camera")


class PointerConverter:
    """Stateful conversion of pointer-event messages (pointer id -> stroke id)."""

    def __init__(self, source: str = "browser", first_stroke: int = 1):
        self.source = source
        self.next_stroke = first_stroke
        self._strokes = {}   # pointerId -> (stroke id, surface fields)

    def convert(self, msg) -> list:
        """The samples one message produces (possibly none). Raises BrowserEventError."""
        if not isinstance(msg, dict):
            raise BrowserEventError("message", f"expected a map, got {type(msg).__name__}")
        typ = msg.get("type")
        if typ not in PHASE:
            raise BrowserEventError("type", f"{typ!r} is not one of {sorted(PHASE)}")
        pid = msg.get("pointerId", 0)
        if isinstance(pid, bool) or not isinstance(pid, (int, str)):
            raise BrowserEventError("pointerId", f"expected an integer or string, got {pid!r:.40}")
        ptype = msg.get("pointerType", "mouse")
        if ptype not in POINTER_TYPES:
            raise BrowserEventError("pointerType", f"{ptype!r} is not one of {list(POINTER_TYPES)}")
        phase = PHASE[typ]
        if phase == "down":
            surface = {k: msg[k] for k in SURFACE_KEYS if k in msg}
            self._strokes[pid] = (self.next_stroke, surface)
            self.next_stroke += 1
        elif pid not in self._strokes:
            return []  # hover, or the up of a stroke we never saw start
        stroke, surface = self._strokes[pid]
        if phase in ("up", "cancel"):
            del self._strokes[pid]
        samples = msg.get("coalesced") if phase == "move" else None
        if samples is not None and not isinstance(samples, list):
            raise BrowserEventError("coalesced", "expected a list of samples")
        if not samples:
            samples = [msg]
        out = []
        for i, s in enumerate(samples):
            where = f"coalesced[{i}]." if s is not msg else ""
            if not isinstance(s, dict):
                raise BrowserEventError(f"{where}sample", "expected a map")
            ts = s.get("timeStamp", msg.get("timeStamp"))
            if isinstance(ts, bool) or not isinstance(ts, (int, float)):
                raise BrowserEventError(f"{where}timeStamp", f"expected milliseconds, got {ts!r:.40}")
            pressure = s.get("pressure", msg.get("pressure", 1.0))
            if ptype == "mouse":
                pressure = 1.0
            d = dict(surface)
            for k in RAY_KEYS:  # a mesh ray moves with the pointer
                if k in s:
                    d[k] = s[k]
            d.update(t=ts / 1000.0, kind="sample", stroke=stroke, phase=phase, x=s.get("x"),
                     y=s.get("y"), pressure=pressure, tilt_x=s.get("tiltX", 0.0),
                     tilt_y=s.get("tiltY", 0.0), source=self.source,
                     character=msg.get("character", "default"))
            d.setdefault("surface", "canvas")
            if d["surface"] != "canvas":
                d.pop("x"), d.pop("y")
            try:
                out.append(event_from_dict(d))
            except EventError as e:
                raise BrowserEventError(where + {"tilt_x": "tiltX", "tilt_y": "tiltY"}.get(e.field, e.field),
                                        e.problem) from None
        return out


class BrowserSource(Source):
    """Pointer events pushed in by the UI connection; ``poll`` returns what was fed."""

    kind = "browser"

    def __init__(self, source: str = "browser"):
        self.converter = PointerConverter(source)
        self.id = source
        self._queue = collections.deque()

    def feed(self, msg) -> list:
        """Convert one message, queue its samples for ``poll`` and return them."""
        ev = self.converter.convert(msg)
        self._queue.extend(ev)
        return ev

    def poll(self, timeout: float = 0.0) -> list:
        out = list(self._queue)
        self._queue.clear()
        return out

    def describe(self) -> dict:
        return {"kind": self.kind, "id": self.id}

    def close(self) -> None:
        self.ended = True
