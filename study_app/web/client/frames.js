// A stimulus as the study server serves it (`study_app/served.py`): float32 frames at the
// layout's fps, one column per channel of the set's layout (`/api/character/info`'s frames),
// the same for every method, so the page holds nothing but the numbers that move the face.
// Linear between frames, held at the ends, as `avatar.js` plays an avatar's weights.

import { addWeights } from '../shared/clip.js';

function reader(buffer, layout) {
  if (layout.format !== 'lipsync.frames' || layout.version !== 1) throw new Error('not a lipsync.frames layout');
  const w = new Float32Array(buffer); // little-endian on every browser that runs WebXR
  const n = layout.channels.length;
  const frames = Math.floor(w.length / n);
  if (!frames || frames * n !== w.length) throw new Error(`a stimulus of ${w.length} values does not fit ${n} channels`);
  // Values at t (s), written into `out` (length n): no garbage per frame.
  return (t, out) => {
    const x = Math.min(Math.max(t * layout.fps, 0), frames - 1);
    const k = Math.floor(x);
    const k1 = Math.min(k + 1, frames - 1);
    const s = x - k;
    for (let j = 0; j < n; j++) out[j] = (1 - s) * w[k * n + j] + s * w[k1 * n + j];
    return out;
  };
}

// Our head: t (s) -> {blendshape name: weight >= 0, or a turn channel's degrees}, split as
// `clip.js`'s clipSampler splits a clip's signed parameters.
export function headFrames(buffer, layout, rig) {
  const at = reader(buffer, layout);
  const turns = new Set(Object.values(rig.rotations || {}).flat().filter(Boolean));
  const table = { ...rig.parameters, ...(rig.face || {}) };
  const values = new Float32Array(layout.channels.length);
  layout.channels.forEach((name) => {
    if (!table[name] && !turns.has(name)) throw new Error(`stimulus channel ${name} is not in the rig`);
  });
  const byName = {};
  return (t) => {
    at(t, values);
    const out = {};
    layout.channels.forEach((name, j) => {
      if (turns.has(name)) out[name] = values[j];
      else byName[name] = values[j];
    });
    addWeights(out, byName, table);
    return out;
  };
}

// An avatar: t (s) -> [{mesh, targets, n, values}] (the tracks `avatar.js`'s pose takes), one
// per glTF mesh of the layout; the arrays are reused from call to call.
export function avatarFrames(buffer, layout) {
  const at = reader(buffer, layout);
  const values = new Float32Array(layout.channels.length);
  const byMesh = new Map();
  layout.channels.forEach(([mesh, target], j) => {
    if (!byMesh.has(mesh)) byMesh.set(mesh, { mesh, targets: [], columns: [] });
    byMesh.get(mesh).targets.push(target);
    byMesh.get(mesh).columns.push(j);
  });
  const tracks = [...byMesh.values()].map((m) => ({ ...m, n: m.targets.length, values: new Float32Array(m.targets.length) }));
  return (t) => {
    at(t, values);
    for (const tr of tracks) for (let i = 0; i < tr.n; i++) tr.values[i] = values[tr.columns[i]];
    return tracks;
  };
}
