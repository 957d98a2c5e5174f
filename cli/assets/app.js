// The page of `patina serve`: an index of the served programs, and a live
// view of one, rendered with WebGPU through the browser host module
// (/patina.js), with controls from the reflection, hot reload over
// server-sent events, and "Check on this GPU", which sends the browser's
// render to the server to be judged against the bounded interpreter.
// Without WebGPU the view shows the server's CPU renders instead.
//
// `window.patina` holds the page's state for tests and the curious: the
// number of renders, a version that grows with every reload, the last
// diagnostics' codes, the last texels and the last check's verdict.

import { Program, uploadTexture } from '/patina.js';

/** The side of the live view, in pixels. */
const SIZE = 256;
/** The side of the image "Check on this GPU" judges. */
const CHECK_SIZE = 128;

const state = {
  device: null,
  gpu: '',
  view: null,
  renders: 0,
  version: 0,
  errors: [],
  lastTexels: null,
  lastCheck: null,
  check: (options) => check(options),
};
window.patina = state;

const main = document.getElementById('main');
const el = (tag, attrs = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') e.className = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const c of children) e.append(c);
  return e;
};

async function initGpu() {
  try {
    const adapter = navigator.gpu && (await navigator.gpu.requestAdapter());
    if (adapter) {
      state.device = await adapter.requestDevice();
      state.gpu = `WebGPU: ${adapter.info?.vendor ?? ''} ${adapter.info?.architecture ?? ''}`.trim();
    }
  } catch (e) {
    state.device = null;
  }
  if (!state.device) state.gpu = 'no WebGPU in this browser: showing the server\'s CPU renders';
  document.getElementById('gpu').textContent = state.gpu;
}

function route() {
  const hash = location.hash || '#/';
  if (hash.startsWith('#/view')) {
    const q = new URLSearchParams(hash.split('?')[1] ?? '');
    openView(q.get('path'), q.get('entry'));
  } else {
    showIndex();
  }
}

async function showIndex() {
  state.view = null;
  document.getElementById('where').textContent = '';
  const list = el('div', { class: 'grid', id: 'list' });
  main.replaceChildren(el('h2', {}, 'Programs'), list);
  const r = await (await fetch('/api/programs')).json();
  state.indexed = r.programs.map((p) => p.path);
  for (const p of r.programs) {
    const q = encodeURIComponent(p.path);
    list.append(
      el('a', { class: 'card', href: `#/view?path=${q}`, 'data-path': p.path },
        el('img', { loading: 'lazy', alt: p.name, src: `/api/thumbnail?path=${q}` }),
        el('b', {}, p.name),
        el('small', {}, p.doc)),
    );
  }
}

/**
 * A parameter's value as `--set` writes it, from the numbers the host module
 * takes: nine significant digits of the f32 the GPU gets, which read back as
 * that f32 exactly.
 */
function text(value) {
  const number = (x) => (Number.isInteger(x) ? String(x) : String(Number(Math.fround(x).toPrecision(9))));
  if (typeof value === 'boolean') return String(value);
  if (Array.isArray(value)) return value.map(number).join(',');
  return number(value);
}

const toSrgb = (v) => {
  const c = Math.min(Math.max(v, 0), 1);
  return c <= 0.0031308 ? 12.92 * c : 1.055 * Math.pow(c, 1 / 2.4) - 0.055;
};
const toLinear = (s) => (s <= 0.04045 ? s / 12.92 : Math.pow((s + 0.055) / 1.055, 2.4));

