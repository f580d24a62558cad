// The live 3D view ([data-view="face"]): every loaded character side by side, each in its own
// viewport with an orbit camera (shared yaw/pitch/zoom), skinned on the GPU from the published
// joints. Drawing on it sends mesh samples in the camera form (px, py + view/projection/viewport,
// docs/events.md): ray casting stays on the server. A 2D overlay draws the curves, their edit
// points (drag one to move its joint: move_edit_point_world) and the stroke being drawn.
import { OrbitCamera, project, unproject } from "./camera.js";
import { add, epCurve, scale, sub } from "./math3d.js";
import { regionColor } from "./layout.js";
import { extentRecorder, placeOverlay } from "./overlay.js";
import { capture, isPrimaryDraw, onPointerMoves, pickRadius, pointerMessage, Press } from "./pointer.js";
import { Renderer } from "./renderer.js";

/** After this long without a change, one frame at full quality (ms). */
const REFINE_MS = 300;

export class FaceView {
  constructor(app, canvas, overlay) {
    this.app = app;
    this.canvas = canvas;
    this.overlay = overlay;
    this.renderer = new Renderer(canvas);
    this.cameras = new Map();        // character -> OrbitCamera
    this.order = [];                 // characters shown, left to right
    this.strokes = new Map();        // pointerId -> {character, points: [[px, py]], camera}
    this.drags = new Map();          // pointerId -> {kind: "orbit"|"pan"|"edit", ...}
    this.touches = new Map();        // pointerId -> [x, y] of touch pointers on the view
    this.gesture = null;
    this.billboardMode = false;
    this.dirty = true;
    this.meshDirty = false;
    this.posed = new Set();          // characters whose joints changed since the last frame
    this.refineAt = null;
    this.bind();
    this.pane = canvas.parentElement;
    new ResizeObserver(() => { this.dirty = true; }).observe(this.pane);
  }

  add(character) {
    this.renderer.addMesh(character.name, character.mesh);
    this.renderer.setJoints(character.name, character.skinMatrices());
    const cam = new OrbitCamera(character.face.center, character.face.radius);
    cam.reach = (target, dir) => character.reach(target, dir);
    cam.extent = 2.2 * character.radius;
    const first = this.cameras.values().next().value;
    if (first) { cam.yaw = first.yaw; cam.pitch = first.pitch; }
    this.cameras.set(character.name, cam);
    if (!this.order.includes(character.name)) this.order.push(character.name);
    this.dirty = true;
  }

  remove(name) {
    this.order = this.order.filter((n) => n !== name);
    this.cameras.delete(name);
    this.renderer.meshes.delete(name);
    this.dirty = true;
  }

  /** A new pose: drawn in the next frame (the mesh only). */
  poseChanged(character) {
    this.posed.add(character.name);      // uploaded once, in the next frame (no GL work per message)
    this.meshDirty = true;
  }

  /** The grid of viewports: as many columns as keeps each cell the largest square. */
  grid() {
    const n = this.order.length || 1, W = this.pane.clientWidth, H = this.pane.clientHeight;
    let best = { cols: 1, rows: n, size: 0 };
    for (let cols = 1; cols <= n; cols++) {
      const rows = Math.ceil(n / cols), size = Math.min(W / cols, H / rows);
      if (size > best.size) best = { cols, rows, size };
    }
    return { ...best, w: W / best.cols, h: H / best.rows };
  }

  /** Viewport [x, y, w, h] (CSS px, y from the top) of each shown character. */
  viewport(name) {
    const i = Math.max(0, this.order.indexOf(name)), g = this.grid();
    return [(i % g.cols) * g.w, Math.floor(i / g.cols) * g.h, g.w, g.h];
  }

