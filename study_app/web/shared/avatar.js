// A user's avatar as the stimulus set gives it (the study client and the editor's preview):
// turned to face +z and placed by the face bounds the set measured (`stimuli.avatars.render.
// placement`), and driven by a stimulus's weights file (lipsync.avatar-weights: the avatar's
// own morph target weights at a fixed rate, linear between samples, the numbers the set's
// video shows). No retarget runs here: the set's build did it once, in Python.
import { Vector3 } from 'three';

import { morphSwitch } from './stillness.js';

// Our own head's mouth (the bounds of what its articulators' targets move) is centred this far
// below its eye line (m): an avatar is placed so its mouth is where ours would be...
export const MOUTH_BELOW_EYES = 0.079;
// ...unless its feet would then be within this much (m) of the floor: a full body stands on
// the floor at its own height. A bust or a head stays at our face's height.
const FEET_SNAP = 0.25;
// An avatar reaching this far below its face (m) has shoulders of its own: the stand-in torso
// goes.
const BODY_BELOW_FACE = 0.3;

// The turn (rad about +y) that makes the face look along +z, and the mouth's centre and the
// lowest point after it, in the avatar's units (glTF: metres, +y up).
export function faceFrame(placement) {
  const [fx, , fz] = placement.front;
  const yaw = -Math.atan2(fx, fz);
  const c = new Vector3().fromArray(placement.mouth_min).add(new Vector3().fromArray(placement.mouth_max)).multiplyScalar(0.5);
  c.applyAxisAngle(new Vector3(0, 1, 0), yaw);
  return { yaw, center: c, lowest: placement.min[1], hasBody: c.y - placement.min[1] > BODY_BELOW_FACE };
}

// The avatar root's height: its mouth at our mouth's height, or (with `floor`) its feet on the
// floor when they are nearly there already.
export function rootHeight(f, eyeHeight, floor = true) {
  const y = eyeHeight - MOUTH_BELOW_EYES - f.center.y;
  return floor && Math.abs(y + f.lowest) < FEET_SNAP ? -f.lowest : y;
}

// mesh index (glTF) -> three meshes drawing it (one per primitive, per node using the mesh).
function meshesByIndex(gltf) {
  const out = new Map();
  gltf.scene.traverse((o) => {
    const a = gltf.parser.associations.get(o);
    if (!o.isMesh || !o.morphTargetInfluences || !a || a.meshes === undefined) return;
    if (!out.has(a.meshes)) out.set(a.meshes, []);
    out.get(a.meshes).push(o);
  });
  return out;
}

// A function t (s) -> [{mesh, targets, values}] for a weights document; the arrays it returns
// are reused from call to call (no garbage per frame).
export function weightsSampler(doc) {
  if (doc.format !== 'lipsync.avatar-weights' || doc.version !== 1) throw new Error('not an avatar weights file');
  const { fps, frames } = doc;
  const tracks = doc.meshes.map((m) => ({
    mesh: m.mesh, targets: m.targets, n: m.targets.length,
    w: Float32Array.from(m.weights.flat()), values: new Float32Array(m.targets.length),
  }));
  return (t) => {
    const x = Math.min(Math.max(t * fps, 0), frames - 1);
    const k = Math.min(Math.floor(x), frames - 1);
    const k1 = Math.min(k + 1, frames - 1);
    const s = x - k;
    for (const tr of tracks) {
      for (let j = 0; j < tr.n; j++) tr.values[j] = (1 - s) * tr.w[k * tr.n + j] + s * tr.w[k1 * tr.n + j];
    }
    return tracks;
  };
}

// Places the avatar with its mouth where ours would be (x, z of `at`; `rootHeight`, `floor`
// false where there is none) and returns {root, meshes, byMesh, hasBody, faceCenter, pose, rest,
// faces}; at rest the avatar draws without its morph targets (`stillness.js`).
export function placeAvatar(scene, gltf, info, at, eyeHeight, { floor = true } = {}) {
  const root = gltf.scene;
  const f = faceFrame(info.placement);
  root.rotation.y = f.yaw;
  const y = rootHeight(f, eyeHeight, floor);
  root.position.set(at.x - f.center.x, y, at.z - f.center.z);
  scene.add(root);
  const byMesh = meshesByIndex(gltf);
  const meshes = [...byMesh.keys()].sort((a, b) => a - b).flatMap((k) => byMesh.get(k));
  const faces = morphSwitch(meshes);
  // Zero, not the file's default weights: the set's video draws the targets from zero too.
  const rest = () => {
    for (const m of meshes) m.morphTargetInfluences.fill(0);
    faces.still();
  };
  rest();
  return {
    root, meshes, byMesh, hasBody: f.hasBody, faces,
    faceCenter: new Vector3(at.x, y + f.center.y + MOUTH_BELOW_EYES, at.z), // at eye level, as ours
    pose(frame) {
      faces.live();
      for (const tr of frame) {
        for (const m of byMesh.get(tr.mesh) || []) {
          const inf = m.morphTargetInfluences;
          for (let j = 0; j < tr.n; j++) if (tr.targets[j] < inf.length) inf[tr.targets[j]] = tr.values[j];
        }
      }
    },
    rest,
  };
}
