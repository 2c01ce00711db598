// Head and controller poses at 10 Hz and the session's events, sent in batches once a second
// (and on leaving the page), each batch tagged with the unit on screen and a batch id made
// once: a batch that fails stays queued and is resent with the same id until the server has
// it, so a retry after a crash or a dropped answer is stored once. A batch that reports a
// playback is also kept in localStorage until the server has it: if the page closes before it
// is delivered, the reopened link sends it again (the server needs it to take the ratings).
import { Quaternion, Vector3 } from 'three';

import { ApiError, newId } from './api.js';

const POSE_HZ = 10;
const FLUSH_MS = 1000;
const MAX_QUEUED = 200; // batches kept while the server is unreachable (about three minutes)
const PENDING = 'lipsync-playback:'; // + the session token: playback batches not yet acknowledged
const PLAYBACK = new Set(['play', 'replay']);

function poseOf(obj) {
  const p = new Vector3();
  const q = new Quaternion();
  obj.matrixWorld.decompose(p, q, new Vector3());
  return [...p.toArray(), q.x, q.y, q.z, q.w].map((v) => Math.round(v * 1e4) / 1e4);
}

export class Telemetry {
  constructor(api) {
    this.api = api;
    this.unit = null;
    this.poses = [];
    this.events = [];
    this.key = PENDING + api.token;
    this.queue = this.restored(); // [{path, body, playback}] not yet acknowledged, oldest first
    this.sealed = this.queue.length; // batches made so far (the restored ones first)
    this.sent = 0; // of those, acknowledged (or dropped): the queue holds the rest
    this.sending = null;
    this.lastPose = -Infinity;
    this.timer = setInterval(() => this.flush().catch(() => {}), FLUSH_MS);
    const leave = () => this.leave();
    window.addEventListener('pagehide', leave);
    document.addEventListener('visibilitychange', () => {
      this.log('visibility', { state: document.visibilityState });
      if (document.visibilityState === 'hidden') leave();
    });
  }

  now() { return performance.now() / 1000; }

  restored() {
    try {
      const kept = JSON.parse(localStorage.getItem(this.key) || '[]');
      return Array.isArray(kept) ? kept.filter((b) => b && b.path && b.body) : [];
    } catch { return []; }
  }

  // The playback batches still queued, kept where a reopened page finds them.
  persist() {
    const keep = this.queue.filter((b) => b.playback);
    try {
      if (keep.length) localStorage.setItem(this.key, JSON.stringify(keep));
      else localStorage.removeItem(this.key);
    } catch { /* storage full or denied: the in-memory queue still resends while the page lives */ }
  }

  setUnit(unit) {
    this.seal();
    this.unit = unit;
  }

  log(kind, data = {}) {
    if (!this.unit) return;
    this.events.push({ kind, t: this.now(), data });
    if (PLAYBACK.has(kind)) this.seal(); // stored (and kept) at once, not at the next flush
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

  // What was gathered becomes batches with their ids (from now on they are resent as they are).
  seal() {
    if (!this.unit) return;
    const add = (path, items) => {
      const playback = items.some((e) => PLAYBACK.has(e.kind));
      this.queue.push({ path, body: { batch_id: newId(), unit: this.unit, items }, playback });
      this.sealed += 1;
      if (playback) this.persist();
    };
    if (this.poses.length) add('/api/session/poses', this.poses.splice(0));
    if (this.events.length) add('/api/session/events', this.events.splice(0));
    // Offline for minutes: the oldest poses go first (counted as sent: nobody waits for them).
    while (this.queue.length > MAX_QUEUED) {
      const i = this.queue.findIndex((b) => b.path.endsWith('/poses'));
      this.queue.splice(i < 0 ? 0 : i, 1);
      this.sent += 1;
    }
  }

  // Sends the batches queued so far, oldest first; resolves when the server has them all,
  // rejects (keeping them queued) if one cannot be delivered. Batches sealed later are not
  // waited for: on a slow link a flush must not chase the poses that keep coming.
  flush() {
    this.seal();
    return this.until(this.sealed);
  }

  async until(target) {
    while (this.sent < target && this.queue.length) {
      this.sending ||= this.sendFirst().finally(() => { this.sending = null; });
      await this.sending;
    }
  }

  async sendFirst() {
    const b = this.queue[0];
    try {
      await this.api.batch(b.path, b.body);
    } catch (e) {
      // A 4xx is the server's final word on that batch (resending cannot change it).
      if (!(e instanceof ApiError && e.status >= 400 && e.status < 500)) throw e;
      console.warn(`telemetry batch refused: ${e.message}`);
    }
    this.queue.shift();
    this.sent += 1;
    if (b.playback) this.persist();
  }

  // The page is closing or hidden: send what is queued with keepalive. The batches stay
  // queued: if the page lives on, they go again with the same ids (stored once).
  leave() {
    this.seal();
    for (const b of this.queue) this.api.beacon(b.path, b.body);
  }
}
