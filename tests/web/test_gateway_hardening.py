"""Each attack of issue 23 on the studio's HTTP/WebSocket side, repeated against a real server
and a real gateway: refused or bounded, the page still served (``docs/deployment.md``, *What
the studio trusts*). Limits are set small (``GatewayLimits``) so the bounds are reached with
few messages; what is checked is counts and bytes, never elapsed time.
"""
from __future__ import annotations

import asyncio
import gc
import json
import logging
import socket
import time
import weakref

import aiohttp
import pytest

from service.client import LocalServer
from service.limits import MAX_KEY_TIME
from service.web.guard import CLOSE_TOO_SLOW, GatewayLimits
from service.web.gateway import Gateway

from .gateway_helpers import Page
from .hostile import RawWebSocket, address, http_get, read_close_code

LIMITS = GatewayLimits(max_queued_bytes=64 * 1024, max_connections=24, max_pages=6, idle_timeout=1.0,
                       max_frames=400, max_page_characters=1)


@pytest.fixture(scope="module")
def studio():
    with LocalServer("--character", "default") as server:
        gw = Gateway(server.endpoints, port=0, limits=LIMITS)
        url = gw.start()
        try:
            yield server, gw, url
        finally:
            gw.stop()


@pytest.fixture
def no_tracebacks(caplog):
    """Fails the test if anything logged a traceback (``log.exception``) meanwhile."""
    caplog.set_level(logging.WARNING)
    yield caplog
    bad = [r for r in caplog.records if r.exc_info or r.levelno >= logging.ERROR]
    assert not bad, [r.getMessage() for r in bad]


def run(coro):
    return asyncio.run(coro)


def page_served(url) -> None:
    """A normal page: index and session over HTTP, hello and a ping over the WebSocket."""
    status, _, body = http_get(url, "/")
    assert status == 200 and b"<html" in body.lower()
    status, _, body = http_get(url, "/api/session")
    assert status == 200 and json.loads(body)["characters"] == ["default"]

    async def go():
        async with Page(url) as page:
            await page.send({"type": "ping", "id": "alive", "t": 1.5})
            return await page.reply("alive")
    assert run(go()) == {"type": "pong", "id": "alive", "t": 1.5}


async def answers(url, messages):
    """The answer to each message (sent with ids 0, 1, ...), in order."""
    async with Page(url) as page:
        out = []
        for i, m in enumerate(messages):
            await page.send({**m, "id": i} if isinstance(m, dict) else m)
            if isinstance(m, dict):
                out.append(await page.reply(i))
            else:
                out.append(await page.next("error"))
        return out


# ----------------------------------------------------------------------------- one message hangs every page
def test_a_page_never_sets_the_gateways_timeout(studio, no_tracebacks):
    _, gw, url = studio
    got = run(answers(url, [{"type": "request", "op": "status", "timeout": 2e6},
                            {"type": "request", "op": "status", "v": 7},
                            {"type": "request", "op": "status", "id_": 1},
                            {"type": "request", "op": "status"}]))
    for a, field in zip(got[:3], ("timeout", "v", "id_")):
        assert a["type"] == "error" and a["code"] == "unknown_field" and a["field"] == field, a
    assert got[3]["type"] == "reply" and got[3]["ok"] is True
    page_served(url)


def test_a_frame_over_the_size_limit_closes_only_that_socket(studio, no_tracebacks):
    _, gw, url = studio

    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url + "ws") as ws:
                await ws.receive_json(timeout=20)              # hello
                await ws.send_str(json.dumps({"type": "ping", "t": 1, "pad": "x" * LIMITS.max_ws_message}))
                while True:
                    m = await ws.receive(timeout=20)
                    if m.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                        return ws.close_code
    assert run(go()) == 1009          # message too big
    page_served(url)


# ----------------------------------------------------------------------------- memory without bound
def test_pong_echoes_only_a_number(studio, no_tracebacks):
    _, _, url = studio
    got = run(answers(url, [{"type": "ping", "t": "x" * 60_000}, {"type": "ping", "t": [1] * 1000},
                            {"type": "ping", "t": 12.25}, {"type": "ping"}]))
    assert got[0]["type"] == got[1]["type"] == "error" and got[0]["field"] == "t"
    assert got[2] == {"type": "pong", "id": 2, "t": 12.25} and got[3]["t"] is None


