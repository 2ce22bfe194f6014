// A small spherical panorama viewer: one full-screen triangle and a fragment shader that turns
// each screen pixel into a world ray and samples the equirectangular texture. Drag to look
// around, wheel / pinch to zoom, double-click or the button for fullscreen. Falls back to a
// (slower, lower-resolution) Canvas 2D renderer when WebGL is unavailable.
//
// Frames: world x right, y down, z forward (longitude 0). The view camera has
// camera-to-world C = R_y(yaw) · R_x(pitch); longitude = atan2(x, z) grows to the right,
// latitude = asin(−y) grows up; the texture's column 0 is longitude −180°, row 0 latitude +90°.

const VERT = `
attribute vec2 a_pos;
varying vec2 v_ndc;
void main() { v_ndc = a_pos; gl_Position = vec4(a_pos, 0.0, 1.0); }`;

const FRAG = `
precision highp float;
varying vec2 v_ndc;
uniform sampler2D u_tex;
uniform vec2 u_tan;   // tan(half fov) horizontally, vertically
uniform mat3 u_C;     // camera-to-world
const float PI = 3.141592653589793;
void main() {
  vec3 d = normalize(u_C * vec3(v_ndc.x * u_tan.x, -v_ndc.y * u_tan.y, 1.0));
  float lon = atan(d.x, d.z);
  float lat = asin(clamp(-d.y, -1.0, 1.0));
  vec2 uv = vec2(lon / (2.0 * PI) + 0.5, 0.5 - lat / PI);
  vec4 c = texture2D(u_tex, uv);
  // Uncovered (transparent) parts of the sphere: a dark checker so they read as "no data".
  float chk = mod(floor(uv.x * 72.0) + floor(uv.y * 36.0), 2.0);
  vec3 bg = mix(vec3(0.06), vec3(0.10), chk);
  gl_FragColor = vec4(mix(bg, c.rgb, c.a), 1.0);
}`;

const clamp = (x, a, b) => Math.min(b, Math.max(a, x));
const RAD = Math.PI / 180;

function viewMatrix(yaw, pitch) {
  const cy = Math.cos(yaw), sy = Math.sin(yaw), cp = Math.cos(pitch), sp = Math.sin(pitch);
  // rows of C = R_y(yaw) R_x(pitch)
  return [
    [cy, sy * sp, sy * cp],
    [0, cp, -sp],
    [-sy, cy * sp, cy * cp],
  ];
}

export class SphereViewer {
  constructor(canvas) {
    this.canvas = canvas;
    this.yaw = 0;
    this.pitch = 0;
    this.vfov = 70 * RAD;
    this.image = null; // {width, height, data} (RGBA) for the 2D fallback
    this.hasImage = false;
    this.pointers = new Map();
    this.pending = false;
    // Until the person moves the view, each new image re-frames it on the covered part.
    this.userMoved = false;
    this.gl = null;
    try {
      this.gl = canvas.getContext('webgl', { preserveDrawingBuffer: true, antialias: false, premultipliedAlpha: false });
    } catch {
      this.gl = null;
    }
    if (this.gl) this.initGL();
    else this.ctx = canvas.getContext('2d');
    this.mode = this.gl ? 'webgl' : '2d';
    canvas.dataset.renderer = this.mode;
    this.bindEvents();
    this.resize();
    new ResizeObserver(() => this.resize()).observe(canvas);
  }

