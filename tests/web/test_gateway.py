"""The studio gateway against a real server: real ZeroMQ sockets, real HTTP and WebSockets.

The page is played by aiohttp's WebSocket client (``gateway_helpers.Page``); what the server
did is checked by a ZeroMQ subscriber of its pose socket, as any viewer sees it.
"""
from __future__ import annotations

import asyncio
import base64
import json
import sys

import aiohttp
import numpy as np
import pytest

from service.client import Client, LocalServer
from core.poses import side_of
from service.web.gateway import Gateway, parse_http

from .gateway_helpers import Page, stroke_messages


@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    """A server (default + twin) recording to a file, and a gateway in front of it."""
    rec = tmp_path_factory.mktemp("studio") / "session.sxrec"
    with LocalServer("--character", "default", "--character", "twin=default", "--record", rec,
                     "--allow-record", rec.parent) as server:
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
    # the side the page's Mirror L→R / R→L go by is the core's rule (core.poses.side_of)
    assert {r: e["side"] for r, e in d["regions"].items()} == {r.name: side_of(r.name) for r in ch.setup.regions}
    assert d["regions"]["brow_l"]["side"] == "left" and d["regions"]["jaw"]["side"] is None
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
                   json.dumps({"type": "request", "id": 8, "op": "state", "character": "nobody"}),
                   json.dumps({**stroke_messages("brow_l", character="nobody")[0], "id": 9})]
            for b in bad:
                await page.send(b)
            errors = [await page.next("error") for _ in range(2)]
            assert [e["id"] for e in errors] == [None, None] and all(e["message"] for e in errors)
            fields = {i: await page.reply(i) for i in range(1, 10)}
            assert fields[9]["field"] == "character" and "nobody" in fields[9]["message"]
            assert fields[1]["field"] == "type" and fields[2]["field"] == "event"
            assert fields[3]["field"] == "timeStamp" and fields[4]["field"] == "command"
            assert fields[5]["field"] == "d[1]"
            assert fields[6]["type"] == "error" and "nowhere" in fields[6]["message"]  # refused by the core
            assert fields[7]["field"] == "op"
            assert fields[8] == {"type": "reply", "id": 8, "ok": False, "error": fields[8]["error"]}
            await page.send({"type": "ping", "id": "still-there", "t": 42})
            assert await page.reply("still-there") == {"type": "pong", "id": "still-there", "t": 42}
        async with aiohttp.ClientSession() as s:      # another web site's page may not connect
            with pytest.raises(aiohttp.WSServerHandshakeError) as e:
                await s.ws_connect(url + "ws", headers={"Origin": "http://evil.example"})
            assert e.value.status == 403
            same = url.rstrip("/")
            async with s.ws_connect(url + "ws", headers={"Origin": same}) as ws:
                assert (await ws.receive_json(timeout=20))["type"] == "hello"
    run(go())
    assert server.proc.poll() is None
    with Client(server.endpoints) as c:
        assert c.status()["ok"]


def test_undo_restores_rest_exactly_and_redo_the_stroke(studio, default_character):
    server, gw, url, _ = studio
    rest = default_character.rig.rest_positions.astype("<f4")
    with Client(server.endpoints, timeout=10.0) as c:
        sub = c.subscribe("default")

        async def go():
            async with Page(url) as page:
                drawn = await draw(page, stroke_messages("lip_upper", bend=0.4))
                out = [drawn]
                for k, cmd in enumerate(["undo", "redo", "undo"]):
                    await page.send({"type": "command", "character": "default", "command": cmd, "id": k})
                    out.append(await page.reply(k))
                return out
        drawn, undo, redo, undo2 = run(go())
        stroke = wait_seq(sub, "default", drawn["seq"])
        assert not np.array_equal(stroke, rest)
        assert all(m["type"] == "ack" for m in (undo, redo, undo2)), (undo, redo, undo2)
        assert np.array_equal(wait_seq(sub, "default", undo["seq"]), rest)      # bit-equal float32
        assert np.array_equal(wait_seq(sub, "default", redo["seq"]), stroke)
        assert np.array_equal(wait_seq(sub, "default", undo2["seq"]), rest)
        sub.close()


