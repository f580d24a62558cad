"""The studio gateway against a real server: real ZeroMQ sockets, real HTTP and WebSockets.

The page is played by aiohttp's WebSocket client (``gateway_helpers.Page``); what the server
did is checked by a ZeroMQ subscriber of its pose socket, as any viewer sees it.
"""
from __future__ import annotations

import asyncio
import base64
import json

import aiohttp
import numpy as np
import pytest

from service.client import Client, LocalServer
from service.web.gateway import Gateway, parse_http

from .gateway_helpers import Page, stroke_messages


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    """A server (default + twin) recording to a file, and a gateway in front of it."""
    rec = tmp_path_factory.mktemp("studio") / "session.sxrec"
    with LocalServer("--character", "default", "--character", "twin=default", "--record", rec) as server:
        gw = Gateway(server.endpoints, port=0)
        url = gw.start()
        try:
            yield server, gw, url, rec
        finally:
            gw.stop()


def run(coro):
    return asyncio.run(coro)


async def _get(url, as_bytes=False):
    async with aiohttp.ClientSession() as s:
        async with s.get(url) as r:
            return r.status, r.headers.get("Content-Type"), (await r.read() if as_bytes else await r.text())


def wait_seq(sub, character, seq, timeout=20.0):
    """Read the subscription until it has applied pose ``seq`` of ``character``."""
    while sub.tracks[character].seq < seq:
        if sub.recv(timeout=timeout) is None:
            raise AssertionError(f"pose {seq} of {character} never arrived (at {sub.tracks[character].seq})")
    return sub.positions(character).copy()


async def draw(page, messages, reset=True, character="default"):
    """Send a stroke's messages (after a reset); returns the ack of the last one."""
    if reset:
        await page.send({"type": "command", "character": character, "command": "reset", "id": "reset"})
        assert (await page.reply("reset"))["type"] == "ack"
    for m in messages:
        await page.send(m)
    last = await page.reply(messages[-1]["id"])
    assert last["type"] == "ack", last
    return last


def test_parse_http():
    assert parse_http("127.0.0.1:0") == ("127.0.0.1", 0)
    assert parse_http(":8765") == ("127.0.0.1", 8765)
    assert parse_http("8000") == ("127.0.0.1", 8000)
    with pytest.raises(ValueError, match="--http"):
        parse_http("localhost:http")


def test_session_character_and_static(studio, default_character):
    server, gw, url, _ = studio
    status, ctype, body = run(_get(url + "api/session"))
    assert status == 200 and ctype.startswith("application/json")
    assert json.loads(body) == {"characters": ["default", "twin"], "leaders": {"default": None, "twin": None},
                                "http": url}
    status, _, body = run(_get(url + "api/character/default"))
    d = json.loads(body)
    ch = default_character
    assert d["joints"] == list(ch.rig.joint_names) and len(d["parents"]) == len(ch.rig)
    assert np.allclose(d["rest"], ch.rig.rest_positions)
    assert {c["name"] for c in d["canvases"]} == {c.name for c in ch.setup.canvases}
    assert d["regions"]["brow_l"]["canvas"] == "brow_l"
    mesh = d["mesh"]
    pos = np.frombuffer(base64.b64decode(mesh["positions"]), "<f4").reshape(-1, 3)
    idx = np.frombuffer(base64.b64decode(mesh["indices"]), "<u4").reshape(-1, 3)
    w4 = np.frombuffer(base64.b64decode(mesh["weights4"]), "<f4").reshape(-1, 4)
    j4 = np.frombuffer(base64.b64decode(mesh["joints4"]), "<u2").reshape(-1, 4)
    assert np.allclose(pos, ch.vertices, atol=1e-6) and np.array_equal(idx, ch.faces)
    assert np.allclose(w4.sum(axis=1), 1.0, atol=1e-5) and j4.max() < len(ch.rig)
    status, _, body = run(_get(url + "api/character/nobody"))
    assert status == 404 and "nobody" in body
    status, ctype, _ = run(_get(url))
    assert status == 200 and ctype.startswith("text/html")
    assert run(_get(url + "static/../gateway.py"))[0] == 404


def test_canvas_stroke_moves_only_its_region(studio, default_character):
    server, gw, url, _ = studio
    with Client(server.endpoints, timeout=10.0) as c:
        sub = c.subscribe("default")
        rest = default_character.rig.rest_positions.astype("<f4")

        async def go():
            async with Page(url) as page:
                last = await draw(page, stroke_messages("brow_l"))
                sample = await page.next("sample", source=page.hello["source"], phase="up")
                assert sample["canvas"] == "brow_l" and "layout_x" in sample
                state = await page.state("default", lambda s: s["regions"]["brow_l"]["surface"] == "canvas")
                return last, state
        last, state = run(go())
        after = wait_seq(sub, "default", last["seq"])
        moved = np.flatnonzero(np.any(after != rest, axis=1))
        brow = default_character.region_joint_indices("brow_l")
        assert len(moved) and set(moved) <= set(brow.tolist())
        assert state["state"]["regions"]["brow_l"]["surface"] == "canvas"
        assert len(state["state"]["world_edit_points"]["brow_l"]) >= 2
        sub.close()


def test_malformed_messages_keep_the_connection_and_server(studio):
    server, gw, url, _ = studio

    async def go():
        async with Page(url) as page:
            bad = ["not json", "[1, 2]", json.dumps({"type": "teleport", "id": 1}),
                   json.dumps({"type": "pointer", "id": 2, "pointerId": 1}),
                   json.dumps({"type": "pointer", "id": 3, "event": "pointerdown", "timeStamp": "soon",
                               "canvas": "brow_l", "x": 0.1, "y": 0.2}),
                   json.dumps({"type": "command", "id": 4, "command": "explode"}),
                   json.dumps({"type": "command", "id": 5, "command": "set_displacement", "region": "brow_l",
                               "d": [1, "x", 0]}),
                   json.dumps({"type": "command", "id": 6, "command": "clear_region", "region": "nowhere"}),
                   json.dumps({"type": "request", "id": 7, "op": "load_state", "state": {}}),
                   json.dumps({"type": "request", "id": 8, "op": "state", "character": "nobody"})]
            for b in bad:
                await page.send(b)
            errors = [await page.next("error") for _ in range(2)]
            assert [e["id"] for e in errors] == [None, None] and all(e["message"] for e in errors)
            fields = {i: await page.reply(i) for i in range(1, 9)}
            assert fields[1]["field"] == "type" and fields[2]["field"] == "event"
            assert fields[3]["field"] == "timeStamp" and fields[4]["field"] == "command"
            assert fields[5]["field"] == "d[1]"
            assert fields[6]["type"] == "error" and "nowhere" in fields[6]["message"]  # refused by the core
            assert fields[7]["field"] == "op"
            assert fields[8] == {"type": "reply", "id": 8, "ok": False, "error": fields[8]["error"]}
            await page.send({"type": "ping", "id": "still-there", "t": 42})
            assert await page.reply("still-there") == {"type": "pong", "id": "still-there", "t": 42}
    run(go())
    assert server.proc.poll() is None
    with Client(server.endpoints) as c:
        assert c.status()["ok"]
