"""Studio page: pointer -> pose -> frame, stage by stage, beside an empty WebGL2 page (the floor).

Measured *in the page* by its own latency meter (``service/web/static/latency.js``): every pose
is paired with the sample that made it (the pose's ``t`` is that pointer event's
``timeStamp``), and each pose gives the stages

- pointer -> send: the event's ``timeStamp`` -> its message left on the WebSocket (the
  browser's input delay; the page reads ``pointerrawupdate``, not the frame-aligned
  ``pointermove``)
- send -> pose received: the WebSocket, the gateway (aiohttp), ZeroMQ, the posing server
  (validate, record, apply) and back
- pose received -> frame drawn: the wait for the next animation frame and its WebGL calls
- pointer -> frame drawn: the whole path

and the frames drawn per second while a stroke is drawn. Strokes are real browser input (CDP
``Input.dispatchMouseEvent``, through the browser's own input pipeline) at ``--rate`` moves per
second, as a mouse sends them (not waiting for the page), back and forth across a canvas box and
across the face in the 3D view, each stroke from rest.

The floor, in the same browser, same run, same size (1280x800), same driving: an empty page
whose one WebGL2 canvas fills the window and is cleared in the first animation frame after each
pointer event (read the same way, ``pointerrawupdate`` + coalesced events): its pointer -> frame
and its frame rate while drawing, one floor stroke right before each studio stroke (the floor
of each surface is the floor of its own strokes; "per stroke" gives each pair's ratio, which
shows how noisy the machine was). The targets (issue 21): pointer -> pose received p50 <= 20 ms;
pointer -> frame drawn p50 <= 2x the floor's; frames while drawing >= 0.5x the floor's.

Run: ``python benchmarks/bench_studio_latency.py [--seconds 3] [--rate 120] [--heads default,lps]``
Playwright drives Debian's chromium; WebGL2 runs on whatever the browser has (in CI and here:
SwiftShader, a CPU rasteriser, ``--use-angle=swiftshader``). The Lee Perry-Smith head is
auto-rigged from ``../shared/assets`` (skipped with a note when absent).
"""
from __future__ import annotations

import argparse
import asyncio
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_latency import find_shared  # noqa: E402

CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 1280, "height": 800}

#: The empty page: one WebGL2 canvas filling the window, cleared in the first frame after each
#: pointer event; its meter records pointer -> frame and the intervals between frames drawn.
FLOOR_HTML = """<!doctype html><html><head><meta charset="utf-8"><title>floor</title></head>
<body style="margin:0;overflow:hidden;background:#222">
<canvas id="c" style="position:fixed;inset:0;width:100vw;height:100vh;display:block;touch-action:none"></canvas>
<script>
const c = document.getElementById("c");
c.width = innerWidth * devicePixelRatio; c.height = innerHeight * devicePixelRatio;
const gl = c.getContext("webgl2", { antialias: false, preserveDrawingBuffer: false });
const m = window.floor = { frame: [], gaps: [], pending: [], down: false, lastFrame: null, last: -Infinity, renderer: "" };
const d = gl.getExtension("WEBGL_debug_renderer_info");
m.renderer = gl.getParameter(d ? d.UNMASKED_RENDERER_WEBGL : gl.RENDERER);
const move = (e) => {
  if (!m.down) return;
  const list = e.getCoalescedEvents ? e.getCoalescedEvents() : [];
  for (const s of list.length ? list : [e]) if (s.timeStamp > m.last) { m.pending.push(s.timeStamp); m.last = s.timeStamp; }
};
if ("onpointerrawupdate" in window) c.addEventListener("pointerrawupdate", move);
c.addEventListener("pointermove", move);
c.addEventListener("pointerdown", (e) => { m.down = true; m.last = e.timeStamp; c.setPointerCapture(e.pointerId); });
c.addEventListener("pointerup", () => { m.down = false; m.lastFrame = null; });
let k = 0;
function frame() {
  if (m.pending.length) {
    k = (k + 1) % 2;
    gl.clearColor(0.13 + 0.02 * k, 0.14, 0.16, 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
    const now = performance.now();
    for (const t0 of m.pending) m.frame.push(now - t0);
    m.pending.length = 0;
    if (m.down && m.lastFrame !== null && now - m.lastFrame < 500) m.gaps.push(now - m.lastFrame);
    m.lastFrame = m.down ? now : null;
  }
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);
</script></body></html>"""