def test_a_page_that_never_reads_is_closed_with_a_bounded_queue(studio, no_tracebacks, monkeypatch):
    """Messages that make long answers, sent by a socket that never reads: its queue stays
    within ``max_queued_bytes``, the page is closed (CLOSE_TOO_SLOW) and, as it does not read
    the close frame either, its connection dropped ``CLOSE_WAIT`` s later."""
    from service.web import page_session
    monkeypatch.setattr(page_session, "CLOSE_WAIT", 1.0)
    _, gw, url = studio
    before = set(gw._pages)
    ws = RawWebSocket(url, rcvbuf=4096)
    assert ws.status == 101
    deadline = time.monotonic() + 60
    while not set(gw._pages) - before and time.monotonic() < deadline:
        time.sleep(0.01)
    (source,) = set(gw._pages) - before
    page = gw._pages[source]
    longest = 0
    bad = json.dumps({"type": "pointer", "event": "pointerdown", "unknown": 1, "why": "x" * 30})
    sent = 0
    try:
        while source in gw._pages and sent < 200_000:
            ws.send_text(bad)
            sent += 1
            longest = max(longest, page.out.bytes)
    except OSError:                     # the gateway aborted the connection: the point
        pass
    deadline = time.monotonic() + 60
    while source in gw._pages and time.monotonic() < deadline:
        time.sleep(0.01)
    ws.close()
    assert source not in gw._pages, f"still open after {sent} messages"
    assert longest <= LIMITS.max_queued_bytes            # (each answer is far smaller than it)
    assert any("reads too slowly" in r.getMessage() for r in no_tracebacks.records)
    no_tracebacks.clear()
    page_served(url)


def test_a_page_that_reads_late_gets_the_close_code(studio, no_tracebacks):
    """A page that stops reading, then reads again: what was queued before the limit, then a
    close frame with CLOSE_TOO_SLOW (1013)."""
    _, gw, url = studio
    before = set(gw._pages)
    ws = RawWebSocket(url, rcvbuf=4096)
    deadline = time.monotonic() + 60
    while not set(gw._pages) - before and time.monotonic() < deadline:
        time.sleep(0.01)
    (source,) = set(gw._pages) - before
    page = gw._pages[source]
    bad = json.dumps({"type": "pointer", "event": "pointerdown", "unknown": 1})
    sent = 0
    try:
        while not page.closed and sent < 200_000:
            ws.send_text(bad)
            sent += 1
    except OSError:       # the gateway stopped reading us while a frame was on its way
        pass
    assert page.closed
    ws.sock.settimeout(30)
    assert read_close_code(ws.sock) == CLOSE_TOO_SLOW
    ws.close()
    no_tracebacks.clear()
    page_served(url)


def test_a_closed_page_is_freed_without_a_garbage_collection(studio, no_tracebacks):
    _, gw, url = studio

    async def go(refs):
        async with Page(url) as page:
            await page.send({"type": "ping", "id": 1, "t": 1})
            await page.reply(1)
            (p,) = [p for p in gw._pages.values() if p.source == page.hello["source"]]
            refs.append(weakref.ref(p))
            del p

    refs = []
    gc.collect()
    gc.disable()
    try:
        run(go(refs))
        deadline = time.monotonic() + 30
        while refs[0]() is not None and time.monotonic() < deadline:
            time.sleep(0.02)
        alive = refs[0]() is not None
    finally:
        gc.enable()
    assert not alive, gc.get_referrers(refs[0]())[:3]


# ----------------------------------------------------------------------------- any web site / DNS rebinding
def test_host_must_name_the_studio(studio, no_tracebacks):
    _, gw, url = studio
    host, port = address(url)
    for bad in (f"evil.example:{port}", "evil.example", f"127.0.0.1:{port + 1}", "", f"localhost.evil:{port}"):
        for path in ("/", "/api/session", "/api/poses", "/ws", "/static/main.js"):
            status, headers, body = http_get(url, path, {"Host": bad or None})
            assert status in (400, 403), (bad, path, status)
            assert "access-control-allow-origin" not in headers
    for good in (f"127.0.0.1:{port}", f"localhost:{port}", f"LOCALHOST:{port}"):
        assert http_get(url, "/api/session", {"Host": good})[0] == 200, good
    ws = RawWebSocket(url, headers={"Host": f"evil.example:{port}"})
    assert ws.status == 403
    ws.close()


