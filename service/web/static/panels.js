// The controls around the views: toolbar buttons, the region and its displacement sliders
// (set_displacement, live), the pose library (save / load / apply to another character /
// mirror), and the timeline (keys, play / pause / scrub of the interpolated animation from
// GET /api/animation/NAME, glTF export from GET /api/export.glb).

const $ = (sel) => document.querySelector(sel);
const AXES = ["d-x", "d-y", "d-z"];

export class Panels {
  constructor(app) {
    this.app = app;
    this.d0 = new Map();             // "character/region" -> the region's first d (slider range)
    this.animation = null;           // {character, times, positions, keys}
    this.playing = false;
    this.time = 0;
    this.lastTick = null;
    this.sliding = false;
    this.saved = new Map();          // "character/pose" -> the pose state saved under that name
    this.bind();
  }

  bind() {
    const app = this.app;
    const on = (action, fn) => $(`[data-action="${action}"]`).addEventListener("click", fn);
    on("undo", () => app.command("undo"));
    on("redo", () => app.command("redo"));
    on("clear-region", () => app.selectedRegion && app.command("clear_region", { region: app.selectedRegion }));
    on("reset", () => app.command("reset"));
    on("billboard", () => this.toggleBillboard());
    for (const v of ["front", "left", "right"]) on(`view-${v}`, () => app.view.setView(v));
    on("frame-face", () => app.view.frameAll());
    on("save-pose", () => this.savePose());
    on("mirror-region", () => app.selectedRegion && this.reply(app.command("mirror_region", { region: app.selectedRegion })));
    on("mirror-lr", () => this.mirrorSide("left"));
    on("mirror-rl", () => this.mirrorSide("right"));
    on("set-key", () => this.setKey());
    on("delete-key", () => this.reply(app.command("delete_key", { time: this.time }), () => this.refreshLibrary()));
    on("play", () => this.togglePlay());
    on("export", () => this.exportGltf());
    $('[data-field="character"]').addEventListener("change", (e) => app.select(e.target.value));
    $('[data-field="region"]').addEventListener("change", (e) => app.selectRegion(e.target.value));
    for (const axis of AXES) {
      const el = $(`[data-slider="${axis}"]`);
      // One slider move (press, slide, release; or one key press) is one gesture: one undo step.
      el.addEventListener("pointerdown", () => { this.sliding = true; this.slideGroup = null; });
      el.addEventListener("pointerup", () => { this.sliding = false; });
      el.addEventListener("change", () => { this.sliding = false; this.slideGroup = null; });
      el.addEventListener("input", () => this.slide());
    }
    const time = $('[data-field="time"]');
    time.addEventListener("input", () => { this.pause(); this.seek(parseFloat(time.value)); });
    $('[data-field="duration"]').addEventListener("change", () => this.layoutKeys());
    $("[data-poses]").addEventListener("click", (e) => {
      const b = e.target.closest("button[data-pose]");
      if (!b) return;
      const name = b.dataset.pose;
      if (b.dataset.action === "load-pose") this.reply(app.command("load_pose", { name }));
      else if (b.dataset.action === "apply-pose") this.applyPose(name);
    });
  }

  /** Show an error reply in the status line; run `then` after an ack. */
  async reply(promise, then) {
    const r = await promise;
    if (r.type === "error") this.app.error(r);
    else if (then) then(r);
    return r;
  }

  charactersChanged() {
    const names = [...this.app.characters.keys()];
    for (const sel of ['[data-field="character"]', '[data-field="apply-target"]']) {
      const el = $(sel), keep = el.value;
      el.replaceChildren(...names.map((n) => new Option(n, n)));
      if (names.includes(keep)) el.value = keep;
    }
    this.pickApplyTarget();
  }

  pickApplyTarget() {
    const el = $('[data-field="apply-target"]');
    const other = [...this.app.characters.keys()].find((n) => n !== this.app.selected);
    if (!el.value || el.value === this.app.selected) el.value = other || this.app.selected || "";
  }

  characterSelected(ch) {
    $('[data-field="character"]').value = ch.name;
    const regions = Object.keys(ch.regions);
    $('[data-field="region"]').replaceChildren(...regions.map((r) => new Option(r, r)));
    this.pickApplyTarget();
    this.stateChanged(ch);
    this.refreshLibrary();
  }

  regionSelected(region) {
    $('[data-field="region"]').value = region;
    this.showD();
  }

  stateChanged(ch) {
    for (const [r, e] of Object.entries(ch.stateRegions())) {
      const key = `${ch.name}/${r}`;
      if (!this.d0.has(key) && e.d) this.d0.set(key, e.d.slice());
    }
    if (!this.sliding) this.showD();
    this.refreshLibrarySoon();
  }

