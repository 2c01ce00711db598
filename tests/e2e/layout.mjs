// The panel's layout, unit by unit, on the desktop and in the emulated headset: every text box
// and widget the panel drew (canvas pixels), the texts, and how much of the Play disc lies over
// the panel from where the participant looks. Each token is a participant already at the unit
// to look at (the Python test advanced them); the test holds the boxes to "no two overlap".
//
//   node tests/e2e/layout.mjs BASE_URL OUT_DIR NAME=TOKEN...
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

import { buildEmulator, launchOptions } from './browser.mjs';

const [base, outDir, ...named] = process.argv.slice(2);
const out = { errors: [], units: {} };
for (const mode of ['desktop', 'vr']) {
  const profile = mkdtempSync(join(tmpdir(), `lipsync-layout-${mode}-`));
  const context = await chromium.launchPersistentContext(profile, launchOptions({ width: 1280, height: 800 }));
  if (mode === 'vr') await context.addInitScript({ path: await buildEmulator(join(profile, 'emulator.js')) });
  const page = context.pages()[0] || await context.newPage();
  page.on('pageerror', (e) => out.errors.push(`${mode}: ${e}`));
  const study = (fn, arg) => page.evaluate(fn, arg);
  for (const entry of named) {
    const [name, token] = entry.split('=');
    await page.goto('about:blank');
    await page.goto(`${base}/study/test.html#token=${token}`);
    await page.waitForFunction(() => window.__study && window.__study.ready, null, { timeout: 60000 });
    if (mode === 'vr') {
      await page.click('#enter-vr');
      await page.waitForFunction(() => window.__study.state().mode === 'vr', null, { timeout: 30000 });
    }
    await study(() => window.__study.frames(3));
    const st = await study(() => window.__study.state());
    out.units[`${mode}:${name}`] = {
      unit: st.unit, kind: st.kind, mode: st.mode, layout: await study(() => window.__study.layout()),
      playOverPanel: st.kind === 'trial' ? await study(() => window.__study.playOverPanel()) : null,
    };
    await page.screenshot({ path: join(outDir, `layout-${mode}-${name}.png`) });
    if (mode === 'vr') await study(() => window.__study.frames(1));
  }
  await context.close();
  rmSync(profile, { recursive: true, force: true });
}
process.stdout.write(`${JSON.stringify(out)}\n`);
