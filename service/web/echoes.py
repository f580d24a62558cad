"""What the gateway makes of the server's event echoes (``event/<character>``).

Every event the server applies or refuses comes back as an :class:`~service.protocol.EventEcho`.
For the page that pushed it, the echo is matched to the page's message (:func:`expect` when
pushed, :func:`answer` when echoed): the ``ack`` (with the seq of the frame that carries its
pose) or the ``error`` reply. For every page, an accepted sample of any source becomes a
``sample`` message (:func:`sample_message`): the live stroke and pen cursor drawn on the
canvas layout, in both the canvas's own coordinates and the layout's (``core.character.Canvas``
maps between them: the one copy of that rule).
"""
from __future__ import annotations

from core.errors import CoreError

from ..protocol import EventEcho


def event_key(d: dict) -> tuple:
    """What an event and its echo share: not the command's name (the server may resolve one
    command into another: ``load_pose`` from another character -> ``apply_state``); a page's
    events are echoed in the order sent."""
    return (d.get("kind"), d.get("t"), d.get("stroke"), d.get("phase"))


def expect(page, dicts, mid) -> None:
    """Note the events of the page's message ``mid`` as awaiting their echo."""
    for i, d in enumerate(dicts):
        page.expect.append((event_key(d), mid, i == len(dicts) - 1))


def answer(page, echo: EventEcho) -> None:
    """Match an echo to the page's pushed event; ack or error it."""
    key = event_key(echo.event)
    entry = None
    while page.expect:
        k, mid, last = page.expect.popleft()
        if k == key:
            entry = (mid, last)
            break
    mid, last = entry if entry is not None else (None, False)
    if not echo.accepted:
        err = echo.error or {}
        if mid is not None:
            page.failed.touch(mid, True)
        page.send({"type": "error", "id": mid, "code": err.get("code"), "field": err.get("field"),
                   "message": err.get("message"), "event": echo.event})
    elif mid is not None and last:
        if mid in page.failed:
            page.failed.pop(mid, None)
        else:
            page.send({"type": "ack", "id": mid, "seq": echo.seq})


def sample_message(echo: EventEcho, setup, strokes) -> dict:
    """The ``sample`` message of an accepted sample's echo. ``setup``: the character's
    ``core.character.Setup`` (None while it loads: then the layout is left out); ``strokes``:
    a ``service.limits.Cap`` of (character, source, stroke) -> the canvas a layout stroke
    began on (a stroke stays on its canvas)."""
    e = echo.event
    out = {"type": "sample", "character": echo.character, "source": e.get("source"),
           "stroke": e.get("stroke"), "surface": e.get("surface"), "phase": e.get("phase"),
           "t": e.get("t"), "pressure": e.get("pressure", 1.0),
           "tilt_x": e.get("tilt_x", 0.0), "tilt_y": e.get("tilt_y", 0.0), "seq": echo.seq}
    if e.get("surface") != "canvas":
        for k in ("origin", "direction", "region", "billboard"):
            if k in e:
                out[k] = e[k]
        return out
    key = (echo.character, e.get("source"), e.get("stroke"))
    x, y = e.get("x"), e.get("y")
    canvas = None
    if e.get("layout"):
        out["layout_x"], out["layout_y"] = x, y
        if e.get("phase") == "down" and setup is not None:
            strokes.touch(key, setup.canvas_at((x, y)))
        c = strokes.get(key)
        if c is not None:
            canvas = c.name
            out["x"], out["y"] = c.to_canvas((x, y))
    else:
        canvas = e.get("canvas")
        out["x"], out["y"] = x, y
        if setup is not None:
            try:
                out["layout_x"], out["layout_y"] = setup.canvas(canvas).to_layout((x, y))
            except CoreError:
                pass
    if canvas is not None:
        out["canvas"] = canvas
    if e.get("phase") in ("up", "cancel"):
        strokes.pop(key, None)
    return out
