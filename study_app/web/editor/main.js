// `lipsync edit`: tags in a lane under the waveform, every edit re-solved by the server and the
// curves redrawn, a 3D preview in sync with the audio, undo/redo, save and export.
import WaveSurfer from 'wavesurfer.js';

import { weightsSampler } from '../shared/avatar.js';
import { clipSampler } from '../shared/clip.js';
import { drawCurves, solvedValue } from './curves.js';
import { History } from './history.js';
import { Lane } from './lane.js';
import { makePreview } from './preview.js';

const $ = (id) => document.getElementById(id);

async function api(method, path, body) {
  const r = await fetch(path, {
    method, headers: body ? { 'Content-Type': 'application/json' } : {}, body: body ? JSON.stringify(body) : undefined,
  });
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(typeof data.detail === 'string' ? data.detail : JSON.stringify(data.detail || r.statusText));
  return data;
}

class Editor {
  constructor(state, rig) {
    this.state = state;
    this.rig = rig;
    this.duration = state.duration;
    this.tags = [];
    this.boundaries = [];
    this.selected = new Set();
    this.history = new History();
    this.view = { t0: 0, t1: state.duration };
    this.playhead = 0;
    this.methodA = 'constraint';
    this.methodB = '';
    this.previewB = false;
    this.solved = null;
    this.version = 0;
    this.inflight = false;
    this.queued = false;
    this.latencies = [];
    this.phaseLog = [];
    this.loop = null;
    this.samplers = {};
  }

  // --- the track ---------------------------------------------------------------------------
  setTags(doc) {
    this.tags = doc.tags.map((t) => ({ ...t }));
    this.boundaries = [...new Set(doc.tags.flatMap((t) => [t.time, t.end].filter((v) => v !== undefined)))].sort((a, b) => a - b);
  }

  doc() {
    const tags = [...this.tags].sort((a, b) => a.time - b.time).map((t) => {
      const time = Math.round(t.time * 1e4) / 1e4;
      return t.release === undefined ? { ...t, time } : { ...t, time, release: Math.max(time, t.release) };
    });
    return { format: 'lipsync.tags', version: 1, duration: this.duration, tags };
  }

  nearestBoundary(t) {
    let best = null;
    for (const b of this.boundaries) if (best === null || Math.abs(b - t) < Math.abs(best - t)) best = b;
    return best;
  }

  // Any change: re-solve and redraw (`live` while dragging: history is written on release).
  changed({ live = false } = {}) {
    this.version += 1;
    this.editAt = performance.now();
    if (!live) this.sortTags();
    this.fitEnds();
    this.showSelection(); // the side panel follows a drag or a nudge, not only a click
    this.drawLane();
    this.solve();
  }

  // A phone ends by the next tag at the latest: a moved phone keeps its length only where
  // there is room for it (two sounds do not overlap).
  fitEnds() {
    const order = this.tags.map((t, i) => i).sort((a, b) => this.tags[a].time - this.tags[b].time);
    order.forEach((i, k) => {
      const tag = this.tags[i];
      const next = k + 1 < order.length ? this.tags[order[k + 1]].time : this.duration;
      if (tag.end !== undefined) tag.end = Math.max(tag.time, Math.min(tag.end, next));
      // a stop's release (the burst the aligner found) stays inside its sound, or is dropped
      if (tag.release !== undefined && !(tag.release >= tag.time && tag.release <= (tag.end ?? next))) {
        delete tag.release;
      }
    });
  }

  sortTags() {
    const sel = new Set([...this.selected].map((i) => this.tags[i]));
    this.tags.sort((a, b) => a.time - b.time);
    this.selected = new Set(this.tags.flatMap((t, i) => (sel.has(t) ? [i] : [])));
  }

  edit(fn) {
    this.history.push(this.tags);
    fn();
    this.changed();
  }

  commitMove(before) {
    this.history.push(before);
    this.changed(); // sorts the moved tags into place
  }

  addTag(t) {
    this.edit(() => {
      this.tags.push({ time: Math.max(0, Math.min(this.duration, t)), viseme: $('viseme').value });
      this.sortTags();
      this.selected = new Set([this.tags.findIndex((x) => Math.abs(x.time - t) < 1e-9)]);
    });
    this.selectionChanged();
  }

