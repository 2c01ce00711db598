// The 3D preview: the character's face framed close, posed every frame at the audio's current
// time: our head from the clip's blendshapes (and an expressive clip's head turn and gaze), a
// user's avatar from the weights the server retargeted (the study client's `avatar.js`, so it
// stands as it would in the study).
import {
  Color,
  DirectionalLight,
  HemisphereLight,
  PerspectiveCamera,
  SRGBColorSpace,
  Scene,
  Vector3,
  WebGLRenderer,
} from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

import { placeAvatar } from '../shared/avatar.js';
import { nodeTurner } from '../shared/turns.js';

export async function makePreview(canvas, url, info = { kind: 'head' }, rig = {}) {
  const renderer = new WebGLRenderer({ canvas, antialias: true });
  renderer.outputColorSpace = SRGBColorSpace;
  const scene = new Scene();
  scene.background = new Color('#2b2d33');
  const camera = new PerspectiveCamera(24, canvas.width / canvas.height, 0.05, 10);
  camera.position.set(0.1, -0.01, 0.6);
  camera.lookAt(0, -0.03, 0.03);
  scene.add(new HemisphereLight('#ffffff', '#444444', 1.0));
  const key = new DirectionalLight('#fff4e8', 2.2);
  key.position.set(0.6, 0.4, 1.0);
  const rim = new DirectionalLight('#ffffff', 1.0);
  rim.position.set(-0.4, 0.5, -1.0);
  scene.add(key, rim);
  const gltf = await new GLTFLoader().loadAsync(url);
  if (info.kind === 'avatar') {
    // The mouth where our head's is (its eyes 28 mm over the origin), so the camera above
    // frames it; a mouth larger or smaller than ours (80 mm tall) moves the camera back or in.
    const face = placeAvatar(scene, gltf, info, new Vector3(0, 0, 0), 0.028, { floor: false });
    const height = info.placement.mouth_max[1] - info.placement.mouth_min[1];
    camera.position.multiplyScalar(Math.max(0.5, height / 0.08));
    camera.lookAt(0, -0.03, 0.03);
    return {
      pose: (frame) => face.pose(frame),
      render() { renderer.render(scene, camera); },
      influences() { return face.meshes[0].morphTargetInfluences.slice(); },
    };
  }
  scene.add(gltf.scene);
  const meshes = [];
  gltf.scene.traverse((o) => { if (o.isMesh && o.morphTargetDictionary) meshes.push(o); });
  const turn = nodeTurner(gltf.scene, rig); // an expressive clip's head turn and gaze
  return {
    pose(weights) {
      for (const m of meshes) for (const name in m.morphTargetDictionary) m.morphTargetInfluences[m.morphTargetDictionary[name]] = weights[name] || 0;
      turn(weights);
    },
    render() { renderer.render(scene, camera); },
    influences() { return meshes[0].morphTargetInfluences.slice(); },
    // the turning nodes' rotations (x, y, z, w), for the tests
    turns() {
      return Object.fromEntries(['head', 'eye_l', 'eye_r'].map((n) => [n, gltf.scene.getObjectByName(n)?.quaternion.toArray() ?? null]));
    },
  };
}