def stats(xs):
    a = np.asarray(xs, dtype=float)
    if not len(a):
        return {"n": 0, "p50": math.nan, "p90": math.nan}
    return {"n": len(a), "p50": float(np.percentile(a, 50)), "p90": float(np.percentile(a, 90))}


def fps_of(gaps):
    return 1000.0 / float(np.mean(gaps)) if len(gaps) else math.nan


def back_and_forth(x0, x1, y, amp, n):
    """n points sweeping x0 -> x1 -> x0 ... with a vertical wiggle of amp (px)."""
    out = []
    for i in range(n):
        u = (i / 60.0) % 2.0
        u = u if u <= 1 else 2 - u
        out.append((x0 + (x1 - x0) * u, y + amp * math.sin(i * 0.35)))
    return out


async def drive(cdp, points, rate):
    """One stroke, as a mouse sends it: press at points[0], then a move every 1/rate s whether
    or not the page has handled the last one (CDP Input.dispatchMouseEvent, not awaited one by
    one: Playwright's page.mouse.move waits for the page's frame, which would tie the input rate
    to the frame rate being measured), lift."""
    async def ev(kind, x, y, buttons=1):
        await cdp.send("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y, "button": "left",
                                                    "buttons": buttons, "clickCount": 1})
    await ev("mouseMoved", *points[0], 0)
    await ev("mousePressed", *points[0])
    t0, pending = time.perf_counter(), []
    for i, p in enumerate(points[1:], 1):
        pending.append(asyncio.ensure_future(ev("mouseMoved", *p)))
        wait = t0 + i / rate - time.perf_counter()
        if wait > 0:
            await asyncio.sleep(wait)
    await asyncio.gather(*pending)
    await ev("mouseReleased", *points[-1], 0)


async def open_floor(browser, url):
    """The empty page (FLOOR_HTML) in a page of its own: (page, its CDP session)."""
    page = await browser.new_page(viewport=VIEWPORT)
    cdp = await page.context.new_cdp_session(page)
    await page.route(url + "bench-floor", lambda route: route.fulfill(status=200, content_type="text/html", body=FLOOR_HTML))
    await page.goto(url + "bench-floor")
    await page.wait_for_function("() => window.floor")
    await page.wait_for_timeout(300)
    return page, cdp


async def floor_stroke(page, cdp, points, rate):
    """One stroke on the empty page: its pointer -> frame times and frame gaps."""
    await page.evaluate("() => { window.floor.frame = []; window.floor.gaps = []; }")
    await drive(cdp, points, rate)
    await page.wait_for_timeout(300)
    return await page.evaluate("() => ({frame: window.floor.frame, gaps: window.floor.gaps})")


