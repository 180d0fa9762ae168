// symlight preview: relights a solved capture in a WebGL2 fragment shader with the arithmetic
// of `symlight relight` (in the capture space), then the config's display view as a 3D LUT.
// Script API for automation and tests: window.symlight (see the bottom of this file).
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const token = new URLSearchParams(location.search).get("token");
  const auth = token ? { Authorization: "Bearer " + token } : {};
  const api = (path, options = {}) =>
    fetch(path, { ...options, headers: { ...auth, ...(options.headers || {}) } }).then(async (r) => {
      if (!r.ok) {
        let message = r.statusText;
        try { message = (await r.json()).error || message; } catch (_) {}
        throw new Error(`${r.status}: ${message}`);
      }
      return r;
    });
  const status = (text) => { $("status").textContent = text; };

  // The binary bodies: u32 header length, JSON header, padding to 4, half floats.
  function unpack(buffer) {
    const length = new DataView(buffer).getUint32(0, true);
    const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, length)));
    const offset = (4 + length + 3) & ~3;
    return { header, halves: new Uint16Array(buffer, offset) };
  }

  // Row-major 3x3 times a vector; sRGB encode/decode of display-referred Rec.709.
  const mul = (m, v) => [0, 1, 2].map((r) => m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2]);
  const encode = (v) => (v <= 0.0031308 ? 12.92 * v : 1.055 * Math.pow(v, 1 / 2.4) - 0.055);
  const decode = (v) => (v <= 0.04045 ? v / 12.92 : Math.pow((v + 0.055) / 1.055, 2.4));

  const state = {
    name: null, info: null, gl: null, program: null, uniforms: {}, textures: {},
    lights: {}, exposure: 1, compare: false, betaView: -1, edits: [], masks: {},
    originalBeta: null, frames: 0, ready: false, webgl: true, lastDraw: 0,
  };

  function toHex(working) {
    const rec = mul(state.info.workingToRec709, working).map((v) => Math.max(v, 0));
    const peak = Math.max(...rec, 1e-6);
    const scaled = peak > 1 ? rec.map((v) => v / peak) : rec;
    return "#" + scaled.map((v) => Math.round(encode(Math.min(v, 1)) * 255).toString(16).padStart(2, "0")).join("");
  }
  function fromHex(hex) {
    const rec = [1, 3, 5].map((i) => decode(parseInt(hex.slice(i, i + 2), 16) / 255));
    return mul(state.info.rec709ToWorking, rec);
  }

  // ---------------------------------------------------------------- WebGL2
  function texture(gl, width, height, rgba) {
    const t = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.NEAREST);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA16F, width, height, 0, gl.RGBA, gl.HALF_FLOAT, rgba);
    return t;
  }

  // Up to four planes (by index into the layers body) interleaved as one RGBA half texture.
  function packed(gl, info, halves, indices) {
    const n = info.width * info.height;
    const rgba = new Uint16Array(n * 4);
    indices.forEach((plane, c) => {
      if (plane < 0) return;
      const from = halves.subarray(plane * n, plane * n + n);
      for (let p = 0; p < n; p++) rgba[4 * p + c] = from[p];
    });
    return texture(gl, info.width, info.height, rgba);
  }

  function shaderSource(info) {
    const n = info.fixtures.length;
    const groups = Math.ceil(n / 4);
    const lines = [];
    lines.push("#version 300 es", "precision highp float;", "precision highp sampler3D;");
    for (let g = 0; g < groups; g++) lines.push(`uniform sampler2D uBeta${g};`);
    lines.push("uniform sampler2D uRefl;", "uniform sampler2D uAmb;", "uniform sampler3D uLut;");
    if (info.lights) for (let i = 0; i < n; i++) lines.push(`uniform sampler2D uLight${i};`);
    lines.push(`uniform vec3 uK[${n}];`, "uniform float uAmbient;", "uniform mat3 uToWorking;",
      "uniform float uExposure;", "uniform int uBetaView;", "uniform int uHeight;",
      "uniform vec3 uShaper;", "out vec4 colour;", "void main() {",
      "  ivec2 p = ivec2(int(gl_FragCoord.x), uHeight - 1 - int(gl_FragCoord.y));");
    for (let g = 0; g < groups; g++) lines.push(`  vec4 b${g} = texelFetch(uBeta${g}, p, 0);`);
    const beta = (i) => `b${Math.floor(i / 4)}.${"rgba"[i % 4]}`;
    lines.push("  if (uBetaView >= 0) {", "    float v = 0.0;");
    for (let i = 0; i < n; i++) lines.push(`    if (uBetaView == ${i}) v = ${beta(i)};`);
    lines.push("    colour = vec4(v, v, v, 1.0);", "    return;", "  }");
    if (info.lights) {
      lines.push("  vec3 rgb = vec3(0.0);");
      for (let i = 0; i < n; i++) lines.push(`  rgb += uK[${i}] * texelFetch(uLight${i}, p, 0).rgb;`);
    } else {
      lines.push("  vec3 shares = vec3(0.0);");
      for (let i = 0; i < n; i++) lines.push(`  shares += uK[${i}] * ${beta(i)};`);
      lines.push("  vec3 rgb = texelFetch(uRefl, p, 0).rgb * shares;");
    }
    lines.push("  rgb += uAmbient * texelFetch(uAmb, p, 0).rgb;",
      "  rgb = uExposure * (uToWorking * rgb);",
      // The LUT's shaper: s = (log2(x + 2^lo) - lo) / (hi - lo); uShaper = (lo, hi, size).
      "  vec3 s = clamp((log2(max(rgb, 0.0) + exp2(uShaper.x)) - uShaper.x) / (uShaper.y - uShaper.x), 0.0, 1.0);",
      "  vec3 at = s * (uShaper.z - 1.0) / uShaper.z + 0.5 / uShaper.z;",
      "  colour = vec4(texture(uLut, at).rgb, 1.0);", "}");
    return lines.join("\n");
  }

  function compile(gl, info) {
    const shader = (type, source) => {
      const s = gl.createShader(type);
      gl.shaderSource(s, source);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      return s;
    };
    const program = gl.createProgram();
    gl.attachShader(program, shader(gl.VERTEX_SHADER,
      "#version 300 es\nvoid main() { vec2 v = vec2(float((gl_VertexID & 1) * 4 - 1), float((gl_VertexID & 2) * 2 - 1)); gl_Position = vec4(v, 0.0, 1.0); }"));
    gl.attachShader(program, shader(gl.FRAGMENT_SHADER, shaderSource(info)));
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(program));
    return program;
  }

  function uploadBeta(gl, info, halves) {
    const n = info.fixtures.length;
    const textures = [];
    for (let g = 0; g < Math.ceil(n / 4); g++) {
      const indices = [0, 1, 2, 3].map((c) => (4 * g + c < n ? 4 * g + c : -1));
      textures.push(packed(gl, info, halves, indices));
    }
    (state.textures.beta || []).forEach((t) => gl.deleteTexture(t));
    state.textures.beta = textures;
  }

  function setUpGl(info, halves, lut) {
    const canvas = $("view");
    canvas.width = info.width;
    canvas.height = info.height;
    const gl = canvas.getContext("webgl2", { preserveDrawingBuffer: true, antialias: false, premultipliedAlpha: false });
    if (!gl) return null;
    const plane = (name) => info.planes.indexOf(name);
    uploadBeta(gl, info, halves);
    state.textures.refl = packed(gl, info, halves, ["R", "G", "B"].map((c) => plane("reflectance." + c)));
    state.textures.amb = packed(gl, info, halves, ["R", "G", "B"].map((c) => plane("ambient." + c)));
    state.textures.lights = info.lights
      ? info.fixtures.map((f) => packed(gl, info, halves, ["R", "G", "B"].map((c) => plane(`light.${f}.${c}`))))
      : [];
    const size = lut.header.size;
    const t = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_3D, t);
    for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T, gl.TEXTURE_WRAP_R]) gl.texParameteri(gl.TEXTURE_3D, p, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
    gl.texParameteri(gl.TEXTURE_3D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    gl.texImage3D(gl.TEXTURE_3D, 0, gl.RGB16F, size, size, size, 0, gl.RGB, gl.HALF_FLOAT, lut.halves.subarray(0, size * size * size * 3));
    state.textures.lut = t;
    state.lutHeader = lut.header;
    state.program = compile(gl, info);
    return gl;
  }

  // Per fixture k_i = g0 * gain_i * colour_i in the capture space, as the CLI's coefficients.
  function coefficients(compare) {
    const info = state.info;
    return info.fixtures.map((f) => {
      const light = compare ? { colour: info.captured[f], gain: 1 } : state.lights[f];
      const gain = compare || !light.mute ? light.gain : 0;
      return mul(info.workingToCapture, light.colour).map((v) => info.exposure * gain * v);
    });
  }

  function draw() {
    const gl = state.gl, info = state.info;
    if (!gl) return renderOnServer();
    gl.viewport(0, 0, info.width, info.height);
    gl.useProgram(state.program);
    let unit = 0;
    const bind = (name, t, target = gl.TEXTURE_2D) => {
      gl.activeTexture(gl.TEXTURE0 + unit);
      gl.bindTexture(target, t);
      gl.uniform1i(gl.getUniformLocation(state.program, name), unit++);
    };
    state.textures.beta.forEach((t, g) => bind(`uBeta${g}`, t));
    bind("uRefl", state.textures.refl);
    bind("uAmb", state.textures.amb);
    state.textures.lights.forEach((t, i) => bind(`uLight${i}`, t));
    bind("uLut", state.textures.lut, gl.TEXTURE_3D);
    const u = (name) => gl.getUniformLocation(state.program, name);
    gl.uniform3fv(u("uK"), new Float32Array(coefficients(state.compare).flat()));
    gl.uniform1f(u("uAmbient"), info.ambient ? info.exposure : 0);
    const m = info.captureToWorking;
    gl.uniformMatrix3fv(u("uToWorking"), false, new Float32Array([m[0][0], m[1][0], m[2][0], m[0][1], m[1][1], m[2][1], m[0][2], m[1][2], m[2][2]]));
    gl.uniform1f(u("uExposure"), state.exposure);
    gl.uniform1i(u("uBetaView"), state.betaView);
    gl.uniform1i(u("uHeight"), info.height);
    gl.uniform3f(u("uShaper"), state.lutHeader.lo, state.lutHeader.hi, state.lutHeader.size);
    gl.drawArrays(gl.TRIANGLES, 0, 3);
    state.frames++;
  }

  let pending = false;
  function redraw() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => { pending = false; draw(); state.lastDraw = performance.now(); });
  }

  // Without WebGL2 the server renders each look (POST …/render) and the page shows the PNG.
  let serverRender = Promise.resolve();
  function renderOnServer() {
    const body = JSON.stringify({ lights: window.symlight.lights(), exposure: state.exposure });
    serverRender = api(`/api/captures/${encodeURIComponent(state.name)}/render`, { method: "POST", body, headers: { "Content-Type": "application/json" } })
      .then((r) => r.blob())
      .then((blob) => { const img = $("fallback"); img.src = URL.createObjectURL(blob); img.style.display = "block"; state.frames++; })
      .catch((e) => status(String(e)));
    return serverRender;
  }

  // ---------------------------------------------------------------- controls
  function fixtureControls(info) {
    const box = $("fixtures");
    box.innerHTML = "";
    const presets = Object.keys(info.presets).map((k) => `<option value="${k}">${k}</option>`).join("");
    for (const f of info.fixtures) {
      const set = document.createElement("fieldset");
      set.innerHTML = `<legend>${f}</legend>
        <label>colour <input id="colour-${f}" type="color"> <select id="kelvin-${f}"><option value="">temperature…</option>${presets}</select></label>
        <label>gain <input id="gain-${f}" type="range" min="0" max="4" step="0.01" value="1"><output id="gain-${f}-value">1.00</output></label>
        <label><input id="mute-${f}" type="checkbox"> mute</label>`;
      box.appendChild(set);
      $(`colour-${f}`).value = toHex(state.lights[f].colour);
      $(`colour-${f}`).addEventListener("input", (e) => { state.lights[f].colour = fromHex(e.target.value); redraw(); });
      $(`kelvin-${f}`).addEventListener("change", (e) => {
        if (!e.target.value) return;
        state.lights[f].colour = info.presets[e.target.value].slice();
        $(`colour-${f}`).value = toHex(state.lights[f].colour);
        redraw();
      });
      $(`gain-${f}`).addEventListener("input", (e) => {
        state.lights[f].gain = parseFloat(e.target.value);
        $(`gain-${f}-value`).textContent = state.lights[f].gain.toFixed(2);
        redraw();
      });
      $(`mute-${f}`).addEventListener("change", (e) => { state.lights[f].mute = e.target.checked; redraw(); });
    }
    const options = info.fixtures.map((f, i) => `<option value="${i}">${f}</option>`).join("");
    $("beta-view").innerHTML = `<option value="-1">off</option>${options}`;
    $("brush-fixture").innerHTML = info.fixtures.map((f) => `<option value="${f}">${f}</option>`).join("");
  }

  function syncControls() {
    for (const f of state.info.fixtures) {
      $(`colour-${f}`).value = toHex(state.lights[f].colour);
      $(`gain-${f}`).value = state.lights[f].gain;
      $(`gain-${f}-value`).textContent = state.lights[f].gain.toFixed(2);
      $(`mute-${f}`).checked = !!state.lights[f].mute;
    }
  }

  function setLights(lights) {
    for (const [f, light] of Object.entries(lights)) {
      if (!state.lights[f]) throw new Error(`no fixture ${f}`);
      if (light.colour) state.lights[f].colour = light.colour.slice();
      if (light.gain !== undefined) state.lights[f].gain = light.gain;
      state.lights[f].mute = false;
    }
    syncControls();
    redraw();
  }

  // ---------------------------------------------------------------- brush
  const brush = { painting: false, dirty: false };
  function setUpBrush(info) {
    const mask = $("mask");
    mask.width = info.width;
    mask.height = info.height;
    const ctx = mask.getContext("2d");
    const at = (e) => {
      const r = mask.getBoundingClientRect();
      return [(e.clientX - r.left) * info.width / r.width, (e.clientY - r.top) * info.height / r.height];
    };
    const paint = (e) => {
      const [x, y] = at(e);
      ctx.fillStyle = "#fff";
      ctx.beginPath();
      ctx.arc(x, y, parseFloat($("brush-size").value), 0, 2 * Math.PI);
      ctx.fill();
      brush.dirty = true;
    };
    mask.addEventListener("pointerdown", (e) => { brush.painting = true; mask.setPointerCapture(e.pointerId); paint(e); });
    mask.addEventListener("pointermove", (e) => { if (brush.painting) paint(e); });
    mask.addEventListener("pointerup", () => { brush.painting = false; });
    $("brush-clear").addEventListener("click", () => { ctx.clearRect(0, 0, info.width, info.height); brush.dirty = false; });
    $("brush-apply").addEventListener("click", () => applyBrush().catch((e) => status(String(e))));
    $("undo").addEventListener("click", () => undo().catch((e) => status(String(e))));
    for (const id of ["brush-amount", "brush-strength", "brush-size", "brush-feather"]) {
      $(id).addEventListener("input", (e) => { $(`${id}-value`).textContent = e.target.value; });
    }
  }

  function maskBytes() {
    const info = state.info;
    const pixels = $("mask").getContext("2d").getImageData(0, 0, info.width, info.height).data;
    const bytes = new Uint8Array(info.width * info.height);
    for (let p = 0; p < bytes.length; p++) bytes[p] = pixels[4 * p + 3]; // the painted coverage
    return bytes;
  }
  function base64(bytes) {
    let text = "";
    for (let i = 0; i < bytes.length; i += 0x8000) text += String.fromCharCode.apply(null, bytes.subarray(i, i + 0x8000));
    return btoa(text);
  }

  async function applyBrush() {
    if (!brush.dirty) throw new Error("paint a mask on the image first");
    const info = state.info;
    const name = `m${state.edits.length + 1}`;
    const op = $("brush-op").value;
    const edit = {
      op, fixture: $("brush-fixture").value, mask: name,
      feather: parseFloat($("brush-feather").value), strength: parseFloat($("brush-strength").value),
    };
    if (op === "scale") edit.amount = parseFloat($("brush-amount").value);
    else edit.radius = Math.max(0.5, 8 * parseFloat($("brush-amount").value));
    state.masks[name] = { width: info.width, height: info.height, data: base64(maskBytes()) };
    state.edits.push(edit);
    await sendEdits();
    $("brush-clear").click();
  }

  async function undo() {
    if (!state.edits.length) return;
    delete state.masks[state.edits.pop().mask];
    await sendEdits();
  }

  // The server applies the whole edit list to the solved capture (stateless: undo resends).
  async function sendEdits() {
    const gl = state.gl;
    if (!state.edits.length) {
      uploadBeta(gl, state.info, state.originalBeta);
    } else {
      const body = JSON.stringify({ symlight: 1, edits: state.edits, masks: state.masks });
      const r = await api(`/api/captures/${encodeURIComponent(state.name)}/edit`, { method: "POST", body, headers: { "Content-Type": "application/json" } });
      const { halves } = unpack(await r.arrayBuffer());
      uploadBeta(gl, state.info, halves);
      if (state.info.lights) {
        // An edited β describes the capture without its separated lights (as `symlight edit`).
        state.info = { ...state.info, lights: false };
        state.textures.lights = [];
        state.program = compile(gl, state.info);
      }
    }
    state.edited = state.edits.length;
    status(`${state.edits.length} edit(s) applied`);
    redraw();
  }

  // ---------------------------------------------------------------- looks
  async function refreshLooks() {
    const r = await api(`/api/captures/${encodeURIComponent(state.name)}/looks`);
    state.looks = await r.json();
    $("looks").innerHTML = Object.keys(state.looks).map((n) => `<option value="${n}">${n}</option>`).join("");
  }
  async function saveLook() {
    const name = $("look-name").value.trim();
    const body = JSON.stringify({ name, lights: window.symlight.lights() });
    const r = await api(`/api/captures/${encodeURIComponent(state.name)}/looks`, { method: "POST", body, headers: { "Content-Type": "application/json" } });
    const saved = await r.json();
    await refreshLooks();
    $("looks").value = name;
    status(`saved look ${name}: ${saved.written.join(", ")}`);
    return saved;
  }

  // ---------------------------------------------------------------- start
  async function load(name) {
    state.name = name;
    state.ready = false;
    status(`loading ${name}…`);
    const t0 = performance.now();
    const [layers, lut] = await Promise.all([
      api(`/api/captures/${encodeURIComponent(name)}/layers`).then((r) => r.arrayBuffer()).then(unpack),
      api(`/api/captures/${encodeURIComponent(name)}/lut`).then((r) => r.arrayBuffer()).then(unpack),
    ]);
    const info = layers.header;
    state.info = info;
    state.lights = {};
    for (const f of info.fixtures) state.lights[f] = { colour: info.captured[f].slice(), gain: 1, mute: false };
    state.edits = [];
    state.masks = {};
    const n = info.width * info.height;
    state.originalBeta = layers.halves.slice(0, info.fixtures.length * n);
    fixtureControls(info);
    setUpBrush(info);
    state.gl = state.webgl ? setUpGl(info, layers.halves, lut) : null;
    if (!state.gl) {
      $("view").style.display = "none";
      $("mask").style.display = "none";
    }
    await refreshLooks();
    if (state.gl) { draw(); state.gl.finish(); } else { await renderOnServer(); }
    state.firstFrameMs = performance.now() - t0;
    state.ready = true;
    status(`${name}: ${info.width}×${info.height}, ${info.fixtures.join(", ")}; capture space ${info.captureColorspace}, working ${info.workingColorspace}${state.gl ? "" : " (server rendering: no WebGL2)"}`);
  }

  async function start() {
    try {
      state.webgl = !new URLSearchParams(location.search).has("nowebgl");
      const captures = await (await api("/api/captures")).json();
      if (!captures.length) { status("no captures yet: they appear as the watcher ingests them (reload)"); return; }
      $("capture").innerHTML = captures.map((c) => `<option value="${c.name}">${c.name}</option>`).join("");
      const wanted = new URLSearchParams(location.search).get("capture");
      const first = captures.some((c) => c.name === wanted) ? wanted : captures[0].name;
      $("capture").value = first;
      $("capture").addEventListener("change", (e) => load(e.target.value).catch((err) => status(String(err))));
      $("exposure").addEventListener("input", (e) => {
        state.exposure = Math.pow(2, parseFloat(e.target.value));
        $("exposure-value").textContent = e.target.value;
        redraw();
      });
      $("compare").addEventListener("change", (e) => { state.compare = e.target.checked; redraw(); });
      $("beta-view").addEventListener("change", (e) => { state.betaView = parseInt(e.target.value, 10); redraw(); });
      $("save-look").addEventListener("click", () => saveLook().catch((e) => status(String(e))));
      $("apply-look").addEventListener("click", () => { const l = state.looks[$("looks").value]; if (l) setLights(l); });
      await load(first);
    } catch (e) {
      status(String(e));
      window.symlight.error = String(e);
    }
  }

  window.symlight = {
    // {"<fixture>": {"colour": [r, g, b], "gain": g}}: colours in the working space (a muted
    // fixture has gain 0), the shape POST …/render and the looks take.
    lights() {
      const out = {};
      for (const [f, l] of Object.entries(state.lights)) out[f] = { colour: l.colour.slice(), gain: l.mute ? 0 : l.gain };
      return out;
    },
    setLights,
    ready: () => state.ready,
    webgl: () => !!state.gl,
    capture: () => state.name,
    edits: () => ({ symlight: 1, edits: state.edits, masks: state.masks }),
    saveLook,
    // Frames per second of `count` full redraws, each finished on the GPU.
    benchmark(count = 60) {
      const gl = state.gl, pixel = new Uint8Array(4);
      draw(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
      const t0 = performance.now();
      for (let i = 0; i < count; i++) { draw(); gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel); }
      return count / ((performance.now() - t0) / 1000);
    },
    // Milliseconds from a gain slider's input event to the new frame finished.
    latency(fixture) {
      const slider = $(`gain-${fixture}`), gl = state.gl, pixel = new Uint8Array(4);
      return new Promise((resolve) => {
        const t0 = performance.now();
        slider.value = String((parseFloat(slider.value) + 0.37) % 4);
        slider.dispatchEvent(new Event("input"));
        requestAnimationFrame(() => requestAnimationFrame(() => {
          gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel);
          resolve(performance.now() - t0);
        }));
      });
    },
    firstFrameMs: () => state.firstFrameMs,
    error: null,
  };
  start();
})();
