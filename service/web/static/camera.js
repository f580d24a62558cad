// An orbit camera around a target: yaw/pitch/distance, pan moves the target. Its matrices are
// exactly what docs/events.md's camera form wants (column-major view and OpenGL projection).
import { add, cross, invert, lookAt, multiply, normalize, perspective, scale, sub, transformPoint } from "./math3d.js";

export class OrbitCamera {
  constructor(center, radius) {
    this.fov = 30;
    this.frame(center, radius);
  }

  frame(center, radius) {
    this.home = { center: center.slice(), radius };
    this.target = center.slice();
    this.radius = radius;
    this.distance = (0.8 * radius) / Math.sin((this.fov * Math.PI) / 360);  // the bounding sphere is loose around a head
    this.home.distance = this.distance;
    this.yaw = 0;       // 0: looking at the face (+Z) from the front
    this.pitch = 0;
  }

  eye() {
    const cp = Math.cos(this.pitch);
    const dir = [Math.sin(this.yaw) * cp, Math.sin(this.pitch), Math.cos(this.yaw) * cp];
    return add(this.target, scale(dir, this.distance));
  }

  view() { return lookAt(this.eye(), this.target, [0, 1, 0]); }

  /** The vertical field of view: `fov`, widened for portrait viewports so the head fits across. */
  fovY(aspect) {
    if (aspect >= 1) return this.fov;
    return (360 / Math.PI) * Math.atan(Math.tan((this.fov * Math.PI) / 360) / aspect);
  }

  projection(aspect) {
    this.aspect = aspect;
    const depth = this.extent || this.radius * 3;       // the whole mesh, behind the face too
    const near = Math.max(this.distance - depth, this.distance * 0.02);
    return perspective(this.fovY(aspect), aspect, near, this.distance + depth);
  }

  /** The viewer's direction into the scene (unit, world). */
  forward() { return normalize(sub(this.target, this.eye())); }

  orbit(dx, dy) {       // pixels of drag
    this.yaw -= dx * 0.008;
    this.pitch = Math.max(-1.45, Math.min(1.45, this.pitch + dy * 0.008));
    this.distance = Math.max(this.distance, this.minDistance());
  }

  pan(dx, dy, heightPx) {
    const f = this.forward();
    const right = normalize(cross(f, [0, 1, 0]));
    const up = cross(right, f);
    const perPx = (2 * this.distance * Math.tan((this.fovY(this.aspect || 1) * Math.PI) / 360)) / heightPx;
    this.target = add(this.target, add(scale(right, -dx * perPx), scale(up, dy * perPx)));
  }

  /** Zoom by `factor`, within limits: never nearer than `minDistance()` (outside the skin),
   *  never farther than 6 times the framing's distance. */
  zoom(factor) {
    this.distance = Math.max(this.minDistance(), Math.min(6 * this.home.distance, this.distance * factor));
  }

  /** The nearest the camera may come: in front of every point of the skin along the view
   *  axis (`reach`, set by the view: the skin's extent towards the eye), plus a margin. */
  minDistance() {
    const reach = this.reach ? this.reach(this.target, normalize(sub(this.eye(), this.target))) : this.radius * 0.3;
    return Math.max(reach + this.radius * 0.15, this.radius * 0.2);
  }

  /** A named view of the framing (`frame`): front, left (the character's left, +X), right, top. */
  setView(name) {
    this.frame(this.home.center, this.home.radius);
    const views = { front: [0, 0], left: [Math.PI / 2, 0], right: [-Math.PI / 2, 0], top: [0, 1.4] };
    [this.yaw, this.pitch] = views[name] || views.front;
  }
}

/** World point -> pixel (origin top-left of the element) in a viewport [x, y, w, h]. */
export function project(view, proj, viewport, p) {
  const c = transformPoint(multiply(proj, view), p);
  if (c[3] <= 0) return null;
  const [vx, vy, w, h] = viewport;
  return [vx + (c[0] / c[3] + 1) * 0.5 * w, vy + (1 - c[1] / c[3]) * 0.5 * h, c[2] / c[3]];
}

/** Pixel + NDC depth -> world point (the inverse of `project`). */
export function unproject(view, proj, viewport, px, py, ndcZ) {
  const inv = invert(multiply(proj, view));
  const [vx, vy, w, h] = viewport;
  const p = transformPoint(inv, [((px - vx) / w) * 2 - 1, 1 - ((py - vy) / h) * 2, ndcZ]);
  return [p[0] / p[3], p[1] / p[3], p[2] / p[3]];
}
