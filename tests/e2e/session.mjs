// Drives one participant through the whole study in headless Chromium, as a person would: in VR
// (IWER's emulated Quest 3, aiming the controller and pulling the trigger) or on the desktop
// (the mouse). Prints one JSON object: every choice it made, the client's frame statistics,
// page errors and the screenshots it kept. The Python test checks the database against it.
//
//   node tests/e2e/session.mjs BASE_URL TOKEN vr|desktop ARTIFACT_DIR [--reload-at trial:1]
import { mkdirSync, mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromium } from 'playwright-core';

import { buildEmulator, launchOptions } from './browser.mjs';

const [base, token, mode, artifacts, ...rest] = process.argv.slice(2);
const option = (name) => (rest.includes(name) ? rest[rest.indexOf(name) + 1] : null);
const reloadAt = option('--reload-at');
const stopAt = option('--until'); // stop when this unit comes up (a partial session)
mkdirSync(artifacts, { recursive: true });
const profile = mkdtempSync(join(tmpdir(), 'lipsync-e2e-'));

// A seeded generator, so a failing run can be repeated.
let seed = 12345;
const rand = (n) => { seed = (seed * 1103515245 + 12345) % 2147483648; return seed % n; };

// Small windows: a session is many hundred frames on SwiftShader, and a frame's pixels are a
// good part of its cost (480x270 halved the VR session's time against 960x540; 640x360 took the
// desktop one from about 0.49 to 0.38 s a frame, the rest being the head's vertices and the
// panel's uploads). The page's layout at a real size is tests/e2e/desktop.mjs's job.
const viewport = mode === 'vr' ? { width: 480, height: 270 } : { width: 640, height: 360 };
const context = await chromium.launchPersistentContext(profile, launchOptions(viewport));
if (mode === 'vr') await context.addInitScript({ path: await buildEmulator(join(profile, 'emulator.js')) });
const page = context.pages()[0] || await context.newPage();
const errors = [];
page.on('pageerror', (e) => errors.push(String(e)));
page.on('console', (m) => { if (m.type() === 'error') errors.push(m.text()); });

const picks = [];
const shots = [];
const started = Date.now();
const log = (...a) => process.stderr.write(`${((Date.now() - started) / 1000).toFixed(1)}s ${a.join(' ')}\n`);

const state = () => page.evaluate(() => window.__study.state());
const frames = (n) => page.evaluate((k) => window.__study.frames(k), n);

async function open() {
  await page.goto(`${base}/study/test.html#token=${token}`);
  await page.waitForFunction(() => window.__study && window.__study.ready, null, { timeout: 60000 });
  if (mode === 'vr') {
    await page.click('#enter-vr');
    await page.waitForFunction(() => window.__study.state().mode === 'vr', null, { timeout: 30000 });
    await frames(3);
  }
}

// Select a widget (or 'play'): in VR the emulated right controller, held a little in front of
// and below the head, aims at it and pulls the trigger over XR frames; on the desktop the mouse
// clicks where the widget is on screen.
async function pick(id) {
  const where = await page.evaluate(async (w) => {
    const study = window.__study;
    if (study.state().mode === 'vr') { await window.__xr.select(w); return null; }
    const world = study.target(w);
    if (!world) throw new Error(`${study.state().unit}: no widget ${w}`);
    return study.project(world);
  }, id);
  if (where) {
    await page.mouse.move(...where);
    await page.mouse.down();
    await page.mouse.up();
    await frames(1);
  }
}

async function shot(name) {
  if (shots.includes(name)) return;
  const file = join(artifacts, `${mode}-${name}.png`);
  await page.screenshot({ path: file });
  shots.push(name);
}

// A wait, not a speed check: on a loaded, shared machine a save can take many seconds.
async function waitState(pred, what, seconds = 90) {
  const until = Date.now() + seconds * 1000;
  let st;
  while (Date.now() < until) {
    st = await state();
    if (pred(st)) return st;
    await frames(1);
  }
  const { mouth, ...rest } = st;
  throw new Error(`timed out waiting for ${what}: ${JSON.stringify(rest)}`);
}

async function submitAndWait(unit) {
  await pick('next');
  const st = await waitState((s) => s.unit !== unit || (!s.busy && s.message.startsWith('Not saved')), `${unit} to be saved`);
  if (st.unit === unit) throw new Error(`${unit}: ${st.message}`);
}

async function playTrial() {
  await pick('play');
  await waitState((s) => s.playing, 'playback to start');
  // During the phrase the face must move: the largest morph weight seen, frame by frame.
  let peak = 0;
  await waitState((s) => {
    peak = Math.max(peak, ...s.mouth);
    return !s.playing;
  }, 'playback to end');
  return peak > 0.05;
}