  /** The selected region's d on the sliders (range: 3x its first d, at least 5 % of the head). */
  showD() {
    const ch = this.app.character, region = this.app.selectedRegion;
    const e = ch?.stateRegions()[region];
    if (!e || !e.d) return;
    const d0 = this.d0.get(`${ch.name}/${region}`) || e.d;
    const max = Math.max(3 * Math.max(...d0), 0.05 * ch.radius, ...e.d);
    AXES.forEach((axis, i) => {
      const el = $(`[data-slider="${axis}"]`);
      el.max = String(max);
      el.step = String(max / 500);
      el.value = String(e.d[i]);
      $(`[data-out="${axis}"]`).textContent = this.length(e.d[i]);
    });
  }

  /** A length of the selected character (character units) in true millimetres. */
  length(v) {
    const ch = this.app.character;
    return ch ? ch.mm(v) : `${(v * 1000).toFixed(1)} mm`;
  }

  slide() {
    const region = this.app.selectedRegion;
    if (!region) return;
    const d = AXES.map((a) => parseFloat($(`[data-slider="${a}"]`).value));
    AXES.forEach((a, i) => { $(`[data-out="${a}"]`).textContent = this.length(d[i]); });
    this.slideGroup ||= this.app.newGroup();
    this.app.liveCommand("d", this.app.selected, "set_displacement", { region, d, group: this.slideGroup });
  }

  toggleBillboard() {
    const v = this.app.view;
    v.billboardMode = !v.billboardMode;
    $('[data-action="billboard"]').setAttribute("aria-pressed", String(v.billboardMode));
    v.dirty = true;
  }

  // ------------------------------------------------------------------ pose library
  async savePose() {
    const input = $('[data-field="pose-name"]');
    const name = input.value.trim() || "pose";
    const source = this.app.selected;
    await this.reply(this.app.command("save_pose", { name }), async () => {
      const state = await this.fetchState(source);
      if (state) this.saved.set(`${source}/${name}`, state);
      const m = /^(.*?)(\d+)$/.exec(name);
      input.value = m ? `${m[1]}${Number(m[2]) + 1}` : `${name}-2`;
      this.refreshLibrary();
    });
  }

  /** Mirror every posed region of one side ("left" or "right": the region's `side`, which the
   *  gateway reads with core.poses.side_of) onto its twin. */
  async mirrorSide(side) {
    const ch = this.app.character;
    const posed = Object.entries(ch.stateRegions()).filter(([r, e]) => ch.regions[r]?.side === side && e.surface);
    if (!posed.length) { this.app.error({ message: `no ${side} region is posed yet` }); return; }
    for (const [region] of posed) await this.reply(this.app.command("mirror_region", { region }));
  }

  /** The pose state of a character (regions only), from the gateway. */
  async fetchState(name) {
    const r = await fetch(`/api/character/${encodeURIComponent(name)}/state`);
    if (!r.ok) return null;
    const s = await r.json();
    return { version: s.version, regions: s.regions };
  }

  /** Apply a library pose to the character chosen in "apply to" (apply_state: retargeting
   *  onto any character with the same region names). The pose's state is the one the page
   *  read right after saving it; a pose saved elsewhere is loaded on its character first. */
  async applyPose(name) {
    const source = this.app.selected;
    const target = $('[data-field="apply-target"]').value || source;
    if (target === source) return this.reply(this.app.command("load_pose", { name }));
    let state = this.saved.get(`${source}/${name}`);
    if (!state) {
      const r = await this.reply(this.app.command("load_pose", { name }, source));
      if (r.type === "error") return r;
      state = await this.fetchState(source);
    }
    return this.reply(this.app.command("apply_state", { state }, target));
  }

  refreshLibrarySoon() {
    clearTimeout(this.libraryTimer);
    this.libraryTimer = setTimeout(() => this.refreshLibrary(), 150);
  }

  async refreshLibrary() {
    const name = this.app.selected;
    if (!name) return;
    let lib;
    try {
      const r = await fetch(`/api/poses?character=${encodeURIComponent(name)}`);
      if (!r.ok) return;
      lib = await r.json();
    } catch { return; }
    if (name !== this.app.selected) return;
    const list = $("[data-poses]");
    const rows = lib.poses.map((p) => {
      const li = document.createElement("li");
      li.dataset.pose = p;
      const span = document.createElement("span");
      span.textContent = p;
      const load = Object.assign(document.createElement("button"), { textContent: "Load", title: `load ${p} on ${name}` });
      load.dataset.action = "load-pose";
      load.dataset.pose = p;
      const apply = Object.assign(document.createElement("button"), { textContent: "Apply", title: "apply to the character chosen above" });
      apply.dataset.action = "apply-pose";
      apply.dataset.pose = p;
      li.append(span, load, apply);
      return li;
    });
    list.replaceChildren(...rows);
    const keysChanged = JSON.stringify(lib.keys) !== JSON.stringify(this.keys);
    this.keys = lib.keys;
    if (keysChanged) { this.layoutKeys(); this.animation = null; }
  }