def test_undo_with_nothing_to_undo_is_an_error_naming_it(tmp_path):
    with LocalServer("--character", "default") as server:
        gw = Gateway(server.endpoints, port=0)
        url = gw.start()
        try:
            async def go():
                async with Page(url) as page:
                    await page.send({"type": "command", "command": "undo", "id": "u"})
                    return await page.reply("u")
            err = run(go())
        finally:
            gw.stop()
    assert err["type"] == "error" and err["code"] == "rejected" and "nothing to undo" in err["message"]


def test_keys_animation_and_export_glb(studio, tmp_path):
    from characters.gltf_import import read_joint_tracks
    server, gw, url, _ = studio

    async def go():
        async with Page(url) as page:
            await page.send({"type": "command", "character": "twin", "command": "reset", "id": "r"})
            await page.reply("r")
            status, _, body = await _get(url + "api/export.glb?character=twin")
            assert status == 409 and "no keys" in body
            await page.send({"type": "command", "character": "twin", "command": "set_key", "time": 0.0, "id": "k0"})
            for m in stroke_messages("jaw", character="twin", t0_ms=5000.0):
                await page.send(m)
            await page.reply("p1-15")
            await page.send({"type": "command", "character": "twin", "command": "set_key", "time": 1.0, "id": "k1"})
            assert (await page.reply("k1"))["type"] == "ack"
            await page.send({"type": "request", "op": "list_poses", "character": "twin", "id": "lp"})
            listed = await page.reply("lp")
            assert listed["ok"] and listed["keys"] == [0.0, 1.0]
        anim = json.loads((await _get(url + "api/animation/twin?fps=10"))[2])
        glb = await _get(url + "api/export.glb?character=twin&fps=10", as_bytes=True)
        bad = await _get(url + "api/animation/twin?fps=-1")
        poses = json.loads((await _get(url + "api/poses?character=twin"))[2])
        return anim, glb, bad, poses
    anim, (status, ctype, data), bad, poses = run(go())
    assert anim["fps"] == 10 and anim["keys"] == [0.0, 1.0] and len(anim["times"]) == 11
    frames = np.array(anim["positions"]).reshape(11, -1, 3)
    assert not np.allclose(frames[0], frames[-1])
    assert status == 200 and ctype == "model/gltf-binary" and data[:4] == b"glTF"
    path = tmp_path / "twin.glb"
    path.write_bytes(data)
    tracks = read_joint_tracks(path)
    assert len(tracks.times) == 11
    assert np.allclose(tracks.positions[-1], frames[-1], atol=1e-5)
    assert bad[0] == 400 and "fps" in bad[2]
    assert poses == {"character": "twin", "poses": [], "keys": [0.0, 1.0]}


def test_export_glb_is_in_metres_for_a_character_in_other_units(default_character, tmp_path):
    """glTF lengths are metres: the studio's export of a character whose unit is 2.5 cm holds
    the animation's positions (character units, as on the wire) times 0.025."""
    import dataclasses

    from characters.format import save_character
    from characters.gltf_import import read_joint_tracks
    scaled = save_character(dataclasses.replace(default_character, metres_per_unit=0.025), tmp_path / "c")
    with LocalServer("--character", f"small={scaled}") as server:
        gw = Gateway(server.endpoints, port=0)
        url = gw.start()
        try:
            async def go():
                async with Page(url) as page:
                    await page.send({"type": "command", "character": "small", "command": "set_key", "time": 0.0,
                                     "id": "k0"})
                    await page.reply("k0")
                    await draw(page, stroke_messages("jaw", character="small"), reset=False)
                    await page.send({"type": "command", "character": "small", "command": "set_key", "time": 1.0,
                                     "id": "k1"})
                    assert (await page.reply("k1"))["type"] == "ack"
                anim = json.loads((await _get(url + "api/animation/small?fps=10"))[2])
                return anim, await _get(url + "api/export.glb?character=small&fps=10", as_bytes=True)
            anim, (status, _, data) = run(go())
        finally:
            gw.stop()
    assert status == 200
    (tmp_path / "small.glb").write_bytes(data)
    tracks = read_joint_tracks(tmp_path / "small.glb")
    frames = np.array(anim["positions"]).reshape(len(anim["times"]), -1, 3)
    assert np.abs(frames[-1] - frames[0]).max() > 1e-3                   # the jaw stroke moved joints
    assert np.allclose(tracks.positions, frames * 0.025, atol=1e-7)      # metres, not units