async function openView(path, entry) {
  document.getElementById('where').textContent = path;
  const v = {
    path, entry, values: new Map(), time: 0, playing: false, drawing: false, dirty: false, renders: 0,
    loading: false, reloadAgain: false, binds: {}, scene: null,
    // The parameters set on the page: they keep their values across reloads; the others follow the source's defaults.
    touched: new Set(),
  };
  state.view = v;
  const canvas = el('canvas', { id: 'view', width: SIZE, height: SIZE });
  const fallback = el('img', { id: 'fallback', alt: 'CPU render' });
  v.canvas = canvas;
  v.fallback = fallback;
  v.entries = el('select', { id: 'entry', onchange: () => { v.entry = v.entries.value; load(); } });
  v.controls = el('div', { id: 'controls' });
  v.scenePanel = el('div', { id: 'scene' });
  v.set = el('pre', { id: 'set' });
  v.diagnostics = el('pre', { id: 'diagnostics' });
  v.verdict = el('div', { id: 'verdict' });
  v.heatmap = el('img', { id: 'heatmap', alt: 'error over bound' });
  const scrub = el('input', { type: 'range', id: 'time', min: 0, max: 20, step: 0.01, value: 0 });
  scrub.addEventListener('input', () => { v.time = Number(scrub.value); schedule(); });
  v.scrub = scrub;
  const play = el('button', { id: 'play' }, 'play');
  play.addEventListener('click', () => {
    v.playing = !v.playing;
    play.textContent = v.playing ? 'pause' : 'play';
    if (v.playing) animate();
  });
  const reset = el('button', { id: 'reset', onclick: () => { v.values.clear(); v.touched.clear(); buildControls(); schedule(); } }, 'defaults');
  const copy = el('button', { onclick: () => navigator.clipboard?.writeText(v.set.textContent) }, 'copy');
  const checkButton = el('button', { id: 'check', onclick: () => check() }, 'Check on this GPU');
  if (!state.device) checkButton.disabled = true;
  main.replaceChildren(
    el('div', { class: 'view' },
      el('div', {}, state.device ? canvas : fallback, el('div', {}, play, ' time ', scrub)),
      el('div', { class: 'side' },
        el('div', {}, 'entry point ', v.entries, ' ', reset),
        v.diagnostics,
        v.scenePanel,
        v.controls,
        el('div', {}, 'as arguments ', copy), v.set,
        el('div', {}, checkButton), v.verdict, v.heatmap)),
  );
  await load();
}

/**
 * Compiles the view's program (again): on errors, shows them and keeps the
 * last image. Saves that arrive while it runs (an editor's save is often
 * several file events) make one more load after it.
 */
async function load() {
  const v = state.view;
  if (!v) return;
  if (v.loading) {
    v.reloadAgain = true;
    return;
  }
  v.loading = true;
  try {
    await loadOnce(v);
  } finally {
    v.loading = false;
  }
  if (v.reloadAgain && state.view === v) {
    v.reloadAgain = false;
    await load();
  }
}

async function loadOnce(v) {
  const q = new URLSearchParams({ path: v.path, bind: JSON.stringify(v.binds) });
  if (v.entry) q.set('entry', v.entry);
  if (v.scene) q.set('scene', sceneText(v));
  let r;
  try {
    r = await (await fetch(`/api/program?${q}`)).json();
  } catch (e) {
    r = { ok: false, diagnostics: `the server did not answer: ${e.message}`, codes: [] };
  }
  if (state.view !== v) return;
  if (!r.ok) {
    v.diagnostics.textContent = r.diagnostics ?? r.error;
    state.errors = r.codes ?? [];
    state.version++;
    return;
  }
  v.info = r;
  v.reflection = r.reflection.entry_points.find((e) => e.name === r.shown);
  v.entries.replaceChildren(...r.entries.map((name) => el('option', { value: name }, name)));
  v.entries.value = r.entry;
  if (state.device) {
    try {
      const program = await Program.create(state.device, r.wgsl, r.reflection);
      const entry = program.entry(r.shown);
      const tq = new URLSearchParams({ path: v.path, entry: r.entry, bind: JSON.stringify(v.binds) });
      if (v.scene) tq.set('scene', sceneText(v));
      for (const t of r.textures) {
        const levels = await Promise.all(t.levels.map(async (l, k) => {
          const bytes = await (await fetch(`/api/texels?${tq}&name=${encodeURIComponent(t.name)}&level=${k}`)).arrayBuffer();
          return { ...l, texels: new Float32Array(bytes) };
        }));
        const { view, sampler } = uploadTexture(state.device, t.type, levels);
        entry.bindTexture(t.name, view, sampler);
      }
      v.program = program;
      v.entry_ = entry;
    } catch (e) {
      v.diagnostics.textContent = `the browser refused the generated WGSL: ${e.message}`;
      state.errors = ['browser'];
      state.version++;
      return;
    }
  }
  v.diagnostics.textContent = '';
  state.errors = [];
  if (r.material) buildScene(r.declared_scene);
  else v.scenePanel.replaceChildren();
  buildControls();
  await draw();
  state.version++;
}