async def studio_run(browser, url, character, seconds, rate, strokes=3):
    """The stages and frame gaps on a canvas box and on the face (each stroke from rest), each
    studio stroke right after one on the empty page (open in another page of the same browser,
    idle meanwhile): the floor of each stroke is measured next to it in time, so the ratios
    compare like with like on a machine whose load changes from second to second."""
    fpage, fcdp = await open_floor(browser, url)
    page = await browser.new_page(viewport=VIEWPORT)
    cdp = await page.context.new_cdp_session(page)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    await page.goto(url)
    await page.wait_for_selector("html[data-ready=true]", timeout=120000)
    await page.wait_for_timeout(500)
    quality = await page.evaluate("() => window.sketchx.quality")
    renderer = await fpage.evaluate("() => window.floor.renderer")
    n = int(seconds * rate)
    floor_points = back_and_forth(300, 980, 400, 20, n)
    read = "() => ({stages: window.sketchx.studio.latency.stages, gaps: window.sketchx.studio.latency.frameGaps})"

    async def from_rest():
        await page.evaluate("() => window.sketchx.studio.command('reset')")
        await page.wait_for_timeout(200)

    async def surface(points):
        """`strokes` pairs (a floor stroke, then a studio stroke): the studio's stages and
        gaps, the floor's, and each pair's p50 pointer -> frame and fps ratios."""
        got = {"stages": {}, "gaps": [], "floor": {"frame": [], "gaps": []}, "pairs": []}
        for _ in range(strokes):
            fl = await floor_stroke(fpage, fcdp, floor_points, rate)
            await from_rest()
            await page.evaluate("() => window.sketchx.studio.latency.reset()")
            await drive(cdp, points, rate)
            await page.wait_for_timeout(300)
            r = await page.evaluate(read)
            for k, v in r["stages"].items():
                got["stages"].setdefault(k, []).extend(v)
            got["gaps"] += r["gaps"]
            got["floor"]["frame"] += fl["frame"]
            got["floor"]["gaps"] += fl["gaps"]
            got["pairs"].append((stats(r["stages"]["frame"])["p50"] / stats(fl["frame"])["p50"],
                                 fps_of(r["gaps"]) / fps_of(fl["gaps"])))
        return got

    results = {}
    canvas = await page.evaluate("(c) => { const cs = window.sketchx.studio.characters.get(c).canvases.map((k) => k.name);"
                                 " return cs.includes('jaw') ? 'jaw' : cs[0]; }", character)
    box = await page.locator(f'[data-canvas="{canvas}"]').bounding_box()
    results[f"canvas '{canvas}'"] = await surface(back_and_forth(box["x"] + box["width"] * 0.1, box["x"] + box["width"] * 0.9,
                                                                box["y"] + box["height"] * 0.5, box["height"] * 0.2, n))
    # The face: across the nose, front view, where the mesh is under the pointer.
    view = await page.locator('[data-view="face"]').bounding_box()
    nose = await page.evaluate("(c) => { const ch = window.sketchx.studio.characters.get(c);"
                               " const r = Object.keys(ch.regions).find((k) => k.includes('nose')) || Object.keys(ch.regions)[0];"
                               " return window.sketchx.screenOf(c, ch.regionCentre(r)); }", character)
    half = view["width"] * 0.08
    results["face (mesh)"] = await surface(back_and_forth(nose[0] - half, nose[0] + half, nose[1], 4, n))
    await page.close()
    await fpage.close()
    if errors:
        raise RuntimeError(f"page errors: {errors}")
    return results, quality, renderer


def heads(shared, work, wanted):
    from characters import load_character
    out = []
    if "default" in wanted:
        ch = load_character("default")
        out.append(("default", "default", ch, f"default head ({len(ch.faces):,} triangles)"))
    path = shared / "assets" / "lee-perry-smith" / "LeePerrySmith.glb" if shared else None
    if "lps" in wanted:
        if path is not None and path.exists():
            from characters.autorig import lee_perry_smith_character
            from characters.format import save_character
            ch = lee_perry_smith_character(path)
            manifest = save_character(ch, work)
            out.append(("lps", f"lps={manifest}", ch, f"Lee Perry-Smith head ({len(ch.faces):,} triangles)"))
        else:
            print(f"note: {path or 'shared/assets'} not found; the Lee Perry-Smith head is not measured\n")
    return out


