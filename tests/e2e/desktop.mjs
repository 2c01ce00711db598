// What a desktop participant sees, in a 1280x800 window of headless Chromium: one page per
// token, each already advanced (by the Python test, over HTTP) to the unit to look at. Prints
// one JSON object of measurements; tests/test_client_e2e.py holds them to the targets.
//
//   node tests/e2e/desktop.mjs BASE_URL EXPERIMENTER_TOKEN BAD_TOKEN TOKEN...
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

import { launchOptions } from './browser.mjs';

const [base, experimenterToken, badToken, ...tokens] = process.argv.slice(2);
const profile = mkdtempSync(join(tmpdir(), 'lipsync-desktop-'));
const context = await chromium.launchPersistentContext(profile, launchOptions({ width: 1280, height: 800 }));
const page = context.pages()[0] || await context.newPage();
const errors = [];
page.on('pageerror', (e) => errors.push(String(e)));

const study = (fn, arg) => page.evaluate(fn, arg);
const state = () => study(() => window.__study.state());
const frames = (n) => study((k) => window.__study.frames(k), n);
const out = { errors, units: {} };

async function waitFor(pred, what, seconds = 90) { // a wait, not a speed check
  const until = Date.now() + seconds * 1000;
  while (Date.now() < until) {
    const st = await state();
    if (pred(st)) return st;
    await frames(1);
  }
  throw new Error(`timed out waiting for ${what}`);
}

async function click(id) {
  const xy = await study((w) => window.__study.project(window.__study.target(w)), id);
  await page.mouse.click(...xy);
  await frames(2);
}

const neutral = (mouth) => mouth.every((w) => Math.abs(w) < 1e-6);

// The dashboard: Export with a wrong token says so (no 40-byte zip of JSON); with the right one a
// participant's "New link" gives a working link.
let downloads = 0;
page.on('download', () => { downloads += 1; });
page.on('dialog', (d) => d.accept());
await page.goto(`${base}/dashboard`);
await page.fill('#tok', 'wrong-token');
await page.click('#export');
await page.waitForFunction(() => document.getElementById('msg').textContent.length > 0);
out.dashboard = { exportMessage: await page.textContent('#msg') };
await page.fill('#tok', experimenterToken);
await page.click('#load');
await page.waitForSelector('#rows button');
await page.click('#rows tr:last-child button'); // the newest participant's
await page.waitForFunction(() => document.querySelector('#msg a'));
out.dashboard.newLink = await page.getAttribute('#msg a', 'href');
out.dashboard.downloads = downloads;
out.dashboard.head = await page.$$eval('thead th', (ths) => ths.map((th) => th.textContent));
out.dashboard.rows = await page.$$eval('#rows tr', (trs) => trs.map((tr) => [...tr.children].map((td) => td.textContent)));

// A wrong link: a plain message on the page, no canvas, no page error.
await page.goto(`${base}/study/test.html#token=${badToken}`);
await page.waitForSelector('#notice:not([hidden])', { timeout: 30000 });
out.badLink = { notice: await page.textContent('#notice'), canvases: await page.locator('canvas:visible').count() };

for (const token of tokens) {
  await page.goto('about:blank'); // a new hash alone would not load the page again
  await page.goto(`${base}/study/test.html#token=${token}`);
  await page.waitForFunction(() => window.__study && window.__study.ready, null, { timeout: 60000 });
  await frames(3);
  const st = await state();
  const m = {
    kind: st.kind, status: st.status, standVisible: st.standVisible, texts: await study(() => window.__study.texts()),
    face: await study(() => window.__study.box('face')), panel: await study(() => window.__study.box('panel')),
    panelPx: await study(() => window.__study.panelScale()),
  };
  if (st.kind === 'trial') {
    m.neutralBefore = neutral(st.mouth);
    m.stillBefore = st.faceStill;
    m.lookBefore = st.playLook;
    await click('play');
    // The mouth is watched from the first frame of playback: on a loaded machine a short
    // phrase can be over within a few frames.
    // The button's look likewise, at any state seen while playing (not a fixed frame later).
    m.movedDuring = false;
    m.stillDuring = false;
    m.lookDuring = null;
    const watch = (s) => {
      if (!neutral(s.mouth)) m.movedDuring = true;
      if (s.playing && s.faceStill) m.stillDuring = true;
      if (s.playing && m.lookDuring !== 'playing') m.lookDuring = s.playLook;
    };
    const during = await waitFor((s) => { watch(s); return s.playing; }, 'playback to start');
    for (let i = 0; i < 5; i++) {
      watch(await state());
      await frames(1);
    }
    const end = await waitFor((s) => { watch(s); return !s.playing; }, 'playback to end');
    await frames(2);
    const after = await state();
    m.neutralAfter = neutral(after.mouth);
    m.stillAfter = after.faceStill;
    m.lookAfter = after.playLook;
    m.playingSeen = during.playing && !end.playing;
    // The mouse over the fifth statement's second option, then off the panel: a patch shows
    // the hover and the panel's canvas is not uploaded again for it.
    const before = await study(() => window.__study.hover());
    const over = await study((w) => window.__study.project(window.__study.target(w)), `${st.rows[4].id}=1`);
    await page.mouse.move(...over);
    await frames(2);
    const on = await study(() => window.__study.hover());
    await page.mouse.move(5, 795);
    await frames(2);
    const off = await study(() => window.__study.hover());
    m.hover = { id: on.id, shown: on.patch, hiddenAfter: !off.patch, uploads: off.uploads - before.uploads };
    // A mouse answer on the third statement, then a digit: the digit answers the fourth.
    await click(`${st.rows[2].id}=1`);
    await page.keyboard.press('5');
    await frames(2);
    m.rowsAfterKeys = (await state()).rows.map((r) => r.value);
    // The close-up: the face fills the frame, the panel is out of it.
    await page.keyboard.press('f');
    await frames(3);
    m.closeUp = { face: await study(() => window.__study.box('face')), panel: await study(() => window.__study.box('panel')) };
    await page.keyboard.press('f');
    await frames(2);
  }
  out.units[st.unit] = m;
}
// A narrower window (5:4): the view steps back so the panel still fits.
await page.goto('about:blank');
await page.setViewportSize({ width: 1000, height: 800 });
await page.goto(`${base}/study/test.html#token=${tokens[0]}`);
await page.waitForFunction(() => window.__study && window.__study.ready, null, { timeout: 60000 });
await frames(3);
out.narrow = { face: await study(() => window.__study.box('face')), panel: await study(() => window.__study.box('panel')) };
await context.close();
rmSync(profile, { recursive: true, force: true });
process.stdout.write(`${JSON.stringify(out)}\n`);