  // ------------------------------------------------------------------ timeline
  duration() {
    const d = parseFloat($('[data-field="duration"]').value) || 2;
    return Math.max(d, ...(this.keys || []).map((k) => k + 0.5));
  }

  layoutKeys() {
    const dur = this.duration();
    const time = $('[data-field="time"]');
    time.max = String(dur);
    $("[data-keys]").replaceChildren(...(this.keys || []).map((k) => {
      const s = document.createElement("span");
      s.style.left = `${(k / dur) * 100}%`;
      s.title = `key at ${k.toFixed(2)} s`;
      return s;
    }));
  }

  async setKey() {
    await this.reply(this.app.command("set_key", { time: Math.round(this.time * 100) / 100 }), async () => {
      await this.refreshLibrary();
      // Step the time on so the next key lands later (animators key, pose, key…).
      const keys = this.keys || [];
      const next = Math.max(this.time, ...keys) + 1;
      if (next > parseFloat($('[data-field="duration"]').value)) $('[data-field="duration"]').value = String(Math.ceil(next));
      this.layoutKeys();
      this.setTime(next);
    });
  }

  setTime(t) {
    this.time = t;
    $('[data-field="time"]').value = String(t);
    $('[data-out="time"]').textContent = `${t.toFixed(2)} s`;
  }

  async loadAnimation() {
    const name = this.app.selected;
    if (this.animation && this.animation.character === name) return this.animation;
    const r = await fetch(`/api/animation/${encodeURIComponent(name)}?fps=60`);
    const body = await r.json();
    if (!r.ok) { this.app.error({ message: body.error || `animation: HTTP ${r.status}` }); return null; }
    this.animation = { character: name, ...body };
    return this.animation;
  }

  /** Show the animation at time t (the published pose stays as it is). */
  async seek(t) {
    this.setTime(t);
    const anim = await this.loadAnimation();
    if (!anim || !anim.times.length) return;
    const ch = this.app.characters.get(anim.character);
    const { times, positions } = anim;
    let i = 0;
    while (i < times.length - 1 && times[i + 1] <= t) i++;
    const j = Math.min(i + 1, times.length - 1);
    const span = times[j] - times[i];
    const u = span > 0 ? Math.max(0, Math.min(1, (t - times[i]) / span)) : 0;
    const a = positions[i], b = positions[j];
    const out = new Float32Array(a.length);
    for (let k = 0; k < a.length; k++) out[k] = a[k] + (b[k] - a[k]) * u;
    ch.playback = out;
    this.app.view.poseChanged(ch);
    this.app.diag.playback = { character: ch.name, time: t, frame: i };
  }

  async togglePlay() {
    if (this.playing) { this.pause(); return; }
    const anim = await this.loadAnimation();
    if (!anim) return;
    if (!anim.times.length) { this.app.error({ message: "no keys yet: Set key at two times, then Play" }); return; }
    this.playing = true;
    this.lastTick = null;
    if (this.time >= anim.times.at(-1)) this.setTime(anim.times[0]);
    const b = $('[data-action="play"]');
    b.setAttribute("aria-pressed", "true");
    b.textContent = "❚❚ Pause";
  }

  pause() {
    if (!this.playing) return;
    this.playing = false;
    const b = $('[data-action="play"]');
    b.setAttribute("aria-pressed", "false");
    b.textContent = "▶ Play";
  }

  /** Leave playback: the live pose is shown again (a stroke or command came in). */
  live(ch) {
    if (ch.playback) { ch.playback = null; this.pause(); }
  }

  tick(now) {
    if (!this.playing || !this.animation) { this.lastTick = now; return; }
    const dt = this.lastTick === null ? 0 : (now - this.lastTick) / 1000;
    this.lastTick = now;
    const end = this.animation.times.at(-1);
    let t = this.time + dt;
    if (t > end) t = this.animation.times[0] + ((t - this.animation.times[0]) % Math.max(1e-3, end - this.animation.times[0]));
    this.app.diag.playFrames = (this.app.diag.playFrames || 0) + 1;
    this.seek(t);
  }

  async exportGltf() {
    const name = this.app.selected;
    const r = await fetch(`/api/export.glb?character=${encodeURIComponent(name)}`);
    if (!r.ok) {
      let msg = `export: HTTP ${r.status}`;
      try { msg = (await r.json()).error || msg; } catch { /* not JSON */ }
      this.app.error({ message: msg });
      return;
    }
    const blob = await r.blob();
    const a = Object.assign(document.createElement("a"), { href: URL.createObjectURL(blob), download: `${name}.glb` });
    document.body.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
    this.app.diag.exported = blob.size;
  }
}
