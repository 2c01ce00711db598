// The study client's and the editor's head turn and gaze, in Node (no browser needed): loads a
// glb, poses it at each time from the clip (clipSampler + nodeTurner, as the client does) and
// from the glb's own animation (three's AnimationMixer, as an engine would), and prints each
// way's world matrices of the moving nodes as JSON for tests/test_rotations.py to compare with
// the renderer's.
// usage: node turns.mjs CHARACTER_WITH_ANIMATION.glb CLIP.json RIG.json T1,T2,...
import { readFileSync } from 'node:fs';
import { AnimationMixer } from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

import { clipSampler } from '../../study_app/web/shared/clip.js';
import { nodeTurner } from '../../study_app/web/shared/turns.js';

const [glbPath, clipPath, rigPath, timesArg] = process.argv.slice(2);
const data = readFileSync(glbPath);
const buffer = data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength);
const gltf = await new GLTFLoader().parseAsync(buffer, '');
const clip = JSON.parse(readFileSync(clipPath, 'utf8'));
const rig = JSON.parse(readFileSync(rigPath, 'utf8'));
const times = timesArg.split(',').map(Number);
const NODES = ['head', 'eye_l', 'eye_r', 'neck'];

const world = (root) => {
  root.updateMatrixWorld(true);
  return Object.fromEntries(NODES.map((n) => [n, root.getObjectByName(n).matrixWorld.toArray()]));
};

const sampler = clipSampler(clip, rig);
const turn = nodeTurner(gltf.scene, rig);
const client = times.map((t) => { const s = sampler(t); turn(s); return { t, sample: s, world: world(gltf.scene) }; });

const mixer = new AnimationMixer(gltf.scene);
const action = mixer.clipAction(gltf.animations[0]);
action.play();
const engine = times.map((t) => { mixer.setTime(t); return { t, world: world(gltf.scene) }; });
process.stdout.write(JSON.stringify({ client, engine }));
