// The editor's 3D preview on a user's avatar: at a few playhead times, the morph influences it
// shows and the weights the server sent for that solve, for the Python test to hold against
// its own reading of them. Prints one JSON object; a screenshot goes to ARTIFACT_DIR.
//
//   node tests/e2e/editor_avatar.mjs BASE_URL ARTIFACT_DIR TIME...
import { mkdirSync } from 'node:fs';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

import { launchOptions } from './browser.mjs';

const [base, artifacts, ...times] = process.argv.slice(2);
mkdirSync(artifacts, { recursive: true });
const { viewport, ...options } = launchOptions({ width: 1400, height: 800 });
const browser = await chromium.launch(options);
const page = await browser.newPage({ viewport });
const errors = [];
page.on('pageerror', (e) => errors.push(String(e)));
await page.goto(`${base}/edit/`);
await page.waitForFunction(() => window.__editor && window.__editor.solved && !window.__editor.inflight
  && window.__editor.preview, null, { timeout: 60000 });
const out = { errors, samples: [] };
out.method = await page.evaluate(() => window.__editor.methodA);
out.weights = await page.evaluate(() => window.__editor.solved.methods[window.__editor.methodA].weights ?? null);
for (const t of times.map(Number)) {
  await page.evaluate((x) => window.__editor.ws.setTime(x), t);
  await page.waitForFunction((x) => String(window.__editor.previewKey || '').startsWith(`${window.__editor.playhead}|`)
    && Math.abs(window.__editor.playhead - x) < 1e-9, t, { timeout: 30000 });
  out.samples.push(await page.evaluate(() => ({ t: window.__editor.playhead, influences: window.__editor.preview.influences() })));
}
await page.screenshot({ path: join(artifacts, 'editor-avatar.png') });
await browser.close();
process.stdout.write(`${JSON.stringify(out)}\n`);
