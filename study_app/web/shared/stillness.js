// A face at rest draws without its morph targets. three.js's vertex shader walks every morph
// target of a mesh for every vertex, each frame, even when all weights are zero; between
// phrases (most of a session: reading, answering) the face is at rest, so that work is spent
// for nothing, on a headset's GPU as on a software renderer (on SwiftShader it was about 40% of
// a VR frame with our 23-target head). Each mesh gets a twin geometry that shares its buffers
// (no second upload) but has no morph attributes; `still()` draws the twins, `live()` the
// originals.
import { BufferGeometry } from 'three';

function twin(geometry) {
  const g = new BufferGeometry();
  g.setIndex(geometry.index);
  for (const [name, attribute] of Object.entries(geometry.attributes)) g.setAttribute(name, attribute);
  for (const { start, count, materialIndex } of geometry.groups) g.addGroup(start, count, materialIndex);
  g.drawRange = { ...geometry.drawRange };
  if (!geometry.boundingSphere) geometry.computeBoundingSphere();
  g.boundingSphere = geometry.boundingSphere.clone();
  if (geometry.boundingBox) g.boundingBox = geometry.boundingBox.clone();
  return g;
}

// {live(), still(), isStill()} for `meshes` (three.js meshes; those without morph targets are
// left alone). The weights (morphTargetInfluences) stay on each mesh either way.
export function morphSwitch(meshes) {
  const pairs = meshes
    .filter((m) => m.geometry.morphAttributes.position || m.geometry.morphAttributes.normal)
    .map((m) => ({ mesh: m, morphing: m.geometry, plain: twin(m.geometry) }));
  let still = false;
  return {
    live() {
      if (!still) return;
      for (const p of pairs) p.mesh.geometry = p.morphing;
      still = false;
    },
    still() {
      if (still) return;
      for (const p of pairs) p.mesh.geometry = p.plain;
      still = true;
    },
    isStill: () => still,
  };
}