def test_browser_strokes_are_recorded_and_replay_to_the_same_poses(studio, tmp_path, default_character):
    from recordings.format import RecordingReader
    from recordings.replay import replay
    server, gw, url, session = studio
    rec = session.parent / "browser.sxrec"   # clients record inside --allow-record only
    with Client(server.endpoints, timeout=10.0) as c:
        sub = c.subscribe("default")
        c.record(True, str(rec))

        async def go():
            async with Page(url) as page:
                await draw(page, stroke_messages("brow_r", t0_ms=100.0))
                await page.send({"type": "command", "command": "undo", "id": "u"})
                await page.reply("u")
                for m in stroke_messages("nose", t0_ms=900.0, pointer=2, bend=-0.3, pointer_type="pen"):
                    await page.send(m)
                await page.send({"type": "command", "command": "mirror_region", "region": "brow_r", "id": "m"})
                return await page.reply("m"), page.hello["source"]
        last, source = run(go())
        live = wait_seq(sub, "default", last["seq"] or sub.tracks["default"].seq)
        c.record(False)
        sub.close()
    events = [e for _, e in RecordingReader(rec).events()]
    assert {e.source for e in events} == {source}
    assert sum(e.kind == "sample" for e in events) == 32
    assert [e.command for e in events if e.kind == "command"] == ["reset", "undo", "mirror_region"]
    finals = []
    for _ in range(2):
        poses = []
        replay(RecordingReader(rec).events(), default_character,
               on_pose=lambda seq, pose: poses.append(np.asarray(pose.positions, "<f4").tobytes()))
        finals.append(poses)
    assert finals[0] == finals[1]
    assert np.frombuffer(finals[0][-1], "<f4").reshape(-1, 3).tobytes() == live.tobytes()


def test_a_tablet_capture_replayed_into_the_server_shows_as_samples(studio, shared_assets, tmp_path):
    from sketchx.cli import main
    server, gw, url, _ = studio
    capture = tmp_path / "capture.sxrec"
    assert main(["recording", "import", str(shared_assets / "tablets/evemu/Wacom-Intuos4-6x9.stylus-drag.events"),
                 "--out", str(capture), "--character", "default"]) == 0
    from recordings.format import RecordingReader
    sent = [e for _, e in RecordingReader(capture).events()]
    tablet = {e.source for e in sent}
    downs = sum(e.kind == "sample" and e.phase == "down" for e in sent)
    assert downs >= 1

    async def go():
        async with Page(url) as page:
            await page.send({"type": "command", "command": "reset", "id": "r"})
            await page.reply("r")
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "sketchx.cli", "replay", str(capture), "--publish", server.endpoints.events[0])
            assert await proc.wait() == 0
            ups = []
            while len(ups) < downs:
                ups.append(await page.next("sample", phase="up"))
            return [m for m in page.messages if m.get("type") == "sample"]
    samples = run(go())
    assert {m["source"] for m in samples} <= tablet and samples
    assert all(m["surface"] == "canvas" and m["canvas"] and "layout_x" in m for m in samples)
    assert all(0.0 <= m["layout_x"] <= 1.0 for m in samples if m["phase"] == "down")


