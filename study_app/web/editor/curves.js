// Every parameter's curve in its own strip under the lane, time-aligned with the waveform: the
// A method solid, B dashed; constraint violations as red rings, velocity-limited spans shaded.

import { curveValue } from '../shared/clip.js';

const STRIP = 46;

export function drawCurves(canvas, ed) {
  const ctx = canvas.getContext('2d');
  const w = (canvas.width = canvas.clientWidth);
  const params = Object.keys(ed.rig.parameters);
  canvas.height = params.length * STRIP;
  ctx.clearRect(0, 0, w, canvas.height);
  const { t0, t1 } = ed.view;
  const x = (t) => ((t - t0) / (t1 - t0)) * w;
  const solved = ed.solved;
  ctx.font = '11px system-ui, "DejaVu Sans", sans-serif';
  params.forEach((p, k) => {
    const top = k * STRIP;
    const signed = Boolean(ed.rig.parameters[p].negative);
    const lo = signed ? -1 : 0;
    const y = (v) => top + 3 + (1 - (v - lo) / (1 - lo)) * (STRIP - 6);
    ctx.fillStyle = k % 2 ? '#fbfaf7' : '#fff';
    ctx.fillRect(0, top, w, STRIP);
    ctx.strokeStyle = '#e3dfd6';
    ctx.beginPath(); ctx.moveTo(0, y(0)); ctx.lineTo(w, y(0)); ctx.stroke();
    for (const tag of ed.tags) { const tx = x(tag.time); ctx.beginPath(); ctx.moveTo(tx, top); ctx.lineTo(tx, top + STRIP); ctx.stroke(); }
    if (!solved) return;
    const a = solved.methods[ed.methodA];
    for (const span of a?.limited || []) {
      if (span.parameter !== p) continue;
      ctx.fillStyle = 'rgba(230,140,20,0.22)';
      ctx.fillRect(x(span.start), top, Math.max(1, x(span.end) - x(span.start)), STRIP);
    }
    // One sample per pixel column, from the clip's own keys.
    const line = (m, color, dash) => {
      const data = solved.methods[m];
      if (!data) return;
      const keys = data.clip.parameters[p];
      ctx.strokeStyle = color;
      ctx.lineWidth = 1.5;
      ctx.setLineDash(dash);
      ctx.beginPath();
      for (let px = 0; px <= w; px += 1) {
        const v = curveValue(keys, t0 + (px / w) * (t1 - t0));
        if (px) ctx.lineTo(px, y(v)); else ctx.moveTo(px, y(v));
      }
      ctx.stroke();
      ctx.setLineDash([]);
    };
    if (ed.methodB) line(ed.methodB, '#e0851c', [5, 4]);
    line(ed.methodA, '#1f6feb', []);
    ctx.strokeStyle = '#d1242f';
    ctx.lineWidth = 2;
    for (const v of a?.violations || []) {
      if (v.parameter !== p) continue;
      ctx.beginPath(); ctx.arc(x(v.time), y(v.value), 4, 0, 2 * Math.PI); ctx.stroke();
    }
    ctx.lineWidth = 1;
    ctx.fillStyle = '#555';
    ctx.fillText(p, 4, top + 11);
  });
  ctx.fillStyle = '#d1242f';
  ctx.fillRect(x(ed.playhead), 0, 1, canvas.height);
}

// The value of parameter `p` in method `m`'s solved curve at time t (s).
export function solvedValue(solved, m, p, t) {
  return curveValue(solved.methods[m].clip.parameters[p], t);
}
