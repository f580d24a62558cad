"""Studio page: pointer event -> the frame that draws the new pose, and the page's frame rate.

Measured *in the page* with ``performance.now()`` (``service/web/static/latency.js``): a pointer
event's ``timeStamp`` -> the pose message it produced arrives -> the animation frame that draws
it has issued its WebGL calls. The path: Chromium input -> page JS (pointer message) ->
WebSocket -> gateway (aiohttp) -> ZeroMQ PUSH -> posing server (validate, record, apply) -> PUB
-> gateway SUB -> WebSocket -> page (joint matrices to the GPU) -> next rAF draws. Each move is
isolated (the next is sent after the previous pose was drawn), so every mark meets its own pose.

The floor, from the same run and the same page: a WebSocket ping round trip to the gateway plus
one ``requestAnimationFrame`` (what any page that answers input from a server pays).

FPS: the page redrawing every frame (``sketchx.continuous = true``) with the Lee Perry-Smith
head (auto-rigged with the project's 29-joint face rig; the default character when the asset is
missing), idle and while a stroke is drawn. Playwright drives Debian's chromium; WebGL2 runs on
whatever the browser has (here SwiftShader, a CPU rasteriser: on a GPU the frame is far cheaper).

Run: ``python benchmarks/bench_studio_latency.py [--moves 120] [--seconds 4]``
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_latency import character_spec, find_shared  # noqa: E402

CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
FRAME_60HZ_MS = 1000.0 / 60.0


def stats(xs):
    a = np.asarray(xs, dtype=float)
    return {"n": len(a), "p50": float(np.percentile(a, 50)), "p90": float(np.percentile(a, 90)),
            "p99": float(np.percentile(a, 99))}


def floor_samples(page, n):
    return page.evaluate("""async (n) => {
        const out = [];
        for (let i = 0; i < n; i++) {
            const t0 = performance.now();
            await window.sketchx.studio.conn.ping();
            await new Promise((r) => requestAnimationFrame(() => r()));
            out.push(performance.now() - t0);
        }
        return out;
    }""", n)


def isolated_moves(page, points):
    """Press at points[0], then move to each further point after the previous pose was drawn.
    Returns (pointer -> drawn, pointer -> pose received, pointer -> handler ran) in ms."""
    lat = "window.sketchx.studio.latency"
    page.evaluate(f"() => {{ {lat}.samples.length = 0; {lat}.arrivals.length = 0; {lat}.handled.length = 0; }}")
    page.mouse.move(*points[0])
    page.mouse.down()
    got = 0
    for p in points[1:]:
        page.mouse.move(*p)
        try:
            page.wait_for_function(f"(n) => {lat}.samples.length > n", arg=got, timeout=5000)
        except Exception:  # noqa: BLE001 -- a move that produced no pose (off the surface)
            continue
        got = page.evaluate(f"() => {lat}.samples.length")
    page.mouse.up()
    page.wait_for_timeout(300)
    return page.evaluate(f"() => [{lat}.samples.slice(), {lat}.arrivals.slice(), {lat}.handled.slice()]")


def wiggle(x0, y0, x1, y1, n, amp):
    return [(x0 + (x1 - x0) * i / (n - 1), y0 + (y1 - y0) * i / (n - 1) + amp * math.sin(i * 0.9)) for i in range(n)]


def fps(page, seconds, draw_points=None):
    page.evaluate("() => { window.sketchx.continuous = true; }")
    page.wait_for_timeout(500)
    f0 = page.evaluate("() => [window.sketchx.frames, performance.now()]")
    if draw_points:
        page.mouse.move(*draw_points[0])
        page.mouse.down()
        per = seconds * 1000 / len(draw_points)
        for p in draw_points[1:]:
            page.mouse.move(*p)
            page.wait_for_timeout(per)
        page.mouse.up()
    else:
        page.wait_for_timeout(seconds * 1000)
    f1 = page.evaluate("() => [window.sketchx.frames, performance.now()]")
    page.evaluate("() => { window.sketchx.continuous = false; }")
    return (f1[0] - f0[0]) * 1000.0 / (f1[1] - f0[1])


def across_canvas(page, character, index, n, amplitude):
    """(canvas name, its bounding box, ``n`` pointer points wiggling left to right across the
    middle of the character's canvas ``index`` by ``amplitude`` of its height)."""
    canvas = page.evaluate(f"(n) => window.sketchx.studio.characters.get(n).canvases[{int(index)}].name", character)
    box = page.locator(f'[data-canvas="{canvas}"]').bounding_box()
    pts = wiggle(box["x"] + box["width"] * 0.1, box["y"] + box["height"] * 0.5,
                 box["x"] + box["width"] * 0.9, box["y"] + box["height"] * 0.5, n, box["height"] * amplitude)
    return canvas, box, pts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, default=120, help="isolated pointer moves per surface")
    ap.add_argument("--seconds", type=float, default=4.0, help="seconds per fps measurement")
    ap.add_argument("--shared", default=None, help="the shared/ folder (default ../shared)")
    args = ap.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("chromium is not installed (apt-get install -y chromium)", file=sys.stderr)
        return 2
    from playwright.sync_api import sync_playwright

    from service.client import LocalServer
    from service.web.gateway import Gateway

    work = Path(tempfile.mkdtemp(prefix="sketchx-bench-studio-"))
    spec, character, described = character_spec(find_shared(args.shared), work)
    name = spec.split("=")[0]
    rows = []
    with LocalServer("--character", spec, cwd=str(ROOT)) as srv:
        gw = Gateway(srv.endpoints, port=0, characters={name: character})
        url = gw.start()
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={"width": 1280, "height": 800})
                page.goto(url)
                page.wait_for_selector("html[data-ready=true]", timeout=60000)
                renderer = page.evaluate("""() => { const gl = document.querySelector('[data-view=face]').getContext('webgl2');
                    const d = gl.getExtension('WEBGL_debug_renderer_info');
                    return gl.getParameter(d ? d.UNMASKED_RENDERER_WEBGL : gl.RENDERER); }""")
                floor = stats(floor_samples(page, args.moves))
                rows.append(("floor: ws ping round trip + one rAF", floor, None))
                canvas, box, pts = across_canvas(page, name, 0, args.moves + 1, 0.25)
                drawn, arrived, handled = isolated_moves(page, pts)
                rows.append((f"canvas '{canvas}': pointer -> page handler (browser input delay)", stats(handled), floor))
                rows.append((f"canvas '{canvas}': pointer -> pose received", stats(arrived), floor))
                rows.append((f"canvas '{canvas}': pointer -> pose drawn", stats(drawn), floor))
                # The face: across the middle of the 3D view, front camera.
                view = page.locator('[data-view="face"]').bounding_box()
                cx, cy = view["x"] + view["width"] * 0.5, view["y"] + view["height"] * 0.45
                pts = wiggle(cx - view["width"] * 0.12, cy, cx + view["width"] * 0.12, cy, args.moves + 1, 6)
                drawn, arrived, handled = isolated_moves(page, pts)
                rows.append(("mesh (3D view): pointer -> page handler (browser input delay)", stats(handled), floor))
                rows.append(("mesh (3D view): pointer -> pose received", stats(arrived), floor))
                rows.append(("mesh (3D view): pointer -> pose drawn", stats(drawn), floor))
                # The same moves with the 3D view not rasterised (sketchx.skip3d): the path
                # pointer -> gateway -> server -> page without the cost of drawing a frame.
                page.evaluate("() => { window.sketchx.skip3d = true; }")
                canvas, box, pts = across_canvas(page, name, 1, args.moves + 1, 0.2)
                drawn, arrived, handled = isolated_moves(page, pts)
                rows.append((f"canvas '{canvas}', 3D drawing off: pointer -> page handler", stats(handled), floor))
                rows.append((f"canvas '{canvas}', 3D drawing off: pointer -> pose received", stats(arrived), floor))
                rows.append((f"canvas '{canvas}', 3D drawing off: pointer -> pose taken in a frame", stats(drawn), floor))
                page.evaluate("() => { window.sketchx.skip3d = false; }")
                scale = page.evaluate("() => [window.sketchx.scale, window.sketchx.frameMs]")
                idle = fps(page, args.seconds)
                drawing = fps(page, args.seconds, wiggle(box["x"] + box["width"] * 0.1, box["y"] + box["height"] * 0.5,
                                                         box["x"] + box["width"] * 0.9, box["y"] + box["height"] * 0.5,
                                                         int(args.seconds * 30), box["height"] * 0.25))
                browser.close()
        finally:
            gw.stop()
    print(f"character: {described}; browser: {os.path.basename(chromium)} ({renderer}); "
          f"viewport 1280x800; {args.moves} isolated moves per surface; 3D render scale {scale[0]:.2f} "
          f"(a full-size frame took {scale[1]:.0f} ms at start); load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} CPUs\n")
    print("| measure | n | p50 (ms) | p90 (ms) | p99 (ms) | p50 / floor | target |")
    print("|:---|---:|---:|---:|---:|---:|:---|")
    for label, s, fl in rows:
        ratio = f"{s['p50'] / fl['p50']:.2f}" if fl else "1.00"
        target = "-"
        if "drawn" in label:
            target = f"p50 <= one 60 Hz frame ({FRAME_60HZ_MS:.1f} ms): {'met' if s['p50'] <= FRAME_60HZ_MS else 'NOT met'}"
        print(f"| {label} | {s['n']} | {s['p50']:.1f} | {s['p90']:.1f} | {s['p99']:.1f} | {ratio} | {target} |")
    print()
    print("| page frame rate (continuous redraw) | fps | target |")
    print("|:---|---:|:---|")
    for label, v in (("idle", idle), ("while drawing a canvas stroke", drawing)):
        print(f"| {label} | {v:.1f} | 60 fps: {'met' if v >= 59 else 'NOT met'} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
