// sketch-express studio: the page's entry point. Loads the characters (GET /api/session,
// /api/character/NAME), opens the WebSocket (/ws), and wires the 3D view, the canvas layout,
// the region / displacement sliders, the pose library and the timeline. docs/studio.md
// documents the DOM contract and the controls; `window.sketchx` is the test/diagnostic hook.
import { Character } from "./character.js";
import { Connection } from "./connection.js";
import { LayoutView } from "./layout.js";
import { Latency } from "./latency.js";
import { Panels } from "./panels.js";
import { FaceView } from "./view3d.js";
import { project } from "./camera.js";

const $ = (sel) => document.querySelector(sel);

class Studio {
  constructor() {
    this.characters = new Map();
    this.loading = new Map();
    this.selected = null;
    this.selectedRegion = null;
    this.leaders = {};
    this.pending = new Map();           // throttled commands, sent once per frame
    this.latency = new Latency();
    this.diag = { ready: false, seq: {}, poses: {}, states: {}, errors: [], acks: 0, frames: 0, echoes: 0 };
    this.conn = new Connection(`${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/ws`);
    this.view = new FaceView(this, $('[data-view="face"]'), $(".view-overlay"));
    this.layout = new LayoutView(this, $("[data-layout]"));
    this.panels = new Panels(this);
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
    this.conn.on("ack", () => { this.diag.acks++; });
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
    this.panels.regionSelected(region);
    this.view.dirty = true;
  }

  onPose(m) {
    const ch = this.characters.get(m.character);
    if (!ch) { this.ensure(m.character); return; }
    ch.setPose(m);
    this.panels.live(ch);
    this.view.poseChanged(ch);
    this.diag.seq[m.character] = m.seq;
    this.diag.poses[m.character] = (this.diag.poses[m.character] || 0) + 1;
    this.latency.pose(m.character);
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

  /** Commands sent at most once per animation frame per key (edit point drags, sliders). */
  throttledCommand(key, character, command, args) { this.pending.set(key, { character, command, args }); }

  flushCommands() {
    for (const { character, command, args } of this.pending.values()) this.conn.command(character, command, args);
    this.pending.clear();
  }

  error(m) {
    const text = m.field ? `${m.field}: ${m.message}` : m.message;
    this.diag.errors.push(text);
    if (this.diag.errors.length > 50) this.diag.errors.shift();
    this.status(text, true);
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
      else if (key === " ") { e.preventDefault(); this.panels.togglePlay(); }
    });
    // No page zoom while drawing (pinch on trackpads, Ctrl+wheel, iOS gestures).
    window.addEventListener("wheel", (e) => { if (e.ctrlKey) e.preventDefault(); }, { passive: false });
    for (const t of ["gesturestart", "gesturechange"]) document.addEventListener(t, (e) => e.preventDefault());
  }

  frame(t) {
    this.flushCommands();
    this.panels.tick(t);
    // `skip3d` (benchmark only): poses are taken in but the 3D view is not rasterised, which
    // separates the input -> server -> page path from the cost of drawing a frame.
    const drew = this.diag.skip3d ? this.latency.toDraw.length > 0 : this.view.draw(this.diag.continuous);
    this.layout.draw(t);
    const now = performance.now();
    if (drew) this.latency.drawn(now);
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
  fps: () => studio.fps(),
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