/** The view's scene as the server reads it: a flat material takes no camera or lights. */
function sceneText(v) {
  return JSON.stringify(v.scene.scene === 'flat' ? { scene: 'flat' } : v.scene);
}

/**
 * A material's scene: the shape, the lights (one `--light` text a line, from
 * the source's `// light:` lines), and the camera, orbited by dragging the view.
 */
function buildScene(declared) {
  const v = state.view;
  if (!v.scene) v.scene = { scene: declared.scene ?? 'sphere', lights: declared.lights ?? [], camera: declared.camera };
  if (v.scenePanel.childElementCount) return;
  const shape = el('select', { id: 'shape' }, ...['sphere', 'plane', 'cube', 'torus', 'quad', 'flat'].map((s) => el('option', { value: s }, s)));
  shape.value = v.scene.scene;
  shape.addEventListener('change', () => {
    v.scene.scene = shape.value;
    v.orbit = null;
    v.scene.camera = null;
    v.touched.delete('camera_eye');
    load();
  });
  const lights = el('textarea', { id: 'lights', rows: 3, cols: 50 });
  lights.value = v.scene.lights.join('\n');
  lights.addEventListener('change', () => { v.scene.lights = lights.value.split('\n').map((l) => l.trim()).filter(Boolean); load(); });
  v.scenePanel.append(el('div', { class: 'control' }, el('label', {}, 'scene (drag the image to orbit the camera)'), shape),
    el('div', { class: 'control' }, el('label', {}, 'lights, one a line: KIND:pos=X,Y,Z:color=R,G,B:intensity=I'), lights));
  // Orbiting: azimuth and elevation around the target, from the shape's default eye.
  const eyes = { plane: [0, 1.2, 2.6], quad: [0, 0, 2.8], cube: [2.6, 2.0, 3.4] };
  const start = () => {
    const e = eyes[v.scene.scene] ?? [0, 1, 2.8];
    const r = Math.hypot(...e);
    return { r, az: Math.atan2(e[0], e[2]), el: Math.asin(e[1] / r) };
  };
  let drag = null;
  // The scene's camera is a parameter of the entry point that shows it (`camera_eye`): orbiting sets it,
  // redrawing as the pointer moves, with no recompilation.
  const orbitTo = (e) => {
    const o = drag.o;
    v.orbit = { r: o.r, az: o.az - (e.clientX - drag.x) * 0.01, el: Math.max(-1.4, Math.min(1.4, o.el + (e.clientY - drag.y) * 0.01)) };
    const { r, az, el: up } = v.orbit;
    const eye = [r * Math.sin(az) * Math.cos(up), r * Math.sin(up), r * Math.cos(az) * Math.cos(up)].map((x) => Math.fround(x));
    v.values.set('camera_eye', eye);
    v.touched.add('camera_eye');
    v.scene.camera = `eye=${eye.map(text).join(',')}:target=0,0,0`;
    schedule();
  };
  v.canvas.addEventListener('pointerdown', (e) => { drag = { x: e.clientX, y: e.clientY, o: v.orbit ?? start() }; });
  v.canvas.addEventListener('pointermove', (e) => { if (drag && state.view === v) orbitTo(e); });
  window.addEventListener('pointerup', (e) => {
    if (!drag || state.view !== v) return;
    orbitTo(e);
    drag = null;
  });
}

