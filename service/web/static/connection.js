// The page's one WebSocket to the gateway (GET /ws, docs/studio.md): JSON text frames.
// Requests and pings carry an id and resolve a promise with their reply; every other
// message goes to the handlers registered with `on(type, fn)`.

export class Connection {
  constructor(url) {
    this.url = url;
    this.nextId = 1;
    this.pending = new Map();
    this.handlers = new Map();
    this.ws = null;
  }

  open() {
    return new Promise((resolve, reject) => {
      const ws = new WebSocket(this.url);
      this.ws = ws;
      ws.onopen = () => resolve(this);
      ws.onerror = () => reject(new Error(`cannot connect to ${this.url}`));
      ws.onclose = () => this.emit("close", {});
      ws.onmessage = (e) => {
        let msg;
        try { msg = JSON.parse(e.data); } catch { return; }
        const waiting = msg.id !== undefined ? this.pending.get(msg.id) : undefined;
        if (waiting && ["reply", "pong", "ack", "error"].includes(msg.type)) {
          this.pending.delete(msg.id);
          waiting(msg);
        }
        this.emit(msg.type, msg);
      };
    });
  }

  on(type, fn) {
    if (!this.handlers.has(type)) this.handlers.set(type, []);
    this.handlers.get(type).push(fn);
  }

  emit(type, msg) { for (const fn of this.handlers.get(type) || []) fn(msg); }

  get isOpen() { return this.ws && this.ws.readyState === WebSocket.OPEN; }

  send(msg) {
    if (this.isOpen) this.ws.send(JSON.stringify(msg));
  }

  /** Send with an id; resolves with the matching reply / pong / ack / error. */
  call(msg, timeoutMs = 10000) {
    const id = this.nextId++;
    return new Promise((resolve) => {
      const timer = setTimeout(() => {
        this.pending.delete(id);
        resolve({ type: "error", id, message: `no reply within ${timeoutMs} ms` });
      }, timeoutMs);
      this.pending.set(id, (reply) => { clearTimeout(timer); resolve(reply); });
      this.send({ ...msg, id });
    });
  }

  request(op, fields = {}) { return this.call({ type: "request", op, ...fields }); }

  command(character, command, args = {}) {
    return this.call({ type: "command", character, command, ...args });
  }

  ping() { return this.call({ type: "ping", t: performance.now() }); }
}