def test_api_is_same_origin_only(studio, no_tracebacks):
    _, gw, url = studio
    host, port = address(url)
    for headers in ({"Origin": "http://evil.example"}, {"Origin": "null"},
                    {"Origin": f"http://localhost:{port + 1}"}, {"Sec-Fetch-Site": "cross-site"},
                    {"Sec-Fetch-Site": "same-site"}):
        for path in ("/api/session", "/api/export.glb?character=default", "/api/animation/default",
                     "/api/character/default"):
            status, h, _ = http_get(url, path, headers)
            assert status == 403, (headers, path, status)
            assert "access-control-allow-origin" not in h
        ws = RawWebSocket(url, headers=headers)
        assert ws.status == 403, headers
        ws.close()
    same = {"Origin": f"http://{host}:{port}", "Sec-Fetch-Site": "same-origin"}
    assert http_get(url, "/api/session", same)[0] == 200
    assert http_get(url, "/api/session", {"Sec-Fetch-Site": "none"})[0] == 200
    # the page's own files may be linked from anywhere (they are the same for everyone)
    assert http_get(url, "/", {"Sec-Fetch-Site": "cross-site"})[0] == 200
    status, h, _ = http_get(url, "/api/session", {"Origin": "http://evil.example", "Access-Control-Request-Method": "GET"})
    assert status == 403 and "access-control-allow-origin" not in h


# ----------------------------------------------------------------------------- half-open connections
def test_half_open_connections_are_bounded_and_the_page_still_served(studio, no_tracebacks):
    _, gw, url = studio
    host, port = address(url)
    socks = []
    try:
        for i in range(4 * LIMITS.max_connections):
            s = socket.create_connection((host, port), timeout=10)
            s.sendall(b"GET / HTTP/1.1\r\nHost: ")     # headers never finished
            socks.append(s)
            assert len(gw.guard.open) <= LIMITS.max_connections
        page_served(url)                               # room is made: the idlest go first
        assert len(gw.guard.open) <= LIMITS.max_connections and gw.guard.evicted > 0
    finally:
        for s in socks:
            s.close()
    assert any("connections open (the most" in r.getMessage() for r in no_tracebacks.records)
    no_tracebacks.clear()


def test_idle_and_unfinished_connections_time_out(studio, no_tracebacks):
    _, gw, url = studio
    host, port = address(url)
    s = socket.create_connection((host, port), timeout=30)
    s.sendall(b"GET / HTTP/1.1\r\nHo")
    # closed by the gateway (idle_timeout 1 s); the socket's own 30 s timeout bounds the wait
    assert s.recv(100) == b""
    s.close()


def test_pages_are_capped(studio, no_tracebacks):
    _, gw, url = studio
    socks = [RawWebSocket(url) for _ in range(LIMITS.max_pages)]
    try:
        deadline = time.monotonic() + 30
        while len(gw._pages) < LIMITS.max_pages and time.monotonic() < deadline:
            time.sleep(0.01)
        extra = RawWebSocket(url)
        assert extra.status == 503
        extra.close()
    finally:
        for s in socks:
            s.close()
    deadline = time.monotonic() + 30
    while gw._pages and time.monotonic() < deadline:
        time.sleep(0.01)
    page_served(url)


# ----------------------------------------------------------------------------- bad values
def test_key_times_on_the_timeline_only(studio, no_tracebacks):
    server, gw, url = studio
    got = run(answers(url, [{"type": "command", "command": "reset", "character": "default"},
                            {"type": "command", "command": "set_key", "character": "default", "time": -5},
                            {"type": "command", "command": "set_key", "character": "default", "time": 1e300},
                            {"type": "command", "command": "set_key", "character": "default",
                             "time": MAX_KEY_TIME + 0.5},
                            {"type": "command", "command": "set_key", "character": "default", "time": 0},
                            {"type": "command", "command": "set_key", "character": "default", "time": 2.0}]))
    for a in got[1:4]:
        assert a["type"] == "error" and a["field"] == "time" and "timeline" in a["message"], a
    assert [a["type"] for a in (got[0], got[4], got[5])] == ["ack"] * 3
    # and from a plain ZeroMQ client, the server itself refuses (its echo says why)
    with server.client(timeout=10) as c:
        with pytest.raises(Exception, match="timeline"):
            c.request("event", event={"kind": "command", "command": "set_key", "time": -5.0, "t": 1e6,
                                      "character": "default", "source": "zmq"})
    status, _, body = http_get(url, "/api/animation/default?fps=30")
    assert status == 200 and len(json.loads(body)["times"]) == 61
    status, _, body = http_get(url, "/api/animation/default?fps=1000")     # 2,001 frames > 400
    assert status == 413 and json.loads(body)["code"] == "limit"
    status, _, body = http_get(url, "/api/export.glb?character=default&fps=1000")
    assert status == 413
    assert http_get(url, "/api/export.glb?character=default&fps=30")[0] == 200


