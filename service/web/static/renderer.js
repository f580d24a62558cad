// WebGL2 drawing of the 3D view: each character's mesh skinned on the GPU (linear blend
// skinning, top-4 joints and weights per vertex, joint matrices in a float texture) and
// translucent billboard quads. Curves, edit points and joints are drawn by the 2D overlay
// (view3d.js) over this canvas.

const MESH_VS = `#version 300 es
layout(location = 0) in vec3 aPosition;
layout(location = 1) in vec3 aNormal;
layout(location = 2) in uvec4 aJoints;
layout(location = 3) in vec4 aWeights;
uniform mat4 uView;
uniform mat4 uProj;
uniform highp sampler2D uJoints;   // 4 texels (the columns of world-from-rest) per joint
uniform vec4 uShrink;              // xyz, w: drawn shrunk about xyz by w (a coarse inside)
out vec3 vWorld;
out vec3 vNormal;
mat4 jointMatrix(uint j) {
  int x = int(j) * 4;
  return mat4(texelFetch(uJoints, ivec2(x, 0), 0), texelFetch(uJoints, ivec2(x + 1, 0), 0),
              texelFetch(uJoints, ivec2(x + 2, 0), 0), texelFetch(uJoints, ivec2(x + 3, 0), 0));
}
void main() {
  mat4 skin = aWeights.x * jointMatrix(aJoints.x) + aWeights.y * jointMatrix(aJoints.y)
            + aWeights.z * jointMatrix(aJoints.z) + aWeights.w * jointMatrix(aJoints.w);
  vec4 world = skin * vec4(uShrink.xyz + (aPosition - uShrink.xyz) * uShrink.w, 1.0);
  vWorld = world.xyz;
  vNormal = mat3(skin) * aNormal;
  gl_Position = uProj * uView * world;
}`;

const MESH_FS = `#version 300 es
precision highp float;
in vec3 vWorld;
in vec3 vNormal;
uniform vec3 uEye;
uniform vec3 uColor;
uniform float uFacet;
out vec4 outColor;
// Powers by multiplication (pow is exp and log: on a software rasteriser the lighting costs
// as much as the rest of a frame's pixels).
float pow40(float x) { float x2 = x * x, x4 = x2 * x2, x8 = x4 * x4, x16 = x8 * x8; return x16 * x16 * x8; }
void main() {
  // The face normal of the *deformed* surface (screen derivatives) blended with the skinned
  // vertex normal: joints only translate, so the vertex normal alone would not show a raised
  // brow; the face normal alone would show facets (uFacet: how much of it; less on a reduced
  // level, whose triangles are larger).
  vec3 faceN = normalize(cross(dFdx(vWorld), dFdy(vWorld)));
  vec3 n = normalize(vNormal);
  if (dot(n, faceN) < 0.0) faceN = -faceN;
  n = normalize(mix(n, faceN, uFacet));
  vec3 v = normalize(uEye - vWorld);
  if (dot(n, v) < 0.0) n = -n;
  vec3 key = normalize(vec3(0.45, 0.6, 0.75));
  vec3 fill = normalize(vec3(-0.7, 0.1, 0.4));
  float diff = max(dot(n, key), 0.0) * 0.75 + max(dot(n, fill), 0.0) * 0.25;
  float spec = pow40(max(dot(n, normalize(key + v)), 0.0)) * 0.18;
  float r = 1.0 - max(dot(n, v), 0.0), rim = r * r * r * 0.25;
  vec3 c = clamp(uColor * (0.22 + diff) + vec3(spec) + vec3(0.55, 0.65, 0.8) * rim, 0.0, 1.0);
  outColor = vec4(mix(c, sqrt(c), 0.26), 1.0);   // ~ c^(1/1.15) (within 0.02 on [0, 1])
}`;

// The inside of an open mesh (the mouth of a head with a lip seam) is flat and dark, as
// characters/render.py's INSIDE draws it: the back faces, in a second pass after the front
// faces (so the depth test rejects the hidden ones before shading).
const INSIDE_FS = `#version 300 es
precision mediump float;
out vec4 outColor;
void main() { outColor = vec4(0.22, 0.07, 0.07, 1.0); }`;

/** True when some edge of the triangles belongs to one triangle only (an open mesh). */
function hasBoundary(indices) {
  const count = new Map();
  for (let t = 0; t < indices.length; t += 3) {
    for (let k = 0; k < 3; k++) {
      const a = indices[t + k], b = indices[t + (k + 1) % 3];
      const key = a < b ? a * 4294967296 + b : b * 4294967296 + a;
      count.set(key, (count.get(key) || 0) + 1);
    }
  }
  for (const c of count.values()) if (c === 1) return true;
  return false;
}

