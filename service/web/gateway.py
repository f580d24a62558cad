"""The studio's gateway: HTTP + WebSocket (aiohttp) in front of a posing server's ZeroMQ sockets.

The gateway is a *client* of the server, like any viewer (``docs/studio.md``)::

    page --ws pointer--> PointerConverter --samples--> PUSH --> server (validates, records, poses)
    page <--ws pose----- latest per character <-------- SUB pose/  <-- PUB
    page <--ws sample--- echo of every applied sample <- SUB event/ <-- PUB  (any source)
    page --ws command/request--> DEALER --> server --> reply --> ws reply / ack / error

Threads: the aiohttp loop runs in one thread; every use of the request/push client happens in
one worker thread (ZeroMQ sockets are not thread-safe, and one thread keeps a connection's
events and commands in the order the page sent them); a third thread reads the SUB socket
(``service.client.Subscription``, late-joiner safe, latest-only) and hands what it reads to
the loop. Nothing here calls the posing core on the live session: every change goes through
the server's events path, so recordings hold it.

Commands from the page are pushed on the events socket, in order with the page's samples (an
``undo`` right after a stroke applies after that stroke); the server's echo of each event
(accepted or refused) is what the gateway's ``ack`` / ``error`` reply reports.

::

    gw = Gateway(endpoints, host="127.0.0.1", port=0)
    url = gw.start()        # "http://127.0.0.1:PORT/"
    ...
    gw.stop()
"""
from __future__ import annotations

import asyncio
import base64
import collections
import concurrent.futures
import functools
import itertools
import json
import logging
import math
import secrets
import threading
import time
from pathlib import Path

from aiohttp import WSMsgType, web

from core.errors import CoreError, EventError
from core.events import COMMANDS, event_from_dict
from devices.browser import PointerConverter
from devices.errors import BrowserEventError

from ..client import Client, ServiceError
from ..limits import Cap
from ..protocol import EventEcho, Heartbeat, PoseFrame, RigChanged
from . import page_protocol
from .guard import (CLOSE_TOO_SLOW, ConnectionGuard, GatewayLimits, GuardedSite, Outbox, origin_middleware,
                    trusted_names)
from .page_protocol import Refused as _Refused

log = logging.getLogger("sketchx.studio")

#: Where ``sketchx studio`` serves the page unless ``--http`` says otherwise.
DEFAULT_HTTP_PORT = 8765
STATIC_DIR = Path(__file__).resolve().parent / "static"
#: Server requests the page may make through ``{"type": "request"}`` (read-only or session
#: configuration). Pose changes are commands, which go through the events path.
REQUEST_OPS = tuple(page_protocol.REQUEST_FIELDS)
#: At most this many ``state`` messages per second per character.
STATE_RATE = 30.0
#: Seconds without a message on the SUB socket (the server heartbeats every second) after
#: which the gateway subscribes again.
QUIET_AFTER = 5.0
#: Seconds a page closed as too slow has to read what was sent and the close frame.
CLOSE_WAIT = 10.0
#: Events of a page awaiting their echo (the oldest are forgotten beyond it).
MAX_QUEUED = 4096


def _jsonable(v):
    """Reply bodies may hold msgpack ``bin`` (snapshots): base64 them for JSON."""
    if isinstance(v, (bytes, bytearray, memoryview)):
        return base64.b64encode(bytes(v)).decode("ascii")
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def _dumps(msg) -> str:
    return json.dumps(msg, separators=(",", ":"), allow_nan=False)


def _event_key(d: dict) -> tuple:
    # not the command's name: the server may resolve one command into another (load_pose
    # from another character -> apply_state); a page's events are echoed in the order sent
    return (d.get("kind"), d.get("t"), d.get("stroke"), d.get("phase"))


class _Page:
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
        if not self.out.append(msg if isinstance(msg, str) else _dumps(msg)):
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


