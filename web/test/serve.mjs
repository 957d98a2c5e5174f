// Drives the page of `patina serve` in headless Chromium (WebGPU on
// SwiftShader) and prints one JSON object of what it saw:
//
//   node web/test/serve.mjs URL ROOT EDITS [SCREENSHOT]
//
// URL is the server's address; ROOT the directory it serves, holding the
// examples and `edit.ptn`, a copy of marble that this script rewrites EDITS
// times to time hot reloads. Exit status 3 when Chromium or its WebGPU adapter
// is missing.

import { launch } from './launch.mjs';
import { readFileSync, writeFileSync } from 'node:fs';
import { join } from 'node:path';

const [url, root, editsArg, screenshot] = process.argv.slice(2);
const edits = Number(editsArg ?? 5);
const browser = await launch();
const out = {};
const page = await browser.newPage({ viewport: { width: 1200, height: 760 } });
page.on('pageerror', (e) => { (out.pageErrors ??= []).push(e.message); });
const waitFor = (fn, arg, timeout = 60000) => page.waitForFunction(fn, arg, { timeout, polling: 20 });

// The index.
await page.goto(`${url}/#/`);
await waitFor(() => window.patina && window.patina.indexed);
out.gpu = await page.evaluate(() => window.patina.gpu);
if (!(await page.evaluate(() => window.patina.device !== null))) {
  console.error(`the page has no WebGPU: ${out.gpu}`);
  await browser.close();
  process.exit(3);
}
out.indexed = await page.evaluate(() => window.patina.indexed);
out.cards = await page.locator('.card').count();

// Marble: it renders, agrees with the interpreter, and a wrong shader does not.
await page.goto(`${url}/#/view?path=marble.ptn`);
await waitFor(() => window.patina.view?.path === 'marble.ptn' && window.patina.view.renders > 0);
out.marble = await page.evaluate(async () => {
  const p = window.patina;
  const texels = p.lastTexels;
  const agree = await p.check();
  // A deliberately wrong shader: uv off by half a pixel.
  const wrong = await p.check({ wgsl: (w) => w.replace('(frag_coord.xy + ', '(frag_coord.xy + vec2<f32>(0.5f) + ') });
  return {
    nonzero: texels.some((x) => x > 0),
    check: { pass: agree.pass, stable: agree.stable, failures: agree.failures },
    wrong: { pass: wrong.pass, failures: wrong.failures },
    verdictText: document.getElementById('verdict').textContent,
  };
});

// A slider: moving it changes the image and the `--set` text.
out.slider = await page.evaluate(async () => {
  const p = window.patina;
  const before = Array.from(p.lastTexels.slice(0, 4096));
  const renders = p.renders;
  const range = document.querySelector('.control[data-name="scale"] input[type=range]');
  range.value = '9';
  range.dispatchEvent(new Event('input'));
  const start = performance.now();
  while (p.renders === renders && performance.now() - start < 30000) await new Promise((r) => setTimeout(r, 20));
  while (p.view.drawing) await new Promise((r) => setTimeout(r, 20));
  const after = Array.from(p.lastTexels.slice(0, 4096));
  const pickers = [...document.querySelectorAll('.control')].filter((c) => c.querySelector('input[type=color]')).map((c) => c.dataset.name);
  return { changed: before.some((x, i) => x !== after[i]), set: document.getElementById('set').textContent, pickers };
});
out.sliderCheck = await page.evaluate(async () => (await window.patina.check()).pass);
if (screenshot) await page.screenshot({ path: screenshot });

// An image chosen on the page replaces the one the source binds.
await page.goto(`${url}/#/view?path=magnification.ptn`);
await waitFor(() => window.patina.view?.path === 'magnification.ptn' && window.patina.view.renders > 0);
const beforeUpload = await page.evaluate(() => { window.patina.before = window.patina.lastTexels; return window.patina.version; });
const input = page.locator('.control[data-texture] input[type=file]').first();
await input.setInputFiles(join(root, 'images', 'leaf64.png'));
await waitFor((v) => window.patina.version > v && window.patina.lastTexels !== window.patina.before, beforeUpload, 30000);
out.upload = await page.evaluate(async () => {
  const p = window.patina;
  const changed = p.lastTexels.some((x, i) => x !== p.before[i]);
  const check = await p.check();
  return { binds: p.view.binds, changed, pass: check.pass, errors: p.errors };
});