/** One control per parameter, from the reflection: ranges, steps, checkboxes, colours. */
function buildControls() {
  const v = state.view;
  const members = v.reflection.params.members;
  // Values the page had keep where the parameter still exists.
  for (const name of [...v.values.keys()]) {
    if (!members.some((m) => m.name === name) || !v.touched.has(name)) v.values.delete(name);
  }
  v.controls.replaceChildren();
  for (const m of members) {
    if (!v.values.has(m.name)) v.values.set(m.name, m.default);
    const value = v.values.get(m.name);
    const label = el('label', {}, m.doc ? `${m.name}: ${m.doc}` : m.name);
    const box = el('div', { class: 'control', 'data-name': m.name }, label);
    const changed = (x) => { v.values.set(m.name, x); v.touched.add(m.name); schedule(); };
    if (m.type === 'bool') {
      const c = el('input', { type: 'checkbox' });
      c.checked = value;
      c.addEventListener('input', () => changed(c.checked));
      box.append(c);
    } else if (m.type === 'float' || m.type === 'int' || m.type === 'uint') {
      const whole = m.type !== 'float';
      const [lo, hi] = m.range ?? [whole ? 0 : 0, whole ? 16 : Math.max(1, Math.abs(value) * 4)];
      // A round step of about a thousandth of the range, so round values are reachable.
      const step = whole ? 1 : Math.pow(10, Math.floor(Math.log10((hi - lo) / 1000)));
      const range = el('input', { type: 'range', min: lo, max: hi, step, value });
      const num = el('input', { type: 'number', step: whole ? 1 : 'any', value });
      if (m.range) { num.min = lo; num.max = hi; }
      range.addEventListener('input', () => { num.value = text(Number(range.value)); changed(Number(range.value)); });
      num.addEventListener('change', () => { range.value = num.value; changed(Number(num.value)); });
      box.append(range, ' ', num);
    } else if (/^[iu]?vec[234]$/.test(m.type) && Array.isArray(value)) {
      const inputs = value.map((x) => el('input', { type: 'number', step: m.type.startsWith('vec') ? 'any' : 1, value: text(x) }));
      inputs.forEach((input) => input.addEventListener('change', () => changed(inputs.map((i) => Number(i.value)))));
      box.append(...inputs);
      // A `color` parameter (linear RGB) also gets a picker, in sRGB.
      if (m.color) {
        const hex = (vals) => '#' + vals.map((x) => Math.round(toSrgb(x) * 255).toString(16).padStart(2, '0')).join('');
        const pick = el('input', { type: 'color', value: hex(value) });
        pick.addEventListener('input', () => {
          const c = [1, 3, 5].map((k) => toLinear(parseInt(pick.value.slice(k, k + 2), 16) / 255));
          inputs.forEach((input, k) => { input.value = c[k]; });
          changed(c);
        });
        box.append(' ', pick);
      }
    } else {
      box.append(el('small', {}, `${m.type}: its default`));
    }
    v.controls.append(box);
  }
  // Texture parameters: the image the source's `// bind:` line names, or one chosen here.
  for (const t of v.reflection.textures) {
    const file = el('input', { type: 'file', accept: '.png,.jpg,.jpeg,.exr,.hdr,.ktx2,.dds' });
    file.addEventListener('change', async () => {
      const f = file.files[0];
      if (!f) return;
      const r = await (await fetch(`/api/upload?name=${encodeURIComponent(f.name)}`, { method: 'POST', body: f })).json();
      if (r.error) { v.diagnostics.textContent = r.error; return; }
      await bindUpload(t.name, r.id);
    });
    const bound = v.binds[t.name] ? 'an uploaded image' : 'the image its // bind: line names';
    v.controls.append(el('div', { class: 'control', 'data-texture': t.name },
      el('label', {}, `${t.name} (${t.type}): ${bound}`), file));
  }
  showSet();
}

/** Binds upload `id` to texture parameter `name` and reloads the view. */
async function bindUpload(name, id) {
  state.view.binds[name] = id;
  await load();
}
state.bindUpload = bindUpload;

/** The values that differ from their defaults, as `patina render` arguments. */
function showSet() {
  const v = state.view;
  const defaults = new Map(v.reflection.params.members.map((m) => [m.name, m.default]));
  const args = [...v.values]
    .filter(([name, x]) => x !== null && x !== undefined && text(x) !== text(defaults.get(name)))
    .map(([name, x]) => `--set ${name}=${text(x)}`);
  v.set.textContent = args.length ? args.join(' ') : '(all defaults)';
}

/** Draws once the current draw is done (slider moves coalesce). */
function schedule() {
  const v = state.view;
  if (!v) return;
  showSet();
  if (v.drawing) { v.dirty = true; return; }
  draw();
}

