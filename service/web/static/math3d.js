// 4x4 matrices as Float32Array(16) in column-major order (WebGL's and three.js's
// `Matrix4.elements`), column vectors: clip = P * V * world. Vectors are plain arrays.

export function identity() {
  const m = new Float32Array(16);
  m[0] = m[5] = m[10] = m[15] = 1;
  return m;
}

export function multiply(a, b) {          // a * b
  const out = new Float32Array(16);
  for (let c = 0; c < 4; c++) {
    for (let r = 0; r < 4; r++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      out[c * 4 + r] = s;
    }
  }
  return out;
}

export function invert(m) {
  // Cofactor expansion (as gl-matrix and three.js do it); null when singular.
  const [a00, a01, a02, a03, a10, a11, a12, a13, a20, a21, a22, a23, a30, a31, a32, a33] = m;
  const b00 = a00 * a11 - a01 * a10, b01 = a00 * a12 - a02 * a10, b02 = a00 * a13 - a03 * a10;
  const b03 = a01 * a12 - a02 * a11, b04 = a01 * a13 - a03 * a11, b05 = a02 * a13 - a03 * a12;
  const b06 = a20 * a31 - a21 * a30, b07 = a20 * a32 - a22 * a30, b08 = a20 * a33 - a23 * a30;
  const b09 = a21 * a32 - a22 * a31, b10 = a21 * a33 - a23 * a31, b11 = a22 * a33 - a23 * a32;
  let det = b00 * b11 - b01 * b10 + b02 * b09 + b03 * b08 - b04 * b07 + b05 * b06;
  if (!det) return null;
  det = 1 / det;
  return new Float32Array([
    (a11 * b11 - a12 * b10 + a13 * b09) * det, (a02 * b10 - a01 * b11 - a03 * b09) * det,
    (a31 * b05 - a32 * b04 + a33 * b03) * det, (a22 * b04 - a21 * b05 - a23 * b03) * det,
    (a12 * b08 - a10 * b11 - a13 * b07) * det, (a00 * b11 - a02 * b08 + a03 * b07) * det,
    (a32 * b02 - a30 * b05 - a33 * b01) * det, (a20 * b05 - a22 * b02 + a23 * b01) * det,
    (a10 * b10 - a11 * b08 + a13 * b06) * det, (a01 * b08 - a00 * b10 - a03 * b06) * det,
    (a30 * b04 - a31 * b02 + a33 * b00) * det, (a21 * b02 - a20 * b04 - a23 * b00) * det,
    (a11 * b07 - a10 * b09 - a12 * b06) * det, (a00 * b09 - a01 * b07 + a02 * b06) * det,
    (a31 * b01 - a30 * b03 - a32 * b00) * det, (a20 * b03 - a21 * b01 + a22 * b00) * det,
  ]);
}

export function perspective(fovYDeg, aspect, near, far) {  // gluPerspective, OpenGL clip z
  const f = 1 / Math.tan((fovYDeg * Math.PI) / 360);
  const m = new Float32Array(16);
  m[0] = f / aspect;
  m[5] = f;
  m[10] = (far + near) / (near - far);
  m[11] = -1;
  m[14] = (2 * far * near) / (near - far);
  return m;
}

export const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
export const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
export const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
export const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
export const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
export const length = (a) => Math.hypot(a[0], a[1], a[2]);
export const normalize = (a) => { const l = length(a) || 1; return [a[0] / l, a[1] / l, a[2] / l]; };

export function lookAt(eye, target, up = [0, 1, 0]) {      // gluLookAt: world -> camera
  const f = normalize(sub(target, eye));
  const s = normalize(cross(f, up));
  const u = cross(s, f);
  const m = identity();
  m[0] = s[0]; m[4] = s[1]; m[8] = s[2];
  m[1] = u[0]; m[5] = u[1]; m[9] = u[2];
  m[2] = -f[0]; m[6] = -f[1]; m[10] = -f[2];
  m[12] = -dot(s, eye); m[13] = -dot(u, eye); m[14] = dot(f, eye);
  return m;
}

export function transformPoint(m, p) {     // (x, y, z, 1) -> homogeneous [x, y, z, w]
  const [x, y, z] = p;
  return [
    m[0] * x + m[4] * y + m[8] * z + m[12],
    m[1] * x + m[5] * y + m[9] * z + m[13],
    m[2] * x + m[6] * y + m[10] * z + m[14],
    m[3] * x + m[7] * y + m[11] * z + m[15],
  ];
}

/** Column-major rotation part of an xyzw unit quaternion, as a 4x4 with no translation. */
export function fromQuaternion(q) {
  const [x, y, z, w] = q;
  const m = identity();
  m[0] = 1 - 2 * (y * y + z * z); m[4] = 2 * (x * y - z * w);     m[8] = 2 * (x * z + y * w);
  m[1] = 2 * (x * y + z * w);     m[5] = 1 - 2 * (x * x + z * z); m[9] = 2 * (y * z - x * w);
  m[2] = 2 * (x * z - y * w);     m[6] = 2 * (y * z + x * w);     m[10] = 1 - 2 * (x * x + y * y);
  return m;
}

/** Natural cubic spline through points with uniform parameters u = 0..k-1: the paper's EP
 *  curve (degree-3 NURBS through the edit points, Maya's uniform knots, natural ends; the
 *  server's core/nurbs.py) evaluated at `steps` samples per span. Points are arrays of any
 *  dimension; returns a list of points. */
export function epCurve(points, steps = 12) {
  const k = points.length;
  if (k < 2) return points.slice();
  if (k === 2) return points.slice();
  const dim = points[0].length;
  // Second derivatives M_i: M_0 = M_{k-1} = 0, M_{i-1} + 4 M_i + M_{i+1} = 6 (p_{i-1} - 2 p_i + p_{i+1}).
  const n = k - 2;
  const M = points.map(() => new Array(dim).fill(0));
  for (let d = 0; d < dim; d++) {
    const c = new Array(n), r = new Array(n);
    for (let i = 0; i < n; i++) {
      const rhs = 6 * (points[i][d] - 2 * points[i + 1][d] + points[i + 2][d]);
      if (i === 0) { c[i] = 1 / 4; r[i] = rhs / 4; } else {
        const m = 4 - c[i - 1];
        c[i] = 1 / m;
        r[i] = (rhs - r[i - 1]) / m;
      }
    }
    for (let i = n - 1; i >= 0; i--) M[i + 1][d] = r[i] - (i < n - 1 ? c[i] * M[i + 2][d] : 0);
  }
  const out = [];
  for (let i = 0; i < k - 1; i++) {
    for (let s = 0; s < steps; s++) {
      const t = s / steps, t1 = 1 - t;
      const p = new Array(dim);
      for (let d = 0; d < dim; d++) {
        p[d] = t1 * points[i][d] + t * points[i + 1][d]
          + ((t1 * t1 * t1 - t1) * M[i][d] + (t * t * t - t) * M[i + 1][d]) / 6;
      }
      out.push(p);
    }
  }
  out.push(points[k - 1].slice());
  return out;
}
