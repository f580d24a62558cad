// Pointer event -> the frame that draws the pose it produced, measured in the page with
// performance.now() (the pointer event's own timeStamp is on the same clock). A mark is made
// when a move is sent; the next pose of that character takes the oldest mark; the next
// animation frame that draws takes the poses waiting to be drawn and records
// (draw time - event time) in ms. Marks older than a second are dropped (a stroke off the
// surface produces no pose). benchmarks/bench_studio_latency.py sends isolated moves, so
// each mark meets exactly its own pose.

export class Latency {
  constructor(limit = 5000) {
    this.marks = [];       // {t0, character}
    this.toDraw = [];      // marks whose pose arrived
    this.samples = [];     // ms, pointer event -> drawn
    this.arrivals = [];    // ms, pointer event -> pose message received
    this.handled = [];     // ms, pointer event -> its handler ran (the browser's input delay)
    this.limit = limit;
  }

  mark(e, character) {
    const t0 = e.timeStamp || performance.now();
    this.handled.push(performance.now() - t0);
    this.marks.push({ t0, character });
    if (this.marks.length > 256) this.marks.shift();
  }

  pose(character) {
    const now = performance.now();
    while (this.marks.length && now - this.marks[0].t0 > 1000) this.marks.shift();
    const i = this.marks.findIndex((m) => m.character === character);
    if (i < 0) return;
    const [m] = this.marks.splice(i, 1);
    this.arrivals.push(now - m.t0);
    this.toDraw.push(m);
  }

  drawn(now) {
    for (const m of this.toDraw) this.samples.push(now - m.t0);
    this.toDraw.length = 0;
    for (const a of [this.samples, this.arrivals, this.handled]) if (a.length > this.limit) a.splice(0, a.length - this.limit);
  }
}
