"""The studio page in a real browser: Playwright (PyPI) driving Debian's chromium against a real
posing server (``sketchx serve`` child process) and the studio gateway (in-process, the
contract's entry point), with a ZeroMQ subscriber (``service.client``) checking what every
other viewer sees.

One browser and one server for the module; each test starts from the rest pose. Screenshots of
the steps go to ``out/screenshots/`` (test artefacts, not committed). The pen-tablet test
replays a real evdev capture of a Wacom Intuos4 (``../shared/assets/tablets/evemu``, MIT,
Red Hat evemu-devices) into the same server with ``sketchx replay --publish``.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest


ROOT = Path(__file__).resolve().parents[2]
SHOTS = ROOT / "out" / "screenshots"
STATIC = ROOT / "service" / "web" / "static"

pytest.importorskip("playwright.sync_api", reason="PyPI playwright missing: pip install -e '.[test]'")


# ---------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def studio(tmp_path_factory):
    """A posing server with the default character (a second one, ``second``, is loaded by the
    test that needs it, late in the module) and the gateway in front of it; its takes go to a
    folder of the module's own."""
    from service.client import Client, LocalServer
    from service.web.gateway import Gateway
    takes = tmp_path_factory.mktemp("takes")
    with LocalServer("--character", "default", "--takes", takes, cwd=str(ROOT)) as srv:
        gw = Gateway(srv.endpoints, host="127.0.0.1", port=0, static_dir=STATIC)
        url = gw.start()
        client = Client(srv.endpoints, timeout=10.0)
        try:
            yield {"url": url, "server": srv, "client": client, "endpoints": srv.endpoints, "takes": takes}
        finally:
            client.close()
            gw.stop()


def open_page(browser, url, **context):
    ctx = browser.new_context(viewport={"width": 1280, "height": 800}, **context)
    page = ctx.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_selector("html[data-ready=true]", timeout=30000)
    page.errors = errors
    return page


@pytest.fixture(scope="module")
def page(browser, studio):
    p = open_page(browser, studio["url"])
    yield p
    assert not p.errors, p.errors
    p.context.close()


@pytest.fixture()
def rest(studio, page):
    """Every character back to rest (and the page showing it); the rest positions."""
    c = studio["client"]
    out = {}
    for name in c.status()["characters"]:
        c.command("reset", character=name, source="test-reset", t=time.monotonic())
        out[name] = c.snapshot(name).positions.copy()
    page.evaluate("() => { for (const s of ['default']) window.sketchx.studio.select(s); }")
    wait_for(page, "(r) => window.sketchx.joints('default').every((v, i) => Math.abs(v - r[i]) < 1e-7)",
             out["default"].reshape(-1).tolist())
    if page.evaluate("() => window.sketchx.studio.view.billboardMode"):
        page.click('[data-action="billboard"]')
    page.click('[data-action="view-front"]')
    return out


@pytest.fixture()
def sub(studio):
    s = studio["client"].subscribe(["default"])
    yield s
    s.close()


# ---------------------------------------------------------------------------- helpers
def shot(page, name, settled=True):
    """A screenshot of what a user sees: once nothing has moved for a moment the page draws one
    frame at full quality (view3d.js REFINE_MS), and a settled shot waits for it (the shot of
    a playing animation does not: it never settles)."""
    SHOTS.mkdir(parents=True, exist_ok=True)
    if settled:
        wait_for(page, "() => window.sketchx.studio.view.refineAt === null", timeout=5000)
    page.wait_for_timeout(150)
    page.screenshot(path=str(SHOTS / f"{name}.png"))


def wait_for(page, js, arg=None, timeout=15000):
    page.wait_for_function(js, arg=arg, timeout=timeout)


def box_point(box, u, v):
    """Client coordinates of (u, v) in an element box, u right, v UP (canvas coordinates)."""
    return box["x"] + u * box["width"], box["y"] + (1 - v) * box["height"]


def drag(page, points, steps_between=1, hold=0):
    """Press at points[0] (resting ``hold`` ms: a rest on an edit point grabs it), move through
    the others, lift."""
    page.mouse.move(*points[0])
    page.mouse.down()
    if hold:
        page.wait_for_timeout(hold)
    for p in points[1:]:
        page.mouse.move(*p, steps=steps_between)
    page.mouse.up()


def arc(box, u0, u1, v, bulge, n=14):
    return [box_point(box, u0 + (u1 - u0) * i / (n - 1), v + bulge * math.sin(math.pi * i / (n - 1))) for i in range(n)]


def latest(sub, character, timeout=10.0, until=None):
    """Read pose frames of ``character`` until ``until(positions)`` holds (or the stream stays
    quiet for a moment when no condition is given); returns (positions, changed regions seen)."""
    deadline = time.monotonic() + timeout
    pos, changed = None, set()
    while time.monotonic() < deadline:
        f = sub.recv(timeout=0.35 if until is None else 1.0)
        if f is None:
            if until is None and pos is not None:
                break
            continue
        if getattr(f, "type", None) != "pose" or f.character != character:
            continue
        pos = np.asarray(f.positions, dtype=np.float32).copy()
        changed |= set(f.changed)
        if until is not None and until(pos):
            return pos, changed
    if until is not None:
        raise AssertionError(f"no pose of {character} met the condition within {timeout} s (last {pos})")
    return pos, changed


def joint_index(page, name):
    return page.evaluate("(n) => window.sketchx.studio.character.joints.indexOf(n)", name)


def region_joints(page, region, character="default"):
    return page.evaluate("([c, r]) => window.sketchx.studio.characters.get(c).regions[r].joints", [character, region])


def moved(pos, rest_pos):
    return np.flatnonzero(np.any(pos != rest_pos, axis=1))


