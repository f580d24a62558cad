"""One page's WebSocket session: its connection, its outbox, and what it sends the gateway.

A :class:`PageSession` is one connection: its own source id (its clock, its stroke ids), a
bounded outbox of JSON texts written in order (a page that does not read is closed as too
slow), the latest pose per character (latest only), and the events it pushed that await
their echo (``service/web/echoes.py``). :class:`PageSessions`, a part of
:class:`service.web.gateway.Gateway` (a mixin), serves ``/ws``: each text frame is checked
against the page protocol (``page_protocol.py``) and becomes pointer samples or a command
pushed on the events socket, or a request to the server.
"""
from __future__ import annotations

import asyncio
import base64
import collections
import json
import logging

from aiohttp import WSMsgType, web

from core.errors import EventError
from core.events import COMMANDS, event_from_dict
from devices.browser import PointerConverter
from devices.errors import BrowserEventError

from ..client import ServiceError
from ..limits import Cap
from . import page_protocol
from .echoes import expect
from .guard import CLOSE_TOO_SLOW, GatewayLimits, Outbox
from .page_protocol import Refused

log = logging.getLogger("sketchx.studio")

#: Seconds a page closed as too slow has to read what was sent and the close frame.
CLOSE_WAIT = 10.0
#: Events of a page awaiting their echo (the oldest are forgotten beyond it).
MAX_QUEUED = 4096


def jsonable(v):
    """Reply bodies may hold msgpack ``bin`` (snapshots): base64 them for JSON."""
    if isinstance(v, (bytes, bytearray, memoryview)):
        return base64.b64encode(bytes(v)).decode("ascii")
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    return v


def dumps(msg) -> str:
    """A message to the page as JSON text (compact; NaN refused)."""
    return json.dumps(msg, separators=(",", ":"), allow_nan=False)


class PageSession:
    """One WebSocket connection: its own source id (its clock, its stroke ids), its outbox."""

    def __init__(self, ws, source: str, limits: GatewayLimits = GatewayLimits(), transport=None):
        self.ws, self.source, self.transport = ws, source, transport
        self.converter = PointerConverter(source)
        self.contract = page_protocol.PageState()
        self.t = 0.0                                     # latest source time sent, seconds
        self.out = Outbox(limits.max_queued_bytes)       # JSON texts, in order, bounded in bytes
        self.poses = {}                                  # character -> latest pose JSON text
        self.wake = asyncio.Event()
        self.expect = collections.deque(maxlen=MAX_QUEUED)  # (event key, id, last of its message)
        self.failed = Cap(MAX_QUEUED)                    # ids already answered with an error
        self.closed = False
        self.closing = None                              # the task closing a page that is too slow

    def send(self, msg) -> None:
        if self.closed:
            return
        if not self.out.append(msg if isinstance(msg, str) else dumps(msg)):
            self.too_slow()
        self.wake.set()

    def too_slow(self) -> None:
        """The page does not read what it is sent: close it (``CLOSE_TOO_SLOW``), at once."""
        log.warning("studio gateway: page %s reads too slowly (%d bytes queued); closing it",
                    self.source, self.out.bytes)
        self.closed = True
        self.out.clear()
        self.poses.clear()
        self.closing = asyncio.ensure_future(self._close(CLOSE_TOO_SLOW, b"too slow: the page did not read its messages"))

    async def _close(self, code: int, why: bytes) -> None:
        try:
            await asyncio.wait_for(self.ws.close(code=code, message=why), CLOSE_WAIT)
        except (asyncio.TimeoutError, ConnectionError, RuntimeError):
            pass
        if self.transport is not None and not self.transport.is_closing():
            self.transport.abort()      # a page that never reads never reads the close frame either

    def release(self) -> None:
        """Drop what a closed page holds (nothing of it waits for a garbage collection)."""
        self.closed = True
        self.out.clear()
        self.poses.clear()
        self.expect.clear()
        self.failed.clear()
        self.converter = self.ws = self.transport = None

    def send_pose(self, character: str, text: str) -> None:
        self.poses[character] = text
        self.wake.set()

    async def write(self) -> None:
        """Send the outbox, then the latest poses, whenever woken, until closed."""
        while not self.closed:
            await self.wake.wait()
            self.wake.clear()
            while (self.out or self.poses) and not self.closed:
                if self.out:
                    text = self.out.popleft()
                else:
                    c = next(iter(self.poses))
                    text = self.poses.pop(c)
                try:
                    await self.ws.send_str(text)
                except (ConnectionError, RuntimeError, AttributeError):  # (released meanwhile)
                    self.closed = True
                    return


