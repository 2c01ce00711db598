// The emulated headset for the end-to-end tests: IWER's Quest 3 installed over Chromium's own
// (empty) navigator.xr, plus helpers to aim a controller and pull its trigger.
import { metaQuest3, XRDevice } from 'iwer';

const device = new XRDevice(metaQuest3);
device.installRuntime({ forceInstall: true });

// The rotation taking the controller's forward (-z) onto the unit vector d.
function lookQuat(d) {
  const [x, y, z] = d;
  const dot = -z;
  if (dot < -0.999999) return [0, 1, 0, 0];
  const q = [y, -x, 0, 1 + dot]; // cross((0,0,-1), d) and 1 + dot
  const n = Math.hypot(...q);
  return q.map((v) => v / n);
}

window.__xr = {
  device,
  // Point `hand`'s controller from `from` at `to`, both in reference-space coordinates (m).
  aim(hand, from, to) {
    const c = device.controllers[hand];
    const d = to.map((v, i) => v - from[i]);
    const n = Math.hypot(...d);
    c.position.set(...from);
    c.quaternion.set(...lookQuat(d.map((v) => v / n)));
  },
  trigger(hand, value) { device.controllers[hand].updateButtonValue('trigger', value); },
  // Aim the right controller at a world point and pull the trigger: one frame for three.js to
  // take up the pose, one for IWER to fire the select. The release is taken up by the next
  // frame, whoever waits for it.
  async selectAt(world) {
    const study = window.__study;
    this.aim('right', [0.15, 1.35, -0.15], study.toRig(world));
    await study.frames(1);
    this.trigger('right', 1);
    await study.frames(1);
    this.trigger('right', 0);
  },
  // The same at a panel widget (or the play button).
  async select(id) {
    const world = window.__study.target(id);
    if (!world) throw new Error(`${window.__study.state().unit}: no widget ${id}`);
    await this.selectAt(world);
  },
  head(position, yaw = 0) {
    device.position.set(...position);
    device.quaternion.set(0, Math.sin(yaw / 2), 0, Math.cos(yaw / 2));
  },
};
