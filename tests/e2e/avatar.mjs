// A trial played on each user avatar: one stimulus set per avatar, each page already at its
// practice trial (the Python test answered the steps before it over HTTP). Per page: the face
// at rest before and after playback, and during playback the avatar's morph influences with
// the playback time they were posed for, for the test to hold against the set's weights file.
// Prints one JSON object.
//
//   node tests/e2e/avatar.mjs NAME=BASE_URL#TOKEN[@vr] ...
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

import { buildEmulator, launchOptions } from './browser.mjs';

const dir = mkdtempSync(join(tmpdir(), 'lipsync-avatar-'));
const emulator = await buildEmulator(join(dir, 'emulator.js'));
const out = {};
const still = (m) => Object.values(m.meshes).every((inf) => inf.every((w) => w === 0));

for (const arg of process.argv.slice(2)) {
  const [name, rest] = arg.split('=');
  const [url, vr] = rest.split('@');
  const [base, token] = url.split('#');
  const viewport = vr ? { width: 480, height: 270 } : { width: 960, height: 600 };
  const context = await chromium.launchPersistentContext(join(dir, name), launchOptions(viewport));
  if (vr) await context.addInitScript({ path: emulator });
  const page = context.pages()[0] || await context.newPage();
  const r = { errors: [], samples: [] };
  page.on('pageerror', (e) => r.errors.push(String(e)));
  try {
    await page.goto(`${base}/study/test.html#token=${token}`);
    await page.waitForFunction(() => window.__study && window.__study.ready, null, { timeout: 90000 });
    if (vr) {
      await page.click('#enter-vr');
      await page.waitForFunction(() => window.__study.state().mode === 'vr', null, { timeout: 60000 });
    }
    const study = (fn, a) => page.evaluate(fn, a);
    await study(() => window.__study.frames(3));
    const st = await study(() => window.__study.state());
    r.kind = st.kind;
    r.character = st.character;
    r.mode = st.mode;
    r.standIn = st.standIn;
    r.restBefore = still(await study(() => window.__study.morphs()));
    r.faceWorld = await study(() => window.__study.faceCenter());
    r.face = await study(() => window.__study.project(window.__study.faceCenter()));
    r.viewport = viewport;
    if (process.env.AVATAR_SHOTS) await page.screenshot({ path: join(process.env.AVATAR_SHOTS, `${name}.png`) });
    // Watched from the first frame: a short phrase on a loaded machine is over in a few frames,
    // so it is played again, up to eight times, until a frame has caught the mouth well open
    // and three frames of playback are in. In VR (software GL, both eyes: half a second a
    // frame here) the first frame after Play lands past the phrase's one word; twice is enough
    // to see the weights applied and the avatar drawn.
    const open = () => r.samples.some((m) => Object.values(m.meshes).some((inf) => inf.some((w) => w > 0.3)));
    for (r.plays = 1; r.plays <= (vr ? 2 : 8); r.plays++) {
      await study(() => window.__study.play());
      let seen = 0;
      for (let i = 0; i < 4000; i++) {
        const m = await study(() => window.__study.frames(1).then(() => window.__study.morphs()));
        if (m.t !== null) { r.samples.push(m); seen++; } else if (seen) break;
      }
      if (open() && r.samples.length >= 3) break;
      await study(() => window.__study.frames(2));
    }
    await study(() => window.__study.frames(3));
    r.restAfter = still(await study(() => window.__study.morphs()));
    r.stats = await study(() => window.__study.stats());
  } catch (e) {
    r.errors.push(`driver: ${e.message}`);
  }
  out[name] = r;
  await context.close();
}
rmSync(dir, { recursive: true, force: true });
console.log(JSON.stringify(out));
