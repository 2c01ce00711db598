// A world-space panel: a canvas drawn by the current view, shown as a textured plane. Views
// draw with the small immediate-mode `Ui` below; the widgets it records are what a controller
// ray or the mouse can hit (by texture coordinate), so VR and desktop share one code path.
import { CanvasTexture, Mesh, MeshBasicMaterial, PlaneGeometry, SRGBColorSpace, Vector3 } from 'three';

const COLORS = {
  focus: 'rgba(31,111,235,0.08)', bg: '#f4f1ea', ink: '#1d1d1f', faint: '#6b6b70', line: '#c9c4b8', accent: '#1f6feb',
  selected: '#1f6feb', hover: '#d8e6fb', disabled: '#e4e1da', error: '#b00020', ok: '#1a7f37',
};

// Pixels around a hovered widget's box that its patch carries (the hover outline is drawn 5 px
// wide on the box's edge).
const PATCH_MARGIN = 8;

function panelTexture(canvas) {
  const t = new CanvasTexture(canvas);
  t.colorSpace = SRGBColorSpace;
  t.anisotropy = 4;
  return t;
}

export class Panel {
  // width and height in metres; `px` canvas pixels per metre (1280 / m: text legible at 1.5 m).
  constructor(width = 1.0, height = 1.0, px = 1280) {
    this.canvas = document.createElement('canvas');
    this.canvas.width = Math.round(width * px);
    this.canvas.height = Math.round(height * px);
    this.ctx = this.canvas.getContext('2d');
    this.texture = panelTexture(this.canvas);
    this.mesh = new Mesh(
      new PlaneGeometry(width, height),
      new MeshBasicMaterial({ map: this.texture, toneMapped: false }),
    );
    this.mesh.name = 'panel';
    // The hovered widget is a patch over the panel, not a redraw of it: a ray sweeping the
    // answers would otherwise upload the whole canvas (5 MB and its mipmaps) at every widget it
    // crosses. The panel is drawn again off screen with the hover, and the widget's box copied.
    this.hoverCanvas = document.createElement('canvas');
    this.hoverCanvas.width = this.canvas.width;
    this.hoverCanvas.height = this.canvas.height;
    this.patch = new Mesh(new PlaneGeometry(1, 1), new MeshBasicMaterial({ toneMapped: false }));
    this.patch.name = 'hover';
    this.patch.position.z = 0.0005; // m in front of the panel: far above the depth buffer's step there
    this.patch.visible = false;
    this.mesh.add(this.patch);
    this.patches = new Map(); // "w x h" -> {canvas, texture}: widgets of a size share one
    this.widgets = [];
    this.hovered = null;
    this.draw = () => {};
  }

  // `draw(ui)` paints the whole panel; it is called again on every change.
  show(draw) {
    this.draw = draw;
    this.hovered = null;
    this.refresh();
  }

  refresh() {
    const ui = new Ui(this.ctx, this.canvas.width, this.canvas.height, null);
    this.draw(ui);
    this.widgets = ui.widgets;
    this.texts = ui.texts; // what was written, for the tests' eyes
    this.texture.needsUpdate = true;
    this.updatePatch();
  }

  // The hovered widget's patch: its box (and a margin) of the panel drawn with the hover.
  updatePatch() {
    const w = this.hovered && this.widgets.find((x) => x.enabled && x.id === this.hovered);
    if (!w) { this.patch.visible = false; return; }
    const { width: cw, height: ch } = this.canvas;
    const x0 = Math.max(0, Math.floor(w.x - PATCH_MARGIN));
    const y0 = Math.max(0, Math.floor(w.y - PATCH_MARGIN));
    const pw = Math.min(cw, Math.ceil(w.x + w.w + PATCH_MARGIN)) - x0;
    const ph = Math.min(ch, Math.ceil(w.y + w.h + PATCH_MARGIN)) - y0;
    this.draw(new Ui(this.hoverCanvas.getContext('2d'), cw, ch, this.hovered));
    const key = `${pw}x${ph}`;
    if (!this.patches.has(key)) {
      const canvas = document.createElement('canvas');
      canvas.width = pw;
      canvas.height = ph;
      this.patches.set(key, { canvas, texture: panelTexture(canvas) });
    }
    const { canvas, texture } = this.patches.get(key);
    canvas.getContext('2d').drawImage(this.hoverCanvas, x0, y0, pw, ph, 0, 0, pw, ph);
    texture.needsUpdate = true;
    const material = this.patch.material;
    if (!material.map) material.needsUpdate = true; // the first map: its shader takes one
    material.map = texture;
    const { width, height } = this.mesh.geometry.parameters;
    this.patch.scale.set((pw / cw) * width, (ph / ch) * height, 1);
    this.patch.position.x = ((x0 + pw / 2) / cw - 0.5) * width;
    this.patch.position.y = (0.5 - (y0 + ph / 2) / ch) * height;
    this.patch.visible = true;
  }