  deleteSelected() {
    if (!this.selected.size) return;
    this.edit(() => { this.tags = this.tags.filter((_, i) => !this.selected.has(i)); this.selected.clear(); });
    this.selectionChanged();
  }

  retag(viseme) {
    if (!this.selected.size) return;
    this.edit(() => {
      for (const i of this.selected) {
        const { phoneme, ...rest } = this.tags[i];
        this.tags[i] = { ...rest, viseme };
      }
    });
  }

  // Tag k at `time + dt` (inside the line); a phone end and a release it carries move with it.
  moveTag(k, time, end, dt, release = this.tags[k].release) {
    const tag = this.tags[k];
    const t = Math.max(0, Math.min(this.duration, time + dt));
    tag.time = t;
    if (end !== undefined) tag.end = Math.max(t, Math.min(this.duration, end + (t - time)));
    if (release !== undefined) tag.release = Math.max(t, Math.min(tag.end ?? this.duration, release + (t - time)));
  }

  nudge(dt) {
    if (!this.selected.size) return;
    this.edit(() => { for (const i of this.selected) this.moveTag(i, this.tags[i].time, this.tags[i].end, dt, this.tags[i].release); });
  }

  undo() { const s = this.history.undo(this.tags); if (s) { this.tags = s; this.selected.clear(); this.changed(); this.selectionChanged(); } }
  redo() { const s = this.history.redo(this.tags); if (s) { this.tags = s; this.selected.clear(); this.changed(); this.selectionChanged(); } }

  showSelection() {
    const sel = [...this.selected].map((i) => this.tags[i]).filter(Boolean);
    $('selection').textContent = sel.length
      ? `${sel.length} selected: ${sel.slice(0, 6).map((t) => `${t.viseme} @ ${t.time.toFixed(3)} s`).join(', ')}${sel.length > 6 ? '…' : ''}`
      : 'No tag selected.';
    return sel;
  }

  selectionChanged() {
    const sel = this.showSelection();
    if (sel.length) $('viseme').value = sel[0].viseme;
    this.drawLane();
  }

  // --- solving -----------------------------------------------------------------------------
  options() {
    const v = parseFloat($('vmax').value);
    const seed = parseInt($('seed').value, 10);
    return { max_velocity: Number.isFinite(v) && v > 0 ? v : null, velocity_mode: $('vmode').value,
      // the expressive layer over the method, driven by this recording (`animate --expressive`)
      expressive: $('expressive').checked, style: $('style').value || null,
      seed: Number.isInteger(seed) && seed >= 0 ? seed : 0 };
  }

  // One request in flight; edits meanwhile coalesce into the next one.
  async solve() {
    if (this.inflight) { this.queued = true; return; }
    this.inflight = true;
    const version = this.version;
    const editAt = this.editAt;
    try {
      const methods = [this.methodA, ...(this.methodB && this.methodB !== this.methodA ? [this.methodB] : [])];
      const tReq = performance.now();
      const res = await api('POST', '/api/edit/solve', { tags: this.doc(), methods, ...this.options() });
      const tRes = performance.now();
      this.solved = res;
      this.solvedVersion = version;
      this.solvedAt = performance.now();
      // A user's avatar plays the weights the server retargeted; our head the clip itself.
      this.samplers = Object.fromEntries(Object.entries(res.methods).map(([m, d]) => [m,
        d.weights ? weightsSampler(d.weights) : clipSampler(d.clip, this.rig)]));
      drawCurves($('curves'), this);
      // Where each edit's time went, for the e2e test's report.
      this.phaseLog.push({ before_request_ms: tReq - editAt, request_ms: tRes - tReq, server_ms: res.solve_ms,
        draw_ms: performance.now() - tRes });
      if (editAt !== undefined && version === this.version) this.latencies.push(performance.now() - editAt);
      const a = res.methods[this.methodA];
      const last = this.latencies.at(-1);
      this.status(`solve ${res.solve_ms.toFixed(1)} ms · edit → curves ${last === undefined ? '-' : last.toFixed(0)} ms · `
        + `${a.violations.length} of ${a.checked} constraints broken · ${a.limited.length} velocity-limited segments`);
      this.error = null;
    } catch (e) {
      this.error = e.message;
      this.status(`cannot solve: ${e.message}`, true);
    } finally {
      this.inflight = false;
      if (this.queued) { this.queued = false; this.solve(); }
    }
  }