  /** The character whose viewport holds the pixel (px, py). */
  at(px, py) {
    const g = this.grid();
    const col = Math.max(0, Math.min(g.cols - 1, Math.floor(px / g.w)));
    const row = Math.max(0, Math.min(g.rows - 1, Math.floor(py / g.h)));
    return this.order[Math.min(this.order.length - 1, row * g.cols + col)];
  }

  matrices(name) {
    const cam = this.cameras.get(name), vp = this.viewport(name);
    return { cam, vp, view: cam.view(), proj: cam.projection(vp[2] / Math.max(1, vp[3])) };
  }

  /** The camera form of docs/events.md for a character's viewport. */
  cameraForm(name) {
    const { vp, view, proj } = this.matrices(name);
    return { view: Array.from(view), projection: Array.from(proj), viewport: vp };
  }

  setView(which) {
    for (const c of this.cameras.values()) c.setView(which);
    this.dirty = true;
  }

  /** Frame every character's face, keeping the direction of view. */
  frameAll() {
    for (const name of this.order) {
      const ch = this.app.characters.get(name), cam = this.cameras.get(name);
      const [yaw, pitch] = [cam.yaw, cam.pitch];
      cam.frame(ch.face.center, ch.face.radius);
      [cam.yaw, cam.pitch] = [yaw, pitch];
    }
    this.dirty = true;
  }

  offset(e) {
    const r = this.canvas.getBoundingClientRect();
    return [e.clientX - r.left, e.clientY - r.top];
  }

  /** World edit points of every curve of a character: {region: [[x, y, z]...]}. */
  worldEditPoints(ch) { return ch.state?.world_edit_points || {}; }

  pick(name, px, py, radius) {
    const ch = this.app.characters.get(name);
    const { vp, view, proj } = this.matrices(name);
    let best = null, bestD = radius;
    for (const [region, pts] of Object.entries(this.worldEditPoints(ch))) {
      pts.forEach((p, index) => {
        const s = project(view, proj, vp, p);
        if (!s) return;
        const d = Math.hypot(s[0] - px, s[1] - py);
        if (d < bestD) { bestD = d; best = { region, index, depth: s[2] }; }
      });
    }
    return best;
  }

  bind() {
    const el = this.canvas, app = this.app;
    el.addEventListener("contextmenu", (e) => e.preventDefault());
    el.addEventListener("wheel", (e) => {
      e.preventDefault();
      const f = Math.exp(e.deltaY * 0.0015);
      for (const c of this.cameras.values()) c.zoom(f);
      this.dirty = true;
    }, { passive: false });
    el.addEventListener("pointerdown", (e) => {
      capture(el, e);
      const [px, py] = this.offset(e);
      const name = this.at(px, py);
      if (!name) return;
      if (e.pointerType === "touch") {
        this.touches.set(e.pointerId, [px, py]);
        if (this.touches.size >= 2) { this.startGesture(); return; }
      }
      if (e.pointerType === "mouse" && (e.button === 2 || (e.button === 0 && e.altKey))) {
        this.drags.set(e.pointerId, { kind: "orbit", last: [px, py] });
        return;
      }
      if (e.pointerType === "mouse" && (e.button === 1 || (e.button === 0 && e.shiftKey))) {
        this.drags.set(e.pointerId, { kind: "pan", last: [px, py] });
        return;
      }
      if (e.pointerType === "mouse" && !isPrimaryDraw(e)) return;
      app.selectCharacter(name);
      const hit = this.pick(name, px, py, pickRadius(e));
      if (hit) {
        // On a dot: resting on it grabs it (a drag = one undo step); moving on at once draws.
        app.selectRegion(hit.region);
        const press = new Press(e, () => { el.style.cursor = "grabbing"; this.dirty = true; });
        this.drags.set(e.pointerId, { kind: "edit", character: name, press, group: app.newGroup(), ...hit });
        return;
      }
      this.startStroke(e, name);
    });
    onPointerMoves(el, (e, samples) => {
      const [px, py] = this.offset(e);
      if (this.touches.has(e.pointerId)) {
        this.touches.set(e.pointerId, [px, py]);
        if (this.gesture) { this.moveGesture(); return; }
      }
      const drag = this.drags.get(e.pointerId);
      if (drag) {
        if (drag.kind === "edit" && !drag.press.decided && !drag.press.movedOn(e, samples) && !drag.press.grabbed) return;
        if (drag.kind !== "edit" || drag.press.grabbed) { this.moveDrag(drag, px, py, e); return; }
        this.drags.delete(e.pointerId);
        this.startStroke(drag.press.down, drag.character);
      }
      const s = this.strokes.get(e.pointerId);
      if (!s) return;
      for (const c of samples) s.points.push(this.offset(c));
      app.latency.sent(samples.map((c) => c.timeStamp), s.character);
      app.conn.send(pointerMessage(e, "move", s.where, s.fields, samples));
      this.meshDirty = true;             // the stroke is drawn in the WebGL frame
    });
    const end = (phase) => (e) => {
      this.touches.delete(e.pointerId);
      if (this.gesture && this.touches.size < 2) this.gesture = null;
      if (this.drags.has(e.pointerId)) {
        const d = this.drags.get(e.pointerId);
        this.drags.delete(e.pointerId);
        if (d.kind === "edit") { d.press.cancel(); el.style.cursor = ""; }
        return;
      }
      const s = this.strokes.get(e.pointerId);
      if (!s) return;
      this.strokes.delete(e.pointerId);
      app.conn.send(pointerMessage(e, phase, s.where, s.fields));
      this.dirty = true;
    };
    el.addEventListener("pointerup", end("up"));
    el.addEventListener("pointercancel", end("cancel"));
  }

