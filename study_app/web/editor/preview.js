// The 3D preview: the character's face framed close, posed every frame from the clip at the
// audio's current time.
import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

export async function makePreview(canvas, url) {
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true });
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  const scene = new THREE.Scene();
  scene.background = new THREE.Color('#2b2d33');
  const camera = new THREE.PerspectiveCamera(24, canvas.width / canvas.height, 0.05, 10);
  camera.position.set(0.1, -0.01, 0.6);
  camera.lookAt(0, -0.03, 0.03);
  scene.add(new THREE.HemisphereLight('#ffffff', '#444444', 1.0));
  const key = new THREE.DirectionalLight('#fff4e8', 2.2);
  key.position.set(0.6, 0.4, 1.0);
  const rim = new THREE.DirectionalLight('#ffffff', 1.0);
  rim.position.set(-0.4, 0.5, -1.0);
  scene.add(key, rim);
  const gltf = await new GLTFLoader().loadAsync(url);
  scene.add(gltf.scene);
  const meshes = [];
  gltf.scene.traverse((o) => { if (o.isMesh && o.morphTargetDictionary) meshes.push(o); });
  return {
    setWeights(weights) {
      for (const m of meshes) for (const name in m.morphTargetDictionary) m.morphTargetInfluences[m.morphTargetDictionary[name]] = weights[name] || 0;
    },
    render() { renderer.render(scene, camera); },
    influences() { return meshes[0].morphTargetInfluences.slice(); },
  };
}
