// The page's latency meter: every pose is paired with the sample that made it.
//
// A pose message carries `t`, the source time of the event the server applied last (for this
// page's own samples: the pointer event's timeStamp / 1000, docs/studio.md), so the meter keeps
// each sample it sent ({t0: event timeStamp, sent: when the message left}) and, when a pose
// arrives, finds the sample whose timeStamp is the pose's t. Samples that made no pose of their
// own (a pen-down, a move the server's latest-only stream folded into the next) are dropped
// when a later one is matched; poses of other sources (a tablet, another page) match nothing.
// All times are performance.now() milliseconds (the event's timeStamp is on the same clock).
//
// Stages, in ms, one entry per matched pose:
//   send    pointer event -> its message sent on the WebSocket (the browser's input delay)
//   receive message sent -> its pose received (gateway + server + back)
//   arrive  pointer event -> pose received (send + receive)
//   draw    pose received -> the animation frame that drew it has issued its WebGL calls
//   frame   pointer event -> that frame (arrive + draw)
// and `frameGaps`: the intervals between frames that drew while a stroke was being drawn
// (frames while drawing per second = 1000 / their mean).

export const STAGES = ["send", "receive", "arrive", "draw", "frame"];

export class Latency {
  constructor(limit = 5000) {
    this.limit = limit;
    this.outstanding = [];        // {t0, sent, character}, oldest first
    this.toDraw = [];             // matched, waiting for the frame that draws them
    this.stages = Object.fromEntries(STAGES.map((s) => [s, []]));
    this.frameGaps = [];
    this.lastDrawFrame = null;
  }

  /** Back-compat names: pointer -> drawn, pointer -> received. */
  get samples() { return this.stages.frame; }
  get arrivals() { return this.stages.arrive; }

  reset() {
    for (const a of Object.values(this.stages)) a.length = 0;
    this.frameGaps.length = 0;
    this.outstanding.length = 0;
    this.toDraw.length = 0;
    this.lastDrawFrame = null;
  }

  /** A pointer message was sent now with the samples of these timeStamps (ms). */
  sent(timeStamps, character) {
    const sent = performance.now();
    for (const t0 of timeStamps) this.outstanding.push({ t0, sent, character });
    if (this.outstanding.length > 1024) this.outstanding.splice(0, this.outstanding.length - 1024);
  }

  /** A pose message arrived: pair it with the sample that made it (by its t); true if ours. */
  pose(msg) {
    if (typeof msg.t !== "number") return false;
    const t = msg.t * 1000, now = performance.now(), list = this.outstanding;
    let i = list.length - 1;
    while (i >= 0 && !(list[i].character === msg.character && Math.abs(list[i].t0 - t) < 0.005)) i--;
    if (i < 0) return false;
    const m = list[i];
    // This pose supersedes the character's older samples (they will make no pose of their own).
    this.outstanding = list.filter((e, k) => k > i || (e.character !== msg.character));
    const s = this.stages;
    s.send.push(m.sent - m.t0);
    s.receive.push(now - m.sent);
    s.arrive.push(now - m.t0);
    this.toDraw.push({ ...m, received: now });
    return true;
  }

  /** An animation frame drew (its WebGL calls issued) at `now`; `drawing`: a stroke is live. */
  drawn(now, drawing) {
    for (const m of this.toDraw) {
      this.stages.draw.push(now - m.received);
      this.stages.frame.push(now - m.t0);
    }
    this.toDraw.length = 0;
    if (drawing && this.lastDrawFrame !== null && now - this.lastDrawFrame < 500) this.frameGaps.push(now - this.lastDrawFrame);
    this.lastDrawFrame = drawing ? now : null;
    for (const a of [...Object.values(this.stages), this.frameGaps]) if (a.length > this.limit) a.splice(0, a.length - this.limit);
  }

  /** {stage: p50} and the frames drawn per second while drawing, for the page's meter. */
  summary() {
    const p50 = (a) => (a.length ? [...a].sort((x, y) => x - y)[Math.floor(a.length / 2)] : null);
    const out = Object.fromEntries(STAGES.map((s) => [s, p50(this.stages[s])]));
    const g = this.frameGaps;
    out.fps = g.length ? 1000 / (g.reduce((x, y) => x + y, 0) / g.length) : null;
    out.n = this.stages.frame.length;
    return out;
  }
}