  widgetAt(uv) {
    const x = uv.x * this.canvas.width;
    const y = (1 - uv.y) * this.canvas.height;
    return this.widgets.find((w) => w.enabled && x >= w.x && x <= w.x + w.w && y >= w.y && y <= w.y + w.h)
      || null;
  }

  setHover(id) {
    if (id === this.hovered) return;
    this.hovered = id;
    this.updatePatch();
  }

  // World positions of the enabled widgets' centres (what a test or a gaze aid aims at).
  targets() {
    this.mesh.updateWorldMatrix(true, false);
    const { width, height } = this.mesh.geometry.parameters;
    return this.widgets.filter((w) => w.enabled).map((w) => {
      const u = (w.x + w.w / 2) / this.canvas.width;
      const v = (w.y + w.h / 2) / this.canvas.height;
      const p = new Vector3((u - 0.5) * width, (0.5 - v) * height, 0.001).applyMatrix4(this.mesh.matrixWorld);
      return { id: w.id, position: p.toArray() };
    });
  }
}

export class Ui {
  constructor(ctx, width, height, hovered) {
    Object.assign(this, { ctx, width, height, hovered, widgets: [], texts: [] });
    this.pad = 48;
    ctx.fillStyle = COLORS.bg;
    ctx.fillRect(0, 0, width, height);
    ctx.textBaseline = 'middle';
  }

  font(size, weight = 400) { this.ctx.font = `${weight} ${size}px system-ui, "DejaVu Sans", sans-serif`; }

  // Wrapped text from (x, y) top-left; returns the height used. `maxHeight` (px): the text is
  // set smaller (down to 60%) until its lines fit in it, so a long statement cannot run into
  // the row below. Each call's box is kept (`texts`) for the layout test.
  text(str, x, y, { size = 30, weight = 400, color = COLORS.ink, maxWidth = this.width - 2 * this.pad,
    align = 'left', lineHeight = 1.3, maxHeight = Infinity } = {}) {
    const { ctx } = this;
    let lines;
    let lh;
    for (let s = size; ; s -= 1) {
      this.font(s, weight);
      lines = this.wrap(String(str), maxWidth);
      lh = s * lineHeight;
      if (lines.length * lh <= maxHeight || s <= size * 0.6) { size = s; break; }
    }
    ctx.fillStyle = color;
    ctx.textAlign = align;
    lines.forEach((l, i) => ctx.fillText(l, x, y + lh * (i + 0.5)));
    const width = Math.max(0, ...lines.map((l) => ctx.measureText(l).width));
    const x0 = align === 'right' ? x - width : align === 'center' ? x - width / 2 : x;
    this.texts.push({ text: String(str), size, box: [x0, y, x0 + width, y + lines.length * lh] });
    return lines.length * lh;
  }

  wrap(str, maxWidth) {
    const lines = [];
    for (const para of str.split('\n')) {
      let line = '';
      for (const word of para.split(' ')) {
        const test = line ? `${line} ${word}` : word;
        if (this.ctx.measureText(test).width > maxWidth && line) {
          lines.push(line);
          line = word;
        } else line = test;
      }
      lines.push(line);
    }
    return lines;
  }

