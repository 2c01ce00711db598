// The end-to-end tests' window onto the study client (`window.__study`): state, geometry on
// screen, frame stepping. Only the tests' page (test.html, made by build.mjs from index.html)
// loads it, before client.js, whose main.js hands it the client in a `study-client` event; the
// participant's page (index.html) never carries it.
import { Vector3 } from 'three';

function expose(client) {
  window.__study = {
    get frame() { return client.frame; },
    get ready() { return Boolean(client.view); },
    // ms from the page's request for the character to the first frame that draws it
    firstFrameMs: () => (client.timing?.firstFrame != null ? client.timing.firstFrame - client.timing.asked : null),
    state: () => ({
      unit: client.view?.unit.unit ?? null,
      kind: client.view?.unit.kind ?? null,
      page: client.view?.draft.page ?? 0,
      pages: client.view?.pages ?? 1,
      busy: client.view?.busy ?? false,
      message: client.view?.message ?? '',
      plays: client.view?.draft.plays ?? 0,
      playing: client.playback.playing,
      mode: client.mode(),
      status: document.getElementById('status').textContent,
      playLook: client.stage.playLook(),
      standVisible: client.stage.stand.visible,
      rows: client.view?.rows().map((r) => ({ id: r.id, n: r.n, value: r.value ?? null, kind: r.kind || 'options' })) ?? [],
      mouth: client.character ? client.character.meshes[0].morphTargetInfluences.slice() : [],
      faceStill: client.character?.faces.isStill() ?? null, // drawn without its morph targets
      character: client.characterInfo?.kind ?? null,
      standIn: client.stage.body.visible, // our stand-in torso under the character
      head: client.stage.camera.getWorldPosition(new Vector3()).toArray(),
    }),
    // World point -> the rig's (the XR reference space's) coordinates, and -> page pixels.
    toRig: (p) => client.stage.rig.worldToLocal(new Vector3(...p)).toArray(),
    project: (p) => {
      const v = new Vector3(...p).project(client.stage.camera);
      const r = client.stage.renderer.domElement.getBoundingClientRect();
      return [r.left + ((v.x + 1) / 2) * r.width, r.top + ((1 - v.y) / 2) * r.height];
    },
    // Resolves after `n` more frames (XR frames in VR): tests step time by frames, not sleeps.
    frames: (n = 1) => new Promise((resolve) => {
      client.waiters.push({ frame: client.frame + n, resolve });
      client.waiters.sort((a, b) => a.frame - b.frame);
    }),
    play: () => client.play('console'),
    // A widget's (or 'play') world position on the current panel, or null.
    target: (id) => (id === 'play' ? client.stage.play.getWorldPosition(new Vector3()).toArray()
      : client.panel.targets().find((w) => w.id === id)?.position ?? null),
    // The screen box [x0, y0, x1, y1] (px) of 'face' (the skin's vertices, rest pose: our head's
    // skin meshes, head and neck; an avatar's first mesh) or 'panel' (its four corners).
    box: (what) => {
      const pts = [];
      if (what === 'play') { // the Play disc's rim
        const disc = client.stage.play;
        disc.updateWorldMatrix(true, false);
        const pos = disc.geometry.attributes.position;
        for (let i = 0; i < pos.count; i++) pts.push(new Vector3().fromBufferAttribute(pos, i).applyMatrix4(disc.matrixWorld));
      } else if (what === 'panel') {
        const { width, height } = client.panel.mesh.geometry.parameters;
        client.panel.mesh.updateWorldMatrix(true, false);
        for (const x of [-width / 2, width / 2]) {
          for (const y of [-height / 2, height / 2]) pts.push(new Vector3(x, y, 0).applyMatrix4(client.panel.mesh.matrixWorld));
        }
      } else {
        const skin = [];
        client.character.root.traverse((o) => { if (o.isMesh && o.material?.name === 'skin') skin.push(o); });
        for (const obj of (client.characterInfo.kind === 'avatar' || !skin.length) ? [client.character.meshes[0]] : skin) {
          obj.updateWorldMatrix(true, false);
          const pos = obj.geometry.attributes.position;
          for (let i = 0; i < pos.count; i++) pts.push(new Vector3().fromBufferAttribute(pos, i).applyMatrix4(obj.matrixWorld));
        }
      }
      const r = client.stage.renderer.domElement.getBoundingClientRect();
      const xs = [];
      const ys = [];
      for (const p of pts) {
        const v = p.project(client.stage.camera);
        xs.push(r.left + ((v.x + 1) / 2) * r.width);
        ys.push(r.top + ((1 - v.y) / 2) * r.height);
      }
      return [Math.min(...xs), Math.min(...ys), Math.max(...xs), Math.max(...ys)];
    },
    // On-screen height (px) of one pixel of the panel's 1280-px canvas, at the panel's centre.
    panelScale: () => {
      const c = client.panel.mesh.getWorldPosition(new Vector3());
      const up = c.clone().add(new Vector3(0, client.panel.mesh.geometry.parameters.height / 1280, 0));
      const a = c.project(client.stage.camera);
      const b = up.project(client.stage.camera);
      return Math.abs(b.y - a.y) / 2 * client.stage.renderer.domElement.getBoundingClientRect().height;
    },
    texts: () => client.panel.texts.map((t) => t.text),
    // How much of the Play disc, seen from the viewer's eye, lies over the panel: the share of
    // points sampled across the disc whose line of sight meets the panel (0: it covers nothing).
    playOverPanel: () => {
      const { play, camera } = client.stage;
      const { mesh } = client.panel;
      play.updateWorldMatrix(true, false);
      mesh.updateWorldMatrix(true, false);
      const eye = camera.getWorldPosition(new Vector3());
      const { width, height } = mesh.geometry.parameters;
      const r = play.geometry.parameters.radius;
      let over = 0;
      let n = 0;
      for (let i = 0; i <= 6; i++) {
        for (let k = 0; k < 24; k++) {
          const a = (2 * Math.PI * k) / 24;
          const p = new Vector3((r * i / 6) * Math.cos(a), (r * i / 6) * Math.sin(a), 0).applyMatrix4(play.matrixWorld);
          const from = mesh.worldToLocal(eye.clone());
          const to = mesh.worldToLocal(p);
          n += 1;
          if (Math.abs(to.z - from.z) < 1e-9 || from.z * (from.z - to.z) <= 0) continue;
          const hit = from.clone().lerp(to, from.z / (from.z - to.z)); // where the sight line meets z = 0
          if (Math.abs(hit.x) <= width / 2 && Math.abs(hit.y) <= height / 2) over += 1;
        }
      }
      return over / n;
    },
    // The panel's text boxes and widget rectangles, in its canvas's pixels (the layout test).
    layout: () => ({
      texts: client.panel.texts.map((t) => ({ text: t.text, box: t.box })),
      widgets: client.panel.widgets.map((w) => ({ id: w.id, box: [w.x, w.y, w.x + w.w, w.y + w.h] })),
    }),
    // The hovered widget, whether its patch is drawn, and how often the panel's canvas has
    // been uploaded (a hover must not upload it).
    hover: () => ({ id: client.panel.hovered, patch: client.panel.patch.visible, uploads: client.panel.texture.version }),
    // An avatar's morph target influences by glTF mesh index (the first node's), and the
    // playback clock (s), read in the same frame: tests compare them with the weights file.
    morphs: () => ({
      t: client.playback.playing ? client.posedAt : null,
      meshes: client.character?.byMesh ? Object.fromEntries([...client.character.byMesh].map(
        ([k, ms]) => [k, Array.from(ms[0].morphTargetInfluences)])) : {},
    }),
    faceCenter: () => client.character?.faceCenter.toArray() ?? null,
    stats: () => client.stats.summary(),
    // Draw the resting face with its morph targets (true) or without (false, the client's own
    // choice at rest) until the next phrase: benchmarks/client_frame.mjs times both.
    restingFacesLive: (on) => (on ? client.character.faces.live() : client.character.faces.still()),
    resetStats: () => client.stats.reset(),
  };
}


window.addEventListener('study-client', (e) => expose(e.detail));