  /** A stroke on the 3D view from the press `down` (a mesh or, with Billboard on, a billboard stroke). */
  startStroke(down, name) {
    const app = this.app;
    const [px, py] = this.offset(down);
    const camera = this.cameraForm(name);
    const fields = { character: name, camera };
    if (this.billboardMode) {
      const ch = app.characters.get(name);
      const point = ch.regionCentre(app.selectedRegion);
      const normal = scale(this.cameras.get(name).forward(), -1);
      Object.assign(fields, { surface: "billboard", billboard: { point, normal }, region: app.selectedRegion });
    } else {
      fields.surface = "mesh";
    }
    const where = (ev) => { const [x, y] = this.offset(ev); return { px: x, py: y }; };
    this.strokes.set(down.pointerId, { character: name, points: [[px, py]], fields, where });
    app.latency.sent([down.timeStamp], name);
    app.conn.send(pointerMessage(down, "down", where, fields));
    this.dirty = true;
  }

  /** Whether one of the page's own strokes is being drawn on the 3D view. */
  get drawing() { return this.strokes.size > 0; }

  moveDrag(drag, px, py, e) {
    if (drag.kind === "edit") {
      // Keep the edit point at its depth: unproject the pointer at that NDC depth.
      const { vp, view, proj } = this.matrices(drag.character);
      const position = unproject(view, proj, vp, px, py, drag.depth);
      this.app.liveCommand(`epw:${drag.region}`, drag.character, "move_edit_point_world",
        { region: drag.region, index: drag.index, position, group: drag.group });
      return;
    }
    const [dx, dy] = [px - drag.last[0], py - drag.last[1]];
    drag.last = [px, py];
    for (const c of this.cameras.values()) {
      if (drag.kind === "orbit") c.orbit(dx, dy);
      else c.pan(dx, dy, this.pane.clientHeight);
    }
    this.dirty = true;
  }

  startGesture() {
    // A second finger: the first finger's stroke is abandoned (cancel), the two orbit/zoom.
    for (const [id, s] of this.strokes) {
      this.app.conn.send({ type: "pointer", event: "pointercancel", pointerId: id, pointerType: "touch",
        timeStamp: performance.now(), ...s.fields, px: s.points.at(-1)[0], py: s.points.at(-1)[1] });
      this.strokes.delete(id);
    }
    this.drags.clear();
    this.gesture = this.gestureState();
  }