def test_mesh_stroke_from_a_camera_moves_one_region(studio, default_character):
    """The page sends pixels and its camera (three.js's column-major matrices); the server
    casts the rays (docs/events.md camera form)."""
    from core import camera
    server, gw, url, _ = studio
    ch = default_character
    nose = ch.rig.rest_positions[ch.region_joint_indices("nose")]
    centre = nose.mean(axis=0)
    view = camera.look_at(centre + [0.0, 0.0, 0.5], centre)
    proj = camera.perspective(30.0, 4 / 3, 0.05, 10.0)
    vp = [0, 0, 800, 600]

    def pixel(p):
        c = proj @ view @ np.append(p, 1.0)
        ndc = c[:3] / c[3]
        return (ndc[0] + 1) / 2 * vp[2], (1 - ndc[1]) / 2 * vp[3]

    cam = {"view": view.T.reshape(-1).tolist(), "projection": proj.T.reshape(-1).tolist(), "viewport": vp}
    a, b = nose[0] + [-0.004, 0.003, 0.0], nose[-1] + [0.004, 0.003, 0.0]
    msgs = []
    for i in range(12):
        px, py = pixel(a + (b - a) * i / 11)
        event = "pointerdown" if i == 0 else "pointerup" if i == 11 else "pointermove"
        msgs.append({"type": "pointer", "event": event, "pointerId": 7, "pointerType": "touch",
                     "timeStamp": 20000.0 + 16 * i, "surface": "mesh", "px": px, "py": py,
                     "character": "default", "id": f"m{i}", **({"camera": cam} if i == 0 else {})})
    rest = ch.rig.rest_positions.astype("<f4")
    with Client(server.endpoints, timeout=10.0) as c:
        sub = c.subscribe("default")

        async def go():
            async with Page(url) as page:
                last = await draw(page, msgs)
                state = await page.state("default", lambda s: any(e["surface"] == "mesh"
                                                                  for e in s["regions"].values()))
                sample = await page.next("sample", surface="mesh", phase="down")
                return last, state, sample
        last, state, sample = run(go())
        after = wait_seq(sub, "default", last["seq"])
        sub.close()
    drawn = [name for name, e in state["state"]["regions"].items() if e["surface"] == "mesh"]
    assert len(drawn) == 1
    moved = set(np.flatnonzero(np.any(after != rest, axis=1)).tolist())
    assert moved and moved <= set(ch.region_joint_indices(drawn[0]).tolist())
    assert len(state["state"]["world_edit_points"][drawn[0]]) >= 2
    assert len(sample["origin"]) == 3 and len(sample["direction"]) == 3


def test_billboard_placed_and_drawn_on(studio, default_character):
    server, gw, url, _ = studio
    ch = default_character
    nose = ch.rig.rest_positions[ch.region_joint_indices("nose")]
    point = (nose.mean(axis=0) + [0.0, 0.0, 0.02]).tolist()
    msgs = []
    for i in range(10):
        target = np.array(point) + [-0.01 + 0.002 * i, 0.004 * np.sin(np.pi * i / 9), 0.0]
        origin = target + [0.0, 0.0, 0.4]
        event = "pointerdown" if i == 0 else "pointerup" if i == 9 else "pointermove"
        msgs.append({"type": "pointer", "event": event, "pointerId": 3, "pointerType": "pen",
                     "timeStamp": 30000.0 + 16 * i, "surface": "billboard", "region": "nose",
                     "origin": origin.tolist(), "direction": [0.0, 0.0, -1.0], "character": "default",
                     "id": f"b{i}"})

    async def go():
        async with Page(url) as page:
            await page.send({"type": "command", "command": "reset", "id": "r"})
            await page.reply("r")
            await page.send({"type": "command", "command": "set_billboard", "region": "nose", "point": point,
                             "normal": [0.0, 0.0, 1.0], "id": "bb"})
            assert (await page.reply("bb"))["type"] == "ack"
            placed = await page.state("default", lambda s: "nose" in s["billboards"])
            last = await draw(page, msgs, reset=False)
            drawn = await page.state("default", lambda s: s["regions"]["nose"]["surface"] == "billboard")
            return placed, last, drawn
    placed, last, drawn = run(go())
    bb = placed["state"]["billboards"]["nose"]
    assert np.allclose(bb["point"], point) and np.allclose(bb["normal"], [0, 0, 1])
    assert len(bb["size"]) == 2 and min(bb["size"]) > 0
    assert last["seq"] is not None
    assert len(drawn["state"]["world_edit_points"]["nose"]) >= 2


