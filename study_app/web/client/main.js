// The participant's client: the server says which unit is next; the panel shows it; answers go
// back with an id that survives retries and reloads. The same page runs in a WebXR headset
// ("Enter VR") and on a desktop (mouse and keyboard).
import { Vector3 } from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

import { Api, ApiError, newId } from './api.js';
import { avatarFrames, headFrames } from './frames.js';
import { aimGaze, seenFrom } from '../shared/turns.js';
import { clearDraft, loadDraft, saveDraft } from './draft.js';
import { Input } from './input.js';
import { Panel } from './panel.js';
import { Playback } from './playback.js';
import { FrameStats } from './stats.js';
import { buildStage, DESKTOP_VIEW, PANEL_SIZE, placePanel, placeSetCharacter } from './stage.js';
import { Telemetry } from './telemetry.js';
import { makeView, stepTitle } from './views.js';

const $ = (id) => document.getElementById(id);
const status = (text) => { $('status').textContent = text; };
const PAUSED = 'The study is paused, your answers are kept. It goes on by itself in a moment.';

class Client {
  constructor(token) {
    this.token = token;
    this.api = new Api(token);
    this.api.onRetry = () => status('Reconnecting to the study server…');
    this.api.onPaused = () => this.paused();
    this.stage = buildStage(document.body);
    this.panel = new Panel(PANEL_SIZE, PANEL_SIZE, 1280 / PANEL_SIZE);
    placePanel(this.stage.scene, this.panel);
    this.input = new Input({ ...this.stage, panel: this.panel }, (hit, source) => this.action(hit, source));
    this.telemetry = new Telemetry(this.api);
    this.playback = new Playback();
    this.playback.onEnded = () => this.telemetry.log('playback_end', {});
    this.stats = new FrameStats(this.stage.renderer);
    this.sampler = null;
    this.gazeListener = null;
    this.viewer = new Vector3(); // the participant's head (world), where the gaze is aimed
    this.frame = 0;
    this.unitShownAt = performance.now();
    this.position = null;
    this.view = null;
    this.waiters = []; // promises resolved after a number of frames (bridge.js)
    this.input.home(DESKTOP_VIEW);
    window.addEventListener('resize', () => this.input.reframe()); // after the stage's own
  }

  async start() {
    await this.api.next(); // the token first: a bad link is refused here, and said plainly
    // when the page asked for the character, and (in tick) when it was first drawn
    this.timing = { asked: performance.now(), firstFrame: null };
    const [rig, info, gltf] = await Promise.all([
      this.api.rig(),
      this.api.characterInfo(),
      new GLTFLoader().setRequestHeader(this.api.headers()).loadAsync(this.api.characterUrl()),
    ]);
    this.rig = rig;
    this.characterInfo = info;
    this.character = placeSetCharacter(this.stage, gltf, info, rig);
    this.facesWarm = 1;
    window.addEventListener('keydown', (e) => this.key(e));
    this.setupVR();
    this.stage.renderer.setAnimationLoop((t, xrFrame) => this.tick(t, xrFrame));
    await this.loadNext({ resumed: true });
  }

  // --- the unit on screen ------------------------------------------------------------------
  async loadNext({ resumed = false } = {}) {
    const next = await this.api.next();
    this.position = next;
    // The end: the server's `done` page (its message) under a fixed unit name for the view.
    const unit = next.kind === 'done' ? { unit: 'done', kind: 'done', payload: next.payload || {} } : next;
    const stored = loadDraft(this.token, unit.unit);
    const draft = stored || { submissionId: newId(), seconds: 0 };
    this.unitShownAt = performance.now();
    this.telemetry.setUnit(next.unit);
    this.telemetry.log('unit_shown', { resumed: Boolean(resumed && stored), mode: this.mode() });
    this.sampler = null;
    this.playback.stop();
    this.character?.rest();
    if (unit.kind === 'trial') await this.loadStimulus(unit.payload.stimulus);
    this.view = makeView(unit, draft, this.env(unit));
    this.saveDraft();
    this.panel.show((ui) => this.view.draw(ui));
    this.stage.setPlayVisible(unit.kind === 'trial');
    this.showForm(unit);
    status(stepTitle(unit, next));
  }

  env(unit) {
    const { xr } = this.stage.renderer;
    return {
      progress: this.position.unit ? { step: this.position.step, steps: this.position.steps } : null,
      trialCount: this.position.trials,
      // Getters: the participant may enter or leave VR while a unit is on screen.
      get desktop() { return !xr.isPresenting; },
      get immersive() { return xr.isPresenting; },
      save: () => this.saveDraft(),
      refresh: () => this.panel.refresh(),
      log: (kind, data) => this.telemetry.log(kind, data),
      trialSeconds: () => this.view.draft.seconds + (performance.now() - this.unitShownAt) / 1000,
      submit: (answer) => this.submit(unit, answer),
    };
  }