  gestureState() {
    const [a, b] = [...this.touches.values()];
    return { mid: [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2], dist: Math.hypot(a[0] - b[0], a[1] - b[1]) };
  }

  moveGesture() {
    const g = this.gestureState();
    const [dx, dy] = [g.mid[0] - this.gesture.mid[0], g.mid[1] - this.gesture.mid[1]];
    const f = this.gesture.dist / Math.max(1, g.dist);
    for (const c of this.cameras.values()) { c.orbit(dx, dy); c.zoom(f); }
    this.gesture = g;
    this.dirty = true;
  }

  /** Choose the 3D render resolution from the cost of a frame (Renderer.calibrate). */
  calibrate() {
    const scale = this.renderer.calibrate(() => this.draw(true));
    this.dirty = true;
    return { scale, frameMs: this.renderer.frameMs, quality: this.renderer.quality };
  }

  /** A copy of the 3D view as drawn now (the WebGL canvas keeps no drawing buffer between
   *  frames: preserveDrawingBuffer is off), in a 2D canvas at the 3D view's resolution; with
   *  `lod` (a level of detail), that level at full size (the tests compare the levels). */
  snapshot(full = true, lod = null) {
    const R = this.renderer, was = [R.scale, R.lod];
    if (lod !== null) [R.scale, R.lod, full] = [1, lod, false];
    this.draw(true, full);
    const c = document.createElement("canvas");
    [c.width, c.height] = [this.canvas.width, this.canvas.height];
    c.getContext("2d").drawImage(this.canvas, 0, 0);
    [R.scale, R.lod] = was;
    this.dirty = true;
    return c;
  }

