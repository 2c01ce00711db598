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

// A function t (s) -> {blendshape name: weight >= 0}: a signed parameter drives its positive
// shape with v > 0 and its negative shape with -v, as lipsync_core.rig.split_weights does. An
// expressive clip's face channels drive our head's targets the same way (rig.face), and its
// rotation channels (rig.rotations: head and eyes, degrees) come out under their own names
// for `nodeTurner`.
export function clipSampler(clip, rig) {
  const turns = new Set(Object.values(rig.rotations || {}).flat().filter(Boolean));
  const split = [];
  const angles = [];
  for (const [name, keys] of Object.entries(clip.parameters)) {
    const pair = rig.parameters[name] || (rig.face || {})[name];
    if (pair) split.push([keys, pair.positive, pair.negative]);
    else if (turns.has(name)) angles.push([name, keys]);
    else throw new Error(`clip parameter ${name} is not in the rig`);
  }
  return (t) => {
    const out = {};
    for (const [keys, positive, negative] of split) {
      const v = curveValue(keys, t);
      out[positive] = (out[positive] || 0) + Math.max(v, 0);
      if (negative) out[negative] = (out[negative] || 0) + Math.max(-v, 0);
    }
    for (const [name, keys] of angles) out[name] = curveValue(keys, t);
    return out;
  };
}