const QUAD_VS = `#version 300 es
layout(location = 0) in vec3 aPosition;
uniform mat4 uView;
uniform mat4 uProj;
void main() { gl_Position = uProj * uView * vec4(aPosition, 1.0); }`;

const QUAD_FS = `#version 300 es
precision highp float;
uniform vec4 uColor;
out vec4 outColor;
void main() { outColor = uColor; }`;

// Thick polylines (the page's own live stroke on the face) drawn in the same WebGL frame as
// the pose (no second canvas to update per frame), in CSS pixels of the canvas.
const FLAT_VS = `#version 300 es
layout(location = 0) in vec2 aXY;          // CSS px, y down
uniform vec2 uSize;                         // the canvas in CSS px
void main() { gl_Position = vec4(aXY.x / uSize.x * 2.0 - 1.0, 1.0 - aXY.y / uSize.y * 2.0, 0.0, 1.0); }`;

const FLAT_FS = `#version 300 es
precision mediump float;
uniform vec4 uColor;
out vec4 outColor;
void main() { outColor = uColor; }`;

function compile(gl, vs, fs) {
  const prog = gl.createProgram();
  for (const [type, src] of [[gl.VERTEX_SHADER, vs], [gl.FRAGMENT_SHADER, fs]]) {
    const sh = gl.createShader(type);
    gl.shaderSource(sh, src);
    gl.compileShader(sh);
    if (!gl.getShaderParameter(sh, gl.COMPILE_STATUS)) throw new Error(`shader: ${gl.getShaderInfoLog(sh)}`);
    gl.attachShader(prog, sh);
  }
  gl.linkProgram(prog);
  if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(`program: ${gl.getProgramInfoLog(prog)}`);
  const uniforms = {};
  const n = gl.getProgramParameter(prog, gl.ACTIVE_UNIFORMS);
  for (let i = 0; i < n; i++) {
    const name = gl.getActiveUniform(prog, i).name;
    uniforms[name] = gl.getUniformLocation(prog, name);
  }
  return { prog, uniforms };
}