// Answer `rows` (default: every row on screen), each with `choose(row)`; returns the new state.
async function answerRows(unit, choose, rows = null) {
  const st = await state();
  for (const r of rows || st.rows) {
    if (r.kind === 'number') {
      await pick(`num:${r.id}:+10`); // the first press sets the minimum, the next adds 10
      await pick(`num:${r.id}:+10`);
      picks.push({ unit, item: r.id, kind: 'number', presses: 2 });
      continue;
    }
    const k = choose(r);
    await pick(`${r.id}=${k}`);
    picks.push({ unit, item: r.id, kind: r.kind, index: k, page: st.page });
  }
  return state();
}

const moving = [];
const done = []; // the final page's texts, before and after a reload
let immersiveStats = null;
let teleported = null;
let reloaded = false;
await open();
if (mode === 'vr') {
  // Teleport: select a point on the floor; the head must land over it.
  teleported = await page.evaluate(async () => {
    await window.__xr.selectAt([0.3, 0, -0.5]);
    await window.__study.frames(2);
    return window.__study.state().head;
  });
}
await page.evaluate(() => window.__study.resetStats());
for (let guard = 0; guard < 200; guard++) {
  const st = await state();
  log(mode, st.unit, st.kind, `page ${st.page}`);
  if (st.kind === 'done') {
    await shot('done');
    // The last page says the study is over, also when the link is opened again.
    const last = async () => ({ mode: (await state()).mode, texts: await page.evaluate(() => window.__study.texts()) });
    done.push(await last());
    await page.reload();
    await open();
    done.push(await last());
    break;
  }
  if (st.unit === stopAt) break;
  // The frame statistics of the immersive part (the client leaves VR for the comments form).
  if (st.mode === 'vr') immersiveStats = await page.evaluate(() => window.__study.stats());
  if (st.kind === 'consent' || st.kind === 'debrief') {
    await shot(st.kind);
    await submitAndWait(st.unit);
  } else if (st.kind === 'trial') {
    if (st.plays === 0 || reloaded) {
      moving.push(await playTrial());
      if (st.plays === 0) await playTrial(); // a replay, counted as one
    }
    await shot(st.unit === 'practice' ? 'practice' : 'trial');
    if (reloadAt === st.unit && !reloaded) {
      // Half the ratings, then a reload: the same trial, the same answers must come back.
      const before = await answerRows(st.unit, (r) => rand(r.n), st.rows.slice(0, 3));
      await page.reload();
      reloaded = true;
      await open();
      const after = await state();
      const same = after.unit === before.unit && JSON.stringify(after.rows) === JSON.stringify(before.rows) && after.plays === before.plays;
      picks.push({ unit: st.unit, resumed: same, before: before.rows, after: after.rows });
      if (!same) throw new Error(`reload lost the trial's state: ${JSON.stringify(before.rows)} -> ${JSON.stringify(after.rows)}`);
      await answerRows(st.unit, (r) => rand(r.n), after.rows.filter((r) => r.value === null));
      await submitAndWait(st.unit);
      continue;
    }
    if (mode === 'desktop' && st.unit === 'trial:0' && st.rows.every((r) => r.n <= 9)) {
      // The experimenter's keys: a digit answers the focused statement and moves to the next;
      // Enter goes on.
      for (const r of st.rows) {
        const k = rand(r.n);
        await page.keyboard.press(String(k + 1));
        picks.push({ unit: st.unit, item: r.id, kind: 'options', index: k, keyboard: true });
      }
      await frames(1);
      await page.keyboard.press('Enter');
      await waitState((s) => s.unit !== st.unit, 'the keyboard-answered trial to be saved');
      continue;
    }
    await answerRows(st.unit, (r) => rand(r.n));
    await submitAndWait(st.unit);
  } else if (st.kind === 'questionnaire' || st.kind === 'tlx_ratings') {
    await shot(st.unit);
    const after = await answerRows(st.unit, (r) => rand(r.n));
    if (after.page < after.pages - 1) {
      await pick('next'); // next page of the same questionnaire
      continue;
    }
    await submitAndWait(st.unit);
  } else if (st.kind === 'tlx_pairs') {
    await shot('tlx_pairs');
    const k = rand(2);
    await pick(`pair${st.page}=${k}`);
    picks.push({ unit: st.unit, item: `pair${st.page}`, kind: 'pair', index: k });
    const after = await state();
    if (after.page === st.page) await submitAndWait(st.unit); // the last pair: stays, Next is live
  } else if (st.kind === 'text') {
    await shot('text');
    await waitState((s) => s.mode === 'desktop', 'the client to leave VR for the form');
    await page.fill('#field-lipsync', 'The lips looked fine.');
    await page.fill('#field-experiment', `Ran in ${mode} mode.`);
    await page.click('#form-submit');
    await waitState((s) => s.unit !== st.unit, 'comments to be saved');
  } else throw new Error(`unknown step kind ${st.kind}`);
}

const stats = immersiveStats || await page.evaluate(() => window.__study.stats());
await context.close();
rmSync(profile, { recursive: true, force: true });
process.stdout.write(`${JSON.stringify({ mode, picks, moving, stats, errors, shots, teleported, done })}\n`);
