// A trial the participant can always leave, and a pause they are told about, in headless
// Chromium with the real client and server: the phrase is played but its play event never
// arrives (every events request fails, then the page closes); the link is opened again and
// the trial is answered without playing again (the client re-sends the kept event). The first
// two submissions meet a paused study (503, as the server answers a full disk): the page says
// so and goes on by itself. Then the dashboard's alarm for a paused store.
//
//   node tests/e2e/lost_play.mjs BASE_URL TOKEN EXPERIMENTER_TOKEN
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

import { launchOptions } from './browser.mjs';

const [base, token, experimenterToken] = process.argv.slice(2);
const profile = mkdtempSync(join(tmpdir(), 'lipsync-lost-'));
const context = await chromium.launchPersistentContext(profile, launchOptions({ width: 640, height: 360 }));
const errors = [];
const out = { errors };

async function open() {
  const page = await context.newPage();
  page.on('pageerror', (e) => errors.push(String(e)));
  return page;
}

const state = (page) => page.evaluate(() => window.__study.state());
async function waitState(page, pred, what, seconds = 90) { // a wait, not a speed check
  const until = Date.now() + seconds * 1000;
  while (Date.now() < until) {
    const st = await state(page);
    if (pred(st)) return st;
    await page.evaluate(() => window.__study.frames(1));
  }
  throw new Error(`timed out waiting for ${what}`);
}

// 1. Played, and the event lost: no events request gets through, then the page closes.
let page = await open();
let eventsTried = 0;
await page.route('**/api/session/events', (route) => { eventsTried += 1; return route.abort(); });
await page.goto(`${base}/study/test.html#token=${token}`);
await page.waitForFunction(() => window.__study && window.__study.ready, null, { timeout: 60000 });
const first = await state(page);
out.unit = first.unit;
await page.evaluate(() => window.__study.play());
await waitState(page, (s) => !s.playing && s.plays > 0, 'the phrase to play through');
await page.waitForTimeout(1500); // the telemetry's flush tries (and fails) to deliver it
out.eventsTried = eventsTried;
await page.close();

// 2. The link again: the trial, its play remembered; answered with the keys, no new play.
page = await open();
let pausedAnswers = 0;
await page.route('**/api/session/submit', (route) => {
  if (pausedAnswers >= 2) return route.continue();
  pausedAnswers += 1;
  return route.fulfill({
    status: 503, contentType: 'application/json', headers: { 'Retry-After': '1' },
    body: JSON.stringify({ detail: 'the study is paused: the disk refused the write (disk full)', reason: 'disk full', paused: true }),
  });
});
await page.goto(`${base}/study/test.html#token=${token}`);
await page.waitForFunction(() => window.__study && window.__study.ready, null, { timeout: 60000 });
const again = await state(page);
out.reopened = { unit: again.unit, plays: again.plays };
for (let i = 0; i < again.rows.length; i++) await page.keyboard.press(String((i % 7) + 1));
await page.evaluate(() => window.__study.frames(1));
await page.keyboard.press('Enter');
const paused = await waitState(page, (s) => s.status.includes('paused') || s.unit !== again.unit, 'a pause or the next unit');
out.pausedStatus = paused.status;
out.pausedMessage = paused.message;
const next = await waitState(page, (s) => s.unit !== again.unit, 'the answer to go through after the pause');
out.next = next.unit;
out.pausedAnswers = pausedAnswers;
await page.close();

// 3. The dashboard while the store is paused (the server's /api/health answer as it gives it).
page = await open();
await page.route('**/api/health', (route) => route.fulfill({
  status: 200, contentType: 'application/json',
  body: JSON.stringify({ storage: 'paused', reason: 'disk full', detail: 'database or disk is full', since: '2026-12-25T10:00:00.000Z' }),
}));
await page.goto(`${base}/dashboard`);
await page.fill('#tok', experimenterToken);
await page.click('#load');
await page.waitForSelector('#alarm:not([hidden])', { timeout: 30000 });
out.alarm = await page.textContent('#alarm');
await page.unroute('**/api/health');
await page.click('#load');
await page.waitForSelector('#alarm[hidden]', { state: 'attached', timeout: 30000 });
out.alarmCleared = true;

await context.close();
rmSync(profile, { recursive: true, force: true });
process.stdout.write(`${JSON.stringify(out)}\n`);