  // A rectangular button; `selected` fills it, `enabled: false` greys it out and makes it inert.
  button(id, x, y, w, h, label, { selected = false, enabled = true, size = 30, primary = false,
    radius = 14 } = {}) {
    const { ctx } = this;
    const hover = enabled && this.hovered === id;
    ctx.beginPath();
    ctx.roundRect(x, y, w, h, radius);
    ctx.fillStyle = !enabled ? COLORS.disabled : selected || primary ? COLORS.selected : hover ? COLORS.hover : '#fff';
    ctx.fill();
    ctx.lineWidth = hover ? 5 : 2;
    ctx.strokeStyle = hover ? COLORS.accent : COLORS.line;
    ctx.stroke();
    if (label !== undefined && label !== '') {
      this.font(size, selected || primary ? 600 : 400);
      ctx.fillStyle = !enabled ? COLORS.faint : selected || primary ? '#fff' : COLORS.ink;
      ctx.textAlign = 'center';
      ctx.fillText(label, x + w / 2, y + h / 2);
    }
    this.widgets.push({ id, x, y, w, h, enabled });
  }

  // A row of `n` round options (a Likert item); returns nothing, records `${id}=${k}` widgets.
  options(id, n, value, x, y, w, h, { enabled = true, labels = null, focused = false } = {}) {
    const { ctx } = this;
    const step = w / n;
    if (focused) this.focus(x - 12, y - 6, w + 24, h + 12);
    for (let k = 0; k < n; k++) {
      const cx = x + step * (k + 0.5);
      const cy = y + h / 2;
      const wid = `${id}=${k}`;
      const hover = enabled && this.hovered === wid;
      const r = Math.min(step, h) * 0.36;
      ctx.beginPath();
      ctx.arc(cx, cy, r, 0, 2 * Math.PI);
      ctx.fillStyle = !enabled ? COLORS.disabled : value === k ? COLORS.selected : hover ? COLORS.hover : '#fff';
      ctx.fill();
      ctx.lineWidth = hover ? 5 : 2.5;
      ctx.strokeStyle = hover ? COLORS.accent : COLORS.line;
      ctx.stroke();
      if (labels) {
        this.font(20);
        ctx.fillStyle = COLORS.faint;
        ctx.textAlign = 'center';
        ctx.fillText(labels[k], cx, cy);
        if (value === k) {
          ctx.fillStyle = '#fff';
          ctx.fillText(labels[k], cx, cy);
        }
      }
      this.widgets.push({ id: wid, x: x + step * k, y, w: step, h, enabled });
    }
  }

  // A slider of `n` steps (0..n-1): a track and a knob; every step is a thin widget, so a ray
  // or the mouse sets the value where it points.
  slider(id, n, value, x, y, w, h, { enabled = true, focused = false } = {}) {
    const { ctx } = this;
    if (focused) this.focus(x - 12, y - 6, w + 24, h + 12);
    const cy = y + h / 2;
    ctx.fillStyle = enabled ? COLORS.line : COLORS.disabled;
    ctx.fillRect(x, cy - 5, w, 10);
    const step = w / n;
    if (value !== undefined && value !== null) {
      ctx.fillStyle = COLORS.selected;
      ctx.fillRect(x, cy - 5, step * (value + 0.5), 10);
      ctx.beginPath();
      ctx.arc(x + step * (value + 0.5), cy, h * 0.32, 0, 2 * Math.PI);
      ctx.fill();
      this.font(22, 600);
      ctx.fillStyle = '#fff';
      ctx.textAlign = 'center';
      ctx.fillText(String(value), x + step * (value + 0.5), cy);
    }
    for (let k = 0; k < n; k++) this.widgets.push({ id: `${id}=${k}`, x: x + step * k, y, w: step, h, enabled });
  }

  // The keyboard focus (desktop mode): a tint behind the focused item.
  focus(x, y, w, h) {
    this.ctx.fillStyle = COLORS.focus;
    this.ctx.fillRect(x, y, w, h);
  }

  progress(done, total, x, y, w) {
    const { ctx } = this;
    ctx.fillStyle = COLORS.line;
    ctx.fillRect(x, y, w, 10);
    ctx.fillStyle = COLORS.accent;
    ctx.fillRect(x, y, total ? (w * done) / total : 0, 10);
  }

  colors() { return COLORS; }
}