class PageSessions:
    """``/ws``: the pages' connections and their messages (see the module)."""

    async def ws(self, request):
        # Host and Origin: checked for every request (guard.origin_middleware): another web site
        # open in the same browser must not pose (or load files) through us
        if len(self._pages) >= self.limits.max_pages:
            raise web.HTTPServiceUnavailable(text=f"{len(self._pages)} pages are connected (the most)")
        ws = web.WebSocketResponse(max_msg_size=self.limits.max_ws_message, heartbeat=30.0)
        await ws.prepare(request)
        page = PageSession(ws, f"browser:{self.token}:{next(self._page_ids)}", self.limits, request.transport)
        self._pages[page.source] = page
        writer = asyncio.ensure_future(page.write())
        try:
            try:
                session = await self._session()
                page.send({"type": "hello", "characters": session["characters"], "leaders": session["leaders"],
                           "source": page.source})
            except (ServiceError, TimeoutError) as e:
                page.send({"type": "error", "message": f"the posing server did not answer: {e}"})
            for c, text in list(self._latest.items()):
                page.send_pose(c, text)
            async for m in ws:
                if m.type == WSMsgType.TEXT:
                    await self._on_text(page, m.data)
                    if page.out:            # let the writer send the answers (a burst of
                        await asyncio.sleep(0)  # requests must not fill the queue of a page that reads)
                elif m.type == WSMsgType.BINARY:
                    page.send({"type": "error", "field": "message", "message": "expected JSON text frames"})
                elif m.type == WSMsgType.ERROR:
                    break
        finally:
            page.closed = True
            page.wake.set()
            self._pages.pop(page.source, None)
            await writer
            if page.closing is not None:   # the connection stays until the close frame is sent
                await page.closing
            page.release()
        return ws

    async def _on_text(self, page: PageSession, text: str):
        mid = None
        try:
            msg = page_protocol.parse(text)
            mid = page_protocol.id_of(msg)
            kind = page_protocol.check(msg, page.contract)
            if kind == "pointer":
                await self._on_pointer(page, msg, mid)
            elif kind == "command":
                await self._on_command(page, msg, mid)
            elif kind == "request":
                await self._on_request(page, msg, mid)
            elif kind == "ping":
                page.send({"type": "pong", "id": mid, "t": msg.get("t")})
        except Refused as r:
            page.send({"type": "error", "id": mid, "field": r.field, "code": r.code, "message": r.message})
        except (TimeoutError, ServiceError) as e:
            page.send({"type": "error", "id": mid, "field": None, "code": "server", "message": str(e)})
        except Exception as e:  # a bug here must not close the page's connection
            log.exception("internal error on a page message")
            page.send({"type": "error", "id": mid, "field": None, "code": "internal",
                       "message": f"{type(e).__name__}: {e}"})

    async def _check_character(self, name: str) -> None:
        """Refuse events for a character the server does not pose (it would drop them unechoed)."""
        if name in self._leaders:
            return
        await self._session()
        if name not in self._leaders:
            raise Refused("character", f"{name!r:.70} is not loaded (have {sorted(self._leaders)})",
                          "unknown_character")

    async def _on_pointer(self, page: PageSession, msg: dict, mid):
        m = {k: v for k, v in msg.items() if k not in ("type", "id")}
        if "event" not in m:
            raise Refused("event", "missing (pointerdown | pointermove | pointerup | pointercancel)")
        m["type"] = m.pop("event")
        try:
            events = page.converter.convert(m)
        except BrowserEventError as e:
            raise Refused(e.field, e.problem, "invalid") from None
        if not events:
            if mid is not None:
                page.send({"type": "ack", "id": mid})
            return
        await self._check_character(events[0].character)
        dicts = [e.to_dict() for e in events]
        page.t = max(page.t, max(d["t"] for d in dicts))
        expect(page, dicts, mid)
        await self.upstream.push(dicts)

    async def _on_command(self, page: PageSession, msg: dict, mid):
        name = msg.get("command")
        if name not in COMMANDS:
            raise Refused("command", f"unknown command {name!r:.40} (known: {sorted(COMMANDS)})")
        d = {k: v for k, v in msg.items() if k not in ("type", "id")}
        d.update(kind="command", source=page.source, t=page.t)
        d.setdefault("character", "default")
        try:
            ev = event_from_dict(d)
        except EventError as e:
            raise Refused(e.field, e.problem, "invalid") from None
        await self._check_character(ev.character)
        ev_d = ev.to_dict()
        page_protocol.check_size(ev_d)
        expect(page, [ev_d], mid)
        await self.upstream.push([ev_d])

    async def _on_request(self, page: PageSession, msg: dict, mid):
        op = msg["op"]
        fields = page_protocol.request_fields(msg)
        if op == "load_character":
            self._page_slot(fields.get("name"))
        try:
            body = await self.request(op, **fields)
        except ServiceError as e:
            page.send({"type": "reply", "id": mid, "ok": False,
                       "error": {"code": e.code, "field": e.field, "message": e.message}})
            return
        if op == "follow":
            self._leaders[body["character"]] = body["leader"]
        elif op == "load_character":
            self._page_characters.add(body["character"])
        out = {k: v for k, v in body.items() if k not in ("v", "id")}
        page.send(jsonable({"type": "reply", "id": mid, **out}))

    def _page_slot(self, name) -> None:
        """Pages load at most ``limits.max_page_characters`` characters (the operator's own,
        loaded on the command line or by other clients, are not counted)."""
        if name in self._page_characters or len(self._page_characters) < self.limits.max_page_characters:
            return
        raise Refused("name", f"pages have loaded {len(self._page_characters)} characters (the most); "
                      f"reload one of {sorted(self._page_characters)[:8]} by name", "limit")
