// The toolbar's Take control: a take name and one Record / Stop button. Record sends the
// server's `take_start` request (docs/protocol.md: from then on every event the server accepts,
// from any source, also goes into the take `<takes folder>/<name>.sxrec`), Stop `take_stop`;
// `sketchx export --take NAME` and `render --take NAME` play a take by name. While a take runs
// the button reads "■ Stop" with the time it has run and the control is red, the name field
// (locked) says which take is recording; a server that keeps no takes, a name in use or a bad
// name are worded on the status line (main.js, HUMAN_ERRORS).

const $ = (sel) => document.querySelector(sel);

export class TakeControl {
  constructor(app) {
    this.app = app;
    this.name = $('[data-field="take-name"]');
    this.button = $('[data-action="take"]');
    this.running = null;             // {take, path, started (Unix s), since (performance.now())}
    this.last = null;                // the last take stopped: {take, path}
    this.busy = false;
    this.timer = null;
    this.button.addEventListener("click", () => (this.running ? this.stop() : this.start()));
    this.name.addEventListener("keydown", (e) => { if (e.key === "Enter") { e.preventDefault(); this.start(); } });
  }

  /** A take already running on the server (started by another page, or before a reload):
   *  shown as running, so Record does not end it unawares. */
  async resume() {
    const r = await this.app.conn.request("status", {});
    const t = r && r.type === "reply" ? r.take : null;
    if (!t || this.running) return;
    const age = Math.max(0, Date.now() / 1000 - t.started);
    this.running = { take: t.name, path: "on the server", started: t.started, since: performance.now() - age * 1000 };
    this.name.value = t.name;
    this.app.diag.take = { running: true, take: t.name, path: null };
    this.show();
    this.timer = setInterval(() => this.show(), 500);
  }

  async start() {
    if (this.busy || this.running) return;
    const name = this.name.value.trim();
    if (!name) { this.app.error({ message: "Give the take a name first.", field: "take-name" }); return; }
    const r = await this.call("take_start", { name, replace: false });
    if (!r) return;
    this.running = { take: r.take, path: r.path, started: r.started, since: performance.now() };
    this.app.diag.take = { running: true, take: r.take, path: r.path };
    this.show();
    this.timer = setInterval(() => this.show(), 500);
  }

  async stop() {
    if (this.busy || !this.running) return;
    const r = await this.call("take_stop", {});
    if (!r) return;
    clearInterval(this.timer);
    this.last = { take: r.take, path: r.path };
    this.running = null;
    this.app.diag.take = { running: false, take: r.take, path: r.path };
    const m = /^(.*?)(\d+)$/.exec(r.take || "");   // the next take's name: take-1 -> take-2
    if (m) this.name.value = `${m[1]}${Number(m[2]) + 1}`;
    this.show();
    this.app.status(r.take ? `take ${r.take} saved · sketchx export --take ${r.take}` : "no take was recording");
  }

  /** A take request; the reply's fields, or null after showing its error. */
  async call(op, fields) {
    this.busy = true;
    this.button.disabled = true;
    try {
      const r = await this.app.conn.request(op, fields);
      if (r.type === "reply" && r.ok !== false) { this.app.succeeded(); return r; }
      this.app.error(r.type === "reply" ? { ...r.error, op } : { ...r, op });
      return null;
    } finally {
      this.busy = false;
      this.button.disabled = false;
    }
  }

  show() {
    const run = this.running;
    this.button.setAttribute("aria-pressed", String(Boolean(run)));
    this.name.disabled = Boolean(run);
    this.button.closest("[data-take]").classList.toggle("recording", Boolean(run));
    if (run) {
      const s = Math.floor((performance.now() - run.since) / 1000);
      this.button.textContent = `■ Stop ${Math.floor(s / 60)}:${String(s % 60).padStart(2, "0")}`;
      this.button.title = `recording take ${run.take} (${run.path}): every accepted event goes into it; Stop closes it`;
    } else {
      this.button.textContent = "● Record";
      this.button.title = "record a take: every event the server accepts from now on, until Stop (sketchx export --take NAME)";
    }
  }
}
