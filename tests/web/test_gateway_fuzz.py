"""A seeded fuzz test of the page protocol (issue 23): thousands of hostile WebSocket messages
and HTTP requests against a real gateway and server; no traceback is logged, memory stays
bounded, and a normal page is served throughout (a ping answered between every batch).

The messages are the contract's (``service/web/page_protocol.py``) with one thing wrong:
unknown fields, wrong kinds, huge or deep values, NaN / Infinity / 1e400, garbage text and
binary frames, frames over the size limit; the HTTP requests: bad paths, NUL bytes, foreign
Host and Origin headers. The loop is bounded by its own time budget; the seed is printed.
"""
from __future__ import annotations

import asyncio
import json
import logging
import os
import random
import time

import aiohttp
import pytest

from core.events import COMMANDS
from service.client import LocalServer
from service.web.gateway import Gateway
from service.web.guard import GatewayLimits
from service.web.page_protocol import MESSAGES, REQUEST_FIELDS

SEED = int(os.environ.get("SKETCHX_FUZZ_SEED", "23"))
WS_MESSAGES = 6000
HTTP_REQUESTS = 600
BUDGET = 30.0          # seconds: the loop's own bound
MAX_RSS_GROWTH = 150 * 1024 * 1024   # after a warm-up; measured: ~12 MB


def _rss() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return 0


def _value(rnd: random.Random):
    """A hostile JSON value, as text (some are not JSON at all)."""
    pick = rnd.randrange(16)
    if pick == 0:
        return json.dumps("x" * rnd.choice((0, 1, 200, 5000, 40_000)))
    if pick == 1:
        return "[" * (d := rnd.choice((33, 100, 3000))) + "1" + "]" * d
    if pick == 2:
        return rnd.choice(("NaN", "Infinity", "-Infinity", "1e400", "-1e400", "1e-400"))
    if pick == 3:
        return "9" * rnd.choice((20, 400, 5000))
    if pick == 4:
        return json.dumps(rnd.choice((True, False, None)))
    if pick == 5:
        return json.dumps(rnd.uniform(-1e300, 1e300))
    if pick == 6:
        return json.dumps(rnd.randint(-2 ** 70, 2 ** 70))
    if pick == 7:
        return json.dumps([rnd.random() for _ in range(rnd.choice((3, 17, 2000)))])
    if pick == 8:
        return json.dumps({"$ne": 1, "__proto__": {"x": 1}})
    if pick == 9:
        return json.dumps("".join(chr(rnd.randrange(1, 0x10FFFF)) for _ in range(20)).encode(
            "utf-16", "surrogatepass").decode("utf-16", "replace"))
    if pick == 10:
        return json.dumps(rnd.choice(("default", "brow_l", "../../etc/passwd", "\u0000", "é" * 100)))
    if pick == 11:
        return json.dumps(rnd.uniform(-10, 700))
    return json.dumps(rnd.uniform(-2, 3))


def _message(rnd: random.Random) -> str | bytes:
    """One hostile WebSocket message: a contract message with something wrong, or garbage."""
    pick = rnd.randrange(20)
    if pick == 0:
        return bytes(rnd.randrange(256) for _ in range(rnd.choice((1, 64, 1000))))   # binary frame
    if pick == 1:
        return rnd.choice(("", "{", "null", "[]", "\"x\"", "{\"type\":", "\ufeff{}", "{}" * 1000))
    if pick == 2:
        return '{"type": "ping", "id": 1, "t": ' + _value(rnd) + "}"
    kind = rnd.choice(sorted(MESSAGES))
    fields = dict(MESSAGES[kind])
    base = {"type": json.dumps(kind), "id": json.dumps(rnd.choice((1, "a", None, 2 ** 60)))}
    if kind == "command":
        name = rnd.choice(sorted(COMMANDS) + ["explode", "load_state"])
        base["command"] = json.dumps(name)
        base["character"] = json.dumps("default")
        fields.update({a: "any" for a in COMMANDS.get(name, {})})
    elif kind == "request":
        op = rnd.choice(sorted(REQUEST_FIELDS) + ["record", "load_state", "event"])
        base["op"] = json.dumps(op)
        fields.update(REQUEST_FIELDS.get(op, {}))
        if op == "load_character" and rnd.random() < 0.9:
            op = "status"                   # (loading characters is slow; a few are enough)
            base["op"] = json.dumps(op)
    elif kind == "pointer":
        base.update({"event": json.dumps(rnd.choice(("pointerdown", "pointermove", "pointerup", "pointercancel",
                                                     "click"))),
                     "pointerId": json.dumps(rnd.randrange(40)), "timeStamp": json.dumps(rnd.uniform(0, 1e6)),
                     "surface": json.dumps("canvas"), "canvas": json.dumps("brow_l"),
                     "x": json.dumps(rnd.random()), "y": json.dumps(rnd.random())})
    for _ in range(rnd.randrange(1, 4)):
        key = rnd.choice(sorted(fields) + ["evil", "timeout", "v", "__proto__", "x" * 300])
        base[key] = _value(rnd)
    return "{" + ", ".join(f"{json.dumps(k)}: {v}" for k, v in base.items()) + "}"


