"""The page's copies of the core's rules, held to the core in a real browser (issue 25, item 3).

The studio page draws curves, skins the mesh and sets up its cameras in JavaScript, for speed
and so it draws without waiting for the server; each of those functions restates a rule the
core owns. Here the page's own ES modules (served from ``service/web/static`` by a plain HTTP
server, imported in Chromium) are run on inputs the Python draws at random, and their answers
compared with the core's:

- ``math3d.epCurve`` (the canvas curves) with ``core.nurbs.EPCurve.evaluate``;
- ``Character.skinMatrices`` (the mesh's joint matrices) with ``core.skinning.pose_matrices``,
  rotations (the hinged jaw) and pure translations (the paper's joints) both;
- ``math3d.lookAt`` / ``perspective`` (the cameras the page sends with mesh strokes) with
  ``core.camera.look_at`` / ``perspective``;
- ``math3d.fromQuaternion`` with ``core.quaternion.to_matrix``;
- ``layout.canvasToLayout`` (where a canvas sample is drawn on the layout) with
  ``core.character.Canvas.to_layout`` (which the gateway's ``sample`` messages use too), and
  ``layout.CANVAS_RANGE`` (where the page clamps a pointer) with ``core.events.CANVAS_RANGE``;
- ``camera.unproject`` / ``project`` (the page's picking and drawing of edit points) with
  ``core.camera.pixel_ray`` (the ray the server casts for the same pixel).

JavaScript computes in float64 (the matrices are stored in Float32Array, so those compare to
float32 precision); the tolerances below are stated per rule.
"""
from __future__ import annotations

import functools
import http.server
import threading

import numpy as np
import pytest

from core import camera, events, quaternion, skinning
from core.character import Canvas
from core.nurbs import EPCurve
from tests.conftest import ROOT

STATIC = ROOT / "service" / "web" / "static"


@pytest.fixture(scope="module")
def page(browser):
    """A blank page on the origin that serves the page's modules (no studio behind it)."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(STATIC))
    handler.log_message = lambda *a, **k: None
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        pg = browser.new_page()
        pg.goto(f"http://127.0.0.1:{httpd.server_address[1]}/math3d.js")
        yield pg
        pg.close()
    finally:
        httpd.shutdown()
        httpd.server_close()


def run(page, module: str, body: str, arg):
    """``body`` (a JS function body with ``m``, the module, and ``arg``) run in the page."""
    return page.evaluate(f"async (arg) => {{ const m = await import('/{module}'); {body} }}", arg)


def test_ep_curve_is_the_cores(page):
    """The canvas curve the page draws through a region's edit points is the core's EP curve."""
    rng = np.random.default_rng(25)
    steps = 12
    cases = [rng.uniform(-1, 1, size=(k, d)) for k in (3, 4, 5, 6, 9) for d in (2, 3)]
    got = run(page, "math3d.js", "return arg.map((pts) => m.epCurve(pts, %d));" % steps,
              [c.tolist() for c in cases])
    for pts, js in zip(cases, got):
        k = len(pts)
        u = np.concatenate([i + np.arange(steps) / steps for i in range(k - 1)] + [[k - 1]])
        assert np.abs(np.asarray(js) - EPCurve(pts).evaluate(u)).max() < 1e-12, k


def test_ep_curve_of_two_points_is_their_segment(page):
    got = run(page, "math3d.js", "return m.epCurve(arg, 12);", [[0.0, 0.0], [1.0, 2.0]])
    assert np.allclose(got, [[0.0, 0.0], [1.0, 2.0]])
    assert np.allclose(EPCurve(np.array(got)).evaluate([0.5]), [[0.5, 1.0]])


def test_skin_matrices_are_the_cores(page):
    """The page's joint matrices are ``core.skinning.pose_matrices``: a moved joint with no
    rotation is a translation by its offset; a hinged one also carries its rotation."""
    rng = np.random.default_rng(7)
    J = 6
    rest = rng.uniform(-0.1, 0.1, size=(J, 3))
    positions = rest + rng.uniform(-0.01, 0.01, size=(J, 3))
    rotations = np.tile([0.0, 0.0, 0.0, 1.0], (J, 1))
    for j in (1, 4):                                   # two hinged joints, two angles
        rotations[j] = quaternion.from_axis_angle(rng.normal(size=3), 0.2 * j)
    body = ("const C = (await import('/character.js')).Character;"
            "const me = {joints: arg.joints, rest: arg.rest, playback: null,"
            " positions: Float32Array.from(arg.positions),"
            " rotations: arg.rotations ? Float32Array.from(arg.rotations) : null};"
            "return Array.from(C.prototype.skinMatrices.call(me));")
    for rot in (None, rotations):
        arg = {"joints": [f"j{j}" for j in range(J)], "rest": rest.tolist(),
               "positions": positions.ravel().tolist(),
               "rotations": None if rot is None else rot.ravel().tolist()}
        js = np.asarray(run(page, "math3d.js", body, arg)).reshape(J, 4, 4).transpose(0, 2, 1)
        # the page's inputs are float32 (as the pose frames carry them): the core on the same
        want = skinning.pose_matrices(rest, positions.astype(np.float32),
                                      None if rot is None else rot.astype(np.float32))
        assert np.abs(js - want).max() < 1e-6, "rotations" if rot is not None else "translations"


def test_cameras_are_the_cores(page):
    """The view and projection the page sends with a mesh stroke are the core's."""
    rng = np.random.default_rng(3)
    for _ in range(8):
        eye, target = rng.uniform(-2, 2, size=3), rng.uniform(-0.2, 0.2, size=3)
        fov, aspect, near, far = rng.uniform(20, 70), rng.uniform(0.5, 2.5), 0.01, rng.uniform(5, 50)
        got = run(page, "math3d.js", "return [Array.from(m.lookAt(arg[0], arg[1])),"
                                     " Array.from(m.perspective(arg[2], arg[3], arg[4], arg[5]))];",
                  [eye.tolist(), target.tolist(), fov, aspect, near, far])
        view, proj = (camera.matrix_from_column_major(g) for g in got)
        assert np.abs(view - camera.look_at(eye, target)).max() < 1e-6
        assert np.allclose(proj, camera.perspective(fov, aspect, near, far), rtol=1e-6, atol=1e-6)


