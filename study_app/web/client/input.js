// Pointing and moving: the mouse (desktop) and controller rays (VR) hit the panel, the play
// button or the floor; a select on the floor teleports. WASD + drag-to-look on the desktop,
// snap turn on a thumbstick in VR.
import {
  BoxGeometry,
  BufferGeometry,
  Line,
  LineBasicMaterial,
  Mesh,
  MeshLambertMaterial,
  Raycaster,
  Vector2,
  Vector3,
} from 'three';

import { CLOSE_UP_DISTANCE, DESKTOP_ASPECT, DESKTOP_DEPTH, ROOM } from './stage.js';

const DRAG_PX = 5;
const WALK_SPEED = 1.2; // m/s
const SNAP_TURN = Math.PI / 6;

export class Input {
  constructor({ renderer, scene, camera, rig, floor, play, panel }, onAction) {
    Object.assign(this, { renderer, scene, camera, rig, floor, play, panel, onAction });
    this.raycaster = new Raycaster();
    this.keys = new Set();
    this.yaw = 0;
    this.pitch = 0;
    this.controllers = [];
    this.grips = [];
    this.hoverSource = null;
    this.setupMouse();
    this.setupControllers();
  }

  // The desktop camera at a standing eye point; `f` toggles a close-up of the face. A window
  // narrower than the view was framed for steps the camera back along its line of sight, so
  // the face and the whole panel stay in frame; a resize re-frames unless the participant has
  // walked off.
  home(view) {
    this.homeView = view;
    const back = DESKTOP_DEPTH * Math.max(0, DESKTOP_ASPECT / this.camera.aspect - 1);
    this.rig.position.set(view.at.x + Math.sin(view.yaw) * back, 0, view.at.z + Math.cos(view.yaw) * back);
    this.camera.position.set(0, view.at.y, 0);
    this.yaw = view.yaw;
    this.pitch = view.pitch;
    this.homeSpot = this.rig.position.clone();
  }

  reframe() {
    const atHome = this.homeSpot && this.rig.position.distanceTo(this.homeSpot) < 1e-6;
    if (atHome && !this.renderer.xr.isPresenting) this.home(this.homeView);
  }

  closeUp(face) {
    const spot = new Vector3(face.x, 0, face.z + CLOSE_UP_DISTANCE);
    if (this.rig.position.distanceTo(spot) < 0.05) { this.home(this.homeView); return; }
    this.rig.position.copy(spot);
    this.camera.position.set(0, face.y, 0);
    this.yaw = 0;
    this.pitch = 0;
  }

  targets() { return [this.panel.mesh, this.play, this.floor]; }

  // The first thing along a ray: {kind: 'widget'|'play'|'floor'|null, id, point, distance}.
  cast(origin, direction) {
    this.raycaster.set(origin, direction);
    const hit = this.raycaster.intersectObjects(this.targets(), false)[0];
    if (!hit) return { kind: null };
    if (hit.object === this.panel.mesh) {
      const w = this.panel.widgetAt(hit.uv);
      return { kind: w ? 'widget' : 'panel', id: w?.id, point: hit.point, distance: hit.distance };
    }
    if (hit.object === this.play) return { kind: 'play', point: hit.point, distance: hit.distance };
    return { kind: 'floor', point: hit.point, distance: hit.distance };
  }

  // --- desktop ----------------------------------------------------------------------------
  setupMouse() {
    const el = this.renderer.domElement;
    const ndc = new Vector2();
    const castMouse = (e) => {
      const r = el.getBoundingClientRect();
      ndc.set(((e.clientX - r.left) / r.width) * 2 - 1, -((e.clientY - r.top) / r.height) * 2 + 1);
      this.raycaster.setFromCamera(ndc, this.camera);
      return this.cast(this.raycaster.ray.origin.clone(), this.raycaster.ray.direction.clone());
    };
    let down = null;
    el.addEventListener('pointerdown', (e) => { down = { x: e.clientX, y: e.clientY, moved: false }; });
    el.addEventListener('pointermove', (e) => {
      if (this.renderer.xr.isPresenting) return;
      if (down && (e.buttons & 1)) {
        const dx = e.clientX - down.x;
        const dy = e.clientY - down.y;
        if (down.moved || Math.hypot(dx, dy) > DRAG_PX) {
          down.moved = true;
          this.yaw -= e.movementX * 0.004;
          this.pitch = Math.max(-1.2, Math.min(1.2, this.pitch - e.movementY * 0.004));
        }
      }
      const h = castMouse(e);
      this.panel.setHover(h.kind === 'widget' ? h.id : null);
      el.style.cursor = h.kind === 'widget' || h.kind === 'play' ? 'pointer' : 'default';
    });
    el.addEventListener('pointerup', (e) => {
      if (down && !down.moved) {
        const h = castMouse(e);
        if (h.kind === 'widget' || h.kind === 'play') this.onAction(h, 'mouse');
      }
      down = null;
    });
    window.addEventListener('keydown', (e) => { if ('wasd'.includes(e.key.toLowerCase())) this.keys.add(e.key.toLowerCase()); });
    window.addEventListener('keyup', (e) => this.keys.delete(e.key.toLowerCase()));
    window.addEventListener('blur', () => this.keys.clear());
  }