def test_pose_names_that_make_a_file(studio, no_tracebacks):
    got = run(answers(studio[2], [{"type": "command", "command": "save_pose", "character": "default",
                                   "name": "é" * 100},
                                  {"type": "command", "command": "save_pose", "character": "default",
                                   "name": "/" * 90},
                                  {"type": "command", "command": "save_pose", "character": "default",
                                   "name": "smile/wide é"}]))
    assert got[0]["type"] == got[1]["type"] == "error" and "file name" in got[0]["message"]
    assert got[2]["type"] == "ack"


def test_pages_load_few_characters(studio, no_tracebacks):
    server, gw, url = studio
    got = run(answers(url, [{"type": "request", "op": "load_character", "spec": "default", "name": "page1"},
                            {"type": "request", "op": "load_character", "spec": "default", "name": "page2"},
                            {"type": "request", "op": "load_character", "spec": "default"},
                            {"type": "request", "op": "load_character", "spec": "default", "name": "page1"}]))
    assert got[0]["type"] == "reply" and got[0]["ok"] and got[0]["character"] == "page1"
    assert got[1]["type"] == got[2]["type"] == "error" and got[1]["code"] == "limit"
    assert got[3]["type"] == "reply" and got[3]["ok"]
    with server.client(timeout=10) as c:      # the operator's own slots are not the pages'
        assert c.load_character("default", name="operator2")["character"] == "operator2"
        assert sorted(c.status()["characters"]) == ["default", "operator2", "page1"]


def test_hostile_values_are_errors_not_tracebacks(studio, no_tracebacks):
    _, gw, url = studio
    deep = "[" * 30_000 + "]" * 30_000
    deep_obj = '{"type": "ping", "t": ' + "[" * 40 + "1" + "]" * 40 + "}"
    got = run(answers(url, [deep, deep_obj, '{"type": "ping", "t": 1e400}', '{"type": "ping", "t": NaN}',
                            '{"type": "ping", "t": Infinity}', '{"type": "ping", "t": ' + "9" * 5000 + "}",
                            {"type": "ping", "id": None, "t": 1},
                            {"type": "command", "command": "reset", "character": "default", "evil": 1},
                            {"type": "command", "command": "reset", "character": "x" * 300},
                            {"type": "pointer", "event": "pointerdown", "pointerId": "p" * 500},
                            {"type": "pointer", "event": "pointermove", "pointerId": 1,
                             "coalesced": [{"x": 0.5}] * 100},
                            {"type": "pointer", "event": "pointermove", "pointerId": 1,
                             "coalesced": [{"x": 0.5, "evil": 1}]},
                            {"type": "request", "op": "state", "character": {"$ne": 1}}]))
    for a in got:
        assert a["type"] in ("error", "pong"), a
        assert a.get("code") != "internal", a
    assert got[7]["field"] == "evil" and got[7]["code"] == "unknown_field"
    assert got[11]["field"] == "coalesced[0].evil"
    for path in ("/static/%00", "/static/a%00b.js", "/static/" + "a" * 5000, "/api/character/%00",
                 "/api/animation/default?fps=1e400", "/api/animation/default?fps=nan",
                 "/api/poses?character=%00"):
        status, _, _ = http_get(url, path)
        assert status in (400, 404, 409, 413, 414), (path, status)


def test_many_pointers_down_are_refused(studio, no_tracebacks):
    msgs = [{"type": "pointer", "event": "pointerdown", "pointerId": i, "timeStamp": 1000.0 + i,
             "surface": "canvas", "canvas": "brow_l", "x": 0.5, "y": 0.5, "character": "default"}
            for i in range(20)]
    got = run(answers(studio[2], msgs))
    assert [a["type"] for a in got[:16]] == ["ack"] * 16
    assert all(a["type"] == "error" and a["code"] == "limit" for a in got[16:])