async def measure(chromium, head_list, args):
    from playwright.async_api import async_playwright

    from service.client import LocalServer
    from service.web.gateway import Gateway
    measured = []
    async with async_playwright() as p:
        browser = await p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        for name, spec, character, described in head_list:
            with LocalServer("--character", spec, cwd=str(ROOT)) as srv:
                gw = Gateway(srv.endpoints, port=0, characters={name: character})
                url = gw.start()
                try:
                    results, quality, renderer = await studio_run(browser, url, name, args.seconds, args.rate)
                finally:
                    gw.stop()
            measured.append((described, renderer, results, quality))
        await browser.close()
    return measured


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="seconds per stroke (3 strokes per surface)")
    ap.add_argument("--rate", type=float, default=120.0, help="pointer moves per second while drawing")
    ap.add_argument("--heads", default="default,lps", help="comma-separated: default, lps")
    ap.add_argument("--shared", default=None, help="the shared/ folder (default ../shared)")
    args = ap.parse_args(argv)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        print("chromium is not installed (apt-get install -y chromium)", file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix="sketchx-bench-studio-"))
    load0 = os.getloadavg()[0]
    try:
        measured = asyncio.run(measure(chromium, heads(find_shared(args.shared), work, args.heads.split(",")), args))
    finally:
        shutil.rmtree(work, ignore_errors=True)

    print(f"browser: {os.path.basename(chromium)} ({measured[0][1] if measured else '?'}); "
          f"viewport {VIEWPORT['width']}x{VIEWPORT['height']}; 3 strokes of {args.seconds:g} s per surface at "
          f"{args.rate:g} moves/s, each after one on the empty page; load average {load0:.1f} before, "
          f"{os.getloadavg()[0]:.1f} after, on {os.cpu_count()} CPUs\n")
    for described, _, results, quality in measured:
        q = quality or {}
        print(f"**{described}**: 3D quality while drawing: render scale {q.get('scale', 1):.2f}, level of detail "
              f"{q.get('lod', 0)} ({100 * q.get('triangles', 1):.0f} % of the triangles; a full frame took "
              f"{q.get('frameMs', 0):.0f} ms at start, this one {q.get('ms', 0):.0f} ms); frames at rest: full quality\n")
        print("| surface | stage | n | p50 (ms) | p90 (ms) | p50 / floor | per stroke | target |")
        print("|:---|:---|---:|---:|---:|---:|:---|:---|")
        for surface, r in results.items():
            fl_frame = stats(r["floor"]["frame"])
            print(f"| {surface}: its floor | empty page: pointer -> frame drawn | {fl_frame['n']} | {fl_frame['p50']:.1f} | "
                  f"{fl_frame['p90']:.1f} | 1.00 |  | - |")
            st = r["stages"]
            for key, label in (("send", "pointer -> send"), ("receive", "send -> pose received"),
                               ("arrive", "pointer -> pose received"), ("draw", "pose received -> frame drawn"),
                               ("frame", "pointer -> frame drawn")):
                s = stats(st[key])
                ratio, per, target = "", "", "-"
                if key == "arrive":
                    target = f"p50 <= 20 ms: {'met' if s['p50'] <= 20 else 'NOT met'}"
                if key == "frame":
                    ratio = f"{s['p50'] / fl_frame['p50']:.2f}"
                    per = " ".join(f"{a:.2f}" for a, _ in r["pairs"])
                    target = f"<= 2x floor: {'met' if s['p50'] <= 2 * fl_frame['p50'] else 'NOT met'}"
                print(f"| {surface} | {label} | {s['n']} | {s['p50']:.1f} | {s['p90']:.1f} | {ratio} | {per} | {target} |")
        print()
        print("| frames drawn while drawing | fps | its floor (fps) | / floor | per stroke | target |")
        print("|:---|---:|---:|---:|:---|:---|")
        for surface, r in results.items():
            f, ff = fps_of(r["gaps"]), fps_of(r["floor"]["gaps"])
            per = " ".join(f"{b:.2f}" for _, b in r["pairs"])
            print(f"| {surface} | {f:.1f} | {ff:.1f} | {f / ff:.2f} | {per} | >= 0.5x floor: {'met' if f >= 0.5 * ff else 'NOT met'} |")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
