// Renders jobs in headless Chromium's WebGPU (Tint on SwiftShader) through
// ../patina.js and compares each with the interpreter's render, by the rule of
// runtime/src/compare.rs: per channel, the error is absolute up to 1 and
// relative above; NaN must be on both sides or neither.
//
//   node web/test/chromium.mjs MANIFEST.json   (prints one JSON result per job)
//
// A manifest is {"jobs": [{"label", "bundle", "width", "height", "depth",
// "cpu"}]}: the directory `patina compile --emit bundle -o DIR` writes, and the
// interpreter's f32 RGBA texels (as `patina render --format raw` writes them),
// and optionally "out": where to write the browser's texels in the same layout,
// for `patina diff --against` (the bounded judgement).
// Exit status 3 when Chromium or its WebGPU adapter is missing.

import { launch } from './launch.mjs';
import { readFileSync, writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';

const here = dirname(fileURLToPath(import.meta.url));
const manifest = JSON.parse(readFileSync(process.argv[2], 'utf8'));
const browser = await launch();
const page = await browser.newPage();
// A secure context for WebGPU; the module is served from the repository, nothing from the network.
const module = readFileSync(join(here, '..', 'patina.js'), 'utf8');
await page.route('http://localhost/**', (route) => {
  const url = new URL(route.request().url());
  if (url.pathname === '/patina.js') return route.fulfill({ status: 200, contentType: 'text/javascript', body: module });
  return route.fulfill({ status: 200, contentType: 'text/html', body: '<!doctype html><title>patina</title>' });
});
await page.goto('http://localhost/index.html');
const adapter = await page.evaluate(async () => {
  if (!navigator.gpu) return null;
  const a = await navigator.gpu.requestAdapter();
  if (!a) return null;
  window.patinaDevice = await a.requestDevice();
  return `${a.info?.vendor ?? ''} ${a.info?.architecture ?? ''}`.trim();
});
if (!adapter) {
  console.error('Chromium has no WebGPU adapter');
  await browser.close();
  process.exit(3);
}

for (const job of manifest.jobs) {
  // The bundle `patina compile --emit bundle` writes: the WGSL, the reflection, the prepared levels.
  const bundle = JSON.parse(readFileSync(join(job.bundle, 'bundle.json'), 'utf8'));
  const wgsl = readFileSync(join(job.bundle, bundle.wgsl), 'utf8');
  const reflection = JSON.parse(readFileSync(join(job.bundle, bundle.reflection), 'utf8'));
  job.entry = bundle.entry;
  // Each level's f32 texels, base64 for the trip into the page.
  const textures = bundle.textures.map((t) => ({
    name: t.name,
    type: t.type,
    levels: t.levels.map((l) => ({
      width: l.width, height: l.height, depth: l.depth, data: readFileSync(join(job.bundle, l.file)).toString('base64'),
    })),
  }));
  const started = Date.now();
  let result;
  try {
    result = await page.evaluate(async ({ wgsl, reflection, job, textures }) => {
      const { Program, uploadTexture } = await import('/patina.js');
      const program = await Program.create(window.patinaDevice, wgsl, reflection);
      const entry = program.entry(job.entry);
      for (const t of textures) {
        const levels = t.levels.map((l) => {
          const bytes = Uint8Array.from(atob(l.data), (c) => c.charCodeAt(0));
          return { width: l.width, height: l.height, depth: l.depth, texels: new Float32Array(bytes.buffer) };
        });
        const { view, sampler } = uploadTexture(window.patinaDevice, t.type, levels);
        entry.bindTexture(t.name, view, sampler);
      }
      const slices = [];
      for (let z = 0; z < job.depth; z++) {
        slices.push(Array.from(await entry.render({ width: job.width, height: job.height, slice: z, depth: job.depth })));
      }
      return { texels: slices.flat(), pipelineSeconds: entry.pipelineSeconds };
    }, { wgsl, reflection, job, textures });
  } catch (e) {
    console.log(JSON.stringify({ label: job.label, error: String(e.message ?? e).split('\n').slice(0, 6).join('\n') }));
    continue;
  }
  if (job.out) writeFileSync(job.out, Buffer.from(new Float32Array(result.texels).buffer));
  const raw = readFileSync(job.cpu);
  const cpu = new Float32Array(raw.buffer, raw.byteOffset, raw.byteLength / 4);
  let worst = 0, nan = 0, at = -1;
  for (let i = 0; i < cpu.length; i++) {
    const x = cpu[i], y = result.texels[i];
    if (Number.isNaN(x) || Number.isNaN(y) || y === null) {
      if (Number.isNaN(x) !== (Number.isNaN(y) || y === null)) nan++;
      continue;
    }
    let e = x === y ? 0 : Math.abs(x - y) / Math.max(Math.abs(x), 1);
    if (Number.isNaN(e)) e = Infinity;
    if (e > worst) { worst = e; at = i; }
  }
  console.log(JSON.stringify({
    label: job.label, worst, nan, pipeline_ms: result.pipelineSeconds * 1000, ms: Date.now() - started,
    worst_at: at >= 0 ? { pixel: Math.floor(at / 4), channel: at % 4, cpu: cpu[at], gpu: result.texels[at] } : null,
  }));
}
await browser.close();