  // --- VR ----------------------------------------------------------------------------------
  setupControllers() {
    const lineGeo = new BufferGeometry().setFromPoints([new Vector3(0, 0, 0), new Vector3(0, 0, -1)]);
    const gripGeo = new BoxGeometry(0.03, 0.025, 0.1);
    const gripMat = new MeshLambertMaterial({ color: '#333' });
    for (let i = 0; i < 2; i++) {
      const c = this.renderer.xr.getController(i);
      const line = new Line(lineGeo, new LineBasicMaterial({ color: '#1f6feb' }));
      line.name = 'ray';
      line.scale.z = 3;
      c.add(line);
      c.userData.line = line;
      c.addEventListener('connected', (e) => { c.userData.source = e.data; c.visible = e.data.targetRayMode !== 'gaze'; });
      c.addEventListener('disconnected', () => { c.userData.source = null; });
      c.addEventListener('select', () => this.selectFrom(c));
      this.rig.add(c);
      this.controllers.push(c);
      const g = this.renderer.xr.getControllerGrip(i);
      g.add(new Mesh(gripGeo, gripMat)); // a simple model of our own, nothing from a CDN
      this.rig.add(g);
      this.grips.push(g);
    }
  }

  rayOf(c) {
    const origin = new Vector3().setFromMatrixPosition(c.matrixWorld);
    const direction = new Vector3(0, 0, -1).transformDirection(c.matrixWorld);
    return [origin, direction];
  }

  selectFrom(c) {
    const h = this.cast(...this.rayOf(c));
    if (h.kind === 'floor') this.teleport(h.point);
    else if (h.kind === 'widget' || h.kind === 'play') this.onAction(h, c.userData.source?.handedness || 'controller');
  }

  // Moves the rig so the viewer's head lands over `point` (room-scale offset kept).
  teleport(point) {
    const head = new Vector3();
    this.camera.getWorldPosition(head); // three keeps the user camera on the XR pose
    const lim = (v, half) => Math.max(-half + 0.3, Math.min(half - 0.3, v));
    this.rig.position.x += lim(point.x, ROOM.width / 2) - head.x;
    this.rig.position.z += lim(point.z, ROOM.depth / 2) - head.z;
    this.onAction({ kind: 'teleport', point: [point.x, point.z] }, 'controller');
  }

  // --- per frame ---------------------------------------------------------------------------
  update(dt) {
    if (this.renderer.xr.isPresenting) {
      let hover = null;
      for (const c of this.controllers) {
        if (!c.userData.source) continue;
        const h = this.cast(...this.rayOf(c));
        c.userData.line.scale.z = h.kind ? h.distance : 3;
        if (h.kind === 'widget') hover = h.id;
        this.snapTurn(c);
      }
      this.panel.setHover(hover);
      return;
    }
    // Desktop: mouse look and WASD on the horizontal plane, inside the room.
    this.camera.rotation.set(this.pitch, this.yaw, 0, 'YXZ');
    const f = (this.keys.has('w') ? 1 : 0) - (this.keys.has('s') ? 1 : 0);
    const s = (this.keys.has('d') ? 1 : 0) - (this.keys.has('a') ? 1 : 0);
    if (f || s) {
      const step = WALK_SPEED * dt;
      const sin = Math.sin(this.yaw);
      const cos = Math.cos(this.yaw);
      const p = this.rig.position;
      p.x = Math.max(-ROOM.width / 2 + 0.3, Math.min(ROOM.width / 2 - 0.3, p.x + (-sin * f + cos * s) * step));
      p.z = Math.max(-ROOM.depth / 2 + 0.3, Math.min(ROOM.depth / 2 - 0.3, p.z + (-cos * f - sin * s) * step));
    }
  }

  snapTurn(c) {
    const axes = c.userData.source?.gamepad?.axes;
    if (!axes || axes.length < 4) return;
    const x = axes[2];
    if (Math.abs(x) > 0.7 && !c.userData.turned) {
      c.userData.turned = true;
      const head = new Vector3();
      this.camera.getWorldPosition(head); // three keeps the user camera on the XR pose
      const a = x > 0 ? -SNAP_TURN : SNAP_TURN;
      // Turn about the head, not the rig origin, so the world does not swing past.
      this.rig.position.sub(head).applyAxisAngle(new Vector3(0, 1, 0), a).add(head);
      this.rig.rotation.y += a;
    } else if (Math.abs(x) < 0.3) c.userData.turned = false;
  }
}