# ---------------------------------------------------------------------------- tests
def test_page_contract_and_webgl(page, rest):
    """The DOM contract of docs/studio.md; WebGL2 draws the shaded head."""
    from characters import load_character
    ch = load_character("default")
    for c in ch.setup.canvases:
        assert page.locator(f'[data-canvas="{c.name}"]').count() == 1, c.name
    assert page.locator('[data-view="face"]').count() == 1
    for action in ("undo", "redo", "save-pose", "set-key", "play", "export", "clear-region"):
        assert page.locator(f'button[data-action="{action}"]').count() == 1, action
    for s in ("d-x", "d-y", "d-z"):
        assert page.locator(f'[data-slider="{s}"]').count() == 1, s
    assert page.evaluate("() => getComputedStyle(document.querySelector('[data-view=face]')).touchAction") == "none"
    assert page.evaluate("() => getComputedStyle(document.querySelector('[data-canvas=brow_l]')).touchAction") == "none"
    # The head is drawn: the middle of the first viewport is shaded skin, the corner background.
    px = page.evaluate("""() => {
        const c = document.querySelector('[data-view=face]');
        const g = window.sketchx.snapshot(), x = g.getContext('2d');
        const [vx, vy, vw, vh] = window.sketchx.studio.view.viewport('default').map((v) => v * c.width / c.clientWidth);
        const at = (u, v) => Array.from(x.getImageData(Math.floor(vx + u * vw), Math.floor(vy + v * vh), 1, 1).data);
        return {centre: at(0.5, 0.45), corner: at(0.02, 0.02)};
    }""")
    assert px["centre"][0] > px["corner"][0] + 60, px
    shot(page, "01-ready")


def level_sheet(page, character, name, inside_share):
    """Each level of detail of ``character``, drawn at full size from the front: it covers the
    whole mesh's skin pixels within 1 %, shows the dark inside on at most ``inside_share`` of
    them more than the whole mesh does, and shades the pixels both cover alike; the levels side
    by side in ``out/screenshots/NAME.png``."""
    import base64
    import io

    from PIL import Image
    got = page.evaluate("""(name) => {
        const V = window.sketchx.studio.view, R = V.renderer, n = R.meshes.get(name).lods.length, out = [];
        let base = null;
        for (let lod = 0; lod < n; lod++) {
            const c = V.snapshot(false, lod), g = c.getContext('2d');
            const [vx, vy, vw, vh] = V.viewport(name).map((v) => Math.round(v * c.width / R.canvas.clientWidth));
            const px = g.getImageData(vx, vy, vw, vh).data;
            let skin = 0, inside = 0, diff = 0, both = 0;
            const isSkin = (d, i) => d[i] > 90 && d[i] > d[i + 2] + 20;
            for (let i = 0; i < px.length; i += 4) {
                if (isSkin(px, i)) skin++;
                else if (px[i] > 40 && px[i] < 90 && px[i + 1] < 35) inside++;
                if (base && isSkin(px, i) && isSkin(base, i)) { both++; diff += Math.abs(px[i] - base[i]) + Math.abs(px[i + 1] - base[i + 1]); }
            }
            if (!base) base = px;
            out.push({ lod, triangles: R.meshes.get(name).lods[lod].count / 3, skin, inside, diff: both ? diff / both / 2 : 0,
                       png: c.toDataURL() });
        }
        return out;
    }""", character)
    full = got[0]
    assert len(got) > 1 and full["skin"] > 10000, full
    for lv in got[1:]:
        assert abs(lv["skin"] - full["skin"]) < 0.01 * full["skin"], (lv["lod"], lv["skin"], full["skin"])
        assert lv["inside"] <= full["inside"] + inside_share * full["skin"], (lv["lod"], lv["inside"], full["inside"])
        assert lv["diff"] < 8, (lv["lod"], lv["diff"])          # mean |red| + |green| difference / 2, of 255
    ims = [Image.open(io.BytesIO(base64.b64decode(g["png"].split(",")[1]))).convert("RGB") for g in got]
    w, h = ims[0].size
    sheet = Image.new("RGB", (w * len(ims), h))
    for i, im in enumerate(ims):
        sheet.paste(im, (i * w, 0))
    SHOTS.mkdir(parents=True, exist_ok=True)
    sheet.save(SHOTS / f"{name}.png")


def test_reduced_levels_look_like_the_face_and_the_layout_stays_sharp(page, rest):
    """While a stroke is drawn the 3D view may draw a reduced level of detail and fewer pixels
    (``Renderer.calibrate``). Each level (``service/web/mesh_lod.py``), drawn at full size from
    the front, covers the whole mesh's pixels (no crack: neither the background nor the dark
    inside shows through the skin) and shades them alike; the canvas layout is its own canvas
    at the full device resolution whatever the 3D render scale (its hint text stays sharp).
    The levels side by side: ``out/screenshots/01b-levels-of-detail.png``."""
    level_sheet(page, "default", "01b-levels-of-detail", inside_share=0.0005)
    # The layout: its own canvas, at the device resolution, beside (not under) the 3D view's.
    sharp = page.evaluate("""() => {
        const R = window.sketchx.studio.view.renderer, L = document.querySelector('.layout-overlay');
        const scale = R.scale; R.scale = 0.5; window.sketchx.studio.view.draw(true); const drawn = R.canvas.width;
        R.scale = scale; window.sketchx.studio.view.dirty = true;
        const dpr = window.devicePixelRatio || 1, gl = R.canvas.getBoundingClientRect(), lr = L.getBoundingClientRect();
        return { shown: getComputedStyle(L).display !== 'none', w: L.width, cssW: Math.round(L.clientWidth * dpr),
                 h: L.height, cssH: Math.round(L.clientHeight * dpr), glRight: gl.right, layoutLeft: lr.left,
                 drawn, glCss: Math.round(R.canvas.clientWidth * dpr) };
    }""")
    assert sharp["shown"] and sharp["w"] == sharp["cssW"] and sharp["h"] == sharp["cssH"], sharp
    assert sharp["glRight"] <= sharp["layoutLeft"] + 1, sharp
    assert sharp["drawn"] < sharp["glCss"], sharp               # the 3D view was at half size