  status(text, bad = false) { const s = $('status'); s.textContent = text; s.style.color = bad ? '#b00020' : ''; }

  // --- drawing -----------------------------------------------------------------------------
  drawLane() { this.lane?.draw(); }
  redraw() { this.drawLane(); drawCurves($('curves'), this); }

  seek(t) { this.ws.setTime(Math.max(0, Math.min(this.duration, t))); }

  frame() {
    this.playhead = this.ws.getCurrentTime();
    if (this.loop && this.ws.isPlaying() && this.playhead >= this.loop[1]) { this.ws.setTime(this.loop[0]); this.playhead = this.loop[0]; }
    // Draw only what changed: an idle editor costs nothing (and leaves the CPU to the solver).
    const m = this.previewB && this.methodB ? this.methodB : this.methodA;
    const sampler = this.samplers[m];
    const key = `${this.playhead}|${m}|${this.solvedVersion}`;
    // A new solve shows once edits pause for 150 ms: with software GL (no GPU) a preview frame
    // costs as much CPU as a solve, and a burst of edits would pay it for every one.
    const settledSolve = this.ws.isPlaying() || performance.now() - (this.solvedAt || 0) > 150;
    if (sampler && this.preview && key !== this.previewKey && settledSolve) {
      this.previewKey = key;
      this.preview.pose(sampler(this.playhead));
      this.preview.render();
    }
    if (this.playhead !== this.lastDrawnPlayhead) { this.lastDrawnPlayhead = this.playhead; this.redraw(); }
    requestAnimationFrame(() => this.frame());
  }

  updateView() {
    const px = this.ws.options.minPxPerSec;
    const width = this.ws.getWidth();
    if (!px || this.duration * px <= width) this.view = { t0: 0, t1: this.duration };
    else { const t0 = this.ws.getScroll() / px; this.view = { t0, t1: t0 + width / px }; }
    this.redraw();
  }

  zoom(factor) {
    const width = this.ws.getWidth();
    const cur = this.ws.options.minPxPerSec || width / this.duration;
    this.ws.zoom(Math.max(width / this.duration, Math.min(5000, cur * factor)));
    this.updateView();
  }
}

function fillSelect(sel, items) { for (const v of items) { const o = document.createElement('option'); o.value = o.textContent = v; sel.append(o); } }