def _http(rnd: random.Random, port: int) -> tuple:
    path = rnd.choice(("/", "/static/main.js", "/static/%00", "/static/../gateway.py", "/static/" + "a" * 3000,
                       "/api/session", "/api/character/default", "/api/character/%00", "/api/character/nobody",
                       "/api/character/default/state", "/api/poses?character=" + "x" * 500,
                       "/api/animation/default?fps=" + rnd.choice(("1e400", "nan", "-1", "30", "0", "x")),
                       "/api/export.glb?character=default&fps=1e9", "/ws", "/nothing", "/api/"))
    headers = {}
    r = rnd.random()
    if r < 0.2:
        headers["Host"] = rnd.choice(("evil.example", f"evil.example:{port}", f"127.0.0.1:{port + 1}"))
    elif r < 0.4:
        headers["Origin"] = rnd.choice(("http://evil.example", "null", f"http://127.0.0.1:{port}"))
    elif r < 0.5:
        headers["Sec-Fetch-Site"] = rnd.choice(("cross-site", "same-site", "same-origin"))
    return path, headers


@pytest.fixture(scope="module")
def studio():
    with LocalServer("--character", "default") as server:
        gw = Gateway(server.endpoints, port=0, limits=GatewayLimits(max_frames=2000))
        url = gw.start()
        try:
            yield server, gw, url
        finally:
            gw.stop()


def test_fuzz_the_page_protocol(studio, caplog):
    caplog.set_level(logging.WARNING)
    server, gw, url = studio
    rnd = random.Random(SEED)
    port = gw.port
    print(f"fuzz seed {SEED}")
    from .hostile import http_get
    for path in ("/api/character/default", "/api/character/default/state", "/api/animation/default",
                 "/api/export.glb?character=default"):
        http_get(url, path)                   # warm up: what is loaded once is not growth
    rss0 = _rss()
    counts = {"ws": 0, "http": 0, "pongs": 0, "reconnects": 0, "closes": {}}

    async def drain(ws):
        async for m in ws:
            if m.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.ERROR):
                break

    async def hostile(session, n, deadline):
        ws = await session.ws_connect(url + "ws", max_msg_size=0)
        reader = asyncio.ensure_future(drain(ws))
        for _ in range(n):
            if time.monotonic() > deadline:
                break
            if ws.closed or reader.done():
                code = ws.close_code
                counts["closes"][code] = counts["closes"].get(code, 0) + 1
                await reader
                await ws.close()
                ws = await session.ws_connect(url + "ws", max_msg_size=0)
                reader = asyncio.ensure_future(drain(ws))
                counts["reconnects"] += 1
            m = _message(rnd)
            try:
                if isinstance(m, bytes):
                    await ws.send_bytes(m)
                else:
                    await ws.send_str(m)
            except (ConnectionError, RuntimeError):   # closed by the gateway (1009: too big)
                await asyncio.wait([reader], timeout=30)
                continue
            counts["ws"] += 1
            if counts["ws"] % 50 == 0:
                await asyncio.sleep(0)
        await ws.close()
        await reader

    async def http(session, n, deadline):
        for _ in range(n):
            if time.monotonic() > deadline:
                break
            path, headers = _http(rnd, port)
            async with session.get(url.rstrip("/") + path, headers=headers, skip_auto_headers=()) as r:
                await r.read()
                assert r.status < 500 or r.status == 503, (path, headers, r.status)
                assert "Access-Control-Allow-Origin" not in r.headers
            counts["http"] += 1

    async def normal(deadline, stop):
        """The page of an artist: a ping answered all along."""
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url + "ws") as ws:
                hello = await ws.receive_json(timeout=30)
                assert hello["type"] == "hello"
                i = 0
                while not stop.is_set() and time.monotonic() < deadline:
                    i += 1
                    await ws.send_json({"type": "ping", "id": f"n{i}", "t": i})
                    while True:
                        m = await ws.receive_json(timeout=30)
                        if m.get("id") == f"n{i}":
                            assert m == {"type": "pong", "id": f"n{i}", "t": i}
                            counts["pongs"] += 1
                            break
                    async with s.get(url + "api/session") as r:
                        assert r.status == 200
                    await asyncio.sleep(0.05)

    async def go():
        deadline = time.monotonic() + BUDGET
        stop = asyncio.Event()
        async with aiohttp.ClientSession() as s:
            artist = asyncio.ensure_future(normal(deadline, stop))
            await asyncio.gather(*(hostile(s, WS_MESSAGES // 3, deadline) for _ in range(3)),
                                 http(s, HTTP_REQUESTS, deadline))
            stop.set()
            await artist
    asyncio.run(go())
    grown = _rss() - rss0
    print(counts, f"RSS +{grown / 1e6:.0f} MB", sorted({r.getMessage()[:90] for r in caplog.records})[:10])
    bad = [r for r in caplog.records if r.exc_info or r.levelno >= logging.ERROR]
    assert not bad, [r.getMessage() for r in bad][:5]
    assert counts["ws"] + counts["http"] >= 5000, counts
    assert counts["pongs"] > 0
    assert grown < MAX_RSS_GROWTH
    assert len(gw._pages) == 0 or all(not p.closed for p in gw._pages.values())