  /** Draw every character and its overlay; returns true when something was drawn. Frames
   *  use the fallback quality (Renderer.calibrate); once nothing has changed for REFINE_MS one
   *  frame is drawn at full quality (full size, whole mesh), and then nothing until a change. */
  draw(force, full = false) {
    const R = this.renderer, now = performance.now();
    if (!this.dirty && !this.meshDirty && !force) {
      if (this.refineAt === null || now < this.refineAt) return false;
      full = true;
    }
    // A new pose alone redraws the mesh, not the overlay (its curves come with states; the
    // joint dots of the selected region catch up at the next full redraw).
    const overlay = this.dirty || force || full || !this.overlayDrawn;
    this.overlayDrawn = true;
    this.dirty = this.meshDirty = false;
    this.refineAt = full || (R.scale === 1 && R.lod === 0) ? null : now + REFINE_MS;
    for (const name of this.posed) {
      const ch = this.app.characters.get(name);
      if (ch && R.meshes.has(name)) R.setJoints(name, ch.skinMatrices());
    }
    this.posed.clear();
    R.resize(full);
    R.clear();
    const drawn = [];
    for (const name of this.order) {
      const ch = this.app.characters.get(name);
      const { cam, vp, view, proj } = this.matrices(name);
      const quads = [];
      for (const [region, b] of Object.entries(ch.state?.billboards || {})) {
        const [sw, sh] = Array.isArray(b.size) ? b.size : [b.size, b.size];
        const r = scale(b.right, sw / 2), u = scale(b.up, sh / 2);
        const corners = [sub(sub(b.point, r), u), sub(add(b.point, r), u), add(add(b.point, r), u), add(sub(b.point, r), u)];
        const hex = regionColor(ch, region);
        const rgb = [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16) / 255);
        quads.push({ corners, color: [...rgb, region === this.app.selectedRegion ? 0.28 : 0.14], region });
      }
      R.draw(name, vp, view, proj, cam.eye(), quads, undefined, full);
      drawn.push([ch, vp, view, proj, quads]);
    }
    if (this.strokes.size) {               // the page's own live strokes on the face, in this frame
      R.flatBegin();
      for (const s of this.strokes.values()) R.polyline(s.points, this.billboardMode ? [0.5, 0.87, 0.92, 1] : [1, 1, 1, 1], 2);
      R.flatEnd();
    }
    // The overlay (curves, dots, strokes) is a transparent canvas over the WebGL one, sized to
    // what it draws and hidden when it draws nothing: every composited frame blends it, and on
    // a software rasteriser that costs per pixel. Its lines are drawn at the full device
    // resolution whatever the 3D render scale.
    if (overlay) {
      const rec = extentRecorder();
      for (const args of drawn) this.drawOverlay(rec.g, ...args);
      this.placeOverlay(rec.box, drawn);
    }
    return true;
  }

  /** Size and place the overlay canvas over `box` and draw. */
  placeOverlay(box, drawn) {
    const g = placeOverlay(this.overlay, box, this.pane.clientWidth, this.pane.clientHeight);
    if (g) for (const args of drawn) this.drawOverlay(g, ...args);
  }

  drawOverlay(g, ch, vp, view, proj, quads) {
    const app = this.app;
    g.save();
    g.beginPath();
    g.rect(vp[0], vp[1], vp[2], vp[3]);
    g.clip();
    g.lineCap = g.lineJoin = "round";
    // Billboard outlines (the translucent quads are drawn by the renderer).
    for (const q of quads) {
      const s = q.corners.map((p) => project(view, proj, vp, p));
      if (s.some((p) => !p)) continue;
      g.strokeStyle = regionColor(ch, q.region);
      g.globalAlpha = 0.8;
      g.setLineDash([5, 4]);
      g.lineWidth = 1.5;
      g.beginPath();
      s.forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y)));
      g.closePath();
      g.stroke();
      g.setLineDash([]);
      g.globalAlpha = 1;
    }
    // Joints of the selected region.
    if (ch.name === app.selected && app.selectedRegion) {
      for (const j of ch.regions[app.selectedRegion]?.joints || []) {
        const s = project(view, proj, vp, ch.joint(j));
        if (!s) continue;
        g.fillStyle = "rgba(255,255,255,0.35)";
        g.beginPath(); g.arc(s[0], s[1], 3, 0, 2 * Math.PI); g.fill();
      }
    }
    // Curves through the world edit points, and the points themselves; the selected region's
    // in full, the others lighter so the face stays readable.
    for (const [region, pts] of Object.entries(this.worldEditPoints(ch))) {
      if (!pts || pts.length < 2) continue;
      const color = regionColor(ch, region);
      const selected = region === app.selectedRegion && ch.name === app.selected;
      const line = epCurve(pts, 10).map((p) => project(view, proj, vp, p)).filter(Boolean);
      g.globalAlpha = selected ? 1 : 0.6;
      g.strokeStyle = color;
      g.lineWidth = selected ? 3 : 1.6;
      g.beginPath();
      line.forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y)));
      g.stroke();
      const r = selected ? 5 : 3.6;
      for (const p of pts) {
        const s = project(view, proj, vp, p);
        if (!s) continue;
        g.fillStyle = "#fff";
        g.beginPath(); g.arc(s[0], s[1], r, 0, 2 * Math.PI); g.fill();
        g.fillStyle = color;
        g.beginPath(); g.arc(s[0], s[1], r - 1.8, 0, 2 * Math.PI); g.fill();
      }
      g.globalAlpha = 1;
    }
    if (this.order.length > 1 || app.leaders?.[ch.name]) {
      g.fillStyle = ch.name === app.selected ? "#fff" : "rgba(255,255,255,0.6)";
      g.font = "13px system-ui, sans-serif";
      const leader = app.leaders?.[ch.name];
      g.fillText(leader ? `${ch.name} (follows ${leader})` : ch.name, vp[0] + 10, vp[1] + 20);
    }
    g.restore();
  }
}