  saveDraft() {
    if (!this.view || this.view.unit.kind === 'done') return;
    const d = this.view.draft;
    saveDraft(this.token, this.view.unit.unit, { ...d, savedAt: Date.now() });
  }

  async loadStimulus(stimulus) {
    // Frames on the set's one layout (blinded: every method's the same size and shape), played
    // through our head's blendshapes or as an avatar's own morph weights.
    const info = this.characterInfo;
    const [frames, audio] = await Promise.all([this.api.frames(stimulus), this.api.audio(stimulus)]);
    this.sampler = info.kind === 'avatar' ? avatarFrames(frames, info.frames) : headFrames(frames, info.frames, this.rig);
    // where an expressive set's gaze was aimed when it was made (re-aimed at the participant)
    this.gazeListener = info.kind === 'avatar' ? null : info.listener || null;
    await this.playback.load(audio);
  }

  async submit(unit, answer) {
    const v = this.view;
    v.busy = true;
    v.message = 'Saving…';
    v.messageError = false;
    this.panel.refresh();
    try {
      // The server checks a trial against the session's events (was the phrase played?):
      // they must be stored before the answer is sent.
      await this.telemetry.flush();
      await this.api.submit(v.draft.submissionId, unit.unit, answer);
      this.telemetry.log('submitted', { submission_id: v.draft.submissionId });
      clearDraft(this.token, unit.unit);
      await this.loadNext();
    } catch (e) {
      v.busy = false;
      v.message = e instanceof ApiError && e.status ? `Not saved: ${e.message}` : `Not saved (${e.message}). Try again.`;
      v.messageError = true;
      this.panel.refresh();
    }
  }

  // The server cannot store answers for now (its disk): say so where the participant looks.
  paused() {
    status(PAUSED);
    if (this.view && this.view.busy) {
      this.view.message = PAUSED;
      this.view.messageError = false;
      this.panel.refresh();
    }
  }

  // --- input -------------------------------------------------------------------------------
  action(hit, source) {
    if (hit.kind === 'teleport') { this.telemetry.log('teleport', { to: hit.point }); return; }
    if (hit.kind === 'play') { this.play(source); return; }
    if (hit.kind === 'widget' && this.view) this.view.select(hit.id);
  }

  async play(source) {
    if (!this.sampler || this.view?.unit.kind !== 'trial') return;
    const d = this.view.draft;
    d.plays += 1;
    this.telemetry.log(d.plays > 1 ? 'replay' : 'play', { plays: d.plays, source, duration: this.playback.duration });
    this.saveDraft();
    await this.playback.play();
    this.panel.refresh();
  }

  key(e) {
    if (e.target.closest && e.target.closest('#form')) return;
    if (this.stage.renderer.xr.isPresenting || !this.view) return;
    if (e.key === ' ' || e.key === 'p') { e.preventDefault(); this.play('keyboard'); return; }
    if (e.key === 'f') { this.input.closeUp(this.character.faceCenter.clone()); return; }
    if ('wasd'.includes(e.key.toLowerCase()) && e.key.length === 1) return;
    if (this.view.key(e)) e.preventDefault();
  }

  // The free-text unit is a desktop form: typing in a headset is slow and error-prone.
  showForm(unit) {
    const form = $('form');
    if (unit.kind !== 'text') { form.hidden = true; return; }
    if (this.stage.renderer.xr.isPresenting) {
      // Leave VR after a moment to read the panel: the form is on the monitor (PC VR) or on the
      // headset browser's 2D page with its system keyboard (Quest).
      setTimeout(() => this.stage.renderer.xr.getSession()?.end(), 2000);
    }
    $('form-title').textContent = 'Your comments (optional)';
    const labels = { lipsync: 'About the lip animation', experiment: 'About the experiment' };
    $('form-fields').replaceChildren(...unit.payload.fields.flatMap((f) => {
      const label = document.createElement('label');
      label.htmlFor = `field-${f}`;
      label.textContent = labels[f] || f;
      const area = document.createElement('textarea');
      area.id = `field-${f}`;
      area.name = f;
      area.maxLength = 10000;
      area.value = this.view.draft.answers[f] || '';
      area.oninput = () => { this.view.draft.answers[f] = area.value; this.saveDraft(); };
      return [label, area];
    }));
    $('form-error').textContent = '';
    form.hidden = false;
    form.onsubmit = async (e) => {
      e.preventDefault();
      const answer = Object.fromEntries(unit.payload.fields.map((f) => [f, this.view.draft.answers[f] || '']));
      $('form-submit').disabled = true;
      try {
        await this.api.submit(this.view.draft.submissionId, unit.unit, answer);
        clearDraft(this.token, unit.unit);
        form.hidden = true;
        await this.loadNext();
      } catch (err) {
        $('form-error').textContent = `Not saved: ${err.message}`;
      } finally {
        $('form-submit').disabled = false;
      }
    };
  }

