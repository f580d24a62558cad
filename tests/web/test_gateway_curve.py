"""The studio gateway in front of a CURVE server: real handshakes, real HTTP and WebSockets.

One server uses CURVE (``--curve-secret``, only ``alice`` authorised) and serves the studio
in-process (``--http``: its gateway gets a key pair made in memory). The page, played by
aiohttp's WebSocket client, draws a canvas stroke and gets its pose back through that
gateway, through a separate ``Gateway`` holding alice's keys, and through ``sketchx studio
--server`` as its own process; mallory's key gets a clear refusal at once, never a hang.
"""
from __future__ import annotations

import asyncio
import json
import subprocess
import sys

import aiohttp
import numpy as np
import pytest

from service.client import Client, LocalServer
from service.curve import ClientKeys
from service.web.gateway import Gateway

from ..service.server_helpers import finish, start, wait_file, wait_until
from .gateway_helpers import Page, stroke_messages

REFUSED = "refused this client's CURVE key"


@pytest.fixture(scope="module")
def server(curve_keys):
    with LocalServer("--character", "default", "--curve-secret", curve_keys / "server.key_secret",
                     "--curve-clients", curve_keys / "clients", "--http", "127.0.0.1:0") as s:
        yield s


def _keys(curve_keys, who):
    return ClientKeys.load(curve_keys / "server.key", curve_keys / f"{who}.key_secret")


def _draw_and_get_pose(url, canvas, t0_ms, default_character):
    """Draw one canvas stroke on the page at ``url``; the pose the page then receives (the
    one the stroke's last event produced, or newer) and its joint positions."""
    async def go():
        async with Page(url) as page:
            msgs = stroke_messages(canvas, t0_ms=t0_ms)
            await page.send({"type": "command", "character": "default", "command": "reset", "id": "reset"})
            assert (await page.reply("reset"))["type"] == "ack"
            for m in msgs:
                await page.send(m)
            last = await page.reply(msgs[-1]["id"])
            assert last["type"] == "ack", last
            return await page._find(lambda m: m.get("type") == "pose" and m["seq"] >= last["seq"], 20.0,
                                    "the stroke's pose")
    pose = asyncio.run(go())
    positions = np.asarray(pose["positions"], "<f4").reshape(-1, 3)
    rest = default_character.rig.rest_positions.astype("<f4")
    moved = set(np.flatnonzero(np.any(positions != rest, axis=1)).tolist())
    assert moved and moved <= set(default_character.region_joint_indices(canvas).tolist()), moved
    return pose


def test_serve_http_with_curve_serves_the_page_through_its_own_key(server, curve_keys, default_character):
    """``serve --http`` with CURVE: the in-process gateway's key is authorised by the server
    itself; the stroke reaches the server (alice's subscriber sees the same pose)."""
    url = server.ready["http"]
    with Client(server.endpoints, timeout=10.0, curve=_keys(curve_keys, "alice")) as c:
        assert c.status()["curve"] is True
        sub = c.subscribe("default")
        pose = _draw_and_get_pose(url, "brow_l", 1000.0, default_character)
        while sub.tracks["default"].seq < pose["seq"]:
            assert sub.recv(timeout=20.0) is not None
        np.testing.assert_array_equal(sub.positions("default").reshape(-1), np.asarray(pose["positions"], "<f4"))
        sub.close()


def test_a_gateway_with_an_authorised_key(server, curve_keys, default_character):
    gw = Gateway(server.endpoints, port=0, curve=_keys(curve_keys, "alice"))
    url = gw.start()
    try:
        _draw_and_get_pose(url, "brow_r", 5000.0, default_character)
    finally:
        gw.stop()


def test_a_gateway_with_an_unauthorised_key_says_so_at_once(server, curve_keys):
    """The answers name the refusal (only a seen refusal says so: a 60 s request timeout
    running out would say "no reply")."""
    gw = Gateway(server.endpoints, port=0, curve=_keys(curve_keys, "mallory"), timeout=60.0)
    url = gw.start()
    try:
        async def go():
            async with aiohttp.ClientSession() as s:
                async with s.get(url + "api/session") as r:
                    status, body = r.status, await r.json()
                async with s.ws_connect(url + "ws") as ws:
                    return status, body, await ws.receive_json(timeout=30)
        status, body, first = asyncio.run(go())
        assert status == 503 and REFUSED in body["error"], body
        assert first["type"] == "error" and REFUSED in first["message"], first
    finally:
        gw.stop()


def _ready_file(server, tmp_path):
    """The server's ready line as the file ``sketchx serve --ready-file`` writes."""
    path = tmp_path / "server.json"
    path.write_text(json.dumps(server.ready) + "\n")
    return path


def test_studio_server_option_with_keys(server, curve_keys, default_character, tmp_path):
    """``sketchx studio --server READY --server-key --client-key``: the gateway alone, as its own
    process, in front of the running CURVE server."""
    studio_ready = tmp_path / "studio.json"
    proc = start([sys.executable, "-m", "sketchx", "studio", "--server", _ready_file(server, tmp_path),
                  "--http", "127.0.0.1:0", "--server-key", curve_keys / "server.key",
                  "--client-key", curve_keys / "alice.key_secret", "--ready-file", studio_ready])
    try:
        wait_file(studio_ready, proc)
        wait_until(lambda: studio_ready.read_text().endswith("\n"), timeout=30)  # written, not just created
        ready = json.loads(studio_ready.read_text())
        assert ready["characters"] == ["default"] and ready["curve"] is True
        _draw_and_get_pose(ready["http"], "cheek_l", 9000.0, default_character)
    finally:
        proc.terminate()
    rc, _, err = finish(proc)
    assert rc == 0, err
    assert f"sketchx studio: open {ready['http']} and draw" in err


def test_studio_server_option_errors_are_one_line(server, curve_keys, tmp_path):
    def studio(*args):
        r = subprocess.run([sys.executable, "-m", "sketchx", "studio", *map(str, args)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        return r.stderr
    assert "--record is an option of the server" in studio("--server", "tcp://127.0.0.1:1", "--record", "x.sxrec")
    assert "go with --server" in studio("--server-key", curve_keys / "server.key")
    assert REFUSED in studio("--server", _ready_file(server, tmp_path), "--http", "127.0.0.1:0",
                             "--server-key", curve_keys / "server.key",
                             "--client-key", curve_keys / "mallory.key_secret", "--timeout", "60")