def test_an_export_stops_when_its_client_goes(studio, no_tracebacks):
    """600 s of keys at 1000 fps (600,001 frames: minutes of work) asked for and abandoned:
    the work stops between frames and the slot is free again; /api/character meanwhile."""
    server, _, _ = studio
    with server.client(timeout=30) as c:
        c.load_character("default", name="long")
        c.command("set_key", character="long", time=0.0)
        c.command("set_key", character="long", time=MAX_KEY_TIME)
    gw = Gateway(server.endpoints, port=0, limits=GatewayLimits(max_frames=10 ** 6, max_busy=1))
    url = gw.start()
    try:
        host, port = address(url)
        s = socket.create_connection((host, port), timeout=10)
        s.sendall(f"GET /api/animation/long?fps=1000 HTTP/1.1\r\nHost: {host}:{port}\r\n\r\n".encode())
        deadline = time.monotonic() + 60
        while not gw._busy.locked() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert gw._busy.locked()                                   # the work has started
        status, _, body = http_get(url, "/api/animation/long?fps=1000")
        assert status == 503 and json.loads(body)["code"] == "busy"
        assert http_get(url, "/api/character/default")[0] == 200  # not starved
        s.close()                                                  # the client goes away
        while (gw._busy.locked() or not gw.exports_stopped) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert gw.exports_stopped == 1 and not gw._busy.locked()
    finally:
        gw.stop()


def test_a_burst_of_pings_is_answered_in_full_or_closed_never_thinned(studio, no_tracebacks):
    """5,000 pings at once from a page that reads: every pong, in order -- or, if the page
    falls more than ``max_queued_bytes`` behind, the close code after an unbroken prefix."""
    _, _, url = studio
    n = 5000

    async def go():
        async with aiohttp.ClientSession() as s:
            async with s.ws_connect(url + "ws") as ws:
                await ws.receive_json(timeout=20)
                try:
                    for i in range(n):
                        await ws.send_str(json.dumps({"type": "ping", "id": i, "t": i}))
                except ConnectionError:      # closed meanwhile (1013): read what came before it
                    pass
                ids = []
                while len(ids) < n:
                    m = await ws.receive(timeout=30)
                    if m.type != aiohttp.WSMsgType.TEXT:
                        return ids, ws.close_code
                    msg = json.loads(m.data)
                    if msg["type"] == "pong":
                        ids.append(msg["id"])
                return ids, None
    ids, code = run(go())
    assert ids == list(range(len(ids)))
    assert len(ids) == n or code == 1013, (len(ids), code)
    no_tracebacks.clear()


def test_when_every_connection_is_busy_a_new_one_gets_503(studio, no_tracebacks):
    """Connections with a request in progress (here: WebSockets) are never closed to make room;
    beyond the cap a new connection is answered 503 and closed."""
    server, _, _ = studio
    gw = Gateway(server.endpoints, port=0, limits=GatewayLimits(max_connections=3, max_pages=8))
    url = gw.start()
    socks = []
    try:
        for _ in range(3):
            try:
                socks.append(RawWebSocket(url))
            except OSError:
                raise AssertionError((len(gw.guard.open), gw.guard.refused, gw.guard.evicted,
                                      [c.busy for c in gw.guard.open.values()]))
            assert socks[-1].status == 101
        status, _, body = http_get(url, "/")
        assert status == 503 and b"too many connections" in body
        assert gw.guard.refused == 1 and gw.guard.evicted == 0
        socks.pop().close()
        deadline = time.monotonic() + 30
        while len(gw.guard.open) >= 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert http_get(url, "/")[0] == 200
    finally:
        for s in socks:
            s.close()
        gw.stop()
    assert any("every connection is busy" in r.getMessage() for r in no_tracebacks.records)
    no_tracebacks.clear()


def test_a_command_too_large_for_the_server_is_refused_at_once(studio, no_tracebacks):
    """A frame under 64 KiB of JSON can be more as msgpack (0.5: 4 bytes of JSON, 9 of msgpack):
    the gateway refuses it ``too_large`` at once instead of pushing what the server could not
    even attribute (no echo would ever answer it)."""
    regions = {f"r{i}": {"surface": "canvas", "canvas": "brow_l", "d": [0.5, 0.5, 0.5],
                         "edit_points": [[0.5, 0.5]] * 1000} for i in range(5)}
    msg = {"type": "command", "command": "apply_state", "character": "default",
           "state": {"version": 1, "regions": regions}}
    assert len(json.dumps(msg)) < LIMITS.max_ws_message
    got = run(answers(studio[2], [msg, {"type": "ping", "t": 1}]))
    assert got[0]["type"] == "error" and got[0]["code"] == "too_large", got[0]
    assert got[1]["type"] == "pong"
