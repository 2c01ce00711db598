// One view per kind of study unit (what the server's "next" names). A view paints the panel,
// turns a selected widget id into a change of its draft, and knows when its answer is complete.
// The draft (answers, page, plays) is the unit's whole state, saved on every change.

const W = 1280;
const PAD = 48;
const FOOT = 1140; // top of the footer's buttons
const ROW = 124; // px from one trial statement to the next


function chunk(items, n) {
  const out = [];
  for (let i = 0; i < items.length; i += n) out.push(items.slice(i, i + n));
  return out.length ? out : [[]];
}

function header(ui, title, env, subtitle = '') {
  ui.text(title, PAD, 36, { size: 38, weight: 700 });
  if (env.progress) {
    const { step, steps } = env.progress;
    ui.text(`Step ${step + 1} of ${steps}`, W - PAD, 36, { size: 24, color: ui.colors().faint, align: 'right' });
    ui.progress(step, steps, PAD, 96, W - 2 * PAD);
  }
  if (subtitle) ui.text(subtitle, PAD, 122, { size: 26, color: ui.colors().faint });
}

function footer(ui, view, { nextLabel = 'Next', pages = 1, page = 0, pageWord = 'Page' } = {}) {
  if (pages > 1) {
    ui.button('page-prev', PAD, FOOT, 220, 96, '‹ Back', { enabled: page > 0 });
    ui.text(`${pageWord} ${page + 1} of ${pages}`, W / 2, FOOT + 34, { size: 24, align: 'center', color: ui.colors().faint });
  }
  const last = page === pages - 1;
  const label = last ? nextLabel : 'More ›';
  const enabled = last ? view.complete() : view.pageComplete();
  ui.button('next', W - PAD - 300, FOOT, 300, 96, label, { enabled: enabled && !view.busy, primary: enabled });
  if (view.message) {
    ui.text(view.message, PAD, FOOT - 56, { size: 24, color: view.messageError ? ui.colors().error : ui.colors().faint });
  }
}

// Shared behaviour: rows of options, paging, keyboard focus, submit.
class View {
  constructor(unit, draft, env) {
    this.unit = unit;
    this.draft = draft;
    this.env = env;
    this.busy = false;
    this.message = '';
    this.messageError = false;
    this.draft.answers ||= {};
    this.draft.page ||= 0;
    this.focus = 0;
  }

  get pages() { return 1; }
  rows() { return []; } // [{id, n, value, enabled}] on the current page, for the keyboard
  pageComplete() { return this.rows().every((r) => r.value !== undefined && r.value !== null); }
  complete() { return this.pageComplete(); }
  answer() { return {}; }
  changed() { this.env.save(); this.env.refresh(); }

  setOption(id, k) {
    this.draft.answers[id] = k;
    this.env.log('answer', { item: id, value: k, page: this.draft.page });
  }

  // `advance`: after an answer the keyboard focus moves on to the next row (a click or a
  // digit); the arrow keys keep it, to step the same row's value.
  select(id, { advance = true } = {}) {
    if (this.busy) return;
    if (id === 'next') {
      if (this.draft.page < this.pages - 1) {
        if (!this.pageComplete()) return;
        this.draft.page += 1;
        this.focus = 0;
        this.changed();
      } else if (this.complete()) {
        this.env.submit(this.answer());
      }
      return;
    }
    if (id === 'page-prev') {
      if (this.draft.page > 0) { this.draft.page -= 1; this.focus = 0; this.changed(); }
      return;
    }
    const m = /^(.+)=(\d+)$/.exec(id);
    if (m) {
      const row = this.rows().find((r) => r.id === m[1]);
      if (!row || !row.enabled) return;
      this.setOption(m[1], Number(m[2]));
      // The keyboard goes on from the row just answered (rows() makes new objects: match ids).
      const i = this.rows().findIndex((r) => r.id === row.id);
      if (i >= 0) this.focus = advance ? Math.min(i + 1, this.rows().length - 1) : i;
      this.changed();
    } else this.other(id);
  }

  other() {}

