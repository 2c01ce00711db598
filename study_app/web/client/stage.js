// The scene: a plain room, the character at standing eye height, the play button on a stand,
// the panel, and the participant's rig (camera and controllers move together on teleport).
import {
  BackSide,
  BoxGeometry,
  CanvasTexture,
  CircleGeometry,
  Color,
  CylinderGeometry,
  DirectionalLight,
  Float32BufferAttribute,
  Group,
  HemisphereLight,
  Mesh,
  MeshBasicMaterial,
  MeshLambertMaterial,
  PerspectiveCamera,
  PlaneGeometry,
  RepeatWrapping,
  SRGBColorSpace,
  Scene,
  Vector3,
  WebGLRenderer,
} from 'three';
import { mergeGeometries } from 'three/addons/utils/BufferGeometryUtils.js';

import { placeAvatar } from '../shared/avatar.js';
import { morphSwitch } from '../shared/stillness.js';
import { nodeTurner } from '../shared/turns.js';

export const EYE_HEIGHT = 1.6; // m, the character's eye line
export const ROOM = { width: 6, depth: 6, height: 3 }; // m
export const CHARACTER_AT = new Vector3(-0.42, 0, -1.15); // feet; faces +z, the participant
export const PANEL_AT = new Vector3(0.32, 1.45, -1.05);
export const PANEL_SIZE = 0.85; // m, square
export const PLAY_AT = new Vector3(-0.26, 1.25, -0.9); // the Play disc's centre
// Where the desktop camera stands and looks: the face and the panel both in view, the face as
// large as that allows (about 260 px tall in a 1280x800 window, the statements about 17 px;
// measured by tests/e2e/desktop.mjs), the Play button below between them. Turned 20 degrees
// towards the panel.
export const DESKTOP_VIEW = { at: new Vector3(-0.28, 1.55, -0.26), yaw: -0.349, pitch: -0.07 };
export const DESKTOP_ASPECT = 1.6; // the window shape DESKTOP_VIEW is framed for (1280x800)
export const DESKTOP_DEPTH = 0.9; // m from the desktop camera to the face and panel, roughly
// The face close-up (key F): near enough that the panel beside the character is out of frame.
export const CLOSE_UP_DISTANCE = 0.38; // m

function floorTexture() {
  const c = document.createElement('canvas');
  c.width = c.height = 256;
  const g = c.getContext('2d');
  g.fillStyle = '#8a8276';
  g.fillRect(0, 0, 256, 256);
  g.strokeStyle = '#7a7368';
  g.lineWidth = 4;
  g.strokeRect(0, 0, 256, 256);
  const t = new CanvasTexture(c);
  t.wrapS = t.wrapT = RepeatWrapping;
  t.repeat.set(ROOM.width * 2, ROOM.depth * 2);
  t.colorSpace = SRGBColorSpace;
  return t;
}

// Idle: a blue disc with a play triangle. Playing: grey, with a sound-wave mark and "Playing",
// so the participant sees that the press took.
function playButtonTexture(label, playing = false) {
  const c = document.createElement('canvas');
  c.width = c.height = 256;
  const g = c.getContext('2d');
  g.fillStyle = playing ? '#6b7280' : '#1f6feb';
  g.beginPath();
  g.arc(128, 128, 124, 0, 2 * Math.PI);
  g.fill();
  g.fillStyle = '#fff';
  g.beginPath();
  if (playing) {
    for (const [x, h] of [[84, 50], [116, 90], [148, 70], [180, 40]]) g.rect(x - 10, 128 - h / 2 - 10, 20, h);
  } else {
    g.moveTo(96, 64); g.lineTo(192, 128); g.lineTo(96, 192); g.closePath();
  }
  g.fill();
  g.font = '600 30px system-ui, "DejaVu Sans", sans-serif';
  g.textAlign = 'center';
  g.fillText(label, 128, 236);
  const t = new CanvasTexture(c);
  t.colorSpace = SRGBColorSpace;
  return t;
}

