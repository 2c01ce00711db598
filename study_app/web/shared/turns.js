// Our head's turn and gaze: the glb's `head`, `eye_l` and `eye_r` nodes (stimuli/export.py)
// rotated by a clip sample's rotation channels (degrees, the rig's signs: + yaw to the
// character's left, + pitch down, + roll top to its left). The same rotation as
// lipsync_core/rotations.py: yaw about +y, then pitch about x, then roll about z, which three.js
// calls the Euler order 'YXZ'.
import { Euler } from 'three';

const DEG = Math.PI / 180;

// A function sample -> void posing `root`'s nodes; a node the file lacks (a glb made before
// rig version 2) is skipped, so an old character still plays its mouth.
export function nodeTurner(root, rig) {
  const parts = rig.rotations || {};
  const nodes = { head: [root.getObjectByName('head')], eyes: [root.getObjectByName('eye_l'), root.getObjectByName('eye_r')] };
  const driven = Object.entries(parts).map(([part, [yaw, pitch, roll]]) => [
    (nodes[part] || []).filter(Boolean), yaw, pitch, roll]).filter(([objs]) => objs.length);
  const e = new Euler(0, 0, 0, 'YXZ');
  return (sample) => {
    for (const [objs, yaw, pitch, roll] of driven) {
      e.set((sample[pitch] || 0) * DEG, (sample[yaw] || 0) * DEG, -(roll ? sample[roll] || 0 : 0) * DEG, 'YXZ');
      for (const o of objs) o.quaternion.setFromEuler(e);
    }
  };
}

// Where `viewer` (world, m) is seen from `eyes` (world, m) by a character facing +z unturned:
// {yaw, pitch} in degrees, + to the character's left, + down (lipsync_core.expressive.
// look_at_angles).
export function seenFrom(eyes, viewer) {
  const dx = viewer.x - eyes.x;
  const dy = viewer.y - eyes.y;
  const dz = viewer.z - eyes.z;
  return { yaw: Math.atan2(dx, dz) / DEG, pitch: Math.atan2(-dy, Math.hypot(dx, dz)) / DEG };
}

// An expressive clip's gaze was made toward `listener` (yaw, pitch degrees: the clip's
// meta.listener); the participant stands where they stand (in VR, anywhere), so the eyes turn by
// the difference to where the participant is (`seen`, from `seenFrom`): fixations land on
// them, glances away keep their offset. Kept within `ranges` ({eye_yaw: [lo, hi], ...}).
// Changes `sample` in place.
export function aimGaze(sample, listener, seen, ranges) {
  for (const [name, delta] of [['eye_yaw', seen.yaw - listener.yaw], ['eye_pitch', seen.pitch - listener.pitch]]) {
    if (!(name in sample)) continue;
    const [lo, hi] = ranges[name] || [-Infinity, Infinity];
    sample[name] = Math.min(hi, Math.max(lo, sample[name] + delta));
  }
  return sample;
}