export class Renderer {
  constructor(canvas) {
    const gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: false, alpha: false });
    if (!gl) throw new Error("this browser has no WebGL2");
    this.gl = gl;
    this.canvas = canvas;
    this.mesh = compile(gl, MESH_VS, MESH_FS);
    this.inside = compile(gl, MESH_VS, INSIDE_FS);
    this.quad = compile(gl, QUAD_VS, QUAD_FS);
    this.quadBuffer = gl.createBuffer();
    this.quadVao = gl.createVertexArray();
    gl.bindVertexArray(this.quadVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.quadBuffer);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 3, gl.FLOAT, false, 0, 0);
    gl.bindVertexArray(null);
    this.flat = compile(gl, FLAT_VS, FLAT_FS);
    this.flatBuffer = gl.createBuffer();
    this.flatVao = gl.createVertexArray();
    gl.bindVertexArray(this.flatVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.flatBuffer);
    gl.enableVertexAttribArray(0);
    gl.vertexAttribPointer(0, 2, gl.FLOAT, false, 0, 0);
    gl.bindVertexArray(null);
    this.meshes = new Map();
    this.scale = 1;          // render resolution / CSS pixels x devicePixelRatio (adaptive)
    this.lod = 0;            // mesh level of detail while things move (0: the whole mesh)
  }

  /** The quality fallback, from timings: a whole frame (`drawFrame`, waited for to completion)
   *  at full size and mesh; if it costs more than `budgetMs`, one frame with fewer pixels and
   *  one with the next level of detail show which cut saves more, and that cut is taken step by
   *  step (then the other) until a frame fits. A software rasteriser (SwiftShader) pays mostly
   *  per triangle; a GPU hardly at all (no cut). Frames at rest are drawn at full quality
   *  (FaceView.draw). */
  calibrate(drawFrame, budgetMs = 8) {
    const gl = this.gl, px = new Uint8Array(4);
    const time = (scale, lod) => {
      [this.scale, this.lod] = [scale, lod];
      drawFrame();
      gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
      const ms = [];
      for (let i = 0; i < 3; i++) {
        const t0 = performance.now();
        drawFrame();
        gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
        ms.push(performance.now() - t0);
      }
      const t = ms.sort((x, y) => x - y)[1];
      tried.push({ scale, lod, ms: t });
      return t;
    };
    const tried = [];
    const levels = Math.max(1, ...[...this.meshes.values()].map((m) => m.lods.length));
    const scales = [1, 0.85, 0.7, 0.6, 0.5];
    time(1, 0);                                     // compiles the shaders, fills the caches
    tried.length = 0;
    const full = time(1, 0);
    let at = { scale: 0, lod: 0, ms: full };
    if (full > budgetMs) {
      const fewerPixels = time(scales[2], 0);
      const fewerTriangles = levels > 1 ? time(1, 1) : Infinity;
      const axes = fewerTriangles <= fewerPixels ? ["lod", "scale"] : ["scale", "lod"];
      for (const axis of axes) {
        while (at.ms > budgetMs) {
          const next = axis === "lod" ? { ...at, lod: at.lod + 1 } : { ...at, scale: at.scale + 1 };
          if (next.lod >= levels || next.scale >= scales.length) break;
          at = { ...next, ms: time(scales[next.scale], next.lod) };
        }
      }
    }
    [this.scale, this.lod] = [scales[at.scale], at.lod];
    const fractions = [...this.meshes.values()][0]?.lods.map((l) => l.fraction) || [1];
    this.quality = { frameMs: full, budgetMs, scale: this.scale, lod: this.lod, triangles: fractions[this.lod] ?? 1,
      ms: at.ms, tried };
    this.frameMs = full;
    return this.scale;
  }

  /** Upload one character's mesh (arrays from /api/character, decoded) and its levels of
   *  detail (`lods`: the server's reduced meshes with their own skin weights,
   *  service/web/mesh_lod.py; `inside`: the coarse one an open mesh's inside is drawn from
   *  while things move), each level in a vertex array of its own. */
  addMesh(name, mesh) {
    const gl = this.gl, { indices, jointCount, lods = [] } = mesh;
    const level = ({ positions, normals, indices: ix, joints4, weights4 }) => {
      const vao = gl.createVertexArray();
      gl.bindVertexArray(vao);
      const attrib = (loc, data, size, type, integer) => {
        gl.bindBuffer(gl.ARRAY_BUFFER, gl.createBuffer());
        gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
        gl.enableVertexAttribArray(loc);
        if (integer) gl.vertexAttribIPointer(loc, size, type, 0, 0);
        else gl.vertexAttribPointer(loc, size, type, false, 0, 0);
      };
      attrib(0, positions, 3, gl.FLOAT, false);
      attrib(1, normals, 3, gl.FLOAT, false);
      attrib(2, joints4, 4, gl.UNSIGNED_SHORT, true);
      attrib(3, weights4, 4, gl.FLOAT, false);
      gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, gl.createBuffer());   // kept by the vertex array
      gl.bufferData(gl.ELEMENT_ARRAY_BUFFER, ix, gl.STATIC_DRAW);
      gl.bindVertexArray(null);
      return { vao, count: ix.length, fraction: ix.length / indices.length };
    };
    const levels = [mesh, ...lods].map(level);
    const inside = mesh.inside ? level(mesh.inside) : levels.at(-1);
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, tex);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.texStorage2D(gl.TEXTURE_2D, 1, gl.RGBA32F, jointCount * 4, 1);
    this.meshes.set(name, { lods: levels, inside, tex, jointCount, open: hasBoundary(indices), center: mesh.center || [0, 0, 0] });
  }

  /** Joint skinning matrices: Float32Array(J * 16), column-major world-from-rest. */
  setJoints(name, matrices) {
    const gl = this.gl;
    const m = this.meshes.get(name);
    gl.bindTexture(gl.TEXTURE_2D, m.tex);
    gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, m.jointCount * 4, 1, gl.RGBA, gl.FLOAT, matrices);
  }

  /** The drawing buffer at the render scale (`full`: at full size). */
  resize(full = false) {
    const dpr = (window.devicePixelRatio || 1) * (full ? 1 : this.scale);
    const w = Math.max(1, Math.round(this.canvas.clientWidth * dpr));
    const h = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    return dpr;
  }

  /** Screen-space drawing in CSS px of the canvas: `polyline(points, color, width)`. */
  flatBegin() {
    const gl = this.gl;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.disable(gl.DEPTH_TEST);
    gl.disable(gl.CULL_FACE);
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    gl.useProgram(this.flat.prog);
    gl.uniform2f(this.flat.uniforms.uSize, this.canvas.clientWidth, this.canvas.clientHeight);
    gl.bindVertexArray(this.flatVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.flatBuffer);
  }

  polyline(points, color, width) {
    if (points.length < 2) return;
    const gl = this.gl, h = width / 2, out = new Float32Array((points.length - 1) * 12);
    let n = 0;
    for (let i = 1; i < points.length; i++) {              // one quad per segment
      const [x0, y0] = points[i - 1], [x1, y1] = points[i];
      const len = Math.hypot(x1 - x0, y1 - y0) || 1, nx = (-(y1 - y0) / len) * h, ny = ((x1 - x0) / len) * h;
      const ex = ((x1 - x0) / len) * h * 0.5, ey = ((y1 - y0) / len) * h * 0.5;   // a little overlap at the joins
      out.set([x0 - ex + nx, y0 - ey + ny, x0 - ex - nx, y0 - ey - ny, x1 + ex + nx, y1 + ey + ny,
        x0 - ex - nx, y0 - ey - ny, x1 + ex - nx, y1 + ey - ny, x1 + ex + nx, y1 + ey + ny], n);
      n += 12;
    }
    gl.uniform4fv(this.flat.uniforms.uColor, color);
    gl.bufferData(gl.ARRAY_BUFFER, out.subarray(0, n), gl.STREAM_DRAW);
    gl.drawArrays(gl.TRIANGLES, 0, n / 2);
  }

  flatEnd() {
    const gl = this.gl;
    gl.bindVertexArray(null);
    gl.disable(gl.BLEND);
  }

  clear() {
    const gl = this.gl;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(0.13, 0.14, 0.16, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  }

  /** Draw one character into a viewport [x, y, w, h] in CSS pixels (y from the top).
   *  `quads`: [{corners: [[x,y,z] x4], color: [r,g,b,a]}] drawn translucent after the mesh;
   *  `full`: the whole mesh whatever the level of detail chosen (a frame at rest). */
  draw(name, viewport, view, proj, eye, quads = [], color = [0.86, 0.7, 0.6], full = false) {
    const gl = this.gl;
    const dpr = this.canvas.width / Math.max(1, this.canvas.clientWidth);
    const [x, y, w, h] = viewport;
    gl.viewport(Math.round(x * dpr), Math.round(this.canvas.height - (y + h) * dpr), Math.round(w * dpr), Math.round(h * dpr));
    gl.enable(gl.DEPTH_TEST);
    gl.depthMask(true);
    gl.disable(gl.BLEND);
    const m = this.meshes.get(name);
    const level = Math.min(full ? 0 : this.lod, m.lods.length - 1);
    const lod = m.lods[level];
    gl.enable(gl.CULL_FACE);
    gl.activeTexture(gl.TEXTURE0);
    gl.bindTexture(gl.TEXTURE_2D, m.tex);
    // Front faces shaded; then, for an open mesh, its inside (back faces, flat): at rest from
    // the whole mesh, while things move from a coarse level of its own (flat and dark, its
    // shape hardly shows; a pass costs per triangle), shrunk by 3 % about the mesh's centre
    // and pushed back in depth, so that it shows only through the openings, never through nor
    // beside the finer front surface. Every level keeps the mesh's borders and
    // adds none (mesh_lod.py): no cracks to show it through.
    const inside = level === 0 ? lod : m.inside;
    const passes = [[gl.BACK, this.mesh, lod], ...(m.open ? [[gl.FRONT, this.inside, inside]] : [])];
    for (const [faces, { prog, uniforms }, at] of passes) {
      gl.cullFace(faces);
      gl.useProgram(prog);
      gl.uniformMatrix4fv(uniforms.uView, false, view);
      gl.uniformMatrix4fv(uniforms.uProj, false, proj);
      gl.uniform1i(uniforms.uJoints, 0);
      gl.uniform4f(uniforms.uShrink, ...m.center, at === lod ? 1 : 0.97);
      if (uniforms.uEye) {
        gl.uniform3fv(uniforms.uEye, eye);
        gl.uniform3fv(uniforms.uColor, color);
        gl.uniform1f(uniforms.uFacet, 0.55 * at.fraction);
      }
      const offset = at !== lod;
      if (offset) { gl.enable(gl.POLYGON_OFFSET_FILL); gl.polygonOffset(4, 64); }
      gl.bindVertexArray(at.vao);
      gl.drawElements(gl.TRIANGLES, at.count, gl.UNSIGNED_INT, 0);
      if (offset) gl.disable(gl.POLYGON_OFFSET_FILL);
    }
    gl.bindVertexArray(null);
    if (!quads.length) return;
    gl.disable(gl.CULL_FACE);
    gl.disable(gl.DEPTH_TEST);          // a billboard mostly lies inside the head: show it whole
    gl.enable(gl.BLEND);
    gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
    gl.depthMask(false);
    gl.useProgram(this.quad.prog);
    gl.uniformMatrix4fv(this.quad.uniforms.uView, false, view);
    gl.uniformMatrix4fv(this.quad.uniforms.uProj, false, proj);
    gl.bindVertexArray(this.quadVao);
    gl.bindBuffer(gl.ARRAY_BUFFER, this.quadBuffer);
    for (const q of quads) {
      const [a, b, c, d] = q.corners;
      gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([...a, ...b, ...c, ...a, ...c, ...d]), gl.STREAM_DRAW);
      gl.uniform4fv(this.quad.uniforms.uColor, q.color);
      gl.drawArrays(gl.TRIANGLES, 0, 6);
    }
    gl.bindVertexArray(null);
    gl.depthMask(true);
  }
}