async function animate() {
  const v = state.view;
  const start = performance.now() - v.time * 1000;
  while (state.view === v && v.playing) {
    v.time = ((performance.now() - start) / 1000) % 20;
    v.scrub.value = v.time;
    await draw();
    await new Promise((r) => requestAnimationFrame(r));
  }
}

function queryOf(v, size) {
  const values = Object.fromEntries([...v.values].filter(([, x]) => x !== null && x !== undefined).map(([n, x]) => [n, text(x)]));
  return new URLSearchParams({
    path: v.path, entry: v.info.entry, width: size, height: size, time: v.time, values: JSON.stringify(values),
    bind: JSON.stringify(v.binds), ...(v.scene ? { scene: sceneText(v) } : {}),
  });
}

async function draw() {
  const v = state.view;
  if (!v || !v.info) return;
  v.drawing = true;
  try {
    if (state.device && v.entry_) {
      for (const [name, x] of v.values) if (x !== null && x !== undefined) v.entry_.set(name, x);
      const texels = await v.entry_.render({ width: SIZE, height: SIZE, time: v.time });
      paint(v, texels);
      state.lastTexels = texels;
    } else {
      await new Promise((resolve) => {
        v.fallback.onload = v.fallback.onerror = resolve;
        v.fallback.src = `/api/render?${queryOf(v, SIZE)}`;
      });
    }
    state.renders++;
    v.renders++;
  } catch (e) {
    v.diagnostics.textContent = e.message;
  } finally {
    v.drawing = false;
  }
  if (v.dirty) {
    v.dirty = false;
    await draw();
  }
}

function paint(v, texels) {
  const ctx = v.canvas.getContext('2d');
  const image = ctx.createImageData(SIZE, SIZE);
  const color = v.reflection.output.is_color;
  for (let i = 0; i < SIZE * SIZE; i++) {
    for (let k = 0; k < 3; k++) {
      const x = texels[i * 4 + k];
      image.data[i * 4 + k] = Math.round((color ? toSrgb(x) : Math.min(Math.max(x, 0), 1)) * 255);
    }
    image.data[i * 4 + 3] = 255;
  }
  ctx.putImageData(image, 0, 0);
}

/**
 * Renders the view at CHECK_SIZE on this GPU and has the server judge it.
 * `options.wgsl`, a function of the WGSL text, changes the shader first (the
 * tests' deliberately wrong one).
 */
async function check(options = {}) {
  const v = state.view;
  if (!v || !state.device || !v.entry_) return null;
  let entry = v.entry_;
  if (options.wgsl) {
    const program = await Program.create(state.device, options.wgsl(v.info.wgsl), v.info.reflection);
    entry = program.entry(v.info.shown);
    for (const [name, t] of v.entry_.textures) entry.bindTexture(name, t.view, t.sampler);
  }
  for (const [name, x] of v.values) if (x !== null && x !== undefined) entry.set(name, x);
  const texels = await entry.render({ width: CHECK_SIZE, height: CHECK_SIZE, time: v.time });
  v.verdict.textContent = 'checking...';
  const r = await (await fetch(`/api/check?${queryOf(v, CHECK_SIZE)}`, { method: 'POST', body: texels.buffer })).json();
  state.lastCheck = r;
  if (r.error || !r.ok) {
    v.verdict.textContent = r.error ?? r.diagnostics;
    v.verdict.className = 'fail';
    return r;
  }
  const counts = `${r.stable} stable, ${r.unstable} unstable, ${r.unspecified} unspecified pixels`;
  v.verdict.className = r.pass ? 'pass' : 'fail';
  v.verdict.textContent = r.pass
    ? `agrees: every stable pixel is within its bound (${counts}; median bound ${r.median_bound.toExponential(1)})`
    : `DISAGREES: ${r.failures} stable pixels beyond their bound (${counts}); worst ${r.worst}`;
  v.heatmap.src = `data:image/png;base64,${r.heatmap}`;
  v.heatmap.style.display = 'block';
  return r;
}

// Each save under the served directory reloads the view (a module it uses may be the file saved).
const events = new EventSource('/api/events');
events.addEventListener('change', (e) => {
  if (state.view && e.data.endsWith('.ptn')) load();
});

await initGpu();
window.addEventListener('hashchange', route);
route();
