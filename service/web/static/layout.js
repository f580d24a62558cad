// 2D canvas mode (paper §4.2.1): the selected character's canvas layout, one labelled box per
// canvas ([data-canvas=NAME]); drawing in a box sends canvas samples in that canvas's own
// [0, 1]^2 (y up). The boxes (labels, per-region gesture hints), the canvas curves (the EP
// curve through the state's edit points) and the edit points are drawn on an opaque 2D canvas
// at the full device resolution, redrawn only when they change (a state, the selection); the
// live strokes (the page's own, and other sources': `sample` echoes of tablets, replays, other
// pages, with their pen cursors) on a small transparent canvas over it, sized to them.
import { epCurve } from "./math3d.js";
import { extentRecorder, placeOverlay } from "./overlay.js";
import { capture, isPrimaryDraw, onPointerMoves, pickRadius, pointerMessage, Press } from "./pointer.js";

/** A changed "held at N %" mark is drawn at most this often (ms). */
const HELD_REDRAW_MS = 250;

const REGION_COLORS = ["#ffb74d", "#4fc3f7", "#aed581", "#f06292", "#ba68c8", "#4db6ac",
  "#fff176", "#ff8a65", "#90caf9", "#e57373", "#81c784", "#ce93d8"];

/** The gesture that works in each region, by its name (the README's and docs/studio.md's):
 *  shown in its box and under the region menu. */
const HINTS = [
  [/brow/, "high line = brow up · low = down · ⌒ lifts the middle"],
  [/lid/, "stroke low (downward) = close · high = wide"],
  [/mouth_corners|corner/, "U = smile · ∩ = frown"],
  [/jaw/, "low stroke = open the mouth"],
  [/lip_upper/, "high = lip up (sneer) · low = down"],
  [/lip_lower/, "low = lip down · high = up"],
  [/lip/, "high = up · low = down"],
  [/cheek/, "high = cheek up (smile) · low = down"],
  [/nose/, "up = sneer · sideways = twist"],
];

/** The canvas coordinates a sample may have (core/events.py's CANVAS_RANGE: a little past the
 *  canvas's edge); a pointer further out is clamped to it. */
export const CANVAS_RANGE = [-1, 2];

/** A canvas's own coordinates -> layout coordinates, `box` = [x0, y0, x1, y1] in the layout
 *  (core/character.py's Canvas.to_layout; tests/web/test_page_rules.py holds the two together). */
export function canvasToLayout(box, x, y) {
  const [x0, y0, x1, y1] = box;
  return [x0 + x * (x1 - x0), y0 + y * (y1 - y0)];
}

/** The hint for a region: the gesture that poses it. */
export function regionHint(region) {
  for (const [re, text] of HINTS) if (re.test(region)) return text;
  return "draw left to right: the box's top is up, its bottom down";
}

/** `hex` (#rrggbb) mixed with `base` by `f` (0: base, 1: hex), as rgb(). */
function mix(hex, base, f) {
  const c = (h, i) => parseInt(h.slice(i, i + 2), 16);
  return `rgb(${[1, 3, 5].map((i) => Math.round(c(base, i) + (c(hex, i) - c(base, i)) * f)).join(",")})`;
}

/** The mark of a region the reach limits held back to `factor` of its stroke. */
export function heldText(factor) {
  return `held at ${Math.round(100 * factor)} %`;
}

export function regionColor(character, region) {
  const names = Object.keys(character.regions);
  return REGION_COLORS[Math.max(0, names.indexOf(region)) % REGION_COLORS.length];
}

export class LayoutView {
  constructor(app, root) {
    this.app = app;
    this.root = root;               // [data-layout]
    this.character = null;
    this.boxes = new Map();         // canvas name -> element
    this.local = new Map();         // pointerId -> {canvas, points: [[lx, ly]], live}
    this.presses = new Map();       // pointerId -> {press: Press, region, index, group} (on an edit point)
    this.echoes = new Map();        // source -> {points, down, last, pressure, until}
    this.overlay = document.createElement("canvas");   // opaque: boxes, labels, hints, curves
    this.overlay.className = "layout-overlay";
    this.trail = document.createElement("canvas");     // transparent, sized to the live strokes
    this.trail.className = "layout-trail";
    this.trailDirty = false;   // the page's own live strokes changed (the trail layer)
    this.echoDirty = false;    // other sources' strokes changed (the trail layer)
    this.dirty = true;         // the boxes and curves changed (the layout canvas)
    this.heldPending = false;  // a held mark changed (drawn within HELD_REDRAW_MS)
    this.heldDrawn = 0;
    root.addEventListener("contextmenu", (e) => e.preventDefault());   // no long-press menu on touch
    new ResizeObserver(() => this.fit()).observe(root.parentElement);
  }