// A material in its scene.
await page.goto(`${url}/#/view?path=metal_bricks.ptn`);
await waitFor(() => window.patina.view?.path === 'metal_bricks.ptn' && (window.patina.view.renders > 0 || window.patina.errors.length > 0));
out.material = await page.evaluate(() => ({
  shown: window.patina.view.info?.shown,
  errors: window.patina.errors,
  nonzero: window.patina.lastTexels?.some((x) => x > 0) ?? false,
}));
// Another shape, then the camera orbited by a drag: each redraws, and the view still agrees with the interpreter.
const sceneStep = async (act) => {
  await waitFor(() => !window.patina.view.loading && !window.patina.view.drawing);
  await page.evaluate(() => { window.patina.before = window.patina.lastTexels; });
  await act();
  await waitFor(() => window.patina.lastTexels !== window.patina.before && !window.patina.view.drawing && !window.patina.view.loading, null, 60000);
  return page.evaluate(() => window.patina.lastTexels.some((x, i) => x !== window.patina.before[i]));
};
out.shapeChanged = await sceneStep(() => page.selectOption('#shape', 'plane'));
const box = await page.locator('#view').boundingBox();
out.orbitChanged = await sceneStep(async () => {
  await page.mouse.move(box.x + 200, box.y + 200);
  await page.mouse.down();
  await page.mouse.move(box.x + 260, box.y + 230, { steps: 4 });
  await page.mouse.up();
});
out.sceneCheck = await page.evaluate(async () => {
  const r = await window.patina.check();
  return { pass: r.pass, stable: r.stable, unstable: r.unstable, camera: window.patina.view.scene.camera };
});

// Hot reload: each save of edit.ptn reaches new pixels; a syntax error shows its code and keeps the image.
const file = join(root, 'edit.ptn');
const original = readFileSync(file, 'utf8');
await page.goto(`${url}/#/view?path=edit.ptn`);
await waitFor(() => window.patina.view?.path === 'edit.ptn' && window.patina.view.renders > 0);
const reloads = [];
for (let i = 0; i < edits; i++) {
  // Saved when the page is idle; timed until its pixels are the new program's.
  await waitFor(() => !window.patina.view.loading && !window.patina.view.drawing);
  await page.evaluate(() => { window.patina.before = window.patina.lastTexels; });
  const started = Date.now();
  writeFileSync(file, original.replace('scale: float = 4.0', `scale: float = ${5 + i}.0`));
  await waitFor(() => window.patina.lastTexels !== window.patina.before && window.patina.view.values.get('scale') !== undefined, null, 20000);
  reloads.push(Date.now() - started);
  // The new default reached the pixels (not only a redraw).
  const moved = await page.evaluate(() => window.patina.lastTexels.some((x, i) => x !== window.patina.before[i]));
  if (!moved) (out.stale ??= []).push(i);
}
out.reloadMs = reloads;
await waitFor(() => !window.patina.view.loading && !window.patina.view.drawing);
const kept = await page.evaluate(() => Array.from(window.patina.lastTexels.slice(0, 64)));
writeFileSync(file, original.replace('-> color {', '-> color {{'));
await waitFor(() => window.patina.errors.length > 0, null, 20000);
out.broken = await page.evaluate((kept) => ({
  errors: window.patina.errors,
  shown: document.getElementById('diagnostics').textContent,
  kept: Array.from(window.patina.lastTexels.slice(0, 64)).every((x, i) => x === kept[i]),
  canvas: !!document.getElementById('view'),
}), kept);
const brokenVersion = await page.evaluate(() => window.patina.version);
writeFileSync(file, original);
await waitFor((v) => window.patina.version > v && window.patina.errors.length === 0, brokenVersion, 20000);
out.fixed = await page.evaluate(() => ({ errors: window.patina.errors, diagnostics: document.getElementById('diagnostics').textContent }));

// Ten open pages: the server's memory with all of them live (PATINA_SERVER_PID names it).
if (process.env.PATINA_SERVER_PID) {
  const rss = () => Number(/VmRSS:\s+(\d+)/.exec(readFileSync(`/proc/${process.env.PATINA_SERVER_PID}/status`, 'utf8'))[1]);
  const before = rss();
  const pages = [];
  for (let i = 0; i < 10; i++) {
    const p = await browser.newPage();
    await p.goto(`${url}/#/view?path=marble.ptn`);
    pages.push(p);
  }
  for (const p of pages) await p.waitForFunction(() => window.patina?.view?.renders > 0, null, { timeout: 120000 });
  out.memoryKb = { before, tenPages: rss() };
  for (const p of pages) await p.close();
}
await browser.close();

// Without WebGPU (a browser launched without it): the page shows the server's CPU renders, still live.
const plain = await launch(['--no-sandbox', '--disable-background-networking', '--disable-gpu']);
const old = await plain.newPage();
old.on('pageerror', (e) => { (out.pageErrors ??= []).push(e.message); });
await old.goto(`${url}/#/view?path=marble.ptn`);
await old.waitForFunction(() => window.patina?.view?.renders > 0, null, { timeout: 60000, polling: 20 });
out.fallback = await old.evaluate(async () => {
  const p = window.patina;
  const img = document.getElementById('fallback');
  const first = { device: p.device !== null, width: img.naturalWidth, gpu: p.gpu };
  // Frame time: the slider's next CPU render, from input to the image loaded.
  const times = [];
  for (const scale of [5, 6, 7, 8, 9]) {
    const renders = p.renders;
    const range = document.querySelector('.control[data-name="scale"] input[type=range]');
    const started = performance.now();
    range.value = String(scale);
    range.dispatchEvent(new Event('input'));
    while (p.renders === renders) await new Promise((r) => setTimeout(r, 5));
    times.push(performance.now() - started);
  }
  return { ...first, frameMs: times, src: img.src.includes('scale') };
});
await plain.close();
console.log(JSON.stringify(out));