  initGL() {
    const gl = this.gl;
    const sh = (type, src) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, src);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    };
    const prog = gl.createProgram();
    gl.attachShader(prog, sh(gl.VERTEX_SHADER, VERT));
    gl.attachShader(prog, sh(gl.FRAGMENT_SHADER, FRAG));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(prog));
    gl.useProgram(prog);
    const buf = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 3, -1, -1, 3]), gl.STATIC_DRAW);
    const loc = gl.getAttribLocation(prog, 'a_pos');
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, 2, gl.FLOAT, false, 0, 0);
    this.uTan = gl.getUniformLocation(prog, 'u_tan');
    this.uC = gl.getUniformLocation(prog, 'u_C');
    this.tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, this.tex);
    for (const [k, v] of [
      [gl.TEXTURE_MIN_FILTER, gl.LINEAR],
      [gl.TEXTURE_MAG_FILTER, gl.LINEAR],
      [gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE],
      [gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE],
    ]) gl.texParameteri(gl.TEXTURE_2D, k, v);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, 1, 1, 0, gl.RGBA, gl.UNSIGNED_BYTE, new Uint8Array([0, 0, 0, 0]));
    this.maxTex = gl.getParameter(gl.MAX_TEXTURE_SIZE);
  }

  /**
   * Shows an equirectangular RGBA image {width, height, data: Uint8ClampedArray}; until the view
   * is moved by hand (see resetView), it opens framed on the part the photos cover.
   */
  setImage(img) {
    if (!this.userMoved) this.frame(coverFrame(img, this.canvas.clientWidth / Math.max(1, this.canvas.clientHeight)));
    let src = img;
    const limit = this.gl ? this.maxTex : 2048;
    if (img.width > limit) src = downscale(img, limit);
    this.image = src;
    if (this.gl) {
      const gl = this.gl;
      gl.bindTexture(gl.TEXTURE_2D, this.tex);
      gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
      gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, src.width, src.height, 0, gl.RGBA, gl.UNSIGNED_BYTE,
        new Uint8Array(src.data.buffer, src.data.byteOffset, src.data.byteLength));
    }
    this.hasImage = true;
    this.draw();
  }

  /** Points the view at {yaw, pitch, vfov} (radians); the canvas' data-yaw/-pitch/-vfov say where, in degrees. */
  frame({ yaw, pitch, vfov }) {
    this.yaw = yaw;
    this.pitch = clamp(pitch, -89.9 * RAD, 89.9 * RAD);
    this.vfov = clamp(vfov, 15 * RAD, 120 * RAD);
    this.requestDraw();
  }

  /** A new set: the next image frames the view again. */
  resetView() {
    this.userMoved = false;
  }

  resize() {
    const c = this.canvas;
    const dpr = Math.min(2, window.devicePixelRatio || 1);
    const scale = this.gl ? dpr : 0.5; // the 2D fallback renders at half resolution
    const w = Math.max(16, Math.round(c.clientWidth * scale));
    const h = Math.max(16, Math.round(c.clientHeight * scale));
    if (c.width !== w || c.height !== h) {
      c.width = w;
      c.height = h;
    }
    this.draw();
  }

  requestDraw() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => {
      this.pending = false;
      this.draw();
    });
  }

  draw() {
    const { width: w, height: h } = this.canvas;
    const ty = Math.tan(this.vfov / 2);
    const tx = (ty * w) / h;
    const C = viewMatrix(this.yaw, this.pitch);
    const ds = this.canvas.dataset;
    ds.yaw = (this.yaw / RAD).toFixed(1);
    ds.pitch = (this.pitch / RAD).toFixed(1);
    ds.vfov = (this.vfov / RAD).toFixed(1);
    if (this.gl) {
      const gl = this.gl;
      gl.viewport(0, 0, w, h);
      gl.clearColor(0, 0, 0, 1);
      gl.clear(gl.COLOR_BUFFER_BIT);
      if (!this.hasImage) return;
      gl.uniform2f(this.uTan, tx, ty);
      // column-major for uniformMatrix3fv
      gl.uniformMatrix3fv(this.uC, false, new Float32Array([
        C[0][0], C[1][0], C[2][0], C[0][1], C[1][1], C[2][1], C[0][2], C[1][2], C[2][2],
      ]));
      gl.drawArrays(gl.TRIANGLES, 0, 3);
      return;
    }
    const ctx = this.ctx;
    ctx.fillStyle = '#000';
    ctx.fillRect(0, 0, w, h);
    if (!this.image) return;
    const out = ctx.createImageData(w, h);
    const { width: W, height: H, data } = this.image;
    const o = out.data;
    for (let py = 0; py < h; py++) {
      const ny = ((2 * (py + 0.5)) / h - 1) * ty; // camera y is down, like screen rows
      for (let px = 0; px < w; px++) {
        const nx = ((2 * (px + 0.5)) / w - 1) * tx;
        const dx = C[0][0] * nx + C[0][1] * ny + C[0][2];
        const dy = C[1][0] * nx + C[1][1] * ny + C[1][2];
        const dz = C[2][0] * nx + C[2][1] * ny + C[2][2];
        const n = Math.hypot(dx, dy, dz);
        const lon = Math.atan2(dx, dz);
        const lat = Math.asin(clamp(-dy / n, -1, 1));
        const u = clamp(Math.floor((lon / (2 * Math.PI) + 0.5) * W), 0, W - 1);
        const v = clamp(Math.floor((0.5 - lat / Math.PI) * H), 0, H - 1);
        const si = (v * W + u) * 4, di = (py * w + px) * 4;
        const a = data[si + 3] / 255;
        o[di] = data[si] * a + 20 * (1 - a);
        o[di + 1] = data[si + 1] * a + 20 * (1 - a);
        o[di + 2] = data[si + 2] * a + 20 * (1 - a);
        o[di + 3] = 255;
      }
    }
    ctx.putImageData(out, 0, 0);
  }

  bindEvents() {
    const c = this.canvas;
    const pinchDist = () => {
      const p = [...this.pointers.values()];
      return p.length >= 2 ? Math.hypot(p[0].x - p[1].x, p[0].y - p[1].y) : 0;
    };
    c.addEventListener('pointerdown', (e) => {
      c.setPointerCapture(e.pointerId);
      this.pointers.set(e.pointerId, { x: e.clientX, y: e.clientY });
      this.lastPinch = pinchDist();
      c.classList.add('dragging');
    });
    c.addEventListener('pointermove', (e) => {
      const prev = this.pointers.get(e.pointerId);
      if (!prev) return;
      const cur = { x: e.clientX, y: e.clientY };
      this.pointers.set(e.pointerId, cur);
      this.userMoved = true;
      if (this.pointers.size >= 2) {
        const d = pinchDist();
        if (this.lastPinch > 0 && d > 0) this.zoom(this.lastPinch / d);
        this.lastPinch = d;
        return;
      }
      // Degrees per CSS pixel follow the current zoom, so the scene moves with the finger.
      const k = this.vfov / Math.max(1, c.clientHeight);
      this.yaw -= (cur.x - prev.x) * k;
      this.pitch = clamp(this.pitch + (cur.y - prev.y) * k, -89.9 * RAD, 89.9 * RAD);
      this.requestDraw();
    });
    const end = (e) => {
      this.pointers.delete(e.pointerId);
      this.lastPinch = pinchDist();
      if (!this.pointers.size) c.classList.remove('dragging');
    };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('wheel', (e) => {
      e.preventDefault();
      this.userMoved = true;
      this.zoom(Math.exp(e.deltaY * 0.0015));
    }, { passive: false });
    c.addEventListener('dblclick', () => this.toggleFullscreen());
    c.addEventListener('keydown', (e) => {
      const step = 5 * RAD;
      const keys = {
        ArrowLeft: () => (this.yaw -= step),
        ArrowRight: () => (this.yaw += step),
        ArrowUp: () => (this.pitch = clamp(this.pitch + step, -89.9 * RAD, 89.9 * RAD)),
        ArrowDown: () => (this.pitch = clamp(this.pitch - step, -89.9 * RAD, 89.9 * RAD)),
        '+': () => this.zoom(1 / 1.1),
        '-': () => this.zoom(1.1),
      };
      if (keys[e.key]) {
        e.preventDefault();
        this.userMoved = true;
        keys[e.key]();
        this.requestDraw();
      }
    });
    document.addEventListener('fullscreenchange', () => this.resize());
  }

  zoom(factor) {
    this.vfov = clamp(this.vfov * factor, 15 * RAD, 120 * RAD);
    this.requestDraw();
  }

  toggleFullscreen() {
    if (document.fullscreenElement) document.exitFullscreen?.();
    else this.canvas.requestFullscreen?.().catch(() => {});
  }
}