  show(character) {
    this.character = character;
    this.root.replaceChildren();
    this.boxes.clear();
    this.root.style.setProperty("--aspect", character.layoutAspect);
    for (const c of character.canvases) {
      const [x0, y0, x1, y1] = c.box;
      const box = document.createElement("div");
      box.className = "canvas-box";
      box.dataset.canvas = c.name;
      box.dataset.region = c.region;
      box.style.left = `${x0 * 100}%`;
      box.style.top = `${(1 - y1) * 100}%`;
      box.style.width = `${(x1 - x0) * 100}%`;
      box.style.height = `${(y1 - y0) * 100}%`;
      box.style.setProperty("--region", regionColor(character, c.region));
      const label = document.createElement("span");
      label.className = "canvas-label";
      label.textContent = c.name === c.region ? c.name : `${c.name} → ${c.region}`;
      box.append(label);
      box.title = `${c.name === c.region ? c.region : `${c.name} → ${c.region}`}: ${regionHint(c.region)} · rest on a dot, then drag, to edit it`;
      box.dataset.hint = regionHint(c.region);
      box.dataset.title = box.title;
      this.bind(box, c);
      this.root.append(box);
      this.boxes.set(c.name, box);
    }
    this.root.append(this.overlay, this.trail);
    this.heldKey = null;
    this.limitedChanged();
    this.fit();
  }

  /** The selected character's latest pose held some regions back (reach limits): their boxes
   *  say so ("held at 60 %", `data-limited` = the factor), until a pose no longer holds them. */
  limitedChanged() {
    const limited = this.character?.limited || {};
    // Redraw the layout canvas only when a mark's text changes, and then at most every
    // HELD_REDRAW_MS, not for every pose of a stroke held a little more or less (a stroke on
    // the face held by the limits changed it ~9 times a second, and each redraw of the
    // full-resolution layout costs about a frame in software).
    const key = Object.entries(limited).map(([r, f]) => `${r}:${heldText(f)}`).sort().join();
    if (key !== this.heldKey) { this.heldKey = key; this.heldPending = true; }
    for (const [name, box] of this.boxes) {
      const f = limited[this.character.canvasOf(name)?.region];
      if (typeof f === "number") {
        box.dataset.limited = String(f);
        box.title = `${heldText(f)} by its reach limits (the stroke went further than this face moves) · ${box.dataset.hint}`;
      } else if (box.dataset.limited !== undefined) {
        delete box.dataset.limited;
        box.title = box.dataset.title;
      }
    }
  }

  fit() {
    if (!this.character) return;
    const pane = this.root.parentElement;
    // The boxes use the space the pane has: the layout stretches to fill it, up to twice its
    // own aspect either way (canvas coordinates are each box's own [0, 1]^2, so a stretched box
    // means the same strokes, drawn bigger).
    const aspect = this.character.layoutAspect, W = Math.max(10, pane.clientWidth - 8), H = Math.max(10, pane.clientHeight - 8);
    const a = Math.max(aspect / 2, Math.min(aspect * 2, W / H));
    const w = Math.min(W, H * a), h = w / a;
    this.root.style.width = `${w}px`;
    this.root.style.height = `${h}px`;
    // The canvas at the device resolution of the size the layout got (the pane's flex box may
    // shrink it a little): drawn 1:1, its labels and hints are never rescaled.
    const dpr = window.devicePixelRatio || 1, got = this.root.getBoundingClientRect();
    this.overlay.width = Math.round(got.width * dpr);
    this.overlay.height = Math.round(got.height * dpr);
    this.dirty = true;
  }

