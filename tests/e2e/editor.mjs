// Drives `lipsync edit` in headless Chromium: drag a tag in the lane, see the curve change at
// its new time, undo and redo, nudge it with the keyboard (timing each re-solve + redraw), save.
// With --expect-error: the page must show the tags file's error instead of a blank editor; with
// --expressive: the expressive layer switched on, the preview's head turn and gaze read back.
// Prints one JSON object for the Python test.
//
//   node tests/e2e/editor.mjs BASE_URL ARTIFACT_DIR [--expect-error | --expressive]
import { mkdirSync } from 'node:fs';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

import { launchOptions } from './browser.mjs';

const [base, artifacts, flag] = process.argv.slice(2);
mkdirSync(artifacts, { recursive: true });
// 2D canvases and compositing on the CPU (Skia): cheaper here than SwiftShader's emulated GL,
// which would otherwise take the CPU the solver needs. WebGL (the preview) stays on SwiftShader.
const { viewport, ...options } = launchOptions({ width: 1400, height: 800 },
  ['--disable-accelerated-2d-canvas', '--disable-gpu-compositing']);
const browser = await chromium.launch(options);
const page = await browser.newPage({ viewport });
const errors = [];
page.on('pageerror', (e) => errors.push(String(e)));
await page.goto(`${base}/edit/`);

if (flag === '--expect-error') {
  await page.waitForSelector('#error:not([hidden])', { timeout: 30000 });
  const text = await page.textContent('#error-text');
  await page.screenshot({ path: join(artifacts, 'editor-error.png') });
  await browser.close();
  process.stdout.write(`${JSON.stringify({ error: text, errors })}\n`);
  process.exit(0);
}

await page.waitForFunction(() => window.__editor && window.__editor.solved && !window.__editor.inflight, null, { timeout: 60000 });

if (flag === '--expressive') {
  // The expressive layer from the page: tick the box, the server re-solves with it, and the
  // preview turns the head and eyes and moves the brows and lids as the clip says.
  await page.waitForFunction(() => window.__editor.preview, null, { timeout: 60000 });
  const neutral = await page.evaluate(() => Object.keys(window.__editor.solved.methods.constraint.clip.parameters));
  const n0 = await page.evaluate(() => window.__editor.latencies.length);
  await page.check('#expressive');
  await page.waitForFunction((k) => window.__editor.latencies.length > k && !window.__editor.inflight, n0, { timeout: 60000 });
  const frames = await page.evaluate(() => {
    const e = window.__editor;
    const out = [];
    for (let k = 1; k <= 8; k++) {
      const t = (k / 9) * e.duration;
      const sample = e.samplers.constraint(t);
      e.preview.pose(sample);
      e.preview.render();
      out.push({ t, sample, turns: e.preview.turns() });
    }
    return out;
  });
  const layered = await page.evaluate(() => Object.keys(window.__editor.solved.methods.constraint.clip.parameters));
  await page.screenshot({ path: join(artifacts, 'editor-expressive.png') });
  await browser.close();
  process.stdout.write(`${JSON.stringify({ neutral, layered, frames, errors })}\n`);
  process.exit(0);
}
async function settled(n) {
  await page.waitForFunction((k) => (window.__editor.latencies.length >= k || window.__editor.error)
    && !window.__editor.inflight && !window.__editor.queued, n, { timeout: 30000 });
  const e = await page.evaluate(() => window.__editor.error);
  if (e) throw new Error(`the editor could not solve: ${e}`);
}
const ed = () => page.evaluate(() => {
  const e = window.__editor;
  const sel = [...e.selected];
  return { tags: e.tags.map((t) => t.time), n: e.latencies.length, selected: sel.length ? e.tags[sel[0]].time : null, error: e.error };
});

// The tag to drag: the middle one; the parameter whose curve moves most around it.
const pick = await page.evaluate(() => {
  const e = window.__editor;
  const i = Math.floor(e.tags.length / 2);
  const rect = document.getElementById('lane').getBoundingClientRect();
  return { i, time: e.tags[i].time, viseme: e.tags[i].viseme, x: rect.left + e.lane.x(e.tags[i].time), y: rect.top + 30,
    pxPerSec: rect.width / (e.view.t1 - e.view.t0) };
});
// Every parameter's constraint-method value at t (s), from the curves the page holds.
const valuesAt = (t) => page.evaluate((time) => Object.fromEntries(Object.keys(window.__editor.rig.parameters)
  .map((p) => [p, window.__editorValue('constraint', p, time)])), t);
const DX = 60;
const newTime = pick.time + DX / pick.pxPerSec;
const before = await valuesAt(newTime);

const start = await ed();
let n = start.n;
await page.keyboard.down('Alt'); // no snapping: an exact offset
await page.mouse.move(pick.x, pick.y);
await page.mouse.down();
for (let k = 1; k <= 6; k++) await page.mouse.move(pick.x + (DX * k) / 6, pick.y);
await page.mouse.up();
await page.keyboard.up('Alt');
await settled(n + 1);
const moved = await ed();
moved.panel = await page.textContent('#selection'); // the side panel, after the drag
const after = await valuesAt(newTime);
await page.screenshot({ path: join(artifacts, 'editor-dragged.png') });

n = moved.n;
await page.keyboard.press('Control+z');
await settled(n + 1);
const undone = await ed();
const afterUndo = await valuesAt(newTime);
n = undone.n;
await page.keyboard.press('Control+Shift+z');
await settled(n + 1);
const redone = await ed();

// Edit -> curves redrawn, timed in the page: select the moved tag again (a click), then twenty
// nudges of it, one at a time.
const at = await page.evaluate((t) => {
  const rect = document.getElementById('lane').getBoundingClientRect();
  return [rect.left + window.__editor.lane.x(t), rect.top + 30];
}, moved.selected);
await page.mouse.click(...at);
const t0 = (await ed()).n;
for (let k = 0; k < 20; k++) {
  await page.keyboard.press(k % 2 ? 'ArrowLeft' : 'ArrowRight');
  await settled(t0 + k + 1);
}
const latencies = await page.evaluate((k) => window.__editor.latencies.slice(k), t0);
const phases = await page.evaluate(() => window.__editor.phaseLog.slice(-20));
await page.click('#save');
await page.waitForFunction(() => document.getElementById('status').textContent.startsWith('saved'), null, { timeout: 10000 });
const status = await page.textContent('#status');
const final = await page.evaluate(() => window.__editor.doc());
// A phone with an end dragged up to the next tag: its end stops there (it does not overlap).
const overlap = await page.evaluate(() => {
  const e = window.__editor;
  const i = e.tags.findIndex((t, k) => t.end !== undefined && k + 1 < e.tags.length && e.tags[k + 1].time - t.time > 0.05);
  if (i < 0) return null;
  const next = e.tags[i + 1].time;
  const { time, end } = e.tags[i];
  e.selected = new Set([i]);
  e.moveTag(i, time, end, next - time - 0.02);
  e.changed();
  const k = e.tags.findIndex((t) => Math.abs(t.time - (next - 0.02)) < 1e-9);
  return { next, end: e.tags[k].end, time: e.tags[k].time, length: end - time };
});
await browser.close();
process.stdout.write(`${JSON.stringify({ pick, newTime, before, after, afterUndo, original: start.tags, moved: moved.tags,
  movedSelected: moved.selected, movedPanel: moved.panel, overlap, undone: undone.tags,
  redone: redone.tags, latencies, phases, status, final, errors })}\n`);
