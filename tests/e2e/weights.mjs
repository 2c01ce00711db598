// Morph weights of a clip at given times, the two ways a browser or an engine gets them: the
// study client's clipSampler on the clip and rig table, and three's AnimationMixer playing the
// glb's own animation (its CUBICSPLINE keys). Prints {"client": [...], "engine": [...]}: per
// time, target name -> weight, for tests/test_human.py to compare with lipsync_core.rig.
// usage: node weights.mjs CHARACTER_WITH_ANIMATION.glb CLIP.json RIG.json T1,T2,...
import { readFileSync } from 'node:fs';
import { AnimationMixer } from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

import { clipSampler } from '../../study_app/web/shared/clip.js';

const [glbPath, clipPath, rigPath, timesArg] = process.argv.slice(2);
const data = readFileSync(glbPath);
const gltf = await new GLTFLoader().parseAsync(data.buffer.slice(data.byteOffset, data.byteOffset + data.byteLength), '');
const sample = clipSampler(JSON.parse(readFileSync(clipPath, 'utf8')), JSON.parse(readFileSync(rigPath, 'utf8')));
const times = timesArg.split(',').map(Number);

let face = null;
gltf.scene.traverse((o) => { if (!face && o.morphTargetDictionary && o.name.startsWith('head')) face = o; });
const mixer = new AnimationMixer(gltf.scene);
mixer.clipAction(gltf.animations[0]).play();
const out = { client: [], engine: [] };
for (const t of times) {
  out.client.push(sample(t));
  mixer.setTime(t);
  const w = {};
  for (const [name, i] of Object.entries(face.morphTargetDictionary)) w[name] = face.morphTargetInfluences[i];
  out.engine.push(w);
}
process.stdout.write(JSON.stringify(out));