  /** Canvas coordinates (y up) of a pointer event relative to a box. */
  canvasXY(box, e) {
    const r = box.getBoundingClientRect();
    const clamp = (v) => Math.max(CANVAS_RANGE[0], Math.min(CANVAS_RANGE[1], v));
    return { x: clamp((e.clientX - r.left) / r.width), y: clamp(1 - (e.clientY - r.top) / r.height) };
  }

  toLayout(canvas, x, y) {
    const c = this.character.canvasOf(canvas);
    return c ? canvasToLayout(c.box, x, y) : null;
  }

  /** Edit points of the region's curve when it lies on this canvas. */
  editPoints(canvas) {
    const st = this.character.stateRegions()[canvas.region];
    return st && st.surface === "canvas" && st.canvas === canvas.name ? st.edit_points : null;
  }

  pick(box, canvas, e) {
    const eps = this.editPoints(canvas);
    if (!eps) return -1;
    const r = box.getBoundingClientRect();
    let best = -1, bestD = pickRadius(e);
    eps.forEach(([x, y], i) => {
      const d = Math.hypot(r.left + x * r.width - e.clientX, r.top + (1 - y) * r.height - e.clientY);
      if (d < bestD) { best = i; bestD = d; }
    });
    return best;
  }

  bind(box, canvas) {
    const app = this.app;
    const fields = () => ({ character: this.character.name, surface: "canvas", canvas: canvas.name });
    const where = (ev) => this.canvasXY(box, ev);
    const startStroke = (down) => {
      const { x, y } = where(down);
      this.local.set(down.pointerId, { canvas: canvas.name, points: [this.toLayout(canvas.name, x, y)], live: true });
      app.latency.sent([down.timeStamp], this.character.name);
      app.conn.send(pointerMessage(down, "down", where, fields()));
      this.trailDirty = true;
    };
    box.addEventListener("pointerdown", (e) => {
      if (!isPrimaryDraw(e) && e.pointerType === "mouse") return;
      capture(box, e);
      app.selectRegion(canvas.region);
      const index = this.pick(box, canvas, e);
      if (index >= 0) {
        // On a dot: resting on it grabs it (a drag = one undo step); moving on at once draws.
        const press = new Press(e, () => { box.classList.add("dragging"); this.dirty = true; });
        this.presses.set(e.pointerId, { press, region: canvas.region, index, group: app.newGroup() });
        return;
      }
      startStroke(e);
    });
    onPointerMoves(box, (e, samples) => {
      const p = this.presses.get(e.pointerId);
      if (p) {
        if (!p.press.decided && !p.press.movedOn(e, samples) && !p.press.grabbed) return;
        if (p.press.grabbed) {
          const { x, y } = where(samples.at(-1));
          app.liveCommand(`ep:${p.region}`, this.character.name, "move_edit_point",
            { region: p.region, index: p.index, x, y, group: p.group });
          return;
        }
        this.presses.delete(e.pointerId);
        startStroke(p.press.down);
      }
      const s = this.local.get(e.pointerId);
      if (!s || !s.live) return;
      for (const c of samples) {
        const { x, y } = where(c);
        s.points.push(this.toLayout(canvas.name, x, y));
      }
      app.latency.sent(samples.map((c) => c.timeStamp), this.character.name);
      app.conn.send(pointerMessage(e, "move", where, fields(), samples));
      this.trailDirty = true;
    });
    const end = (phase) => (e) => {
      const p = this.presses.get(e.pointerId);
      if (p) {
        p.press.cancel();
        this.presses.delete(e.pointerId);
        box.classList.remove("dragging");
        return;
      }
      const s = this.local.get(e.pointerId);
      if (!s || !s.live) return;
      s.live = false;
      s.ended = performance.now();
      app.conn.send(pointerMessage(e, phase, where, fields()));
      this.trailDirty = true;
    };
    box.addEventListener("pointerup", end("up"));
    box.addEventListener("pointercancel", end("cancel"));
  }

  /** Whether one of the page's own strokes is being drawn on the layout. */
  get drawing() { return [...this.local.values()].some((s) => s.live); }