/**
 * Where to look to see the covered (alpha > 0) part of an equirectangular image whole: the yaw at
 * the middle of its longitudes (the widest uncovered gap of columns is taken as the outside, so a pan
 * across ±180° is one part), the pitch at the middle of its latitudes, and a vertical field of view
 * that holds both spans on a canvas of the given aspect (width / height), with a margin. A sphere
 * covered all round keeps the usual 70° at the horizon's middle. Radians; the viewer's frames.
 */
export function coverFrame({ width: W, height: H, data }, aspect = 16 / 9) {
  const cols = new Uint8Array(W);
  let top = H, bottom = -1;
  const ys = Math.max(1, Math.floor(H / 1024)), xs = Math.max(1, Math.floor(W / 4096));
  for (let y = 0; y < H; y += ys) {
    const row = y * W * 4;
    let any = false;
    for (let x = 0; x < W; x += xs) {
      if (data[row + x * 4 + 3] > 0) {
        cols[x] = 1;
        any = true;
      }
    }
    if (any) {
      top = Math.min(top, y);
      bottom = y + ys;
    }
  }
  const home = { yaw: 0, pitch: 0, vfov: 70 * RAD };
  if (bottom < 0) return home;
  // The widest circular run of uncovered (sampled) columns.
  const n = Math.ceil(W / xs);
  let gap = 0, gapEnd = 0, run = 0;
  for (let i = 0; i < 2 * n; i++) {
    const k = (i % n) * xs;
    if (cols[k]) run = 0;
    else {
      run += xs;
      if (run > gap && run <= W) {
        gap = run;
        gapEnd = k;
      }
    }
  }
  const latTop = (0.5 - top / H) * Math.PI, latBottom = (0.5 - Math.min(H, bottom) / H) * Math.PI;
  const latSpan = latTop - latBottom;
  const pitch = (latTop + latBottom) / 2;
  if (gap < W / 36) {
    // covered all round: look at the horizon (or the middle of a cap), straight ahead
    return { ...home, pitch: latSpan > 0.9 * Math.PI ? 0 : pitch };
  }
  const lonSpan = ((W - gap) / W) * 2 * Math.PI;
  // the covered run starts just after the gap's end
  const startCol = (gapEnd + xs) % W;
  const mid = (startCol + (W - gap) / 2) % W;
  const yaw = (mid / W - 0.5) * 2 * Math.PI;
  // A span seen from its middle needs a field of view as wide; past 180° no rectilinear view holds it.
  const need = (span) => Math.min(span, 0.95 * Math.PI);
  const vNeed = need(latSpan * 1.1);
  const hNeed = need(lonSpan * 1.1);
  const vFromH = 2 * Math.atan(Math.tan(hNeed / 2) / Math.max(0.2, aspect));
  // Fit the whole part, but a long pan is not shrunk into a thin strip: the view grows at most to
  // 90° (or the latitudes' own need) and the rest is a drag away.
  return { yaw, pitch, vfov: Math.min(Math.max(vNeed, vFromH), Math.max(vNeed, 90 * RAD)) };
}

