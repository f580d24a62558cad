// sketch-express studio: the page's entry point. Loads the characters (GET /api/session,
// /api/character/NAME), opens the WebSocket (/ws), and wires the 3D view, the canvas layout,
// the region / displacement sliders, the pose library and the timeline. docs/studio.md
// documents the DOM contract and the controls; `window.sketchx` is the test/diagnostic hook.
import { Character } from "./character.js";
import { Connection } from "./connection.js";
import { LayoutView } from "./layout.js";
import { Latency } from "./latency.js";
import { Panels } from "./panels.js";
import { TakeControl } from "./takes.js";
import { FaceView } from "./view3d.js";
import { project } from "./camera.js";

const $ = (sel) => document.querySelector(sel);

// Messages of the server and gateway -> what a person should do (docs/studio.md, "Errors").
const HUMAN_ERRORS = [
  [/zero length|under 2 samples/, "That was a tap: press, draw a line, then lift (a box's bottom means down, its top up)."],
  [/wholly off the mesh|off the mesh/, "That stroke missed the head: start it on the face, or turn Billboard on to draw beside it."],
  [/wholly off the (canvas|billboard)/, "That stroke left the box at once: draw inside the box."],
  [/is on no canvas/, "That stroke started between the boxes: start it inside a box."],
  [/nothing to undo/, "Nothing to undo yet."],
  [/nothing to redo/, "Nothing to redo."],
  [/has no curve to edit/, "That region has no curve yet: draw one first."],
  [/billboard sample without a billboard/, "Pick a region first: Billboard draws on a plane through the selected region."],
  [/no keys|no key at time/, "No key there: Set key at two times, then Play."],
  [/keeps no takes/, "This server keeps no takes: start it with --takes DIR (sketchx serve or sketchx studio)."],
  [/take .* exists/, "A take of that name exists already: give the take another name."],
  [/take name .*expected/, "A take name is 1-64 letters, digits, _ - or . (no spaces or slashes)."],
  [/refused this client's CURVE key|does not answer/, "The posing server does not answer: is it still running?"],
];

/** A refused message worded for a person: what to do, not which exception was raised. */
export function humanError(m) {
  const message = String(m.message ?? "");
  for (const [re, text] of HUMAN_ERRORS) if (re.test(message)) return text;
  const plain = message.replace(/^[A-Za-z]+Error: /, "").replace(/^stroke \S+ rejected: /, "");
  return m.field && !plain.includes(m.field) ? `${plain} (${m.field})` : plain || "That did not work.";
}

class Studio {
  constructor() {
    this.characters = new Map();
    this.loading = new Map();
    this.selected = null;
    this.selectedRegion = null;
    this.leaders = {};
    this.live = new Map();              // key -> {inFlight, next}: live commands (drags, sliders)
    this.groups = 0;
    this.latency = new Latency();
    this.diag = { ready: false, seq: {}, poses: {}, states: {}, errors: [], acks: 0, frames: 0, echoes: 0 };
    this.conn = new Connection(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
    this.view = new FaceView(this, $('[data-view="face"]'), $(".view-overlay"));
    this.layout = new LayoutView(this, $("[data-layout]"));
    this.panels = new Panels(this);
    this.takes = new TakeControl(this);
    this.fpsFrames = [];
  }

  async start() {
    this.status("loading characters…");
    const session = await (await fetch("/api/session")).json();
    this.leaders = session.leaders || {};
    this.conn.on("pose", (m) => this.onPose(m));
    this.conn.on("state", (m) => this.onState(m.character, m.state));
    this.conn.on("sample", (m) => this.layout.echo(m));
    this.conn.on("hello", (m) => { this.source = m.source; this.leaders = m.leaders || this.leaders; for (const c of m.characters || []) this.ensure(c); });
    this.conn.on("error", (m) => this.error(m));
    this.conn.on("rig", (m) => this.reload(m.character));
    this.conn.on("ack", () => { this.diag.acks++; this.succeeded(); });
    this.conn.on("close", () => this.status("disconnected: reload the page", true));
    for (const name of session.characters) await this.ensure(name);
    await this.conn.open();
    this.select(session.characters[0]);
    Object.assign(this.diag, this.view.calibrate());
    this.bindKeys();
    requestAnimationFrame((t) => this.frame(t));
    setInterval(() => this.refreshSession(), 2000);
    // Ready: every character loaded and the pose stream subscribed (the socket is open).
    this.diag.ready = true;
    document.documentElement.dataset.ready = "true";
    this.readyStatus();
    this.takes.resume().catch((e) => console.warn("take status:", e));
  }

  readyStatus() {
    const n = this.characters.size;
    this.status(`ready · ${n} character${n > 1 ? "s" : ""}`);
  }

  /** Load a character the page does not know yet (first time only). */
  ensure(name) {
    if (this.characters.has(name)) return Promise.resolve(this.characters.get(name));
    if (!this.loading.has(name)) {
      this.loading.set(name, (async () => {
        const info = await (await fetch(`/api/character/${encodeURIComponent(name)}`)).json();
        const ch = new Character(info);
        const st = await fetch(`/api/character/${encodeURIComponent(name)}/state`);
        if (st.ok) ch.state = await st.json();
        this.characters.set(name, ch);
        this.view.add(ch);
        this.panels.charactersChanged();
        if (this.diag.ready) this.readyStatus();
        return ch;
      })());
    }
    return this.loading.get(name);
  }

  /** A character was (re)loaded with another rig: fetch its description again. */
  async reload(name) {
    if (!this.characters.has(name)) { this.ensure(name); return; }
    this.loading.delete(name);
    this.characters.delete(name);
    this.view.remove(name);
    await this.ensure(name);
    if (this.selected === name || !this.selected) this.select(name);
  }

  async refreshSession() {
    try {
      const s = await (await fetch("/api/session")).json();
      this.leaders = s.leaders || {};
      for (const n of s.characters) if (!this.characters.has(n)) await this.ensure(n);
    } catch { /* the next poll */ }
  }

  get character() { return this.characters.get(this.selected); }

  select(name) {
    if (!this.characters.has(name)) return;
    this.selected = name;
    const ch = this.character;
    this.layout.show(ch);
    const regions = Object.keys(ch.regions);
    if (!regions.includes(this.selectedRegion)) this.selectedRegion = regions[0] || null;
    this.panels.characterSelected(ch);
    this.selectRegion(this.selectedRegion);
    this.view.dirty = true;
  }

  selectCharacter(name) { if (name !== this.selected) this.select(name); }

  selectRegion(region) {
    if (!region) return;
    this.selectedRegion = region;
    for (const box of document.querySelectorAll("[data-canvas]")) box.classList.toggle("selected", box.dataset.region === region);
    this.layout.dirty = true;
    this.panels.regionSelected(region);
    this.view.dirty = true;
  }

  onPose(m) {
    const ch = this.characters.get(m.character);
    if (!ch) { this.ensure(m.character); return; }
    if (ch.setPose(m) && ch === this.character) this.layout.limitedChanged();
    this.panels.live(ch);
    this.view.poseChanged(ch);
    this.diag.seq[m.character] = m.seq;
    this.diag.poses[m.character] = (this.diag.poses[m.character] || 0) + 1;
    if (this.latency.pose(m)) {
      // One of this page's strokes made this pose: the region panel follows it (any surface).
      this.succeeded();
      if (m.character === this.selected && m.changed?.length && !m.changed.includes(this.selectedRegion)) this.selectRegion(m.changed[0]);
    }
  }

  onState(name, state) {
    const ch = this.characters.get(name);
    if (!ch) return;
    ch.state = state;
    this.diag.states[name] = (this.diag.states[name] || 0) + 1;
    if (name === this.selected) { this.layout.dirty = true; this.panels.stateChanged(ch); }
    this.view.dirty = true;
  }

  /** A command on the selected (or given) character; resolves with the ack or error. */
  async command(command, args = {}, character = this.selected) {
    const reply = await this.conn.command(character, command, args);
    return reply;
  }

  /** A new gesture id: the commands of one drag or slider move carry it (`group`), and the
   *  server's history makes them one undo step. */
  newGroup() { return `${this.source || "page"}:${++this.groups}`; }

  /** A command of a live gesture (edit point drag, slider), sent at once; while one is in
   *  flight for the same key only the newest waits, sent when the reply comes. */
  liveCommand(key, character, command, args) {
    let slot = this.live.get(key);
    if (!slot) { slot = { inFlight: false, next: null }; this.live.set(key, slot); }
    slot.next = { character, command, args };
    if (slot.inFlight) return;
    const pump = async () => {
      while (slot.next) {
        const { character: c, command: name, args: a } = slot.next;
        slot.next = null;
        slot.inFlight = true;
        const reply = await this.conn.command(c, name, a);
        if (reply.type === "error" && !reply.code) this.error(reply);   // a timeout (server errors come as messages)
      }
      slot.inFlight = false;
    };
    pump();
  }

  /** A refused message: worded for a person in the status line until the next success. */
  error(m) {
    const text = humanError(m);
    this.diag.errors.push(text);
    this.diag.lastError = { text, message: m.message, field: m.field, code: m.code };
    if (this.diag.errors.length > 50) this.diag.errors.shift();
    this.status(text, true);
    this.showingError = true;
  }

  /** Something the page sent was applied: an error on the status line is old news. */
  succeeded() {
    if (!this.showingError) return;
    this.showingError = false;
    this.diag.lastError = null;
    this.readyStatus();
  }

  status(text, bad = false) {
    const el = $("[data-status]");
    el.textContent = text;
    el.title = text;
    el.classList.toggle("error", bad);
  }

  bindKeys() {
    window.addEventListener("keydown", (e) => {
      if (e.target.matches("input:not([type=range]), select")) return;
      const key = e.key.toLowerCase();
      if ((e.ctrlKey || e.metaKey) && key === "z") { e.preventDefault(); this.command(e.shiftKey ? "redo" : "undo"); }
      else if ((e.ctrlKey || e.metaKey) && key === "y") { e.preventDefault(); this.command("redo"); }
      else if (key === "b" && !e.ctrlKey) this.panels.toggleBillboard();
      else if (key === "f" && !e.ctrlKey && !e.metaKey) this.view.frameAll();
      else if (key === " ") { e.preventDefault(); this.panels.togglePlay(); }
    });
    // No page zoom while drawing (pinch on trackpads, Ctrl+wheel, iOS gestures).
    window.addEventListener("wheel", (e) => { if (e.ctrlKey) e.preventDefault(); }, { passive: false });
    for (const t of ["gesturestart", "gesturechange"]) document.addEventListener(t, (e) => e.preventDefault());
  }

  frame(t) {
    this.panels.tick(t);
    // `skip3d` (benchmark only): poses are taken in but the 3D view is not rasterised, which
    // separates the input -> server -> page path from the cost of drawing a frame.
    this.layout.draw(t);                // first: what it changed is drawn in the 3D view's frame
    const drew = this.diag.skip3d ? this.latency.toDraw.length > 0 : this.view.draw(this.diag.continuous);
    const now = performance.now();
    if (drew) this.latency.drawn(now, this.layout.drawing || this.view.drawing);
    this.diag.frames++;
    this.fpsFrames.push(t);
    while (this.fpsFrames.length && this.fpsFrames[0] < t - 2000) this.fpsFrames.shift();
    requestAnimationFrame((tt) => this.frame(tt));
  }

  fps() {
    const f = this.fpsFrames;
    return f.length > 1 ? ((f.length - 1) * 1000) / (f.at(-1) - f[0]) : 0;
  }
}

const studio = new Studio();
// The test / diagnostic hook (docs/studio.md).
window.sketchx = Object.assign(studio.diag, {
  studio,
  latency: studio.latency.samples,
  meter: () => studio.latency.summary(),
  fps: () => studio.fps(),
  /** The 3D view as drawn (at full quality), as a 2D canvas: read its pixels. */
  snapshot: () => studio.view.snapshot(),
  selected: () => ({ character: studio.selected, region: studio.selectedRegion }),
  camera: (name = studio.selected) => studio.view.cameraForm(name),
  /** Page (client) coordinates of a world point in a character's viewport, or null. */
  screenOf: (name, p) => {
    const { vp, view, proj } = studio.view.matrices(name);
    const s = project(view, proj, vp, p);
    const r = studio.view.canvas.getBoundingClientRect();
    return s ? [r.left + s[0], r.top + s[1]] : null;
  },
  joints: (name = studio.selected) => Array.from(studio.characters.get(name).positions),
  state: (name = studio.selected) => studio.characters.get(name)?.state,
  ping: async () => { const t0 = performance.now(); await studio.conn.ping(); return performance.now() - t0; },
});
studio.start().catch((e) => { studio.status(`failed to start: ${e.message}`, true); console.error(e); });