def test_canvas_stroke_poses_only_its_region(page, rest, sub):
    """Draw in [data-canvas=brow_l]: a ZeroMQ subscriber sees only brow_l's joints move; the
    curve reaches the page (state) and the page measured pointer -> drawn latencies; Clear
    region puts brow_l back to rest."""
    r0 = rest["default"]
    brow = set(region_joints(page, "brow_l"))
    box = page.locator('[data-canvas="brow_l"]').bounding_box()
    drag(page, arc(box, 0.1, 0.9, 0.6, 0.3))
    pos, changed = latest(sub, "default")
    assert changed == {"brow_l"}
    assert set(moved(pos, r0)) == brow
    assert pos[joint_index(page, "brow_l_mid"), 1] > r0[joint_index(page, "brow_l_mid"), 1]
    # The curve stays visible: the state reached the page with brow_l's canvas curve.
    wait_for(page, "() => window.sketchx.state()?.regions?.brow_l?.surface === 'canvas'")
    shot(page, "02-brow-stroke")
    assert page.evaluate("() => window.sketchx.latency.length") > 0
    # Clear region (the region the stroke selected): brow_l back to rest, its curve forgotten.
    assert page.evaluate("() => window.sketchx.selected().region") == "brow_l"
    page.click('[data-action="clear-region"]')
    latest(sub, "default", until=lambda p: not np.any(p != r0))
    wait_for(page, "() => window.sketchx.state().regions.brow_l.surface === null")


def needs_command(name):
    from core.events import COMMANDS
    assert name in COMMANDS, f"the page sends {name!r}: the core must have that command"


def test_undo_redo_buttons_and_keys_restore_the_pose_exactly(page, rest, sub):
    """Undo (button) and Ctrl+Z give the rest pose exactly (bit-equal); Redo and
    Ctrl+Shift+Z bring the stroke back."""
    needs_command("undo")
    r0 = rest["default"]
    brow = set(region_joints(page, "brow_l"))
    box = page.locator('[data-canvas="brow_l"]').bounding_box()
    drag(page, arc(box, 0.1, 0.9, 0.6, 0.3))
    latest(sub, "default", until=lambda p: set(moved(p, r0)) == brow)
    page.click('[data-action="undo"]')
    pos, _ = latest(sub, "default", until=lambda p: not np.any(p != r0))
    assert np.array_equal(pos, r0)
    page.click('[data-action="redo"]')
    latest(sub, "default", until=lambda p: set(moved(p, r0)) == brow)
    page.locator('[data-view="face"]').hover()
    page.keyboard.press("Control+z")
    pos, _ = latest(sub, "default", until=lambda p: not np.any(p != r0))
    assert np.array_equal(pos, r0)
    page.keyboard.press("Control+Shift+z")
    latest(sub, "default", until=lambda p: set(moved(p, r0)) == brow)


def face_box(page, character="default"):
    """A character's viewport inside [data-view=face] (client coordinates)."""
    b = page.locator('[data-view="face"]').bounding_box()
    x, y, w, h = page.evaluate("(c) => window.sketchx.studio.view.viewport(c)", character)
    return {"x": b["x"] + x, "y": b["y"] + y, "width": w, "height": h}


def screen_of(page, character, joint):
    return page.evaluate("([c, j]) => { const ch = window.sketchx.studio.characters.get(c);"
                         " return window.sketchx.screenOf(c, ch.joint(ch.joints.indexOf(j))); }", [character, joint])


def test_mesh_strokes_from_two_viewpoints(page, rest, sub):
    """Drag across the face view: mesh strokes (camera form; the server casts the rays) move
    the joints of the region under the stroke, from the front and after orbiting."""
    r0 = rest["default"]
    x0, y0 = screen_of(page, "default", "mouth_corner_r")
    x1, y1 = screen_of(page, "default", "mouth_corner_l")
    pts = [(x0 + (x1 - x0) * i / 19, y0 + (y1 - y0) * i / 19 - 25 * math.sin(math.pi * i / 19) - 6) for i in range(20)]
    drag(page, pts)
    pos, changed = latest(sub, "default")
    assert "mouth_corners" in changed, changed
    assert set(moved(pos, r0)) <= set(region_joints(page, "mouth_corners"))
    wait_for(page, "() => window.sketchx.state()?.regions?.mouth_corners?.surface === 'mesh'")
    shot(page, "03-mesh-front")
    # Orbit with the right button, then draw on the (now oblique) brow.
    fb = face_box(page)
    cx, cy = fb["x"] + fb["width"] * 0.5, fb["y"] + fb["height"] * 0.8
    page.mouse.move(cx, cy)
    page.mouse.down(button="right")
    page.mouse.move(cx + 60, cy, steps=5)
    page.mouse.up(button="right")
    assert page.evaluate("() => window.sketchx.studio.view.cameras.get('default').yaw") < -0.2
    ax, ay = screen_of(page, "default", "brow_r_outer")
    bx, by = screen_of(page, "default", "brow_r_inner")
    drag(page, [(ax + (bx - ax) * i / 15, ay + (by - ay) * i / 15 - 8 * math.sin(math.pi * i / 15) - 4) for i in range(16)])
    pos, changed = latest(sub, "default")
    assert "brow_r" in changed, changed
    shot(page, "04-mesh-orbited")


def test_billboard_pulls_the_nose(page, rest, sub):
    """Billboard mode (§4.2.2) from the side: a stroke on a plane through the nose facing the
    viewer, then a second stroke further forward pulls the nose out; the billboard is drawn."""
    r0 = rest["default"]
    page.select_option('[data-field="region"]', "nose")
    page.click('[data-action="view-left"]')
    page.click('[data-action="billboard"]')
    tip = joint_index(page, "nose_tip")
    x, y = screen_of(page, "default", "nose_tip")
    drag(page, [(x, y - 30 + 60 * i / 15) for i in range(16)])
    latest(sub, "default")
    wait_for(page, "() => window.sketchx.state()?.regions?.nose?.surface === 'billboard'"
                   " && Object.keys(window.sketchx.state().billboards || {}).includes('nose')")
    # From the character's left, screen left is world +Z (forward): draw 40 px further left.
    drag(page, [(x - 25, y - 30 + 60 * i / 15) for i in range(16)])
    pos, _ = latest(sub, "default", until=lambda p: p[tip, 2] > r0[tip, 2] + 0.004)
    assert set(moved(pos, r0)) <= set(region_joints(page, "nose"))
    shot(page, "05-billboard-nose")