async function main() {
  const [state, rig, face] = await Promise.all([api('GET', '/api/edit/state'), api('GET', '/api/rig'),
    api('GET', '/api/edit/character/info')]);
  const ed = new Editor(state, rig);
  window.__editor = ed;
  $('file').textContent = `${state.audio} → ${state.tags_path}`;
  $('text').value = state.text;
  fillSelect($('viseme'), state.visemes);
  fillSelect($('method-a'), state.methods);
  fillSelect($('method-b'), state.methods);
  fillSelect($('style'), state.styles);
  const empty = { tags: [{ time: 0, viseme: 'sil' }] };
  if (state.error) {
    $('error').hidden = false;
    $('error-text').textContent = state.error;
  }
  ed.setTags(state.tags || empty);

  ed.ws = WaveSurfer.create({ container: '#wave', url: '/api/edit/audio', height: 100, waveColor: '#8a9bb0',
    progressColor: '#3b5b86', cursorColor: '#d1242f', autoScroll: true, hideScrollbar: false });
  ed.ws.on('scroll', () => ed.updateView());
  ed.ws.on('zoom', () => ed.updateView());
  ed.ws.on('ready', () => ed.updateView());
  ed.lane = new Lane($('lane'), ed);
  try { ed.preview = await makePreview($('preview'), '/api/edit/character', face, rig); } catch (e) { ed.status(`no 3D preview: ${e.message}`, true); }
  window.addEventListener('resize', () => ed.updateView());

  $('start-empty').onclick = () => { $('error').hidden = true; };
  $('play').onclick = () => ed.ws.playPause();
  ed.ws.on('play', () => { $('play').textContent = '❚❚ Pause'; });
  ed.ws.on('pause', () => { $('play').textContent = '▶ Play'; });
  $('loop').onclick = () => {
    const sel = [...ed.selected].sort((a, b) => a - b);
    if (ed.loop || !sel.length) { ed.loop = null; $('loop').textContent = 'Loop'; return; }
    const end = ed.tags[sel.at(-1) + 1]?.time ?? ed.duration;
    ed.loop = [ed.tags[sel[0]].time, end];
    $('loop').textContent = `Loop ${ed.loop[0].toFixed(2)}-${ed.loop[1].toFixed(2)} s`;
    ed.seek(ed.loop[0]);
    ed.ws.play();
  };
  $('zoom-in').onclick = () => ed.zoom(2);
  $('zoom-out').onclick = () => ed.zoom(0.5);
  $('lane').addEventListener('wheel', (e) => { if (e.ctrlKey) { e.preventDefault(); ed.zoom(e.deltaY < 0 ? 1.25 : 0.8); } }, { passive: false });
  $('viseme').onchange = () => ed.retag($('viseme').value);
  $('delete').onclick = () => ed.deleteSelected();
  $('undo').onclick = () => ed.undo();
  $('redo').onclick = () => ed.redo();
  $('method-a').onchange = () => { ed.methodA = $('method-a').value; ed.changed(); };
  $('method-b').onchange = () => { ed.methodB = $('method-b').value; ed.changed(); };
  $('ab').onclick = () => { ed.previewB = !ed.previewB && Boolean(ed.methodB); $('ab').textContent = `Preview ${ed.previewB ? 'B' : 'A'}`; };
  $('vmax').onchange = () => ed.changed();
  $('vmode').onchange = () => ed.changed();
  for (const id of ['expressive', 'style', 'seed']) $(id).onchange = () => ed.changed();
  $('autotag').onclick = async () => {
    ed.status('aligning…');
    try {
      const r = await api('POST', '/api/edit/autotag', { text: $('text').value });
      ed.history.push(ed.tags);
      ed.setTags(r.tags);
      ed.selected.clear();
      ed.changed();
    } catch (e) { ed.status(`Auto-tag failed: ${e.message}`, true); }
  };
  const save = async () => {
    try {
      const r = await api('POST', '/api/edit/save', { tags: ed.doc() });
      ed.status(`saved ${r.tags} tags to ${r.saved}${r.backup ? ` (previous version: ${r.backup})` : ''}`);
      $('error').hidden = true;
    } catch (e) { ed.status(`not saved: ${e.message}`, true); }
  };
  $('save').onclick = save;
  for (const b of document.querySelectorAll('[data-export]')) {
    b.onclick = async () => {
      ed.status(`exporting ${b.dataset.export}…`);
      try {
        const r = await api('POST', '/api/edit/export', { tags: ed.doc(), method: ed.methodA, kind: b.dataset.export, ...ed.options() });
        ed.status(`wrote ${r.written}`);
      } catch (e) { ed.status(`export failed: ${e.message}`, true); }
    };
  }
  window.addEventListener('keydown', (e) => {
    if (e.target.matches('input, select, textarea')) return;
    const k = e.key;
    if ((e.ctrlKey || e.metaKey) && k.toLowerCase() === 'z') { e.preventDefault(); if (e.shiftKey) ed.redo(); else ed.undo(); } else if ((e.ctrlKey || e.metaKey) && k === 'y') { e.preventDefault(); ed.redo(); } else if ((e.ctrlKey || e.metaKey) && k === 's') { e.preventDefault(); save(); } else if (k === 'Delete' || k === 'Backspace') { ed.deleteSelected(); } else if (k === ' ') { e.preventDefault(); ed.ws.playPause(); } else if (k === 'b') { $('ab').click(); } else if (k === 'l') { $('loop').click(); } else if (k === 'ArrowLeft' || k === 'ArrowRight') {
      e.preventDefault();
      ed.nudge((k === 'ArrowRight' ? 1 : -1) * (e.shiftKey ? 0.001 : 0.01));
    } else if (k === '[' || k === ']') {
      const names = state.visemes;
      const cur = names.indexOf($('viseme').value);
      ed.retag(names[(cur + (k === ']' ? 1 : names.length - 1)) % names.length]);
    }
  });
  ed.selectionChanged();
  ed.changed();
  ed.frame();
}

// For the end-to-end test: a parameter's solved value at a time.
window.__editorValue = (m, p, t) => solvedValue(window.__editor.solved, m, p, t);

main().catch((e) => {
  $('status').textContent = `the editor failed to start: ${e.message}`;
  $('status').style.color = '#b00020';
});
