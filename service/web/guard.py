"""The gateway's bounds in bytes, time and connections, and its same-origin rule.

What a web page in the same browser, or a program on the same machine, can make the studio's
HTTP/WebSocket side do is bounded here (``docs/deployment.md``, *What the studio trusts*):

- :class:`GatewayLimits`: every bound in one place (bytes per WebSocket message and per page's
  send queue, connections, idle time, frames per HTTP request, characters pages may load).
- :func:`host_allowed` / :func:`same_origin`: the ``Host`` header must name the studio itself
  (an IP literal, ``localhost``, this machine's name, or the ``--http`` host) with its port --
  a DNS name that *resolves* to 127.0.0.1 (DNS rebinding) is refused -- and a request that
  says where it comes from (``Origin``, ``Sec-Fetch-Site``) must come from the studio's page.
  No CORS header is ever sent.
- :class:`ConnectionGuard` + :class:`GuardedSite`: at most ``max_connections`` TCP connections
  (kept well below the process's file-descriptor limit); at the cap, the longest-idle
  connection (no request in progress) is closed to make room, and when every connection is
  busy the new one gets a ``503`` -- one log line per burst, never a traceback storm.
- :class:`Outbox`: a page's send queue, bounded in bytes; a page that does not read is closed
  with :data:`CLOSE_TOO_SLOW` instead of growing the process.
"""
from __future__ import annotations

import asyncio
import collections
import ipaddress
import json
import logging
import resource
import socket
import time
import urllib.parse
from dataclasses import dataclass

from aiohttp import web

from ..protocol import MAX_MESSAGE

log = logging.getLogger("sketchx.studio")

#: WebSocket close code for a page whose send queue went over ``max_queued_bytes`` (1013:
#: "try again later"); the page reconnects and starts from the latest pose.
CLOSE_TOO_SLOW = 1013


def _fd_limit() -> int:
    try:
        soft = resource.getrlimit(resource.RLIMIT_NOFILE)[0]
    except (OSError, ValueError):
        soft = 1024
    return 1024 if soft == resource.RLIM_INFINITY else int(soft)