def test_drag_edit_points_canvas_and_3d_one_drag_one_undo(page, rest, sub):
    """Rest on an edit point of a canvas curve and drag it (move_edit_point), then one in the
    3D view (move_edit_point_world): the joint follows. Each drag, many commands, is one undo
    step; a stroke that starts on a dot and moves on at once draws (no grab)."""
    r0 = rest["default"]
    box = page.locator('[data-canvas="brow_l"]').bounding_box()
    drag(page, arc(box, 0.1, 0.9, 0.5, 0.0))
    after_stroke, _ = latest(sub, "default")
    wait_for(page, "() => window.sketchx.state()?.regions?.brow_l?.edit_points?.length === 3")
    eps = page.evaluate("() => window.sketchx.state().regions.brow_l.edit_points")
    u, v = eps[1]
    mid = joint_index(page, "brow_l_mid")
    before = latest_positions(page)[mid]
    acks = page.evaluate("() => window.sketchx.acks")
    drag(page, [box_point(box, u, v), box_point(box, u, v + 0.15), box_point(box, u, v + 0.35)], steps_between=3, hold=250)
    pos, _ = latest(sub, "default", until=lambda p: p[mid, 1] > before[1] + 0.002)
    wait_for(page, "() => window.sketchx.state().regions.brow_l.edit_points[1][1] > 0.75")
    assert page.evaluate("() => window.sketchx.acks") - acks >= 2       # a drag is many commands
    after_canvas_drag, _ = latest(sub, "default")
    shot(page, "06-edit-point-canvas")
    # In 3D: the world edit point of the outer brow joint, dragged 30 px up.
    outer = joint_index(page, "brow_l_outer")
    wait_for(page, "() => (window.sketchx.state().world_edit_points?.brow_l || []).length === 3")
    p3 = page.evaluate("() => window.sketchx.screenOf('default', window.sketchx.state().world_edit_points.brow_l[2])")
    y_before = after_canvas_drag[outer, 1]
    drag(page, [tuple(p3), (p3[0], p3[1] - 15), (p3[0], p3[1] - 30)], steps_between=3, hold=250)
    latest(sub, "default", until=lambda p: p[outer, 1] > y_before + 0.001)
    latest(sub, "default")
    shot(page, "07-edit-point-3d")
    # One Undo per drag: back to after the canvas drag, then to after the stroke, exactly.
    page.click('[data-action="undo"]')
    latest(sub, "default", until=lambda p: np.array_equal(p, after_canvas_drag))
    page.click('[data-action="undo"]')
    latest(sub, "default", until=lambda p: np.array_equal(p, after_stroke))
    # A stroke from the curve's end dot, moving on at once, draws (its samples come back).
    eps = page.evaluate("() => window.sketchx.state().regions.brow_l.edit_points")
    u, v = eps[0]
    echoes = page.evaluate("() => window.sketchx.echoes")
    drag(page, [box_point(box, u, v)] + arc(box, u + 0.02, 0.9, v, 0.2)[1:])
    wait_for(page, "(n) => window.sketchx.echoes > n + 5 && window.sketchx.lastEcho.phase === 'up'", echoes)
    assert page.evaluate("() => window.sketchx.lastEcho.source === window.sketchx.studio.source")
    assert moved(latest(sub, "default")[0], r0).size > 0


def latest_positions(page, character="default"):
    return np.asarray(page.evaluate("(c) => window.sketchx.joints(c)", character), dtype=np.float32).reshape(-1, 3)


def test_d_slider_is_live(page, rest, sub):
    """Moving the d y slider of the selected region changes its deformation space: the joints
    of a curve drawn in the upper part of the canvas rise at once. (Not at its very top: there
    the brow is already at its reach, docs/method.md, and a larger d cannot raise it further.)"""
    box = page.locator('[data-canvas="brow_l"]').bounding_box()
    drag(page, arc(box, 0.1, 0.9, 0.65, 0.0))
    pos0, _ = latest(sub, "default")
    mid = joint_index(page, "brow_l_mid")
    slider = page.locator('[data-slider="d-y"]').bounding_box()
    page.mouse.click(slider["x"] + slider["width"] * 0.95, slider["y"] + slider["height"] / 2)
    pos, changed = latest(sub, "default", until=lambda p: p[mid, 1] > pos0[mid, 1] + 0.003)
    wait_for(page, "() => window.sketchx.state().regions.brow_l.d[1] > 0.012")
    shot(page, "08-d-slider")
    # One slider move (press, slide through many values, release) is one undo step.
    x, y = slider["x"], slider["y"] + slider["height"] / 2
    acks = page.evaluate("() => window.sketchx.acks")
    drag(page, [(x + slider["width"] * 0.95, y)] + [(x + slider["width"] * (0.9 - 0.05 * i), y) for i in range(8)],
         steps_between=2)
    moved_d, _ = latest(sub, "default")
    assert page.evaluate("() => window.sketchx.acks") - acks >= 2
    assert not np.array_equal(moved_d, pos)
    page.click('[data-action="undo"]')
    latest(sub, "default", until=lambda p: np.array_equal(p, pos))


def test_errors_are_worded_for_people_and_cleared_by_the_next_success(page, rest, sub):
    """A tap in a box is refused by the server (zero length): the status line says what to do,
    in words (not the exception), until the next stroke succeeds."""
    box = page.locator('[data-canvas="mouth_corners"]').bounding_box()
    page.mouse.click(*box_point(box, 0.5, 0.5))
    wait_for(page, "() => document.querySelector('[data-status]').classList.contains('error')")
    text = page.locator("[data-status]").text_content()
    assert "tap" in text and "Error" not in text and "rejected" not in text, text
    assert page.evaluate("() => window.sketchx.lastError.message").startswith("StrokeError")
    # shown whole (not cut to the toolbar's slot): every line of it fits its box
    assert page.evaluate("() => { const e = document.querySelector('[data-status]');"
                         " return e.scrollWidth <= e.clientWidth && e.scrollHeight <= e.clientHeight + 1; }")
    shot(page, "09-error-worded")
    drag(page, arc(box, 0.1, 0.9, 0.6, -0.3))            # a smile: a U
    latest(sub, "default")
    wait_for(page, "() => !document.querySelector('[data-status]').classList.contains('error')")
    assert "tap" not in page.locator("[data-status]").text_content()
    # The region panel follows the last stroke, on any surface: a mesh stroke on the nose.
    assert page.evaluate("() => window.sketchx.selected().region") == "mouth_corners"
    nose = screen_of(page, "default", "nose_tip")
    drag(page, [(nose[0] - 6, nose[1]), (nose[0], nose[1] - 3), (nose[0] + 6, nose[1] - 6)], steps_between=3)
    latest(sub, "default")
    wait_for(page, "() => window.sketchx.selected().region === 'nose'")
    assert page.locator('[data-field="region"]').input_value() == "nose"


