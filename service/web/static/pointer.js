// Pointer events -> the gateway's pointer messages (docs/events.md "Browser pointer events",
// wrapped as {"type": "pointer", "event": ...}). `where(e)` gives the surface coordinates of
// one event: {x, y} on a canvas, {px, py} on the 3D view.

const EVENT = { down: "pointerdown", move: "pointermove", up: "pointerup", cancel: "pointercancel" };

export function sampleOf(e, where) {
  return { ...where(e), pressure: e.pressure, tiltX: e.tiltX || 0, tiltY: e.tiltY || 0, timeStamp: e.timeStamp };
}

/** The message for one pointer event; a move carries its new samples (`samples`, from
 *  onPointerMoves: every coalesced sample not sent yet, so a 240 Hz pen is not decimated). */
export function pointerMessage(e, phase, where, fields, samples = null) {
  const last = samples && samples.length ? samples.at(-1) : e;
  const msg = {
    type: "pointer", event: EVENT[phase], pointerId: e.pointerId,
    pointerType: ["mouse", "pen", "touch"].includes(e.pointerType) ? e.pointerType : "mouse",
    ...sampleOf(last, where), ...fields,
  };
  if (phase === "move" && samples && samples.length > 1) msg.coalesced = samples.map((c) => sampleOf(c, where));
  return msg;
}

/** Pointer moves on `el` as they arrive: `pointerrawupdate` (fired when the input reaches the
 *  page, not held for the next animation frame as `pointermove` is) where the browser has it,
 *  `pointermove` always (touch, browsers without rawupdate). `fn(e, samples)` gets each event
 *  with its samples not handled yet (getCoalescedEvents, by timeStamp), so a sample that
 *  arrived by pointerrawupdate is not sent again by the pointermove that follows. */
export function onPointerMoves(el, fn) {
  const last = new Map();            // pointerId -> timeStamp of the newest sample handled
  const handle = (e) => {
    const list = e.getCoalescedEvents ? e.getCoalescedEvents() : [];
    const prev = last.get(e.pointerId) ?? -Infinity;
    const fresh = (list.length ? list : [e]).filter((c) => c.timeStamp > prev);
    if (!fresh.length) return;
    last.set(e.pointerId, fresh.at(-1).timeStamp);
    fn(e, fresh);
  };
  if ("onpointerrawupdate" in window) el.addEventListener("pointerrawupdate", handle);
  el.addEventListener("pointermove", handle);
  el.addEventListener("pointerdown", (e) => last.set(e.pointerId, e.timeStamp));
}

/** How long a press must rest on an edit point before it grabs it (ms), and how far it may
 *  move meanwhile (CSS px): a press that moves on at once draws a stroke from there. */
export const GRAB_MS = 150;
export const GRAB_SLOP = 4;

/** Capture the pointer so a stroke continues outside its element; never scroll or zoom. */
export function capture(el, e) {
  try { el.setPointerCapture(e.pointerId); } catch { /* a synthetic pointer */ }
  e.preventDefault();
}

export const isPrimaryDraw = (e) => e.button === 0 && !e.altKey && !e.shiftKey && !e.ctrlKey && !e.metaKey;

/** Pick radius in CSS pixels for an edit point: fingers are fatter than pens. */
export const pickRadius = (e) => (e.pointerType === "touch" ? 22 : 11);

/** A press on an edit point. Its first move beyond GRAB_SLOP decides, by the events' own
 *  timeStamps (not a timer: a busy page must not turn a quick stroke into a grab): after
 *  resting GRAB_MS it grabs the point, sooner it is a stroke from there. `onRest` runs (for
 *  the cursor only) once the press has rested GRAB_MS. */
export class Press {
  constructor(e, onRest) {
    this.down = e;
    this.grabbed = false;
    this.decided = false;
    this.timer = setTimeout(onRest, GRAB_MS);
  }

  /** Whether this move turns the press into a stroke (false: still undecided, or grabbed). */
  movedOn(e, samples = [e]) {
    if (this.decided) return false;
    const far = samples.find((c) => Math.hypot(c.clientX - this.down.clientX, c.clientY - this.down.clientY) > GRAB_SLOP);
    if (!far) return false;
    this.decided = true;
    clearTimeout(this.timer);
    this.grabbed = far.timeStamp - this.down.timeStamp >= GRAB_MS;
    return !this.grabbed;
  }

  cancel() { clearTimeout(this.timer); }
}