@dataclass(frozen=True)
class GatewayLimits:
    """Bounds of one gateway (``Gateway(..., limits=GatewayLimits(...))``).

    ``max_ws_message``: bytes of one WebSocket text frame (a larger one closes the socket with
    1009); what a page sends becomes one server message, which must fit the server's
    ``MAX_MESSAGE`` anyway. ``max_queued_bytes``: a page's send queue. ``max_connections``:
    open TCP connections, HTTP and WebSocket (default: a quarter of the fd limit, at most
    512). ``max_pages``: open WebSockets. ``idle_timeout``: seconds a connection may stay
    without a request (headers not complete, or idle between requests) before it is closed.
    ``max_frames``: frames one ``/api/animation`` or ``/api/export.glb`` may compute;
    ``max_busy``: such computations at once (more: 503). ``max_page_characters``: characters
    pages may load through ``load_character`` (the operator's own are not counted).
    ``request_timeout``: seconds the gateway waits for the server's reply (its own, never a
    page's).
    """

    max_ws_message: int = MAX_MESSAGE
    max_queued_bytes: int = 8 * 1024 * 1024
    max_connections: int = min(512, _fd_limit() // 4)
    max_pages: int = min(64, _fd_limit() // 8)   # (half of max_connections at most)
    idle_timeout: float = 15.0
    max_frames: int = 40_000              # the whole timeline (600 s) at 60 fps, with room
    max_busy: int = 2
    max_page_characters: int = 8
    request_timeout: float = 5.0


# ----------------------------------------------------------------------------- same origin
def _split_host(value: str):
    """``host:port`` / ``[v6]:port`` / ``host`` -> (host lower-case, port or None), or None."""
    try:
        u = urllib.parse.urlsplit("//" + value)
        return (u.hostname or "").lower(), u.port
    except ValueError:
        return None


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
        return True
    except ValueError:
        return False


def trusted_names(http_host: str, extra=()) -> frozenset:
    """Host names (not IP literals: those are always trusted) a request may name: ``localhost``,
    this machine's names, the ``--http`` host and ``extra``."""
    names = {"localhost", "localhost.", (http_host or "").lower().strip("[]")}
    try:
        host = socket.gethostname().lower()
        names.update({host, host + ".local", socket.getfqdn().lower()})     # (.local: mDNS)
    except OSError:
        pass
    names.update(n.lower() for n in extra)
    return frozenset(n for n in names if n and not _is_ip(n))


def host_allowed(host_header, port: int, names) -> bool:
    """Whether a ``Host`` header names the studio: an IP literal or one of ``names``, and
    ``port`` (a browser always sends the port unless it is 80)."""
    if not host_header:
        return False
    hp = _split_host(host_header)
    if hp is None:
        return False
    name, p = hp
    if (p if p is not None else 80) != port:
        return False
    return _is_ip(name) or name in names


def same_origin(headers, host_header) -> str | None:
    """None when the request may be from the studio's page, else why not: an ``Origin`` that is
    not ``http://`` + the request's own Host, or ``Sec-Fetch-Site`` other than ``same-origin``
    / ``none`` (typed in the address bar)."""
    origin = headers.get("Origin")
    if origin is not None:
        u = urllib.parse.urlsplit(origin)
        if u.scheme not in ("http", "https") or u.netloc.lower() != (host_header or "").lower():
            return f"origin {origin[:80]!r} is not the studio's ({host_header})"
    site = headers.get("Sec-Fetch-Site")
    if site is not None and site not in ("same-origin", "none"):
        return f"a {site[:20]} request (Sec-Fetch-Site); only the studio's own page may ask"
    return None


def _forbidden(message: str):
    return web.HTTPForbidden(text=json.dumps({"error": message, "code": "forbidden"}),
                             content_type="application/json")


def origin_middleware(port_of, names, guard=None):
    """aiohttp middleware: every request's Host checked; ``/api/*`` and ``/ws`` same-origin
    only (the page's files may be fetched from anywhere: they are the same for everyone).
    ``port_of()``: the served port (known once bound). ``guard``: a :class:`ConnectionGuard`
    told which connections are busy."""

    @web.middleware
    async def middleware(request, handler):
        host = request.headers.get("Host")
        if not host_allowed(host, port_of(), names):
            raise _forbidden(f"Host {str(host)[:80]!r} is not the studio's address (DNS rebinding?)")
        path = request.path
        if path.startswith("/api/") or path == "/ws":
            why = same_origin(request.headers, host)
            if why is not None:
                raise _forbidden(why)
        if guard is None:
            return await handler(request)
        with guard.busy(request.transport):
            return await handler(request)

    return middleware


# ----------------------------------------------------------------------------- connections
class _Conn:
    __slots__ = ("transport", "busy")

    def __init__(self, transport):
        self.transport, self.busy = transport, 0


class _Busy:
    __slots__ = ("guard", "conn")

    def __init__(self, guard, conn):
        self.guard, self.conn = guard, conn

    def __enter__(self):
        if self.conn is not None:
            self.conn.busy += 1
        return self

    def __exit__(self, *exc):
        c = self.conn
        if c is not None:
            c.busy -= 1
            if c.transport in self.guard.open:
                self.guard.open.move_to_end(c.transport)    # most recently used last


class ConnectionGuard:
    """Counts the server's TCP connections; at ``limit`` makes room (see the module docstring).
    ``refused`` / ``evicted``: connections turned away / closed to make room."""

    def __init__(self, limit: int):
        self.limit = limit
        self.open = collections.OrderedDict()    # transport -> _Conn, least recently used first
        self.refused = self.evicted = 0
        self.lingering = 0                       # refused connections read for a moment (503)
        self._said = 0.0
        self._unsaid = 0

    def busy(self, transport) -> _Busy:
        return _Busy(self, self.open.get(transport))

    def admit(self, transport) -> bool:
        """A new connection: True when it may be served (room made if needed)."""
        if len(self.open) >= self.limit:
            idle = next((c for c in self.open.values() if c.busy == 0), None)
            if idle is None:
                self.refused += 1
                self._say("every connection is busy; refusing new ones (503)")
                return False
            self.evicted += 1
            self._say("closing the longest idle ones to make room")
            del self.open[idle.transport]
            idle.transport.abort()
        self.open[transport] = _Conn(transport)
        return True

    def lost(self, transport) -> None:
        self.open.pop(transport, None)

    def _say(self, what: str) -> None:
        """One log line per 10 s of a burst, with the count since the last one."""
        self._unsaid += 1
        now = time.monotonic()
        if now - self._said >= 10.0:
            log.warning("studio gateway: %d connections open (the most: GatewayLimits.max_connections); %s "
                        "(%d times since the last notice)", self.limit, what, self._unsaid)
            self._said, self._unsaid = now, 0


_BUSY_BODY = b"the studio has too many connections open\n"
_BUSY = (b"HTTP/1.1 503 Service Unavailable\r\nConnection: close\r\nContent-Type: text/plain\r\n"
         b"Content-Length: %d\r\n\r\n" % len(_BUSY_BODY)) + _BUSY_BODY


#: A refused connection is read (and dropped) for this long before it is closed, at most
#: this many at once.
_LINGER, _LINGER_MAX = 1.0, 16


class _Guarded(asyncio.Protocol):
    """The aiohttp request handler of one connection, counted by a :class:`ConnectionGuard`."""

    __slots__ = ("inner", "guard", "transport")

    def __init__(self, inner, guard):
        self.inner, self.guard, self.transport = inner, guard, None

    def connection_made(self, transport):
        if not self.guard.admit(transport):
            self.inner = None
            transport.write(_BUSY)
            if self.guard.lingering < _LINGER_MAX:
                # read (and drop) the request for a moment, so that closing does not reset the
                # connection before the client has read the 503; under a flood, close at once
                self.guard.lingering += 1
                self.transport = transport
                transport.write_eof()
                asyncio.get_running_loop().call_later(_LINGER, self._drop)
            else:
                transport.abort()
            return
        self.transport = transport
        self.inner.connection_made(transport)

    def _drop(self):
        self.guard.lingering -= 1
        self.transport.abort()
        self.transport = None

    def connection_lost(self, exc):
        if self.inner is not None:
            self.guard.lost(self.transport)
            self.inner.connection_lost(exc)
            self.inner = None

    def data_received(self, data):
        if self.inner is not None:
            self.inner.data_received(data)

    def eof_received(self):
        return self.inner.eof_received() if self.inner is not None else None

    def pause_writing(self):
        if self.inner is not None:
            self.inner.pause_writing()

    def resume_writing(self):
        if self.inner is not None:
            self.inner.resume_writing()


class GuardedSite(web.TCPSite):
    """``web.TCPSite`` whose connections pass through a :class:`ConnectionGuard`."""

    def __init__(self, runner, host, port, guard: ConnectionGuard, **kw):
        super().__init__(runner, host, port, **kw)
        self.guard = guard

    async def start(self) -> None:
        await web.BaseSite.start(self)
        loop = asyncio.get_running_loop()
        server, guard = self._runner.server, self.guard
        self._server = await loop.create_server(lambda: _Guarded(server(), guard), self._host, self._port,
                                                backlog=self._backlog, reuse_address=self._reuse_address)
        socks = self._server.sockets
        self._bound_port = socks[0].getsockname()[1] if socks else self._port


# ----------------------------------------------------------------------------- send queues
class Outbox:
    """A page's queue of JSON texts, in order, bounded in bytes: :meth:`append` returns False
    (and queues nothing) when the text would take the queue past ``limit`` bytes -- the page is
    then closed as too slow, so nothing is ever dropped silently from the middle of its
    stream. One text larger than ``limit`` (a big reply) is queued when nothing else waits."""

    __slots__ = ("_q", "bytes", "limit")

    def __init__(self, limit: int):
        self._q = collections.deque()
        self.bytes, self.limit = 0, limit

    def append(self, text: str) -> bool:
        n = len(text)
        if self.bytes and self.bytes + n > self.limit:
            return False
        self._q.append(text)
        self.bytes += n
        return True

    def popleft(self) -> str:
        text = self._q.popleft()
        self.bytes -= len(text)
        return text

    def clear(self) -> None:
        self._q.clear()
        self.bytes = 0

    def __bool__(self) -> bool:
        return bool(self._q)