def test_the_view_frames_the_face_and_zoom_stays_outside_the_skin(page, rest):
    """The first view, Front/Left/Right and Frame face frame the face (the regions' joints fill
    most of the viewport, all inside it); zooming in as far as it goes keeps the camera in
    front of the skin; Front after zooming frames the face again."""
    def joints_on_screen():
        return page.evaluate("""() => { const s = window.sketchx.studio, ch = s.character;
            const js = [...new Set(Object.values(ch.regions).flatMap((r) => r.joints))];
            const r = s.view.canvas.getBoundingClientRect(), vp = s.view.viewport(ch.name);
            const pts = js.map((j) => window.sketchx.screenOf(ch.name, ch.rest[j]));
            return {pts, vp: [r.left + vp[0], r.top + vp[1], vp[2], vp[3]]}; }""")
    def check_framed():
        f = joints_on_screen()
        xs, ys = [p[0] for p in f["pts"]], [p[1] for p in f["pts"]]
        x, y, w, h = f["vp"]
        assert x <= min(xs) and max(xs) <= x + w and y <= min(ys) and max(ys) <= y + h, f
        assert (max(ys) - min(ys)) > 0.45 * h, (max(ys) - min(ys), h)      # the face, not the bust
    check_framed()
    view = page.locator('[data-view="face"]').bounding_box()
    centre = (view["x"] + view["width"] / 2, view["y"] + view["height"] / 2)
    for side in ("left", "right", "front"):
        page.click(f'[data-action="view-{side}"]')
        page.mouse.move(*centre)
        for _ in range(30):
            page.mouse.wheel(0, -400)                     # zoom in as far as it goes
        outside = page.evaluate("""() => { const s = window.sketchx.studio, ch = s.character, cam = s.view.cameras.get(ch.name);
            const eye = cam.eye(), f = cam.forward(), P = ch.mesh.positions; let worst = Infinity;
            for (let i = 0; i < P.length; i += 3) worst = Math.min(worst, (P[i] - eye[0]) * f[0] + (P[i + 1] - eye[1]) * f[1] + (P[i + 2] - eye[2]) * f[2]);
            return worst; }""")
        assert outside > 0, (side, outside)             # every vertex is in front of the camera
    shot(page, "10-zoomed-in")
    page.click('[data-action="view-front"]')
    check_framed()
    page.mouse.move(*centre)
    for _ in range(5):
        page.mouse.wheel(0, 400)
    page.click('[data-action="frame-face"]')
    check_framed()