  // --- VR ----------------------------------------------------------------------------------
  async setupVR() {
    if (!navigator.xr || !(await navigator.xr.isSessionSupported('immersive-vr').catch(() => false))) return;
    const button = $('enter-vr');
    button.hidden = false;
    button.onclick = async () => {
      if (this.stage.renderer.xr.isPresenting) { this.stage.renderer.xr.getSession().end(); return; }
      const session = await navigator.xr.requestSession('immersive-vr', {
        optionalFeatures: ['local-floor', 'bounded-floor'],
      });
      await this.stage.renderer.xr.setSession(session);
      button.textContent = 'Exit VR';
      // In VR the floor is the real floor: the rig starts where the desktop camera stood.
      this.stage.rig.position.set(0, 0, 0);
      this.stage.camera.position.set(0, 0, 0);
      this.telemetry.log('enter_vr', {});
      this.facesWarm = 1;
      this.view && this.panel.refresh();
      session.addEventListener('end', () => {
        button.textContent = 'Enter VR';
        this.input.home(DESKTOP_VIEW);
        this.telemetry.log('exit_vr', {});
      });
    };
  }

  mode() { return this.stage.renderer.xr.isPresenting ? 'vr' : 'desktop'; }

  // --- the frame ---------------------------------------------------------------------------
  tick(time) {
    const t0 = performance.now();
    if (this.timing && this.timing.firstFrame === null) this.timing.firstFrame = t0;
    const dt = this.lastTime === undefined ? 0 : Math.min(0.1, (time - this.lastTime) / 1000);
    this.lastTime = time;
    this.input.update(dt);
    // The face is neutral whenever the phrase is not playing: a pose held before or after
    // playback would differ between a phrase's methods and hint at the condition.
    const playing = Boolean(this.sampler && this.playback.playing);
    if (playing) {
      this.posedAt = this.playback.time();
      const sample = this.sampler(this.posedAt);
      if (this.gazeListener) {
        aimGaze(sample, this.gazeListener, seenFrom(this.character.eyes, this.stage.camera.getWorldPosition(this.viewer)),
          this.rig.ranges);
      }
      this.character.pose(sample);
    } else if (this.wasPlaying) this.character.rest();
    this.wasPlaying = playing;
    this.stage.showPlaying(playing);
    const { renderer, scene, camera } = this.stage;
    // The user camera carries the viewer's pose in VR too (three copies it there each frame).
    this.telemetry.sample(camera, this.input.grips, this.input.controllers.map((c) => c.userData.source));
    // One frame with the morph targets at the start and on entering VR, the face at rest or
    // not: their shaders are compiled then, not in the first frame of the first phrase.
    const { faces } = this.character;
    if (this.facesWarm) faces.live();
    renderer.render(scene, camera);
    if (this.facesWarm && !--this.facesWarm && !playing) faces.still();
    this.stats.record(performance.now() - t0);
    this.frame += 1;
    while (this.waiters.length && this.waiters[0].frame <= this.frame) this.waiters.shift().resolve(this.frame);
  }
}

// A plain full-page message for a participant (no canvas, no developer detail).
function notice(text) {
  document.querySelectorAll('canvas').forEach((c) => { c.style.display = 'none'; });
  $('bar').hidden = true;
  const box = $('notice');
  box.textContent = text;
  box.hidden = false;
  status('');
}

const token = new URLSearchParams(location.hash.slice(1)).get('token');
if (!token) {
  notice('No session: open the link the experimenter gave you (it ends in #token=…).');
} else {
  const client = new Client(token);
  // The tests' page (test.html) loads a bridge onto the client (bridge.js); the participant's does not.
  window.dispatchEvent(new CustomEvent('study-client', { detail: client }));
  client.start().catch((e) => {
    if (e instanceof ApiError && e.status === 401) {
      // A mistyped, old or replaced link: say so plainly, no developer error.
      notice('This study link is not valid (it may be mistyped, or replaced by a newer one). '
        + 'Please ask the experimenter for your link.');
      return;
    }
    notice(e instanceof ApiError && e.status === 0
      ? 'The study server cannot be reached. Please tell the experimenter.'
      : 'The study cannot start in this browser. Please tell the experimenter.');
    console.warn(e);
  });
}
