// A character as the page holds it: the description from GET /api/character/NAME (rig,
// regions, canvases, mesh arrays), the latest published pose and the latest pose state.
import { fromQuaternion } from "./math3d.js";

function b64(text, Type) {
  const bin = atob(text);
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
  return new Type(bytes.buffer);
}

/** A mesh level of /api/character (base64 arrays) decoded. */
const level = (l) => ({ positions: b64(l.positions, Float32Array), normals: b64(l.normals, Float32Array),
  indices: b64(l.indices, Uint32Array), joints4: b64(l.joints4, Uint16Array), weights4: b64(l.weights4, Float32Array) });

export class Character {
  constructor(info) {
    this.info = info;
    this.name = info.name;
    this.joints = info.joints;
    this.rest = info.rest.map((p) => p.slice());
    this.regions = info.regions || {};
    this.canvases = info.canvases || [];
    this.layoutAspect = info.layout_aspect || 1;
    const m = info.mesh;
    this.mesh = {
      positions: b64(m.positions, Float32Array),
      normals: b64(m.normals, Float32Array),
      indices: b64(m.indices, Uint32Array),
      joints4: b64(m.joints4, Uint16Array),
      weights4: b64(m.weights4, Float32Array),
      jointCount: this.joints.length,
      center: m.center,
      // reduced levels of detail, each with its own vertices and skin weights (mesh_lod.py)
      lods: (m.lods || []).map(level),
      inside: m.inside ? level(m.inside) : null,     // an open mesh's inside while things move
    };
    this.center = m.center;
    this.radius = m.radius;
    this.face = this.faceFrame();
    this.positions = new Float32Array(this.rest.flat());   // J * 3, the latest pose
    this.rotations = null;                                   // J * 4 xyzw world-from-rest, or null
    this.playback = null;                                    // J * 3 of the timeline, or null
    this.seq = -1;
    this.units = 1 / (info.units_per_metre || 1);             // metres per unit (the poses' `units`)
    this.limited = {};                                        // region -> factor (pose `limited`)
    this.state = null;                                        // the latest pose state
    this.jointRegion = new Array(this.joints.length).fill(null);
    for (const [region, r] of Object.entries(this.regions)) for (const j of r.joints) this.jointRegion[j] = region;
  }

  setPose(msg) {
    this.positions = Float32Array.from(msg.positions);
    this.rotations = msg.rotations ? Float32Array.from(msg.rotations) : null;
    this.seq = msg.seq;
    if (typeof msg.units === "number" && msg.units > 0) this.units = msg.units;
    // {region: factor} of the regions the reach limits held back (docs/protocol.md `limited`):
    // the pose's whole set, so a region left out of a later pose is no longer held.
    const before = JSON.stringify(this.limited || {});
    this.limited = msg.limited && typeof msg.limited === "object" ? msg.limited : {};
    return JSON.stringify(this.limited) !== before;
  }

  /** Joint j's current world position. */
  joint(j) { return [this.positions[3 * j], this.positions[3 * j + 1], this.positions[3 * j + 2]]; }

  /** Skinning matrices (J * 16, column-major), world-from-rest [R | p - R rest] as
   *  core/skinning.pose_matrices: a joint with no rotation (the paper's case) is a pure
   *  translation by its offset from rest; a hinge joint also carries R (its quaternion). */
  skinMatrices() {
    const J = this.joints.length;
    const out = new Float32Array(J * 16);
    const P = this.playback || this.positions;     // a timeline frame while playing / scrubbing
    for (let j = 0; j < J; j++) {
      const p = [P[3 * j], P[3 * j + 1], P[3 * j + 2]], r = this.rest[j];
      const o = j * 16;
      let rot = null;
      if (this.rotations && !this.playback) {
        const q = Array.from(this.rotations.subarray(4 * j, 4 * j + 4));
        if (Math.abs(q[3]) < 1 - 1e-7) rot = fromQuaternion(q);
      }
      if (!rot) {
        out[o] = out[o + 5] = out[o + 10] = out[o + 15] = 1;
        out[o + 12] = p[0] - r[0]; out[o + 13] = p[1] - r[1]; out[o + 14] = p[2] - r[2];
        continue;
      }
      // T(p) * R * T(-r): rotation R, translation p - R r.
      for (let k = 0; k < 12; k++) out[o + k] = rot[k];
      out[o + 15] = 1;
      for (let i = 0; i < 3; i++) {
        out[o + 12 + i] = p[i] - (rot[i] * r[0] + rot[4 + i] * r[1] + rot[8 + i] * r[2]);
      }
    }
    return out;
  }

  /** The face, not the bust: {center, radius} of the box around the rest joints of every
   *  region (brows to jaw), with a margin for what a pose moves; the mesh's bounds when the
   *  rig has no regions. */
  faceFrame() {
    const js = [...new Set(Object.values(this.regions).flatMap((r) => r.joints))];
    if (!js.length) return { center: this.center.slice(), radius: this.radius };
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    for (const j of js) for (let k = 0; k < 3; k++) {
      lo[k] = Math.min(lo[k], this.rest[j][k]);
      hi[k] = Math.max(hi[k], this.rest[j][k]);
    }
    const center = lo.map((v, k) => (v + hi[k]) / 2);
    const half = Math.hypot(hi[0] - lo[0], hi[1] - lo[1]) / 2;     // across the face, as seen from the front
    return { center, radius: Math.min(this.radius, Math.max(half * 1.5, this.radius * 0.25)) };
  }

  /** How far the skin reaches towards a viewer looking along -`dir` from `target`: the
   *  largest (v - target) . dir over the rest mesh (a camera nearer than that is inside it). */
  reach(target, dir) {
    const P = this.mesh.positions;
    let best = -Infinity;
    for (let i = 0; i < P.length; i += 3) {
      const d = (P[i] - target[0]) * dir[0] + (P[i + 1] - target[1]) * dir[1] + (P[i + 2] - target[2]) * dir[2];
      if (d > best) best = d;
    }
    return best;
  }

  /** The region's current joints' centroid (world). */
  regionCentre(region) {
    const js = this.regions[region]?.joints || [];
    const c = [0, 0, 0];
    for (const j of js) { const p = this.joint(j); c[0] += p[0]; c[1] += p[1]; c[2] += p[2]; }
    return js.length ? c.map((v) => v / js.length) : this.center.slice();
  }

  /** Regions of the pose state ({} before the first state arrives). */
  stateRegions() { return this.state?.regions || {}; }

  /** A length in character units as a person reads it: true millimetres. */
  mm(v) { return `${(v * this.units * 1000).toFixed(1)} mm`; }

  canvasOf(name) { return this.canvases.find((c) => c.name === name); }
}
