// Head and controller poses at 10 Hz and the session's events, sent in batches once a second
// (and on leaving the page), each batch tagged with the unit on screen.
import * as THREE from 'three';

const POSE_HZ = 10;
const FLUSH_MS = 1000;

function poseOf(obj) {
  const p = new THREE.Vector3();
  const q = new THREE.Quaternion();
  obj.matrixWorld.decompose(p, q, new THREE.Vector3());
  return [...p.toArray(), q.x, q.y, q.z, q.w].map((v) => Math.round(v * 1e4) / 1e4);
}

export class Telemetry {
  constructor(api) {
    this.api = api;
    this.unit = null;
    this.poses = [];
    this.events = [];
    this.lastPose = -Infinity;
    this.timer = setInterval(() => this.flush(), FLUSH_MS);
    const leave = () => this.flush(true);
    window.addEventListener('pagehide', leave);
    document.addEventListener('visibilitychange', () => {
      this.log('visibility', { state: document.visibilityState });
      if (document.visibilityState === 'hidden') leave();
    });
  }

  now() { return performance.now() / 1000; }

  setUnit(unit) {
    this.flush();
    this.unit = unit;
  }

  log(kind, data = {}) {
    if (this.unit) this.events.push({ kind, t: this.now(), data });
  }

  // Called every frame; samples at POSE_HZ. `head` is the viewer (the XR camera in VR).
  sample(head, grips, sources) {
    const t = this.now();
    if (!this.unit || t - this.lastPose < 1 / POSE_HZ) return;
    this.lastPose = t;
    const hands = { left: null, right: null };
    grips.forEach((g, i) => {
      const side = sources[i]?.handedness;
      if (side && side in hands && g.visible) hands[side] = poseOf(g);
    });
    this.poses.push({ t: Math.round(t * 1000) / 1000, head: poseOf(head), left: hands.left, right: hands.right });
  }

  flush(keepalive = false) {
    if (!this.unit) return;
    if (this.poses.length) {
      this.api.post('/api/session/poses', { unit: this.unit, items: this.poses.splice(0) }, keepalive);
    }
    if (this.events.length) {
      this.api.post('/api/session/events', { unit: this.unit, items: this.events.splice(0) }, keepalive);
    }
  }
}
