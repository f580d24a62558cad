// Pointer events -> the gateway's pointer messages (docs/events.md "Browser pointer events",
// wrapped as {"type": "pointer", "event": ...}). `where(e)` gives the surface coordinates of
// one event: {x, y} on a canvas, {px, py} on the 3D view.

const EVENT = { down: "pointerdown", move: "pointermove", up: "pointerup", cancel: "pointercancel" };

export function sampleOf(e, where) {
  return { ...where(e), pressure: e.pressure, tiltX: e.tiltX || 0, tiltY: e.tiltY || 0, timeStamp: e.timeStamp };
}

/** The message for one pointer event; moves carry every coalesced sample (240 Hz pens). */
export function pointerMessage(e, phase, where, fields) {
  const msg = {
    type: "pointer", event: EVENT[phase], pointerId: e.pointerId,
    pointerType: ["mouse", "pen", "touch"].includes(e.pointerType) ? e.pointerType : "mouse",
    ...sampleOf(e, where), ...fields,
  };
  if (phase === "move" && e.getCoalescedEvents) {
    const list = e.getCoalescedEvents();
    if (list.length > 1) msg.coalesced = list.map((c) => sampleOf(c, where));
  }
  return msg;
}

/** Capture the pointer so a stroke continues outside its element; never scroll or zoom. */
export function capture(el, e) {
  try { el.setPointerCapture(e.pointerId); } catch { /* a synthetic pointer */ }
  e.preventDefault();
}

export const isPrimaryDraw = (e) => e.button === 0 && !e.altKey && !e.shiftKey && !e.ctrlKey && !e.metaKey;

/** Pick radius in CSS pixels for an edit point: fingers are fatter than pens. */
export const pickRadius = (e) => (e.pointerType === "touch" ? 22 : 11);