def test_two_studios_at_once(browser, tmp_path):
    """Two ``sketchx studio --http 127.0.0.1:0``: the second finds the default ZeroMQ ports
    taken (or both do, when something else holds them) and binds free ones; both pages work."""
    procs, ready = [], []
    try:
        for i in range(2):
            rf = tmp_path / f"ready{i}.json"
            procs.append(subprocess.Popen([sys.executable, "-m", "sketchx", "studio", "--http", "127.0.0.1:0",
                                           "--no-library", "--ready-file", str(rf)], cwd=str(ROOT),
                                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
            deadline = time.monotonic() + 60
            while not rf.exists() and procs[-1].poll() is None and time.monotonic() < deadline:
                time.sleep(0.1)
            assert rf.exists(), procs[-1].stderr.read() if procs[-1].poll() is not None else "no ready line"
            ready.append(json.loads(rf.read_text()))
        eps = [r["endpoints"] for r in ready]
        assert eps[0] != eps[1] and ready[0]["http"] != ready[1]["http"], ready
        pages = [open_page(browser, r["http"]) for r in ready]
        for p in pages:
            box = p.locator('[data-canvas="brow_l"]').bounding_box()
            drag(p, arc(box, 0.1, 0.9, 0.5, 0.3))
            wait_for(p, "() => (window.sketchx.poses.default || 0) > 2")
            assert not p.errors, p.errors
            p.context.close()
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
    if len(procs) == 2 and procs[1].stderr is not None:
        err = procs[1].stderr.read()
        assert "taken" in err or eps[0]["events"] != ["tcp://127.0.0.1:5570"], err


def save_smile(page, sub):
    box = page.locator('[data-canvas="mouth_corners"]').bounding_box()
    drag(page, arc(box, 0.05, 0.95, 0.5, 0.4))
    posed, _ = latest(sub, "default")
    page.fill('[data-field="pose-name"]', "smile")
    page.click('[data-action="save-pose"]')
    page.wait_for_selector('[data-poses] li[data-pose="smile"]')
    return posed


def test_save_and_load_a_pose(page, rest, sub):
    """Save a pose in the library panel; Reset all; Load brings it back."""
    posed = save_smile(page, sub)
    page.click('[data-action="reset"]')
    latest(sub, "default", until=lambda p: not np.any(p != rest["default"]))
    page.click('[data-poses] li[data-pose="smile"] [data-action="load-pose"]')
    latest(sub, "default", until=lambda p: np.allclose(p, posed, atol=1e-6))


def test_mirror_a_region_onto_its_twin(page, rest, sub):
    """Draw the left brow, "Mirror region": the right brow takes the mirrored pose (x -> -x)."""
    needs_command("mirror_region")
    box = page.locator('[data-canvas="brow_l"]').bounding_box()
    drag(page, arc(box, 0.1, 0.9, 0.4, 0.45))
    posed, _ = latest(sub, "default")
    page.click('[data-action="mirror-region"]')
    lo, ro = joint_index(page, "brow_l_outer"), joint_index(page, "brow_r_outer")
    pos, _ = latest(sub, "default", until=lambda p: bool(np.any(p[ro] != rest["default"][ro])))
    assert abs(pos[ro, 0] + posed[lo, 0]) < 1e-3 and abs(pos[ro, 1] - posed[lo, 1]) < 1e-3, (pos[ro], posed[lo])
    shot(page, "09b-mirrored")
    # "Mirror R→L": every posed region of the right side (the gateway's `side`, core.poses.side_of)
    box = page.locator('[data-canvas="brow_r"]').bounding_box()
    drag(page, arc(box, 0.1, 0.9, 0.6, 0.2))
    posed, _ = latest(sub, "default")
    wait_for(page, """(x) => { const st = window.sketchx.studio.character.stateRegions().brow_r;
        return st && st.surface === "canvas" && Math.abs(st.edit_points[0][1] - x) > 1e-9; }""", 0.0)
    assert page.evaluate("() => window.sketchx.studio.character.regions.brow_r.side") == "right"
    page.click('[data-action="mirror-rl"]')
    assert abs(posed[lo, 1] - posed[ro, 1]) > 1e-3                 # the left brow is posed otherwise
    pos, _ = latest(sub, "default", until=lambda p: abs(p[lo, 1] - posed[ro, 1]) < 1e-3)
    assert abs(pos[lo, 0] + posed[ro, 0]) < 1e-3 and abs(pos[lo, 1] - posed[ro, 1]) < 1e-3, (pos[lo], posed[ro])


def test_keys_play_and_export(page, rest, sub):
    """Set two keys, play the interpolated animation in the page, export the glTF."""
    r0 = rest["default"]
    page.evaluate("() => window.sketchx.studio.panels.setTime(0)")
    page.click('[data-action="set-key"]')                     # key 0: rest
    wait_for(page, "() => (window.sketchx.studio.panels.keys || []).length === 1")
    box = page.locator('[data-canvas="jaw"]').bounding_box()
    drag(page, [box_point(box, 0.2 + 0.6 * i / 11, 0.05) for i in range(12)])
    posed, _ = latest(sub, "default")
    page.click('[data-action="set-key"]')                     # key 1 s: jaw open
    wait_for(page, "() => (window.sketchx.studio.panels.keys || []).length === 2")
    assert page.evaluate("() => window.sketchx.studio.panels.keys") == [0.0, 1.0]
    page.click('[data-action="play"]')
    wait_for(page, "() => (window.sketchx.playFrames || 0) > 10")
    jaw = joint_index(page, "jaw")
    ys, deadline = set(), time.monotonic() + 20
    while len(ys) < 3 and time.monotonic() < deadline:        # the jaw moves while playing
        page.wait_for_timeout(100)
        ys.add(round(page.evaluate(f"() => window.sketchx.studio.characters.get('default').playback?.[{3 * jaw + 1}]"), 5))
    assert len(ys) >= 3, ys
    assert min(ys) >= min(r0[jaw, 1], posed[jaw, 1]) - 1e-4 and max(ys) <= max(r0[jaw, 1], posed[jaw, 1]) + 1e-4
    shot(page, "10-playing", settled=False)
    page.click('[data-action="play"]')                        # pause
    with page.expect_download() as dl:
        page.click('[data-action="export"]')
    data = Path(dl.value.path()).read_bytes()
    assert data[:4] == b"glTF"
    for t in (0.0, 1.0):
        studio_cmd(page, "delete_key", time=t)


def latest_frame(sub, character, until, timeout=10.0):
    """The first pose frame of ``character`` for which ``until(frame)`` holds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        f = sub.recv(timeout=1.0)
        if f is not None and getattr(f, "type", None) == "pose" and f.character == character and until(f):
            return f
    raise AssertionError(f"no pose frame of {character} met the condition within {timeout} s")


def test_a_region_held_by_its_reach_limits_says_so(page, rest, sub):
    """A jaw stroke drawn past the bottom of its box goes further than the jaw moves: the
    reach limits hold it back, the pose frame says by how much (``limited``), and the jaw's
    box shows "held at N %" until a later jaw stroke inside the range is not held."""
    box = page.locator('[data-canvas="jaw"]').bounding_box()
    drag(page, [box_point(box, 0.2 + 0.6 * i / 11, 0.4 - 0.9 * i / 11) for i in range(12)], steps_between=2)
    f = latest_frame(sub, "default", lambda f: "jaw" in f.limited)
    while True:                                              # the stroke's last pose, on the page too
        while (g := sub.recv(timeout=1.0)) is not None:
            if getattr(g, "type", None) == "pose" and g.character == "default":
                f = g
        wait_for(page, "(s) => window.sketchx.seq.default >= s", f.seq)
        if page.evaluate("() => window.sketchx.seq.default") == f.seq:
            break
    factor = f.limited["jaw"]
    assert 0 < factor < 1, f.limited
    shown = float(page.locator('[data-canvas="jaw"]').get_attribute("data-limited"))
    assert shown == pytest.approx(factor, rel=1e-6)
    assert f"held at {round(100 * factor)} %" in page.locator('[data-canvas="jaw"]').get_attribute("title")
    held = page.evaluate("() => [...document.querySelectorAll('[data-canvas][data-limited]')].map((b) => b.dataset.region)")
    assert held and set(held) == {"jaw"}, held           # the jaw's boxes only (jaw, jaw_side)
    # The mark is drawn on the layout (the dashed outline in the jaw box's corner).
    # (polled: the layout is redrawn in the animation frame after the pose)
    wait_for(page, """() => { const L = window.sketchx.studio.layout, c = L.overlay.getContext('2d');
        const b = L.character.canvasOf('jaw').box, W = L.overlay.width, H = L.overlay.height;
        const x = Math.floor(b[0] * W + 3 * (window.devicePixelRatio || 1)), y0 = Math.floor((1 - b[3]) * H), y1 = Math.floor((1 - b[1]) * H);
        let n = 0; for (let y = y0; y < y1; y++) { const [r, g, bb] = c.getImageData(x, y, 1, 1).data; if (r > 200 && g > 100 && g < 170 && bb < 130) n++; }
        return n > 5; }""")
    shot(page, "10b-held-by-limits")
    # A small jaw stroke well inside the range: not held, the mark is gone.
    drag(page, [box_point(box, 0.2 + 0.6 * i / 11, 0.55) for i in range(12)], steps_between=2)
    latest_frame(sub, "default", lambda f: "jaw" in f.changed and "jaw" not in f.limited)
    wait_for(page, "() => document.querySelector('[data-canvas=jaw]').dataset.limited === undefined")
    assert "held at" not in page.locator('[data-canvas="jaw"]').get_attribute("title")


def test_record_a_take_from_the_page_and_export_it_by_name(page, studio, rest, sub, tmp_path, capsys):
    """The toolbar's Take control: name a take, Record (take_start), draw, Stop (take_stop):
    the take is a recording in the server's takes folder that ``sketchx export --take NAME``
    exports by name, with the stroke in it. A second take of the same name is refused in words."""
    from characters.gltf_import import read_joint_tracks
    from sketchx.cli import main
    page.fill('[data-field="take-name"]', "studio-1")
    page.click('[data-action="take"]')
    wait_for(page, "() => window.sketchx.take?.running === true")
    assert page.locator('[data-action="take"]').get_attribute("aria-pressed") == "true"
    assert page.locator('[data-action="take"]').text_content().startswith("■ Stop")
    assert page.locator('[data-field="take-name"]').is_disabled()
    assert page.locator('[data-field="take-name"]').input_value() == "studio-1"
    assert page.evaluate("() => document.querySelector('[data-take]').classList.contains('recording')")
    box = page.locator('[data-canvas="jaw"]').bounding_box()
    drag(page, [box_point(box, 0.2 + 0.6 * i / 11, 0.25) for i in range(12)], steps_between=2)
    latest(sub, "default")
    shot(page, "10c-take-recording")
    page.click('[data-action="take"]')
    wait_for(page, "() => window.sketchx.take?.running === false")
    path = page.evaluate("() => window.sketchx.take.path")
    assert path == str(studio["takes"] / "studio-1.sxrec")
    assert "take studio-1 saved" in page.locator("[data-status]").text_content()
    assert page.locator('[data-field="take-name"]').input_value() == "studio-2"    # the next take's name
    assert page.locator('[data-action="take"]').text_content() == "● Record"
    out = tmp_path / "studio-1.glb"
    assert main(["export", "--take", "studio-1", "--takes", str(studio["takes"]), "--out", str(out)]) == 0
    capsys.readouterr()
    tracks = read_joint_tracks(out)
    jaw = list(tracks.joint_names).index("jaw")
    assert np.linalg.norm(tracks.positions[-1, jaw] - tracks.positions[0, jaw]) > 1e-3
    # The same name again: refused by the server, worded on the status line; nothing runs.
    page.fill('[data-field="take-name"]', "studio-1")
    page.click('[data-action="take"]')
    wait_for(page, "() => document.querySelector('[data-status]').classList.contains('error')")
    assert "exists already" in page.locator("[data-status]").text_content()
    assert page.evaluate("() => window.sketchx.take.running") is False
    page.fill('[data-field="take-name"]', "take-1")



def test_a_take_running_on_the_server_shows_on_a_page_opened_later(browser, studio):
    """A take started elsewhere (another page, a script, before a reload) is shown running on a
    page that opens while it runs (the server's ``status`` says which), so Record does not end
    it unawares; Stop there stops it."""
    studio["client"].request("take_start", name="from-a-script")
    p = open_page(browser, studio["url"])
    try:
        wait_for(p, "() => window.sketchx.take?.running === true")
        assert p.locator('[data-field="take-name"]').input_value() == "from-a-script"
        assert p.locator('[data-action="take"]').text_content().startswith("■ Stop")
        p.click('[data-action="take"]')
        wait_for(p, "() => window.sketchx.take?.running === false")
        assert studio["client"].request("status")["take"] is None
        assert not p.errors, p.errors
    finally:
        p.context.close()

LPS_METRES_PER_UNIT = 0.23 / 8.5     # the scan is 8.5 units chin to crown; an adult's is ~23 cm


@pytest.fixture(scope="module")
def other_studio(browser, tmp_path_factory):
    """A second studio: a server in this process as ``sketchx demo`` runs one (it keeps no
    takes), posing the default head and, when ``../shared/assets`` holds it, the Lee Perry-Smith
    head as ``character init --metres-per-unit 0.23/8.5`` rigs it (docs/setup-walkthrough.md: a
    glTF file made at about 2.7 cm per unit); and a page on it."""
    import threading

    from characters import load_character
    from service.server import Endpoints, PosingServer
    from service.web.gateway import Gateway
    from sketchx.cli import main
    from tests.conftest import SHARED
    server = PosingServer(Endpoints.from_base("tcp://127.0.0.1:*"))
    server.add_character("default", load_character("default"), spec="default")
    lps = SHARED / "assets" / "lee-perry-smith" / "LeePerrySmith.glb" if SHARED else None
    if lps is not None and lps.is_file():
        out = tmp_path_factory.mktemp("lps")
        assert main(["character", "init", str(lps), "--out", str(out), "--name", "lps",
                     "--metres-per-unit", repr(LPS_METRES_PER_UNIT)]) == 0
        manifest = out / "lps.character.json"
        server.add_character("lps", load_character(manifest), spec=str(manifest))
    thread = threading.Thread(target=server.run, name="other-studio-server", daemon=True)
    thread.start()
    gw = Gateway(server.bound, host="127.0.0.1", port=0, static_dir=STATIC)
    try:
        p = open_page(browser, gw.start())
        yield p
        assert not p.errors, p.errors
        p.context.close()
    finally:
        gw.stop()
        server.stop()
        thread.join(timeout=5)
        server.close()


def test_reduced_levels_of_the_lee_perry_smith_head(other_studio):
    """The Lee Perry-Smith head's levels (open eyes, nostrils and mouth: long borders, kept whole)
    cover its skin and shade it as the whole mesh; its inside shows only through the openings
    (the nostrils: a little more than the whole mesh shows there)."""
    page = other_studio
    if "lps" not in page.evaluate("() => [...window.sketchx.studio.characters.keys()]"):
        pytest.skip("../shared/assets/lee-perry-smith is absent")
    level_sheet(page, "lps", "01c-levels-of-detail-lps", inside_share=0.003)


def test_lengths_read_in_true_millimetres(other_studio):
    """The Lee Perry-Smith head at 0.23/8.5 m per unit: its d sliders read d x 27 mm per unit
    (about 2-11 mm, the default head's range), not d x 1000 ("223.0 mm" of a giant head); the
    default head (metres) reads d x 1000."""
    p = other_studio
    if "lps" not in p.evaluate("() => [...window.sketchx.studio.characters.keys()]"):
        pytest.skip("../shared/assets/lee-perry-smith/LeePerrySmith.glb missing")

    def shown(character, region):
        p.select_option('[data-field="character"]', character)
        p.select_option('[data-field="region"]', region)
        wait_for(p, "([c, r]) => window.sketchx.state(c)?.regions?.[r]?.d", [character, region])
        d = p.evaluate("([c, r]) => window.sketchx.state(c).regions[r].d", [character, region])
        texts = [p.locator(f'[data-out="{a}"]').text_content() for a in ("d-x", "d-y", "d-z")]
        assert all(t.endswith(" mm") for t in texts), texts
        return np.array(d), np.array([float(t[:-3]) for t in texts])

    assert p.evaluate("() => window.sketchx.studio.characters.get('lps').units") == pytest.approx(LPS_METRES_PER_UNIT)
    for region in ("brow_l", "jaw", "mouth_corners"):
        d, mm = shown("lps", region)
        assert np.allclose(mm, d * LPS_METRES_PER_UNIT * 1000, atol=0.051), (region, mm, d)
        assert 1.0 <= mm.min() and mm.max() <= 15.0, (region, mm)        # a face's range, in mm
    d, mm = shown("default", "brow_l")
    assert np.allclose(mm, d * 1000, atol=0.051), (mm, d)
    p.select_option('[data-field="character"]', "default")


def test_a_server_that_keeps_no_takes_says_so_on_the_page(other_studio):
    """A server that keeps no takes (``sketchx demo``'s): Record says so in words (and how to
    get takes), and the control stays ready to record."""
    p = other_studio
    p.click('[data-action="take"]')
    wait_for(p, "() => document.querySelector('[data-status]').classList.contains('error')")
    text = p.locator("[data-status]").text_content()
    assert "keeps no takes" in text and "--takes DIR" in text, text
    assert p.locator('[data-action="take"]').get_attribute("aria-pressed") == "false"
    assert not p.locator('[data-field="take-name"]').is_disabled()


def studio_cmd(page, command, **args):
    return page.evaluate("([c, a]) => window.sketchx.studio.command(c, a)", [command, args])


def test_touch_strokes_and_taps(browser, studio, rest, sub):
    """A touch screen (1280x800, has_touch): a finger stroke in a canvas box poses its region
    (touch pointer events, dispatched through the DevTools protocol as real touches); a tap on
    "Reset all" puts it back (page.touchscreen)."""
    r0 = rest["default"]
    page = open_page(browser, studio["url"], has_touch=True)
    try:
        box = page.locator('[data-canvas="brow_r"]').bounding_box()
        cdp = page.context.new_cdp_session(page)
        pts = arc(box, 0.1, 0.9, 0.5, 0.35, n=16)
        cdp.send("Input.dispatchTouchEvent", {"type": "touchStart", "touchPoints": [{"x": pts[0][0], "y": pts[0][1]}]})
        for x, y in pts[1:]:
            cdp.send("Input.dispatchTouchEvent", {"type": "touchMove", "touchPoints": [{"x": x, "y": y}]})
        cdp.send("Input.dispatchTouchEvent", {"type": "touchEnd", "touchPoints": []})
        pos, changed = latest(sub, "default")
        assert changed == {"brow_r"}
        assert page.evaluate("() => window.scrollY") == 0
        shot(page, "11-touch")
        ub = page.locator('[data-action="reset"]').bounding_box()
        page.touchscreen.tap(ub["x"] + ub["width"] / 2, ub["y"] + ub["height"] / 2)
        latest(sub, "default", until=lambda p: not np.any(p != r0))
        assert not page.errors, page.errors
    finally:
        page.context.close()


def test_pen_tablet_replay_shows_on_the_page(page, studio, rest, sub, shared_assets):
    """A real pen capture (Wacom Intuos4, evemu) replayed into the same server: the page shows
    its live stroke and pen cursor over the canvas layout, and the subscriber sees poses."""
    capture = shared_assets / "tablets" / "evemu" / "Wacom-Intuos4-6x9.stylus-drag.events"
    if not capture.exists():
        pytest.skip(f"{capture} missing")
    page.evaluate("() => { window.sketchx.echoes = 0; }")
    ep = studio["endpoints"].events[0]
    proc = subprocess.Popen([sys.executable, "-m", "sketchx", "replay", str(capture), "--character", "default",
                             "--publish", ep, "--realtime", "--speed", "2"], cwd=str(ROOT),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(page, "() => window.sketchx.echoes > 40 && !window.sketchx.lastEcho.source.startsWith('browser')",
                 timeout=30000)
        shot(page, "12-tablet-replay")
        echo = page.evaluate("() => window.sketchx.lastEcho")
        assert 0 <= echo["x"] <= 1 and 0 <= echo["y"] <= 1, echo
        drawn = page.evaluate("() => [...window.sketchx.studio.layout.echoes.values()].some(e => e.points.length > 20)")
        assert drawn
    finally:
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    pos, changed = latest(sub, "default")
    assert pos is not None and changed


def test_apply_a_saved_pose_to_the_second_character(page, studio, rest):
    """A second character loaded into the running server by another client joins the 3D view
    (side by side); a pose saved on `default` applied to it (retargeting, "sketch once, use
    many"). Late in the module: two heads make every later frame dearer."""
    needs_command("apply_state")
    studio["client"].load_character("default", name="second")
    wait_for(page, "() => window.sketchx.studio.view.order.join() === 'default,second'", timeout=30000)
    r0 = studio["client"].snapshot("second").positions.copy()
    sub = studio["client"].subscribe(["default", "second"])
    try:
        posed = save_smile(page, sub)
        page.select_option('[data-field="apply-target"]', "second")
        page.click('[data-poses] li[data-pose="smile"] [data-action="apply-pose"]')
        pos, _ = latest(sub, "second", until=lambda p: bool(np.any(p != r0)))
        assert np.allclose(pos, posed, atol=1e-6)   # the same head: the same pose
        shot(page, "09-pose-applied")
    finally:
        sub.close()