  // Experimenter's keys in desktop mode: ↑/↓ item, ←/→ or digits answer, Enter next.
  key(e) {
    const rows = this.rows();
    const row = rows[this.focus];
    if (e.key === 'ArrowDown' || e.key === 'ArrowUp') {
      this.focus = Math.max(0, Math.min(rows.length - 1, this.focus + (e.key === 'ArrowDown' ? 1 : -1)));
      this.env.refresh();
      return true;
    }
    if (e.key === 'Enter') { this.select('next'); return true; }
    if (e.key === 'Backspace') { this.select('page-prev'); return true; }
    if (!row || !row.enabled) return false;
    if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') {
      const d = e.key === 'ArrowRight' ? 1 : -1;
      const v = row.value ?? (d > 0 ? -1 : row.n);
      this.select(`${row.id}=${Math.max(0, Math.min(row.n - 1, v + d))}`, { advance: false });
      return true;
    }
    if (/^[1-9]$/.test(e.key) && Number(e.key) <= row.n) {
      this.select(`${row.id}=${Number(e.key) - 1}`); // answers, and moves focus to the next row
      return true;
    }
    return false;
  }

  drawRowsFocus(i) { return this.env.desktop && i === this.focus; }
}

class TrialView extends View {
  constructor(unit, draft, env) {
    super(unit, draft, env);
    this.draft.plays ||= 0;
    this.draft.seconds ||= 0;
  }

  get aspects() { return this.unit.payload.aspects; }
  rows() {
    const enabled = this.draft.plays > 0;
    return this.aspects.map((a) => ({ id: a.id, n: this.unit.payload.scale_points, value: this.draft.answers[a.id], enabled }));
  }

  answer() {
    const ratings = {};
    for (const a of this.aspects) ratings[a.id] = { value: this.draft.answers[a.id], touched: true };
    return {
      ratings,
      replays: Math.max(0, this.draft.plays - 1),
      trial_seconds: Number(this.env.trialSeconds().toFixed(2)),
      mode: this.env.desktop ? 'desktop' : 'vr', // the export keeps where each trial was rated
    };
  }

  draw(ui) {
    const p = this.unit.payload;
    const practice = p.trial_index < 0;
    header(ui, practice ? 'Practice trial' : `Phrase ${p.trial_index + 1} of ${this.env.trialCount}`, this.env,
      this.draft.plays ? 'Watch again with ▶ Play as often as you like.' : 'Press ▶ Play to watch the character say the phrase.');
    const labels = p.labels || [];
    const ox = 600;
    const ow = W - PAD - ox;
    const c = ui.colors();
    ui.text(labels[0] || '', ox, 186, { size: 20, color: c.faint, maxWidth: 200 });
    ui.text(labels[labels.length - 1] || '', ox + ow, 186, { size: 20, color: c.faint, align: 'right', maxWidth: 200 });
    const rows = this.rows();
    rows.forEach((r, i) => {
      const y = 232 + i * ROW;
      // at most the row's height: a three-line statement is set smaller, never into the next row
      ui.text(this.aspects[i].statement, PAD, y + 4, { size: 32, maxWidth: ox - PAD - 24, maxHeight: ROW - 12,
        color: r.enabled ? c.ink : c.faint });
      if (r.n > 11) ui.slider(r.id, r.n, r.value, ox, y + 18, ow, 60, { enabled: r.enabled, focused: this.drawRowsFocus(i) });
      else {
        ui.options(r.id, r.n, r.value, ox, y, ow, 96, {
          enabled: r.enabled, labels: Array.from({ length: r.n }, (_, k) => String(k + 1)), focused: this.drawRowsFocus(i),
        });
      }
    });
    footer(ui, this);
  }
}

function itemRow(item, scale) {
  const kind = item.kind || 'scale';
  if (kind === 'choice') return { n: item.options.length, kind };
  if (kind === 'number') return { n: 0, kind };
  const lo = item.min ?? scale.min;
  const hi = item.max ?? scale.max;
  return { n: hi - lo + 1, kind, lo };
}

class QuestionnaireView extends View {
  get items() { return this.unit.payload.items; }
  get pageItems() { return chunk(this.items, 5); }
  get pages() { return this.pageItems.length; }
  get scale() { return this.unit.payload.scale || {}; }

  rows() {
    return this.pageItems[this.draft.page].map((it) => {
      const r = itemRow(it, this.scale);
      const v = this.draft.answers[it.id];
      return { id: it.id, n: r.n, kind: r.kind, lo: r.lo, value: v, enabled: true };
    });
  }

  complete() { return this.items.every((it) => this.draft.answers[it.id] !== undefined); }

  // An item's words where the participant is: some have a desktop variant (no headset there).
  words(it) { return this.env.desktop && it.text_desktop ? it.text_desktop : it.text; }

