// The tag lane under the waveform: one marker per tag with its viseme, selection, dragging
// (snapped to phone boundaries unless Alt is held), span selection and double-click to add.

const HIT_PX = 6;
const SNAP_PX = 8;

export class Lane {
  constructor(canvas, editor) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.ed = editor;
    this.drag = null;
    canvas.addEventListener('pointerdown', (e) => this.down(e));
    canvas.addEventListener('pointermove', (e) => this.move(e));
    canvas.addEventListener('pointerup', (e) => this.up(e));
    canvas.addEventListener('dblclick', (e) => this.ed.addTag(this.timeAt(e.offsetX)));
  }

  x(t) { const { t0, t1 } = this.ed.view; return ((t - t0) / (t1 - t0)) * this.canvas.width; }
  timeAt(x) { const { t0, t1 } = this.ed.view; return t0 + (x / this.canvas.width) * (t1 - t0); }

  hit(x) {
    let best = -1;
    let bestD = HIT_PX + 1;
    this.ed.tags.forEach((tag, i) => {
      const d = Math.abs(this.x(tag.time) - x);
      if (d < bestD) { best = i; bestD = d; }
    });
    return best;
  }

  down(e) {
    this.canvas.setPointerCapture(e.pointerId);
    const i = this.hit(e.offsetX);
    const sel = this.ed.selected;
    if (i < 0) {
      if (!e.shiftKey) sel.clear();
      this.drag = { kind: 'span', x0: e.offsetX, x1: e.offsetX };
    } else {
      if (e.shiftKey) { if (sel.has(i)) sel.delete(i); else sel.add(i); } else if (!sel.has(i)) { sel.clear(); sel.add(i); }
      this.drag = { kind: 'move', x0: e.offsetX, primary: i, before: structuredClone(this.ed.tags),
        orig: new Map([...sel].map((k) => [k, this.ed.tags[k].time])),
        ends: new Map([...sel].map((k) => [k, this.ed.tags[k].end])),
        releases: new Map([...sel].map((k) => [k, this.ed.tags[k].release])), moved: false };
    }
    this.ed.selectionChanged();
  }

  move(e) {
    const d = this.drag;
    if (!d) return;
    if (d.kind === 'span') { d.x1 = e.offsetX; this.draw(); return; }
    let dt = this.timeAt(e.offsetX) - this.timeAt(d.x0);
    if (!e.altKey) {
      const target = d.orig.get(d.primary) + dt;
      const snap = this.ed.nearestBoundary(target);
      if (snap !== null && Math.abs(this.x(snap) - this.x(target)) <= SNAP_PX) dt = snap - d.orig.get(d.primary);
    }
    if (!d.moved && Math.abs(e.offsetX - d.x0) < 2) return;
    d.moved = true;
    for (const [k, t] of d.orig) this.ed.moveTag(k, t, d.ends.get(k), dt, d.releases.get(k));
    this.ed.changed({ live: true });
  }

  up(e) {
    const d = this.drag;
    this.drag = null;
    if (!d) return;
    if (d.kind === 'span') {
      const [a, b] = [this.timeAt(Math.min(d.x0, d.x1)), this.timeAt(Math.max(d.x0, d.x1))];
      if (Math.abs(d.x1 - d.x0) > 3) {
        this.ed.tags.forEach((tag, i) => { if (tag.time >= a && tag.time <= b) this.ed.selected.add(i); });
      } else this.ed.seek(this.timeAt(e.offsetX));
      this.ed.selectionChanged();
      return;
    }
    if (d.moved) this.ed.commitMove(d.before);
  }

  draw() {
    const { ctx, canvas } = this;
    const w = (canvas.width = canvas.clientWidth);
    const h = canvas.height;
    ctx.clearRect(0, 0, w, h);
    ctx.font = '12px system-ui, "DejaVu Sans", sans-serif';
    ctx.textBaseline = 'middle';
    ctx.strokeStyle = '#ddd';
    for (const b of this.ed.boundaries) { const x = this.x(b); ctx.beginPath(); ctx.moveTo(x, h - 8); ctx.lineTo(x, h); ctx.stroke(); }
    this.ed.tags.forEach((tag, i) => {
      const x = this.x(tag.time);
      if (x < -60 || x > w + 2) return;
      const on = this.ed.selected.has(i);
      ctx.fillStyle = on ? '#1f6feb' : '#444';
      ctx.fillRect(x - 1, 0, on ? 3 : 2, h);
      ctx.fillStyle = on ? '#d8e6fb' : '#f1eee8';
      const label = tag.viseme;
      const tw = ctx.measureText(label).width + 8;
      const room = i + 1 < this.ed.tags.length ? this.x(this.ed.tags[i + 1].time) - x : Infinity;
      if (room < tw + 3 && !on) return; // zoom in to read crowded labels
      ctx.fillRect(x + 2, 6, tw, 20);
      ctx.fillStyle = '#1d1d1f';
      ctx.fillText(label, x + 6, 16);
      if (tag.word && (i === 0 || this.ed.tags[i - 1].word !== tag.word)) {
        ctx.fillStyle = '#777';
        ctx.fillText(tag.word, x + 6, 40);
      }
    });
    if (this.drag?.kind === 'span') {
      ctx.fillStyle = 'rgba(31,111,235,0.15)';
      ctx.fillRect(Math.min(this.drag.x0, this.drag.x1), 0, Math.abs(this.drag.x1 - this.drag.x0), h);
    }
    const px = this.x(this.ed.playhead);
    ctx.fillStyle = '#d1242f';
    ctx.fillRect(px, 0, 1, h);
  }
}