class Gateway:
    """The studio's HTTP/WebSocket server, a ZeroMQ client of the posing server at ``endpoints``.

    Parameters
    ----------
    endpoints : ``service.protocol.Endpoints`` (or the ready line's ``endpoints`` map)
    host, port : where to serve HTTP (port 0: a free port)
    characters : {name: core Character}, optional -- characters the caller has loaded already
        (``sketchx studio`` passes the server's); others are loaded from the spec the server's
        ``status`` reports, on first use.
    static_dir : the page's files (default: ``service/web/static``)
    timeout : seconds to wait for the server's reply to a request (the gateway's own: a page
        never sets it)
    curve : ``service.curve.ClientKeys`` for a server that uses CURVE (the same keys as
        ``Client``'s), used on every ZeroMQ socket the gateway opens (DEALER, PUSH, SUB)
    limits : ``service.web.guard.GatewayLimits`` (bytes, connections, idle time, frames)
    allowed_hosts : host names the ``Host`` header may name besides IP literals, ``localhost``,
        this machine's names and ``host`` (e.g. a reverse proxy's)
    """

    def __init__(self, endpoints, host: str = "127.0.0.1", port: int = 0, *, characters=None,
                 static_dir=None, timeout: float = 5.0, curve=None, limits=None, allowed_hosts=()):
        self.endpoints = Client(endpoints).endpoints
        self.curve = curve
        self.host, self.port = host, int(port)
        self.static_dir = Path(static_dir) if static_dir else STATIC_DIR
        self.url = None
        self.token = secrets.token_hex(3)
        self.limits = limits or GatewayLimits()
        self.guard = ConnectionGuard(self.limits.max_connections)
        self._names = trusted_names(host, allowed_hosts)
        self._page_characters = set()     # characters pages loaded (load_character), capped
        self._busy = None                 # asyncio.Semaphore of /api/animation and export work
        self.exports = self.exports_stopped = 0   # exports begun; stopped (their client went away)
        self._given = dict(characters or {})
        self._characters = {}             # name -> (rig hash, Character)
        self._described = {}              # (name, rig hash) -> /api/character JSON text
        self._pages = {}                  # source -> _Page
        self._page_ids = itertools.count(1)
        self._latest = {}                 # character -> latest pose JSON text
        self._strokes = Cap(MAX_QUEUED)   # (character, source, stroke) -> canvas of a layout stroke
        self._state_tasks = {}
        self._warming = set()
        self._leaders = {}                # character -> the character it follows (last status)
        self._state_again = set()
        self._loop = None
        self._thread = None
        self._sub_thread = None
        self._stopping = threading.Event()
        self.timeout = timeout
        self._client = Client(self.endpoints, timeout=timeout, curve=curve)
        self._zmq = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="sketchx-gw-zmq")
        # exports take at most max_busy workers: one is left for /api/character and loading characters
        self._work = concurrent.futures.ThreadPoolExecutor(self.limits.max_busy + 1, thread_name_prefix="sketchx-gw-work")
        self._runner = None

    # ------------------------------------------------------------------ life cycle
    def start(self, timeout: float = 30.0) -> str:
        """Serve in background threads; returns the page's URL (``http://HOST:PORT/``)."""
        started = threading.Event()
        failure = []

        def main():
            loop = asyncio.new_event_loop()
            self._loop = loop
            asyncio.set_event_loop(loop)
            try:
                loop.run_until_complete(self._serve())
            except Exception as e:  # a bind failure: report it to start()
                failure.append(e)
                started.set()
                loop.close()
                return
            started.set()
            try:
                loop.run_forever()
            finally:
                loop.run_until_complete(self._shutdown())
                loop.close()

        self._thread = threading.Thread(target=main, name="sketchx-gw-http", daemon=True)
        self._thread.start()
        if not started.wait(timeout):
            raise TimeoutError(f"the studio gateway did not start within {timeout:g} s")
        if failure:
            e = failure[0]
            raise OSError(f"cannot serve http on {self.host}:{self.port}: {e}") from e
        self._sub_thread = threading.Thread(target=self._sub_main, name="sketchx-gw-sub", daemon=True)
        self._sub_thread.start()
        return self.url

    def stop(self) -> None:
        """Close every page connection and the HTTP server; join the threads (idempotent)."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        if self._loop is not None and self._thread is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(10)
        if self._sub_thread is not None:
            self._sub_thread.join(5)
        self._zmq.submit(self._client.close).result(self.timeout + 5)   # (after a request in flight)
        self._zmq.shutdown(wait=True)
        self._work.shutdown(wait=False, cancel_futures=True)

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    async def _serve(self):
        self._busy = asyncio.Semaphore(self.limits.max_busy)
        app = web.Application(client_max_size=self.limits.max_ws_message,
                              middlewares=[origin_middleware(lambda: self.port, self._names, self.guard)])
        r = app.router
        r.add_get("/", self.index)
        r.add_get("/static/{path:.+}", self.static)
        r.add_get("/api/session", self.api_session)
        r.add_get("/api/character/{name}", self.api_character)
        r.add_get("/api/character/{name}/state", self.api_state)
        r.add_get("/api/poses", self.api_poses)
        r.add_get("/api/animation/{name}", self.api_animation)
        r.add_get("/api/export.glb", self.api_export)
        r.add_get("/ws", self.ws)
        self._runner = web.AppRunner(app, access_log=None, handle_signals=False, handler_cancellation=True,
                                     keepalive_timeout=self.limits.idle_timeout)
        await self._runner.setup()
        site = GuardedSite(self._runner, self.host, self.port, self.guard)
        await site.start()
        port = self._runner.addresses[0][1]
        host = self.host if ":" not in self.host else f"[{self.host}]"
        self.port = port
        self.url = f"http://{host}:{port}/"
        log.info("studio at %s", self.url)

    async def _shutdown(self):
        for page in list(self._pages.values()):
            page.closed = True
            page.wake.set()
            try:
                await page.ws.close()
            except Exception:  # a connection already gone
                pass
        if self._runner is not None:
            await self._runner.cleanup()
        rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for task in rest:
            task.cancel()
        await asyncio.gather(*rest, return_exceptions=True)

    # ------------------------------------------------------------------ server access
    async def request(self, op: str, **fields) -> dict:
        """A request to the server from the ZeroMQ thread (raises ServiceError, TimeoutError)."""
        call = functools.partial(self._client.request, op, timeout=self.timeout, **fields)
        return await self._loop.run_in_executor(self._zmq, call)

    async def _push(self, events) -> None:
        def push():
            for e in events:
                self._client.send_event(e)
        await self._loop.run_in_executor(self._zmq, push)

    async def character(self, name: str):
        """The core Character posed as ``name`` (loaded once per rig)."""
        status = await self._call(self.request("status"))
        info = status["characters"].get(name)
        if info is None:
            raise web.HTTPNotFound(text=_dumps({"error": f"character {name!r} is not loaded",
                                                "characters": sorted(status["characters"])}),
                                   content_type="application/json")
        hit = self._characters.get(name)
        if hit is not None and hit[0] == info["rig"]:
            return hit[1]
        ch = self._given.get(name)
        if ch is None or ch.rig_hash()[:16] != info["rig"]:
            spec = info.get("spec")
            if not spec:
                raise web.HTTPConflict(text=_dumps({"error": f"the server does not say where character "
                                                             f"{name!r} was loaded from"}),
                                       content_type="application/json")
            from characters import load_character
            ch = await self._loop.run_in_executor(self._work, load_character, spec)
        self._characters[name] = (info["rig"], ch)
        return ch

    # ------------------------------------------------------------------ HTTP
    async def index(self, request):
        path = self.static_dir / "index.html"
        if not path.is_file():
            raise web.HTTPNotFound(text="the studio page (service/web/static/index.html) is missing")
        return web.FileResponse(path, headers={"Cache-Control": "no-cache"})

    async def static(self, request):
        rel = request.match_info["path"]
        root = self.static_dir.resolve()
        try:
            path = (root / rel).resolve()
            found = root in path.parents and path.is_file()
        except (ValueError, OSError):     # a NUL byte, a name too long for the file system
            found = False
        if not found:
            raise web.HTTPNotFound(text=f"no such file: /static/{rel[:200]}")
        return web.FileResponse(path, headers={"Cache-Control": "no-cache"})

    async def _session(self) -> dict:
        status = await self.request("status")
        chars = status["characters"]
        self._leaders = {n: c.get("leader") for n, c in chars.items()}
        return {"characters": list(chars), "leaders": {n: c.get("leader") for n, c in chars.items()},
                "http": self.url}

    async def api_session(self, request):
        return web.json_response(await self._call(self._session()))

    async def api_character(self, request):
        name = request.match_info["name"]
        ch = await self.character(name)
        key = (name, self._characters[name][0])
        text = self._described.get(key)
        if text is None:
            from .character_json import describe
            text = await self._loop.run_in_executor(self._work, lambda: _dumps(describe(name, ch)))
            self._described[key] = text
        return web.Response(text=text, content_type="application/json")

    async def _state(self, character: str) -> dict:
        body = await self.request("state", character=character, overlay=True)
        state = dict(body["state"])
        state["world_edit_points"] = body.get("world_edit_points", {})
        state["billboards"] = body.get("billboards", {})
        return state

    async def api_state(self, request):
        return web.json_response(await self._call(self._state(request.match_info["name"])))

    async def api_poses(self, request):
        c = request.query.get("character", "default")
        body = await self._call(self.request("list_poses", character=c))
        return web.json_response({"character": c, "poses": body["poses"], "keys": body["keys"]})

    async def _call(self, coro):
        """Await a server request; its error becomes an HTTP error with a JSON body."""
        try:
            return await coro
        except TimeoutError as e:   # no reply, or the server refused the gateway's CURVE key
            raise web.HTTPServiceUnavailable(text=_dumps({"error": str(e)}), content_type="application/json")
        except ServiceError as e:
            cls = web.HTTPNotFound if e.code == "unknown_character" else web.HTTPBadRequest
            raise cls(text=_dumps({"error": e.message, "code": e.code, "field": e.field}),
                      content_type="application/json") from None

    @staticmethod
    def _fps(request) -> float:
        raw = request.query.get("fps", "30")
        try:
            fps = float(raw)
        except ValueError:
            fps = math.nan
        if not math.isfinite(fps) or not 0 < fps <= 1000:
            raise web.HTTPBadRequest(text=_dumps({"error": f"fps: expected a number in (0, 1000], got {raw!r}",
                                                  "field": "fps"}), content_type="application/json")
        return fps

    async def _animation(self, name: str, fps: float, finish):
        """``finish(character, keys, times, positions)`` of the session's keys sampled at
        ``fps`` (computed and finished in one worker: the busy slot covers both), or a 409 when
        there are no keys, a 413 when they make too many frames."""
        from core.animation import Animation
        from characters.gltf_export import animation_positions
        ch = await self.character(name)
        keys = (await self._call(self.request("keys", character=name)))["keys"]
        if not keys:
            raise web.HTTPConflict(text=_dumps({"error": f"character {name!r} has no keys (set_key first)"}),
                                   content_type="application/json")
        try:
            anim = Animation(tuple((k["time"], k["pose"]) for k in keys), fps=fps)
        except CoreError as e:     # keys the server holds that no animation plays (an old library)
            raise web.HTTPConflict(text=_dumps({"error": f"the keys of {name!r} do not play: {e}"}),
                                   content_type="application/json") from None
        frames = anim.duration * fps + 2
        if not frames <= self.limits.max_frames:
            raise web.HTTPRequestEntityTooLarge(
                self.limits.max_frames, int(min(frames, 1e18)),
                text=_dumps({"error": f"{anim.duration:g} s of keys at {fps:g} fps is {int(min(frames, 1e18))} "
                                      f"frames; at most {self.limits.max_frames} per request (ask a lower fps)",
                             "field": "fps", "code": "limit"}), content_type="application/json")
        def work(stop):
            return finish(ch, keys, *animation_positions(ch, anim, fps, stop=stop))
        return await self._busy_work(work)

    async def _busy_work(self, fn, *args):
        """``fn(*args, stop=...)`` in a worker thread, at most ``limits.max_busy`` at once (more:
        503); stopped between frames when the client goes away (the handler is cancelled)."""
        if self._busy.locked():
            raise web.HTTPServiceUnavailable(text=_dumps({"error": "the studio is busy with other exports; "
                                                                  "try again", "code": "busy"}),
                                             content_type="application/json")
        stop = threading.Event()
        async with self._busy:
            self.exports += 1
            fut = self._loop.run_in_executor(self._work, functools.partial(fn, *args, stop=stop.is_set))
            try:
                return await asyncio.shield(fut)
            except asyncio.CancelledError:
                stop.set()
                await asyncio.wait([fut])        # the slot is free once the work has stopped
                if not fut.cancelled() and isinstance(fut.exception(), InterruptedError):
                    self.exports_stopped += 1
                raise

    async def api_animation(self, request):
        name, fps = request.match_info["name"], self._fps(request)

        def body(ch, keys, times, positions):
            return _dumps({"character": name, "fps": fps, "times": [float(t) for t in times],
                           "positions": positions.reshape(len(times), -1).tolist(),
                           "keys": [k["time"] for k in keys]})
        text = await self._animation(name, fps, body)
        return web.Response(text=text, content_type="application/json")

    async def api_export(self, request):
        from characters.gltf_export import glb_bytes
        from characters.gltf_write import build          # (metres, from the source glTF if any)
        name, fps = request.query.get("character", "default"), self._fps(request)
        data = await self._animation(name, fps, lambda ch, keys, times, positions: glb_bytes(
            build(ch, times, positions, animation_name="sketchx-studio")))
        return web.Response(body=data, content_type="model/gltf-binary",
                            headers={"Content-Disposition": f'attachment; filename="{name}.glb"'})

    # ------------------------------------------------------------------ WebSocket
    async def ws(self, request):
        # Host and Origin: checked for every request (guard.origin_middleware): another web site
        # open in the same browser must not pose (or load files) through us
        if len(self._pages) >= self.limits.max_pages:
            raise web.HTTPServiceUnavailable(text=f"{len(self._pages)} pages are connected (the most)")
        ws = web.WebSocketResponse(max_msg_size=self.limits.max_ws_message, heartbeat=30.0)
        await ws.prepare(request)
        page = _Page(ws, f"browser:{self.token}:{next(self._page_ids)}", self.limits, request.transport)
        self._pages[page.source] = page
        writer = asyncio.ensure_future(self._writer(page))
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

    async def _writer(self, page: _Page):
        while not page.closed:
            await page.wake.wait()
            page.wake.clear()
            while (page.out or page.poses) and not page.closed:
                if page.out:
                    text = page.out.popleft()
                else:
                    c = next(iter(page.poses))
                    text = page.poses.pop(c)
                try:
                    await page.ws.send_str(text)
                except (ConnectionError, RuntimeError, AttributeError):  # (released meanwhile)
                    page.closed = True
                    return

    async def _on_text(self, page: _Page, text: str):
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
        except _Refused as r:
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
            raise _Refused("character", f"{name!r:.70} is not loaded (have {sorted(self._leaders)})",
                           "unknown_character")

    def _expect(self, page: _Page, dicts, mid) -> None:
        for i, d in enumerate(dicts):
            page.expect.append((_event_key(d), mid, i == len(dicts) - 1))

    async def _on_pointer(self, page: _Page, msg: dict, mid):
        m = {k: v for k, v in msg.items() if k not in ("type", "id")}
        if "event" not in m:
            raise _Refused("event", "missing (pointerdown | pointermove | pointerup | pointercancel)")
        m["type"] = m.pop("event")
        try:
            events = page.converter.convert(m)
        except BrowserEventError as e:
            raise _Refused(e.field, e.problem, "invalid") from None
        if not events:
            if mid is not None:
                page.send({"type": "ack", "id": mid})
            return
        await self._check_character(events[0].character)
        dicts = [e.to_dict() for e in events]
        page.t = max(page.t, max(d["t"] for d in dicts))
        self._expect(page, dicts, mid)
        await self._push(dicts)

    async def _on_command(self, page: _Page, msg: dict, mid):
        name = msg.get("command")
        if name not in COMMANDS:
            raise _Refused("command", f"unknown command {name!r:.40} (known: {sorted(COMMANDS)})")
        d = {k: v for k, v in msg.items() if k not in ("type", "id")}
        d.update(kind="command", source=page.source, t=page.t)
        d.setdefault("character", "default")
        try:
            ev = event_from_dict(d)
        except EventError as e:
            raise _Refused(e.field, e.problem, "invalid") from None
        await self._check_character(ev.character)
        ev_d = ev.to_dict()
        page_protocol.check_size(ev_d)
        self._expect(page, [ev_d], mid)
        await self._push([ev_d])

    async def _on_request(self, page: _Page, msg: dict, mid):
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
        page.send(_jsonable({"type": "reply", "id": mid, **out}))

    def _page_slot(self, name) -> None:
        """Pages load at most ``limits.max_page_characters`` characters (the operator's own,
        loaded on the command line or by other clients, are not counted)."""
        if name in self._page_characters or len(self._page_characters) < self.limits.max_page_characters:
            return
        raise _Refused("name", f"pages have loaded {len(self._page_characters)} characters (the most); "
                       f"reload one of {sorted(self._page_characters)[:8]} by name", "limit")

    # ------------------------------------------------------------------ from the server
    def _sub_main(self):
        """The SUB thread: poses (latest only) and event echoes, handed to the loop."""
        client = Client(self.endpoints, timeout=self.timeout, curve=self.curve)
        sub = None
        try:
            while not self._stopping.is_set():
                try:
                    if sub is None:
                        sub = client.subscribe(None, latest_only=True, echoes=True,
                                               wait_connected=min(2.0, self.timeout))
                        for name in client.status()["characters"]:
                            self._post(sub.resync(name).as_frame())
                            self._call_soon(self._warm, name)
                    msg = sub.recv(timeout=0.1)
                    if msg is None and time.monotonic() - sub.heard > QUIET_AFTER:
                        # no heartbeat for seconds: a server gone, or a frame over MAXMSGSIZE
                        # made libzmq drop the connection for good -- subscribe again
                        log.warning("studio gateway: the posing server said nothing for %.0f s; "
                                    "subscribing again", time.monotonic() - sub.heard)
                        sub.close()
                        sub = None
                        continue
                except (TimeoutError, ServiceError) as e:
                    log.warning("studio gateway: the posing server does not answer (%s); retrying", e)
                    self._stopping.wait(1.0)
                    continue
                if msg is None:
                    continue
                self._post(msg)
                if isinstance(msg, RigChanged):
                    self._post(sub.snapshot(msg.character).as_frame())
        finally:
            if sub is not None:
                sub.close()
            client.close()

    def _post(self, msg) -> None:
        self._call_soon(self._on_update, msg)

    def _call_soon(self, fn, *args) -> None:
        loop = self._loop
        if loop is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(fn, *args)
            except RuntimeError:  # the loop closed meanwhile
                pass

    def _on_update(self, msg) -> None:
        try:
            if isinstance(msg, PoseFrame):
                out = {"type": "pose", "character": msg.character, "seq": msg.seq, "t": msg.t,
                       "positions": msg.positions.reshape(-1).tolist(), "changed": list(msg.changed),
                       "units": msg.units}      # metres per character unit: lengths shown in mm
                if msg.limited:         # the regions the reach limits held back, and by how much
                    out["limited"] = {str(k): float(v) for k, v in msg.limited.items()}
                text = _dumps(out)
                self._latest[msg.character] = text
                for page in list(self._pages.values()):
                    page.send_pose(msg.character, text)
            elif isinstance(msg, EventEcho):
                self._on_echo(msg)
            elif isinstance(msg, RigChanged):
                self._characters.pop(msg.character, None)
                self._broadcast({"type": "rig", "character": msg.character, "rig": msg.rig})
            elif isinstance(msg, Heartbeat):
                pass
        except Exception:  # never let one message stop the stream
            log.exception("studio gateway: cannot forward %r", msg)

    def _broadcast(self, msg) -> None:
        text = _dumps(msg)
        for page in list(self._pages.values()):
            page.send(text)

    def _on_echo(self, echo: EventEcho) -> None:
        e = echo.event
        page = self._pages.get(e.get("source"))
        if page is not None:
            self._answer(page, echo)
        if not echo.accepted:
            return
        if e.get("kind") == "sample":
            sample = self._sample_message(echo)
            if sample is not None:
                self._broadcast(sample)
            if e.get("phase") in ("up", "cancel"):
                self._state_changed(echo.character)
        elif e.get("kind") == "command":
            self._state_changed(echo.character)

    def _answer(self, page: _Page, echo: EventEcho) -> None:
        """Match an echo to the page's pushed event; ack or error it."""
        key = _event_key(echo.event)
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

    def _sample_message(self, echo: EventEcho):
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
        hit = self._characters.get(echo.character)
        setup = hit[1].setup if hit is not None else None
        x, y = e.get("x"), e.get("y")
        canvas = None
        if e.get("layout"):
            out["layout_x"], out["layout_y"] = x, y
            if e.get("phase") == "down" and setup is not None:
                c = setup.canvas_at((x, y))
                self._strokes.touch(key, c)
            c = self._strokes.get(key)
            if c is not None:
                canvas = c.name
                out["x"], out["y"] = c.to_canvas((x, y))
        else:
            canvas = e.get("canvas")
            out["x"], out["y"] = x, y
            if setup is not None:
                try:
                    x0, y0, x1, y1 = setup.canvas(canvas).rect
                    out["layout_x"], out["layout_y"] = x0 + x * (x1 - x0), y0 + y * (y1 - y0)
                except CoreError:
                    pass
        if canvas is not None:
            out["canvas"] = canvas
        if e.get("phase") in ("up", "cancel"):
            self._strokes.pop(key, None)
        if setup is None:
            self._warm(echo.character)
        return out

    def _warm(self, name: str) -> None:
        """Load a character in the background (the sample echoes' canvas layout needs it)."""
        if name in self._warming or name in self._characters:
            return
        self._warming.add(name)

        async def load():
            try:
                await self.character(name)
            except Exception as e:  # noqa: BLE001 -- best effort; the next echo tries again
                log.debug("cannot load %s for echoes: %s", name, e)
            finally:
                self._warming.discard(name)
        asyncio.ensure_future(load())

    def _state_changed(self, character: str) -> None:
        if not self._pages:
            return
        for follower, leader in self._leaders.items():   # retargeted onto its followers too
            if leader == character and follower != character:
                self._state_changed(follower)
        if character in self._state_tasks:
            self._state_again.add(character)
            return
        self._state_tasks[character] = asyncio.ensure_future(self._state_loop(character))

    async def _state_loop(self, character: str):
        try:
            while True:
                self._state_again.discard(character)
                try:
                    state = await self._state(character)
                except (ServiceError, TimeoutError) as e:
                    log.warning("studio gateway: state of %s: %s", character, e)
                else:
                    self._broadcast({"type": "state", "character": character, "state": state})
                await asyncio.sleep(1.0 / STATE_RATE)
                if character not in self._state_again:
                    return
        finally:
            self._state_tasks.pop(character, None)


def parse_http(value: str, default_host: str = "127.0.0.1") -> tuple:
    """``HOST:PORT`` / ``:PORT`` / ``PORT`` -> (host, port); raises ValueError."""
    host, sep, port = str(value).rpartition(":")
    if not sep:
        host, port = "", value
    host = host.strip("[]") or default_host
    try:
        p = int(port)
    except ValueError:
        raise ValueError(f"--http {value!r}: expected HOST:PORT (port 0 picks a free one)") from None
    if not 0 <= p <= 65535:
        raise ValueError(f"--http {value!r}: port {p} outside 0..65535")
    return host, p


__all__ = ["DEFAULT_HTTP_PORT", "Gateway", "parse_http"]
