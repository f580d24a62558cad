"""Takes (recordings/takes.py): ``take_start`` / ``take_stop`` on a running ``sketchx serve``
record a named take that ``export --take`` and ``render --take`` play by name; and
``replay --publish --character C`` addresses its events to C."""
from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from characters.format import save_character
from characters.gltf_import import read_joint_tracks
from recordings.format import RecordingReader
from service.client import LocalServer
from service.errors import ServiceError
from sketchx.cli import main
from sketchx.demo_session import DEMO_SESSION, load_demo_events
from tests.service.server_helpers import push, wait_until


def test_a_take_recorded_on_the_server_exports_and_renders_by_name(tmp_path, capsys):
    takes = tmp_path / "takes"
    n = len(load_demo_events())
    before = time.time()
    with LocalServer("--character", "default", "--takes", takes) as server:
        client = server.client()
        with pytest.raises(ServiceError, match="take name"):
            client.request("take_start", name="../escape")
        started = client.request("take_start", name="shot-1")
        assert started["take"] == "shot-1" and started["path"] == str(takes / "shot-1.sxrec")
        assert push(server.endpoints, DEMO_SESSION) == n
        wait_until(lambda: client.status()["counters"].get("accepted", 0) == n)
        stopped = client.request("take_stop")
        assert (stopped["take"], stopped["path"]) == ("shot-1", str(takes / "shot-1.sxrec"))
        with pytest.raises(ServiceError, match="exists"):
            client.request("take_start", name="shot-1")
        client.close()
    reader = RecordingReader(takes / "shot-1.sxrec")
    meta = reader.header.meta
    assert meta["take"] == "shot-1" and before <= meta["started"] <= time.time()
    recorded = [ev for _, ev in reader.events()]
    assert [e.t for e in recorded] == [e["t"] for e in load_demo_events()]     # source times kept

    out, ref = tmp_path / "take.glb", tmp_path / "file.glb"
    assert main(["export", "--take", "shot-1", "--takes", str(takes), "--out", str(out)]) == 0
    assert main(["export", str(DEMO_SESSION), "--out", str(ref)]) == 0
    a, b = read_joint_tracks(out), read_joint_tracks(ref)
    assert len(a.times) > 100 and np.array_equal(a.times, b.times) and np.array_equal(a.positions, b.positions)
    assert main(["render", "default", "--take", "shot-1", "--takes", str(takes),
                 "--out", str(tmp_path / "take.png")]) == 0
    capsys.readouterr()
    assert main(["export", "--take", "nope", "--takes", str(takes), "--out", str(out)]) != 0
    assert "no take 'nope'" in capsys.readouterr().err


def test_replay_publish_addresses_the_events_to_the_character(tmp_path, default_character, capsys):
    """The issue's case: a server holding only the user's character took every event as
    ``unknown_character`` while the command said "published"."""
    manifest = save_character(dataclasses.replace(default_character, name="mine"), tmp_path / "mine")
    n = len(load_demo_events())
    with LocalServer("--character", manifest) as server:
        client = server.client()
        assert main(["replay", str(DEMO_SESSION), "--character", str(manifest),
                     "--publish", server.endpoints.events[0]]) == 0
        assert "as character 'mine'" in capsys.readouterr().err
        status = wait_until(lambda: (lambda s: s if s["counters"].get("accepted", 0) == n else None)(client.status()))
        assert status["rejected"] == {}
        client.close()


def test_a_take_recorded_in_the_studio_exports_by_name(tmp_path):
    """The studio's gateway passes take_start / take_stop on (its page's request messages,
    docs/studio.md); strokes drawn through it go into the take, which exports by name."""
    import asyncio
    from service.web.gateway import Gateway
    from tests.web.gateway_helpers import Page, stroke_messages
    takes = tmp_path / "takes"
    with LocalServer("--character", "default", "--takes", takes) as server:
        gw = Gateway(server.endpoints, port=0)
        url = gw.start()

        async def go():
            async with Page(url) as page:
                await page.send({"type": "request", "op": "take_start", "name": "studio-1", "id": "ts"})
                started = await page.reply("ts")
                for m in stroke_messages("jaw"):
                    await page.send(m)
                assert (await page.reply("p1-15"))["type"] == "ack"
                await page.send({"type": "request", "op": "take_stop", "id": "te"})
                return started, await page.reply("te")
        try:
            started, stopped = asyncio.run(go())
        finally:
            gw.stop()
    assert started["ok"] and started["take"] == "studio-1"
    assert stopped["ok"] and stopped["path"] == str(takes / "studio-1.sxrec")
    out = tmp_path / "studio-1.glb"
    assert main(["export", "--take", "studio-1", "--takes", str(takes), "--out", str(out)]) == 0
    tracks = read_joint_tracks(out)
    jaw = list(tracks.joint_names).index("jaw")
    assert np.linalg.norm(tracks.positions[-1, jaw] - tracks.positions[0, jaw]) > 1e-3