export function buildStage(canvasParent) {
  const renderer = new WebGLRenderer({ antialias: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio, 2));
  renderer.setSize(window.innerWidth, window.innerHeight);
  renderer.outputColorSpace = SRGBColorSpace;
  renderer.xr.enabled = true;
  renderer.xr.setReferenceSpaceType('local-floor');
  canvasParent.appendChild(renderer.domElement);

  const scene = new Scene();
  scene.background = new Color('#cfd6dc');

  // Room: floor, and walls/ceiling as one inward-facing box (one draw call).
  const floor = new Mesh(
    new PlaneGeometry(ROOM.width, ROOM.depth),
    new MeshLambertMaterial({ map: floorTexture() }),
  );
  floor.rotation.x = -Math.PI / 2;
  floor.name = 'floor';
  scene.add(floor);
  const walls = new Mesh(
    new BoxGeometry(ROOM.width, ROOM.height, ROOM.depth),
    new MeshLambertMaterial({ color: '#e8e2d6', side: BackSide }),
  );
  walls.position.y = ROOM.height / 2 + 0.001;
  scene.add(walls);

  // Three-point lighting on the face: key from front left, fill from front right, rim behind.
  scene.add(new HemisphereLight('#ffffff', '#8a8276', 0.9));
  const key = new DirectionalLight('#fff4e8', 2.0);
  key.position.set(-1.5, 2.6, 1.0);
  key.target.position.copy(CHARACTER_AT).setY(EYE_HEIGHT);
  const fill = new DirectionalLight('#e8f0ff', 0.8);
  fill.position.set(1.8, 1.8, 0.8);
  fill.target.position.copy(key.target.position);
  const rim = new DirectionalLight('#ffffff', 1.2);
  rim.position.set(0.3, 2.4, -3.0);
  rim.target.position.copy(key.target.position);
  scene.add(key, key.target, fill, fill.target, rim, rim.target);

  // A simple body under the head, so the character stands in the room: torso and neck in one
  // geometry with vertex colours (one draw call).
  const torso = new CylinderGeometry(0.17, 0.13, 0.62, 24).scale(1, 1, 0.6).translate(0, EYE_HEIGHT - 0.48, 0);
  const neck = new CylinderGeometry(0.045, 0.05, 0.14, 16).translate(0, EYE_HEIGHT - 0.16, 0);
  const paint = (g, hex) => {
    const c = new Color(hex);
    g.setAttribute('color', new Float32BufferAttribute(Array.from({ length: g.attributes.position.count }, () => [c.r, c.g, c.b]).flat(), 3));
    return g;
  };
  const body = new Mesh(
    mergeGeometries([paint(torso, '#4a5a6a'), paint(neck, '#c99a82')]),
    new MeshLambertMaterial({ vertexColors: true }),
  );
  body.position.copy(CHARACTER_AT);
  scene.add(body);

  // The play button, on a stand in front of the gap between the character and the panel (not
  // in front of the body), at chest height; far enough left that, seen from the desktop view or
  // a standing participant, it covers no corner of the panel (tests/e2e/layout.mjs measures it).
  const stand = new Mesh(new CylinderGeometry(0.02, 0.05, 1.2, 12), new MeshLambertMaterial({ color: '#555' }));
  stand.position.set(PLAY_AT.x, 0.6, PLAY_AT.z - 0.02);
  scene.add(stand);
  const looks = { idle: playButtonTexture('Play'), playing: playButtonTexture('Playing', true) };
  const play = new Mesh(
    new CircleGeometry(0.065, 40),
    new MeshBasicMaterial({ map: looks.idle, transparent: true, toneMapped: false }),
  );
  play.name = 'play';
  play.position.copy(PLAY_AT);
  play.lookAt(new Vector3(0, 1.5, 0));
  scene.add(play);

  const camera = new PerspectiveCamera(55, window.innerWidth / window.innerHeight, 0.05, 50);
  const rig = new Group();
  rig.name = 'rig';
  rig.add(camera);
  scene.add(rig);

  window.addEventListener('resize', () => {
    camera.aspect = window.innerWidth / window.innerHeight;
    camera.updateProjectionMatrix();
    renderer.setSize(window.innerWidth, window.innerHeight);
  });

  // The stand goes with the button: between trials no post stands in front of the character.
  const setPlayVisible = (v) => { play.visible = v; stand.visible = v; };
  const showPlaying = (on) => {
    const map = on ? looks.playing : looks.idle;
    if (play.material.map !== map) { play.material.map = map; play.material.needsUpdate = true; }
  };
  const playLook = () => (play.material.map === looks.playing ? 'playing' : 'idle');
  return { renderer, scene, camera, rig, floor, body, play, stand, setPlayVisible, showPlaying, playLook };
}

// Places the panel beside the character, turned towards where the participant stands.
export function placePanel(scene, panel) {
  panel.mesh.position.copy(PANEL_AT);
  panel.mesh.lookAt(new Vector3(0, PANEL_AT.y, 0.1));
  scene.add(panel.mesh);
}

// Our head (`lipsync character`): at eye height over the body, facing the participant.
// pose({name: weight}) sets its morph targets by the names the rig uses (a clip's sample), and
// an expressive clip's head turn and gaze (`turns.js`); rest() zeroes them and draws the face
// without its morph targets until the next pose (`stillness.js`).
export function placeCharacter(scene, gltf, rig) {
  const root = gltf.scene;
  root.position.copy(CHARACTER_AT).setY(EYE_HEIGHT - 0.028); // the glb's eyes sit 28 mm over its origin
  scene.add(root);
  const meshes = [];
  root.traverse((o) => { if (o.isMesh && o.morphTargetDictionary) meshes.push(o); });
  const turn = nodeTurner(root, rig);
  const faces = morphSwitch(meshes);
  const pose = (weights) => {
    faces.live();
    for (const m of meshes) {
      const dict = m.morphTargetDictionary;
      const inf = m.morphTargetInfluences;
      for (const name in dict) inf[dict[name]] = weights[name] || 0;
    }
    turn(weights);
  };
  const eyes = root.position.clone().add(new Vector3().fromArray(rig.eyes || [0, 0.028, 0.066]));
  const rest = () => { pose({}); faces.still(); };
  return { root, meshes, faceCenter: CHARACTER_AT.clone().setY(EYE_HEIGHT), eyes, pose, rest, faces };
}

// The set's character: our head, or the user's avatar (`avatar.js`; its own body replaces
// the stand-in torso).
export function placeSetCharacter(stage, gltf, info, rig) {
  if (info.kind !== 'avatar') return placeCharacter(stage.scene, gltf, rig);
  const c = placeAvatar(stage.scene, gltf, info, CHARACTER_AT, EYE_HEIGHT);
  stage.body.visible = !c.hasBody;
  return c;
}