def test_a_pose_saved_on_one_character_loaded_on_another_and_mirrored(studio, default_character):
    server, gw, url, _ = studio
    with Client(server.endpoints, timeout=10.0) as c:
        sub = c.subscribe(["default", "twin"])

        async def go():
            async with Page(url) as page:
                await page.send({"type": "command", "character": "twin", "command": "reset", "id": "rt"})
                await page.reply("rt")
                drawn = await draw(page, stroke_messages("brow_l", t0_ms=40000.0))
                await page.send({"type": "command", "command": "save_pose", "name": "left", "id": "s"})
                await page.reply("s")
                await page.send({"type": "command", "character": "twin", "command": "load_pose", "name": "left",
                                 "from": "default", "id": "l"})
                loaded = await page.reply("l")
                await page.send({"type": "command", "character": "twin", "command": "load_pose", "name": "nope",
                                 "from": "default", "id": "n"})
                missing = await page.reply("n")
                await page.send({"type": "command", "command": "mirror_pose", "id": "mp"})
                mirrored = await page.reply("mp")
                return drawn, loaded, missing, mirrored
        drawn, loaded, missing, mirrored = run(go())
        assert loaded["type"] == "ack" and mirrored["type"] == "ack", (loaded, mirrored)
        posed = wait_seq(sub, "default", drawn["seq"])
        assert np.array_equal(wait_seq(sub, "twin", loaded["seq"]), posed)      # the same head: the same pose
        assert missing["type"] == "error" and missing["field"] == "from" and "nope" in missing["message"]
        after = wait_seq(sub, "default", mirrored["seq"])
        sub.close()
    ch = default_character
    rest = ch.rig.rest_positions.astype("<f4")
    left, right = ch.region_joint_indices("brow_l"), ch.region_joint_indices("brow_r")
    assert np.array_equal(after[left], rest[left]) and not np.array_equal(after[right], rest[right])


def test_a_gateway_whose_server_is_gone_answers_with_errors():
    with LocalServer("--character", "default") as server:
        endpoints = server.endpoints
    gw = Gateway(endpoints, port=0, timeout=0.5)     # the server is gone: do not wait 5 s per request
    url = gw.start()
    try:
        status, ctype, body = run(_get(url + "api/session"))
        assert status == 503 and ctype.startswith("application/json") and "no reply" in json.loads(body)["error"]

        async def go():
            async with aiohttp.ClientSession() as s:
                async with s.ws_connect(url + "ws") as ws:
                    return await ws.receive_json(timeout=20)
        first = run(go())               # no hello: an error saying the server did not answer
        assert first["type"] == "error" and "did not answer" in first["message"]
    finally:
        gw.stop()


def test_a_follower_gets_its_state_with_its_leaders(studio):
    server, gw, url, _ = studio

    async def go():
        async with Page(url) as page:
            await page.send({"type": "request", "op": "follow", "character": "twin", "leader": "default", "id": "f"})
            assert (await page.reply("f"))["leader"] == "default"
            try:
                await page.send({"type": "command", "character": "twin", "command": "reset", "id": "rt"})
                await page.reply("rt")
                await draw(page, stroke_messages("cheek_l", t0_ms=60000.0))
                return await page.state("twin", lambda s: s["regions"]["cheek_l"]["surface"] == "canvas")
            finally:
                await page.send({"type": "request", "op": "follow", "character": "twin", "leader": None, "id": "u"})
                assert (await page.reply("u"))["leader"] is None
    state = run(go())
    assert len(state["state"]["world_edit_points"]["cheek_l"]) >= 2