  // ...and the answer records which of the two an item was answered to.
  setOption(id, k) {
    super.setOption(id, k);
    const it = this.items.find((x) => x.id === id);
    if (it?.text_desktop) (this.draft.wording ||= {})[id] = this.env.desktop ? 'desktop' : 'vr';
  }

  // Stored answers: choice -> the option, scale -> min + index, number -> the number.
  answer() {
    const out = {};
    for (const it of this.items) {
      const r = itemRow(it, this.scale);
      const v = this.draft.answers[it.id];
      out[it.id] = r.kind === 'choice' ? it.options[v] : r.kind === 'number' ? v : r.lo + v;
    }
    return this.draft.wording ? { answers: out, wording: this.draft.wording } : { answers: out };
  }

  other(id) {
    const m = /^num:(.+):([+-]\d+)$/.exec(id);
    if (!m) return;
    const it = this.items.find((x) => x.id === m[1]);
    const cur = this.draft.answers[it.id];
    const next = Math.max(it.min, Math.min(it.max, (cur ?? it.min) + (cur === undefined ? 0 : Number(m[2]))));
    this.setOption(it.id, next);
    this.changed();
  }

  key(e) {
    const row = this.rows()[this.focus];
    if (row && row.kind === 'number' && /^[0-9]$/.test(e.key)) {
      const it = this.items.find((x) => x.id === row.id);
      const typed = Number(`${row.value ?? ''}${e.key}`.slice(-3));
      this.setOption(row.id, Math.min(it.max, typed));
      this.changed();
      return true;
    }
    return super.key(e);
  }

  draw(ui) {
    const title = this.unit.unit === 'demographics' ? 'About you' : 'Your experience';
    header(ui, title, this.env, this.unit.unit === 'vrux' ? 'How much do you agree with each statement?' : '');
    const c = ui.colors();
    const anchors = this.unit.payload.anchors;
    this.rows().forEach((r, i) => {
      const it = this.pageItems[this.draft.page][i];
      const y = 180 + i * 190;
      if (this.drawRowsFocus(i)) ui.focus(PAD - 12, y - 6, W - 2 * PAD + 24, 180);
      const words = this.words(it);
      // one line above its answers: a longer item is set smaller rather than run into them
      ui.text(r.kind === 'number' ? `${words} (use − and +, from ${it.min})` : words, PAD, y,
        { size: 28, weight: 600, maxHeight: 50 });
      const cy = y + 56;
      if (r.kind === 'choice') {
        const w = (W - 2 * PAD) / it.options.length;
        it.options.forEach((o, k) => ui.button(`${it.id}=${k}`, PAD + k * w + 6, cy, w - 12, 84, o, { selected: r.value === k, size: 26 }));
      } else if (r.kind === 'number') {
        const steps = [-10, -1, null, 1, 10];
        steps.forEach((d, k) => {
          const x = PAD + k * 190;
          if (d === null) ui.text(r.value === undefined ? '—' : String(r.value), x + 90, cy + 10, { size: 44, weight: 700, align: 'center' });
          else ui.button(`num:${it.id}:${d > 0 ? '+' : ''}${d}`, x, cy, 170, 84, d > 0 ? `+${d}` : `−${-d}`, { size: 30 });
        });
      } else {
        const a = it.anchors || anchors || [];
        const ox = 300;
        const ow = W - 2 * ox;
        ui.text(a[0] || '', ox - 16, cy + 42, { size: 22, color: c.faint, align: 'right', maxWidth: ox - PAD - 16 });
        ui.text(a[1] || '', ox + ow + 16, cy + 42, { size: 22, color: c.faint, maxWidth: ox - PAD - 16 });
        ui.options(it.id, r.n, r.value, ox, cy, ow, 84, { labels: Array.from({ length: r.n }, (_, k) => String(r.lo + k)) });
      }
    });
    footer(ui, this, { pages: this.pages, page: this.draft.page });
  }
}