  /** A `sample` echo from any source: the live stroke and the pen cursor. */
  echo(msg) {
    if (!this.character || msg.character !== this.character.name) return;
    let p = null;
    if (typeof msg.layout_x === "number" && typeof msg.layout_y === "number") p = [msg.layout_x, msg.layout_y];
    else if (msg.surface === "canvas" && msg.canvas && typeof msg.x === "number") p = this.toLayout(msg.canvas, msg.x, msg.y);
    if (!p) return;
    let e = this.echoes.get(msg.source);
    if (!e || msg.phase === "down") {
      e = { points: [], down: true, source: msg.source, pointer: msg.source === this.app.source };
      this.echoes.set(msg.source, e);
    }
    e.points.push(p);
    if (e.points.length > 4000) e.points.splice(0, e.points.length - 4000);
    e.last = p;
    e.pressure = msg.pressure ?? 1;
    e.down = msg.phase === "down" || msg.phase === "move";
    e.seen = performance.now();
    this.app.diag.echoes = (this.app.diag.echoes || 0) + 1;
    this.app.diag.lastEcho = { source: msg.source, x: p[0], y: p[1], phase: msg.phase };
    this.echoDirty = true;
  }

  /** Redraw what changed (called once per animation frame): the boxes and curves when a state
   *  or the selection changed, the live strokes while drawing or fading. */
  draw(now) {
    if (!this.character) return;
    if (this.heldPending && performance.now() - this.heldDrawn >= HELD_REDRAW_MS) { this.heldPending = false; this.dirty = true; }
    const fading = [...this.echoes.values()].some((e) => !e.down && now - e.seen < 2000 + 100)
      || [...this.local.values()].some((s) => !s.live);
    if (this.echoDirty || this.trailDirty || fading || this.dirty) { this.echoDirty = this.trailDirty = false; this.drawTrails(now); }
    if (!this.dirty) return;
    this.dirty = false;
    this.heldDrawn = performance.now();
    // The canvas is opaque and draws the boxes too (the DOM boxes under it take the input):
    // one opaque layer to composite, not a transparent one over the page. It is drawn at the
    // full device resolution whatever the 3D view's render scale: its labels and hints stay
    // sharp while a stroke is drawn.
    const cv = this.overlay, g = cv.getContext("2d", { alpha: false });
    const W = cv.width, H = cv.height, dpr = window.devicePixelRatio || 1;
    const L = (p) => [p[0] * W, (1 - p[1]) * H];
    g.fillStyle = "#202329";
    g.fillRect(0, 0, W, H);
    for (const c of this.character.canvases) {
      const [x0, y0, x1, y1] = c.box;
      const color = regionColor(this.character, c.region);
      const selected = c.region === this.app.selectedRegion;
      const [bx, by, bw, bh] = [x0 * W, (1 - y1) * H, (x1 - x0) * W, (y1 - y0) * H];
      g.fillStyle = mix(color, "#23262c", selected ? 0.18 : 0.09);
      g.strokeStyle = selected ? color : mix(color, "#202329", 0.7);
      g.lineWidth = 1.5 * dpr;
      g.beginPath();
      g.roundRect(bx + dpr, by + dpr, bw - 2 * dpr, bh - 2 * dpr, 4 * dpr);
      g.fill();
      g.stroke();
      g.fillStyle = color;
      g.globalAlpha = 0.85;
      g.font = `${11 * dpr}px system-ui, sans-serif`;
      g.textBaseline = "top";
      g.fillText(c.name === c.region ? c.name : `${c.name} → ${c.region}`, bx + 5 * dpr, by + 4 * dpr, bw - 8 * dpr);
      const held = this.character.limited?.[c.region];
      if (bh > 34 * dpr && typeof held !== "number") {   // the gesture that works here, when there is room
        g.globalAlpha = selected ? 0.75 : 0.45;
        g.fillStyle = "#c8ccd2";
        g.font = `${10 * dpr}px system-ui, sans-serif`;
        g.textBaseline = "bottom";
        g.fillText(regionHint(c.region), bx + 5 * dpr, by + bh - 4 * dpr, bw - 10 * dpr);
      }
      if (typeof held === "number") {       // the reach limits held this region back: its mark in place of the hint
        g.globalAlpha = 1;
        g.strokeStyle = "#ff8a65";
        g.lineWidth = 2.5 * dpr;
        g.setLineDash([6 * dpr, 4 * dpr]);
        g.beginPath();
        g.roundRect(bx + 2.5 * dpr, by + 2.5 * dpr, bw - 5 * dpr, bh - 5 * dpr, 4 * dpr);
        g.stroke();
        g.setLineDash([]);
        g.fillStyle = "#ff8a65";
        g.font = `600 ${11 * dpr}px system-ui, sans-serif`;
        g.textBaseline = "bottom";
        g.fillText(heldText(held), bx + 6 * dpr, by + bh - 5 * dpr, bw - 12 * dpr);
      }
      g.globalAlpha = 1;
    }
    g.textBaseline = "alphabetic";
    // Curves and edit points of every canvas curve.
    for (const c of this.character.canvases) {
      const eps = this.editPoints(c);
      if (!eps) continue;
      const color = regionColor(this.character, c.region);
      const pts = epCurve(eps.map((q) => this.toLayout(c.name, q[0], q[1])), 16).map(L);
      g.strokeStyle = color;
      g.lineWidth = 3 * dpr;
      g.beginPath();
      pts.forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y)));
      g.stroke();
      for (const q of eps) {
        const [x, y] = L(this.toLayout(c.name, q[0], q[1]));
        g.fillStyle = "#fff";
        g.beginPath(); g.arc(x, y, 5.5 * dpr, 0, 2 * Math.PI); g.fill();
        g.fillStyle = color;
        g.beginPath(); g.arc(x, y, 3.5 * dpr, 0, 2 * Math.PI); g.fill();
      }
    }
  }

  /** The live strokes, on their own transparent layer sized to them (overlay.js): the page's
   *  own (fading after the pen lifts) and other sources' (pen tablets, replays, other pages)
   *  with a pen cursor. */
  drawTrails(now) {
    const root = this.root, W = root.clientWidth, H = root.clientHeight;
    const L = (p) => [p[0] * W, (1 - p[1]) * H];
    const rec = extentRecorder();
    this.trails(rec.g, now, L);
    const g = placeOverlay(this.trail, rec.box, W, H);
    if (g) this.trails(g, now, L);
  }

  trails(g, now, L) {
    g.lineCap = g.lineJoin = "round";
    for (const [id, s] of this.local) {
      const age = s.live ? 0 : now - s.ended;
      if (age > 600) { this.local.delete(id); continue; }
      g.globalAlpha = s.live ? 0.9 : 0.9 * (1 - age / 600);
      g.strokeStyle = "#fff";
      g.lineWidth = 2;
      g.beginPath();
      s.points.map(L).forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y)));
      g.stroke();
    }
    g.globalAlpha = 1;
    // Other sources (pen tablets, replays, other pages): live stroke + pen cursor.
    for (const [src, e] of this.echoes) {
      const age = e.down ? 0 : now - e.seen;
      if (age > 2000) { this.echoes.delete(src); continue; }
      if (e.pointer) continue;   // the page's own stroke, drawn from its pointer events
      const alpha = e.down ? 1 : 1 - age / 2000;
      g.globalAlpha = 0.85 * alpha;
      g.strokeStyle = "#80deea";
      g.lineWidth = 2.5 ;
      g.beginPath();
      e.points.map(L).forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y)));
      g.stroke();
      const [x, y] = L(e.last);
      g.globalAlpha = alpha;
      g.strokeStyle = "#80deea";
      g.lineWidth = 2;
      g.beginPath(); g.arc(x, y, (5 + 9 * e.pressure) , 0, 2 * Math.PI); g.stroke();
      g.beginPath(); g.moveTo(x - 14 , y); g.lineTo(x + 14 , y); g.moveTo(x, y - 14 ); g.lineTo(x, y + 14 ); g.stroke();
      g.font = `${11 }px system-ui, sans-serif`;
      g.fillStyle = "#80deea";
      g.fillText(src, x + 12 , y - 12 );
      g.globalAlpha = 1;
    }
  }
}
