// Evaluates a lipsync.clip: one cubic Hermite curve per rig parameter, keys [t, value,
// in_tangent, out_tangent] (s, fraction of full travel, per s). The same rule as
// lipsync_core.curves.evaluate: held outside the keys.

export function curveValue(keys, t) {
  const n = keys.length;
  if (n === 0) return 0;
  if (t <= keys[0][0] || n === 1) return keys[0][1];
  if (t >= keys[n - 1][0]) return keys[n - 1][1];
  let lo = 0;
  let hi = n - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (keys[mid][0] <= t) lo = mid; else hi = mid;
  }
  const [t0, v0, , out0] = keys[lo];
  const [t1, v1, in1] = keys[hi];
  const h = t1 - t0;
  const s = (t - t0) / h;
  const s2 = s * s;
  const s3 = s2 * s;
  return (2 * s3 - 3 * s2 + 1) * v0 + (s3 - 2 * s2 + s) * out0 * h
    + (-2 * s3 + 3 * s2) * v1 + (s3 - s2) * in1 * h;
}

// A function t (s) -> {blendshape name: weight >= 0}: the clip's parameters split into their
// blendshapes by `addWeights`; an expressive clip's face channels drive our head's targets the
// same way (rig.face), and its rotation channels (rig.rotations: head and eyes, degrees) come
// out under their own names for `nodeTurner`.
export function clipSampler(clip, rig) {
  const turns = new Set(Object.values(rig.rotations || {}).flat().filter(Boolean));
  const table = { ...rig.parameters, ...(rig.face || {}) };
  const split = [];
  const angles = [];
  for (const [name, keys] of Object.entries(clip.parameters)) {
    if (table[name]) split.push([name, keys]);
    else if (turns.has(name)) angles.push([name, keys]);
    else throw new Error(`clip parameter ${name} is not in the rig`);
  }
  const values = {};
  return (t) => {
    const out = {};
    for (const [name, keys] of split) values[name] = curveValue(keys, t);
    addWeights(out, values, table);
    for (const [name, keys] of angles) out[name] = curveValue(keys, t);
    return out;
  };
}

// Parameter values (name -> signed value) into blendshape weights, added into `out`, as
// lipsync_core.rig.blendshape_weights splits them: a signed parameter drives its positive shape
// with v > 0 and its negative shape with -v; a limited one (mouth_open) drives its negative
// shape (mouth_close) at most as far as its limit (jaw_down) opens, what it closes beyond goes
// to its press shape (mouth_press), and a parameter that lifts it (lower_lip_in) drives its lift
// shape (lower_lip_lift) within the room the seal leaves under the limit.
export function addWeights(out, values, table) {
  for (const name in values) {
    const pair = table[name];
    if (!pair) continue;
    const v = values[name];
    out[pair.positive] = (out[pair.positive] || 0) + Math.max(v, 0);
    if (pair.negative && !pair.press) out[pair.negative] = (out[pair.negative] || 0) + Math.max(-v, 0);
  }
  for (const name in table) {
    const pair = table[name];
    if (!pair.press || !(name in values)) continue;
    const closing = Math.max(-values[name], 0);
    const reach = Math.max(Math.min(values[pair.limit] ?? 0, 1), 0);
    const close = Math.min(closing, reach);
    out[pair.negative] = (out[pair.negative] || 0) + close;
    out[pair.press] = (out[pair.press] || 0) + closing - close;
    let room = reach - close;
    for (const q in table) {
      if (table[q].lifts !== name || !(q in values)) continue;
      const lift = Math.min(Math.max(values[q], 0), room);
      out[table[q].lift] = (out[table[q].lift] || 0) + lift;
      room -= lift;
    }
  }
}