class TlxRatingsView extends View {
  get dims() { return this.unit.payload.dimensions; }
  rows() {
    const { min, max } = this.unit.payload.scale;
    return this.dims.map((d) => ({ id: d.id, n: max - min + 1, value: this.draft.answers[d.id], enabled: true }));
  }
  answer() {
    const { min } = this.unit.payload.scale;
    const ratings = {};
    for (const d of this.dims) ratings[d.id] = min + this.draft.answers[d.id];
    return { ratings };
  }
  draw(ui) {
    header(ui, 'Workload', this.env, 'Rate the task you just did on each scale.');
    const c = ui.colors();
    this.rows().forEach((r, i) => {
      const d = this.dims[i];
      const y = 170 + i * 160;
      if (this.drawRowsFocus(i)) ui.focus(PAD - 12, y - 6, W - 2 * PAD + 24, 150);
      ui.text(`${d.title || d.id}: ${d.text}`, PAD, y, { size: 25, maxWidth: W - 2 * PAD });
      ui.options(d.id, r.n, r.value, PAD, y + 44, W - 2 * PAD, 56);
      ui.text(d.anchors[0], PAD, y + 118, { size: 20, color: c.faint });
      ui.text(d.anchors[1], W - PAD, y + 118, { size: 20, color: c.faint, align: 'right' });
    });
    footer(ui, this);
  }
}

class TlxPairsView extends View {
  get pairs() { return this.unit.payload.pairs; }
  get pages() { return this.pairs.length; }
  rows() { return [{ id: `pair${this.draft.page}`, n: 2, value: this.draft.answers[`pair${this.draft.page}`], enabled: true }]; }
  complete() { return this.pairs.every((_, i) => this.draft.answers[`pair${i}`] !== undefined); }
  answer() { return { chosen: this.pairs.map((p, i) => p[this.draft.answers[`pair${i}`]]) }; }

  setOption(id, k) {
    super.setOption(id, k);
    if (this.draft.page < this.pages - 1) { this.draft.page += 1; }
  }

  draw(ui) {
    const page = this.draft.page;
    header(ui, 'Workload: which mattered more?', this.env, 'Which of the two contributed more to the workload of the task?');
    const dims = Object.fromEntries(this.unit.payload.dimensions.map((d) => [d.id, d]));
    this.pairs[page].forEach((id, k) => {
      const x = PAD + k * 604;
      const chosen = this.draft.answers[`pair${page}`] === k;
      ui.button(`pair${page}=${k}`, x, 260, 580, 520, '', { selected: chosen });
      ui.text(dims[id]?.title || id, x + 290, 330, { size: 40, weight: 700, align: 'center', color: chosen ? '#fff' : ui.colors().ink });
      ui.text(dims[id]?.text || '', x + 40, 420, { size: 28, maxWidth: 500, color: chosen ? '#fff' : ui.colors().ink });
    });
    footer(ui, this, { pages: this.pages, page, pageWord: 'Pair' });
  }
}

// A page of text and at most one button: consent, the comments hand-over, debrief, done. The
// words come from the protocol (the unit's payload.message): `body`, or `body_vr` and
// `body_desktop` for the mode the participant is in now.
class MessageView extends View {
  constructor(unit, draft, env, { answer = {} } = {}) {
    super(unit, draft, env);
    this.message_ = unit.payload.message || {};
    this.reply = answer;
  }

  get title() { return this.message_.title || ''; }
  get button() { return this.message_.button || null; }
  get body() {
    const m = this.message_;
    return (this.env.immersive ? m.body_vr : m.body_desktop) ?? m.body ?? '';
  }

  complete() { return this.button !== null; }
  answer() { return this.reply; }
  draw(ui) {
    header(ui, this.title, this.env);
    ui.text(this.body, PAD, 170, { size: 30 });
    if (this.button) footer(ui, this, { nextLabel: this.button });
  }
}

const MESSAGES = { consent: { answer: { consent: true } }, text: {}, debrief: {}, done: {} };

// What the top bar says for a unit: its title for a person, never an internal step name.
export function stepTitle(unit, position) {
  const titles = {
    consent: 'Welcome', questionnaire: unit.unit === 'demographics' ? 'About you' : 'Your experience',
    tlx_ratings: 'Workload', tlx_pairs: 'Workload comparisons', text: 'Comments', debrief: 'Thank you',
    done: 'Done. Thank you!',
  };
  if (unit.kind === 'trial') {
    const i = unit.payload.trial_index;
    return i < 0 ? 'Practice trial' : `Phrase ${i + 1} of ${position.trials}`;
  }
  return titles[unit.kind] || '';
}

const KINDS = { trial: TrialView, questionnaire: QuestionnaireView, tlx_ratings: TlxRatingsView, tlx_pairs: TlxPairsView };

export function makeView(unit, draft, env) {
  if (MESSAGES[unit.kind]) return new MessageView(unit, draft, env, MESSAGES[unit.kind]);
  const Kind = KINDS[unit.kind];
  if (!Kind) throw new Error(`this client cannot show a step of kind ${unit.kind}`);
  return new Kind(unit, draft, env);
}