/** Box-ish downscale of an RGBA image to a given width (height = width/2 for equirect). */
export function downscale(img, width) {
  const s = img.width / width;
  const height = Math.max(1, Math.round(img.height / s));
  const out = new Uint8ClampedArray(width * height * 4);
  const { data, width: W, height: H } = img;
  for (let y = 0; y < height; y++) {
    const y0 = Math.floor(y * s), y1 = Math.max(y0 + 1, Math.min(H, Math.floor((y + 1) * s)));
    for (let x = 0; x < width; x++) {
      const x0 = Math.floor(x * s), x1 = Math.max(x0 + 1, Math.min(W, Math.floor((x + 1) * s)));
      let r = 0, g = 0, b = 0, a = 0, n = 0;
      for (let yy = y0; yy < y1; yy++) {
        for (let xx = x0; xx < x1; xx++) {
          const i = (yy * W + xx) * 4;
          const al = data[i + 3];
          r += data[i] * al; g += data[i + 1] * al; b += data[i + 2] * al; a += al; n++;
        }
      }
      const o = (y * width + x) * 4;
      if (a > 0) { out[o] = r / a; out[o + 1] = g / a; out[o + 2] = b / a; }
      out[o + 3] = a / n;
    }
  }
  return { width, height, data: out };
}
