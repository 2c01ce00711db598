// JavaScript time per frame (update + draw submission; the GPU, or a software rasterizer, runs
// after) and what the last frame drew, for the client's performance budget.

export class FrameStats {
  constructor(renderer, size = 2000) {
    this.renderer = renderer;
    this.size = size;
    this.reset();
  }

  reset() {
    this.ms = [];
    this.maxTriangles = 0;
    this.maxCalls = 0;
  }

  record(ms) {
    if (this.ms.length >= this.size) this.ms.shift();
    this.ms.push(ms);
    const { triangles, calls } = this.renderer.info.render;
    this.triangles = triangles;
    this.calls = calls;
    this.maxTriangles = Math.max(this.maxTriangles, triangles);
    this.maxCalls = Math.max(this.maxCalls, calls);
  }

  summary() {
    const s = [...this.ms].sort((a, b) => a - b);
    const q = (p) => (s.length ? s[Math.min(s.length - 1, Math.floor(p * s.length))] : null);
    return {
      frames: s.length, median_ms: q(0.5), p95_ms: q(0.95), max_ms: s.length ? s[s.length - 1] : null,
      triangles: this.triangles, calls: this.calls, max_triangles: this.maxTriangles, max_calls: this.maxCalls,
      presenting: this.renderer.xr.isPresenting,
    };
  }
}
