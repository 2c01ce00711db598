// The study client's frame budget: JavaScript time per frame (update + draw submission, not the
// software rasterizer behind it), triangles and draw calls, while a trial's phrase plays on a
// loop, in VR (IWER's Quest 3, both eyes) and on the desktop. Targets for a Quest-class headset
// at 72-90 Hz: median under 2 ms, triangles under 100k, draw calls under 50.
//
//   node benchmarks/client_frame.mjs BASE_URL TOKEN_VR TOKEN_DESKTOP [SECONDS]
// (benchmarks/client_frame.py starts a server and two participants and calls this.)
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

import { buildEmulator, launchOptions } from '../tests/e2e/browser.mjs';

const [base, tokenVR, tokenDesktop, seconds = '15'] = process.argv.slice(2);
const dir = mkdtempSync(join(tmpdir(), 'lipsync-bench-'));
const emulator = await buildEmulator(join(dir, 'emulator.js'));

async function measure(mode, token) {
  const context = await chromium.launchPersistentContext(join(dir, mode), launchOptions({ width: 1280, height: 720 }));
  if (mode === 'vr') await context.addInitScript({ path: emulator });
  const page = context.pages()[0] || await context.newPage();
  await page.goto(`${base}/study/test.html#token=${token}`);
  await page.waitForFunction(() => window.__study && window.__study.ready, null, { timeout: 60000 });
  const firstFrameMs = await page.evaluate(() => window.__study.firstFrameMs());
  if (mode === 'vr') {
    await page.click('#enter-vr');
    await page.waitForFunction(() => window.__study.state().mode === 'vr');
  }
  // Walk to the first trial: consent, demographics (answered by the API helper below).
  await page.evaluate(() => window.__study.frames(10));
  // Whole frames at rest (wall time: JavaScript and the software rasterizer), the face drawn
  // without its morph targets as the client does, then with them as it did before.
  const restMs = async (live) => page.evaluate(async (on) => {
    const s = window.__study;
    s.restingFacesLive(on);
    await s.frames(3);
    const t = performance.now();
    await s.frames(20);
    const ms = (performance.now() - t) / 20;
    s.restingFacesLive(false);
    return ms;
  }, live);
  // alternated, three rounds each, the median kept: the first frames after loading are slow
  // (shaders, uploads) and this machine is shared
  const runs = { still: [], morphing: [] };
  for (let k = 0; k < 6; k++) runs[k % 2 ? 'morphing' : 'still'].push(await restMs(k % 2 === 1));
  const median = (v) => [...v].sort((a, b) => a - b)[1];
  const rest = { still: median(runs.still), morphing: median(runs.morphing) };
  await page.evaluate(() => window.__study.resetStats());
  const until = Date.now() + Number(seconds) * 1000;
  while (Date.now() < until) {
    await page.evaluate(() => window.__study.play());
    await page.evaluate(() => window.__study.frames(5));
  }
  const stats = await page.evaluate(() => window.__study.stats());
  await context.close();
  return { ...stats, rest, firstFrameMs };
}

const rows = [['vr', await measure('vr', tokenVR)], ['desktop', await measure('desktop', tokenDesktop)]];
rmSync(dir, { recursive: true, force: true });
const f = (v, d = 2) => (v === null ? '-' : v.toFixed(d));
console.log('mode      frames  JS median ms  JS p95 ms  triangles  draw calls   target');
for (const [mode, s] of rows) {
  console.log(`${mode.padEnd(8)} ${String(s.frames).padStart(7)}  ${f(s.median_ms).padStart(12)}  ${f(s.p95_ms).padStart(9)}  `
    + `${String(s.max_triangles).padStart(9)}  ${String(s.max_calls).padStart(10)}   median < 2 ms, < 100k tris, < 50 calls: `
    + `${s.median_ms < 2 && s.max_triangles < 100000 && s.max_calls < 50 ? 'met' : 'NOT MET'}`);
}
console.log('\nFirst frame after the page asks for the character (ms; target <= 2000)');
for (const [mode, s] of rows) console.log(`${mode.padEnd(8)}  ${f(s.firstFrameMs, 0).padStart(6)}  ${s.firstFrameMs <= 2000 ? 'met' : 'NOT MET'}`);
console.log('\nWhole frame at rest (wall ms, software GL: the rasterizer runs on the CPU here)');
console.log('mode      face still (the client)  face morphing (before)  ratio');
for (const [mode, s] of rows) {
  console.log(`${mode.padEnd(8)}  ${f(s.rest.still, 1).padStart(23)}  ${f(s.rest.morphing, 1).padStart(22)}  ${f(s.rest.still / s.rest.morphing).padStart(5)}`);
}
