// Transparent overlays sized to what they draw. Every composited frame blends each visible
// layer, and on a software rasteriser (SwiftShader) that costs per pixel: an overlay that
// covers only its strokes (and is hidden when it has none) costs a fraction of one that covers
// its pane. `extentRecorder()` is a stand-in 2D context that records the extent of what a
// drawing function draws on it; `placeOverlay` sizes and places the canvas to that extent and
// returns its real context, translated so the same drawing function draws in place.

/** {box, g}: g takes 2D-context calls and records their extent (CSS px) in box. */
export function extentRecorder() {
  const box = { x0: Infinity, y0: Infinity, x1: -Infinity, y1: -Infinity };
  const add = (x, y, r = 3) => {
    box.x0 = Math.min(box.x0, x - r); box.y0 = Math.min(box.y0, y - r);
    box.x1 = Math.max(box.x1, x + r); box.y1 = Math.max(box.y1, y + r);
  };
  const methods = {
    moveTo: (x, y) => add(x, y), lineTo: (x, y) => add(x, y), arc: (x, y, r) => add(x, y, r + 2),
    fillText: (t, x, y) => { add(x, y - 14, 0); add(x + 8 * String(t).length, y + 4, 0); },
  };
  const noop = () => {};
  return { box, g: new Proxy({}, { get: (o, k) => methods[k] || (k in o ? o[k] : noop), set: (o, k, v) => { o[k] = v; return true; } }) };
}

/** Place `canvas` (absolutely positioned in a W x H CSS-px parent) over `box` snapped out to
 *  32 px; returns its cleared 2D context drawing in the parent's CSS px, or null (hidden:
 *  nothing to draw). */
export function placeOverlay(canvas, box, W, H) {
  const dpr = window.devicePixelRatio || 1, snap = 32;
  const x0 = Math.max(0, Math.floor((box.x0 - 4) / snap) * snap), y0 = Math.max(0, Math.floor((box.y0 - 4) / snap) * snap);
  const x1 = Math.min(W, Math.ceil((box.x1 + 4) / snap) * snap), y1 = Math.min(H, Math.ceil((box.y1 + 4) / snap) * snap);
  if (!(x1 > x0 && y1 > y0)) {
    canvas.style.display = "none";
    canvas.dataset.place = "";
    return null;
  }
  const place = `${x0},${y0},${x1 - x0},${y1 - y0},${dpr}`;
  if (canvas.dataset.place !== place) {
    canvas.dataset.place = place;
    Object.assign(canvas.style, { display: "block", left: `${x0}px`, top: `${y0}px`, width: `${x1 - x0}px`, height: `${y1 - y0}px` });
    canvas.width = Math.round((x1 - x0) * dpr);
    canvas.height = Math.round((y1 - y0) * dpr);
  }
  const g = canvas.getContext("2d", { willReadFrequently: true });
  g.setTransform(1, 0, 0, 1, 0, 0);
  g.clearRect(0, 0, canvas.width, canvas.height);
  g.setTransform(dpr, 0, 0, dpr, -x0 * dpr, -y0 * dpr);
  return g;
}
