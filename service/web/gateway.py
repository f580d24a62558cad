"""The studio's gateway: HTTP + WebSocket (aiohttp) in front of a posing server's ZeroMQ sockets.

The gateway is a *client* of the server, like any viewer (``docs/studio.md``)::

    page --ws pointer--> PointerConverter --samples--> PUSH --> server (validates, records, poses)
    page <--ws pose----- latest per character <-------- SUB pose/  <-- PUB
    page <--ws sample--- echo of every applied sample <- SUB event/ <-- PUB  (any source)
    page --ws command/request--> DEALER --> server --> reply --> ws reply / ack / error

The gateway's rooms, one concern each: ``upstream.py`` (the ZeroMQ link: one thread for
requests and pushes, one reading the SUB socket), ``page_session.py`` (one page's WebSocket
session and its messages), ``echoes.py`` (an echo matched to the page's message; the ``sample``
message every page draws), ``fanout.py`` (what the server publishes, to every page),
``http_api.py`` (``/api/*``), ``static_files.py`` (the page's files); this module starts and
stops them and keeps the characters the pages see. Nothing here calls the posing core on the
live session: every change goes through the server's events path, so recordings hold it.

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
import concurrent.futures
import itertools
import logging
import secrets
import threading

from aiohttp import web

from ..client import Client
from ..limits import Cap
from .fanout import Fanout
from .guard import ConnectionGuard, GatewayLimits, GuardedSite, origin_middleware, trusted_names
from .http_api import HttpApi, json_error
from .page_session import MAX_QUEUED, PageSessions
from .static_files import StaticFiles
from .upstream import Upstream

log = logging.getLogger("sketchx.studio")

#: Where ``sketchx studio`` serves the page unless ``--http`` says otherwise.
DEFAULT_HTTP_PORT = 8765

class Gateway(Fanout, HttpApi, PageSessions):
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
        self.files = StaticFiles(static_dir)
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
        self._pages = {}                  # source -> page_session.PageSession
        self._page_ids = itertools.count(1)
        self._latest = {}                 # character -> latest pose JSON text
        self._strokes = Cap(MAX_QUEUED)   # (character, source, stroke) -> canvas of a layout stroke
        self._state_tasks = {}
        self._warming = set()
        self._leaders = {}                # character -> the character it follows (last status)
        self._state_again = set()
        self._loop = None
        self._thread = None
        self._stopping = threading.Event()
        self.timeout = timeout
        self.upstream = Upstream(self.endpoints, timeout, curve)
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
        self.upstream.listen(self._post, lambda name: self._call_soon(self._warm, name))
        return self.url

    def stop(self) -> None:
        """Close every page connection and the HTTP server; join the threads (idempotent)."""
        if self._stopping.is_set():
            return
        self._stopping.set()
        self.upstream.stop()
        if self._loop is not None and self._thread is not None and self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._loop.stop)
            self._thread.join(10)
        self.upstream.close()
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
        r.add_get("/", self.files.index)
        r.add_get("/static/{path:.+}", self.files.file)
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
        """A request to the server (raises ServiceError, TimeoutError)."""
        return await self.upstream.request(op, **fields)

    async def character(self, name: str):
        """The core Character posed as ``name`` (loaded once per rig)."""
        status = await self._call(self.request("status"))
        info = status["characters"].get(name)
        if info is None:
            raise json_error(web.HTTPNotFound, {"error": f"character {name!r} is not loaded",
                                                "characters": sorted(status["characters"])})
        hit = self._characters.get(name)
        if hit is not None and hit[0] == info["rig"]:
            return hit[1]
        ch = self._given.get(name)
        if ch is None or ch.rig_hash()[:16] != info["rig"]:
            spec = info.get("spec")
            if not spec:
                raise json_error(web.HTTPConflict, {"error": f"the server does not say where character "
                                                            f"{name!r} was loaded from"})
            from characters import load_character
            ch = await self._loop.run_in_executor(self._work, load_character, spec)
        self._characters[name] = (info["rig"], ch)
        return ch

    async def _session(self) -> dict:
        status = await self.request("status")
        chars = status["characters"]
        self._leaders = {n: c.get("leader") for n, c in chars.items()}
        return {"characters": list(chars), "leaders": dict(self._leaders), "http": self.url}

    async def _state(self, character: str) -> dict:
        body = await self.request("state", character=character, overlay=True)
        state = dict(body["state"])
        state["world_edit_points"] = body.get("world_edit_points", {})
        state["billboards"] = body.get("billboards", {})
        return state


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
