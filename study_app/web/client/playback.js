// Plays a trial's phrase and drives the face from the audio clock: the clip time is
// AudioContext time since the start, less the output latency, so lips and sound stay together
// whatever the frame rate.

export class Playback {
  constructor() {
    this.ctx = new (window.AudioContext || window.webkitAudioContext)();
    this.buffer = null;
    this.source = null;
    this.startedAt = null;
    this.onEnded = () => {};
  }

  async load(arrayBuffer) {
    this.stop();
    this.buffer = await this.ctx.decodeAudioData(arrayBuffer);
  }

  get duration() { return this.buffer ? this.buffer.duration : 0; }
  get playing() { return this.source !== null; }

  async play() {
    if (!this.buffer) return;
    if (this.ctx.state !== 'running') await this.ctx.resume();
    this.stop();
    const src = this.ctx.createBufferSource();
    src.buffer = this.buffer;
    src.connect(this.ctx.destination);
    const at = this.ctx.currentTime + 0.05; // scheduled a little ahead, so the start is exact
    src.start(at);
    this.startedAt = at;
    this.source = src;
    src.onended = () => {
      if (this.source !== src) return;
      this.source = null;
      this.startedAt = null;
      this.onEnded();
    };
  }

  stop() {
    if (!this.source) return;
    const src = this.source;
    this.source = null;
    this.startedAt = null;
    try { src.stop(); } catch { /* already stopped */ }
  }

  // Seconds into the phrase now (0 when idle, before the start, or after the end).
  time() {
    if (this.startedAt === null) return 0;
    const latency = this.ctx.outputLatency || this.ctx.baseLatency || 0;
    return Math.max(0, this.ctx.currentTime - this.startedAt - latency);
  }
}