def test_quaternion_matrix_is_the_cores(page):
    rng = np.random.default_rng(11)
    qs = rng.normal(size=(10, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    got = run(page, "math3d.js", "return arg.map((q) => Array.from(m.fromQuaternion(q)));", qs.tolist())
    for q, js in zip(qs, got):
        m = camera.matrix_from_column_major(js)
        assert np.abs(m[:3, :3] - quaternion.to_matrix(q)).max() < 1e-6
        assert np.array_equal(m[3], [0, 0, 0, 1]) and np.array_equal(m[:3, 3], [0, 0, 0])


def test_layout_is_the_cores(page, default_character):
    """A canvas sample is drawn where the core puts it on the layout: the default character's
    canvases and random boxes, points inside and a little past the edge."""
    rng = np.random.default_rng(21)
    boxes = [c.rect for c in default_character.setup.canvases]
    for _ in range(6):
        x0, y0 = rng.uniform(0, 0.6, size=2)
        boxes.append((x0, y0, x0 + rng.uniform(0.05, 0.4), y0 + rng.uniform(0.05, 0.4)))
    points = rng.uniform(*events.CANVAS_RANGE, size=(16, 2)).tolist() + [[0, 0], [1, 1], [0.5, 0.25]]
    got = run(page, "layout.js", "return arg.boxes.map((b) => arg.points.map(([x, y]) => m.canvasToLayout(b, x, y)));",
              {"boxes": [list(b) for b in boxes], "points": points})
    for box, js in zip(boxes, got):
        c = Canvas("c", "r", box)
        want = [c.to_layout(p) for p in points]
        assert np.abs(np.asarray(js) - want).max() < 1e-15, box
        assert np.allclose([c.to_canvas(q) for q in js], points, atol=1e-12)


def test_the_page_clamps_pointers_to_the_cores_canvas_range(page):
    assert tuple(run(page, "layout.js", "return m.CANVAS_RANGE;", None)) == events.CANVAS_RANGE


def test_picking_is_the_cores_pixel_ray(page):
    """The page finds edit points under the pointer by projecting them (``camera.project``) and
    drags them by unprojecting (``camera.unproject``); the server casts ``core.camera.pixel_ray``
    for the same pixel: the page's near and far points lie on that ray, and project back."""
    rng = np.random.default_rng(5)
    for _ in range(8):
        eye, target = rng.uniform(-2, 2, size=3), rng.uniform(-0.2, 0.2, size=3)
        fov, near, far = rng.uniform(20, 70), 0.05, rng.uniform(5, 50)
        viewport = [float(rng.integers(0, 200)), float(rng.integers(0, 100)), float(rng.integers(200, 900)),
                    float(rng.integers(150, 700))]
        view, proj = camera.look_at(eye, target), camera.perspective(fov, viewport[2] / viewport[3], near, far)
        px, py = viewport[0] + rng.uniform(0, viewport[2]), viewport[1] + rng.uniform(0, viewport[3])
        got = run(page, "camera.js", "const d3 = await import('/math3d.js');"
                  "const v = d3.lookAt(arg.eye, arg.target), p = d3.perspective(arg.fov, arg.vp[2] / arg.vp[3], arg.near, arg.far);"
                  "const a = m.unproject(v, p, arg.vp, arg.px, arg.py, -1), b = m.unproject(v, p, arg.vp, arg.px, arg.py, 1);"
                  "return [a, b, m.project(v, p, arg.vp, a), m.project(v, p, arg.vp, b)];",
                  {"eye": eye.tolist(), "target": target.tolist(), "fov": fov, "near": near, "far": far,
                   "vp": viewport, "px": px, "py": py})
        a, b, pa, pb = (np.asarray(g) for g in got)
        origin, direction = camera.pixel_ray(px, py, view, proj, viewport)
        scale = np.linalg.norm(b - origin)
        # float32 matrices on the page: the near point to ~1e-6 of the scene, the far one relative to its distance
        assert np.abs(a - origin).max() < 1e-4 * max(1.0, np.linalg.norm(origin)), (a, origin)
        assert np.linalg.norm(np.cross((b - a) / np.linalg.norm(b - a), direction)) < 1e-4 * max(1.0, scale)
        assert float((b - a) @ direction) > 0
        assert np.abs(pa[:2] - [px, py]).max() < 1e-2 and np.abs(pb[:2] - [px, py]).max() < 0.5


def test_the_modules_load_without_a_studio(page):
    """The modules above import nothing that needs the studio (they load on a bare origin)."""
    assert run(page, "character.js", "return typeof m.Character;", None) == "function"
    assert run(page, "layout.js", "return typeof m.LayoutView;", None) == "function"
