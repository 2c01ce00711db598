// The study server's participant API. A submission keeps its id across retries, so a network
// failure or a reload never records an answer twice (the server acknowledges a repeat as such).

export class ApiError extends Error {
  constructor(status, detail) {
    super(detail);
    this.status = status;
  }
}

const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

export class Api {
  constructor(token, base = '') {
    this.token = token;
    this.base = base;
    this.onRetry = () => {};
    this.onPaused = () => {}; // the server's disk refused a write: nothing was stored, it will retry
  }

  headers(json = false) {
    const h = { Authorization: `Bearer ${this.token}` };
    if (json) h['Content-Type'] = 'application/json';
    return h;
  }

  // Retries network failures and 5xx with backoff (the server may be restarting); a 4xx is an
  // answer, not an outage, and is thrown at once. A 503 that says the study is paused (its
  // disk refused the write) is retried as long as it lasts, after its Retry-After: the
  // answer is kept here until the server can keep it.
  async request(method, path, body, { retries = 8 } = {}) {
    for (let attempt = 0; ; attempt++) {
      let r;
      try {
        r = await fetch(this.base + path, {
          method,
          headers: this.headers(body !== undefined),
          body: body === undefined ? undefined : JSON.stringify(body),
        });
      } catch (e) {
        if (attempt >= retries) throw new ApiError(0, `the study server cannot be reached (${e.message})`);
        this.onRetry(attempt);
        await sleep(Math.min(4000, 250 * 2 ** attempt));
        continue;
      }
      if (r.status === 503) {
        const body = await r.json().catch(() => ({}));
        if (body.paused) {
          this.onPaused(body);
          const wait = Number(r.headers.get('retry-after')) || 5;
          await sleep(Math.min(30, Math.max(1, wait)) * 1000);
          attempt = -1; // not an outage of the network: start the backoff anew afterwards
          continue;
        }
      }
      if (r.status >= 500 && attempt < retries) {
        this.onRetry(attempt);
        await sleep(Math.min(4000, 250 * 2 ** attempt));
        continue;
      }
      const type = r.headers.get('content-type') || '';
      if (!r.ok) {
        const detail = type.includes('json') ? (await r.json()).detail : await r.text();
        throw new ApiError(r.status, typeof detail === 'string' ? detail : JSON.stringify(detail));
      }
      return type.includes('json') ? r.json() : r.arrayBuffer();
    }
  }

  next() { return this.request('GET', '/api/session/next'); }
  submit(submissionId, unit, answer) {
    return this.request('POST', '/api/session/submit', { submission_id: submissionId, unit, answer });
  }
  rig() { return this.request('GET', '/api/rig'); }
  frames(stimulus) { return this.request('GET', `/api/stimulus/${encodeURIComponent(stimulus)}/frames`); }
  audio(stimulus) { return this.request('GET', `/api/stimulus/${encodeURIComponent(stimulus)}/audio`); }
  characterInfo() { return this.request('GET', '/api/character/info'); }
  characterUrl() { return `${this.base}/api/character`; }

  // A telemetry batch: it carries its own batch_id, so sending it again (a retry, a crash in
  // between) stores it once. Rejects if it cannot be delivered; the caller keeps it to resend.
  batch(path, body, { retries = 2 } = {}) { return this.request('POST', path, body, { retries }); }

  // Best effort as the page closes: keepalive lets the request outlive it.
  beacon(path, body) {
    return fetch(this.base + path, {
      method: 'POST', headers: this.headers(true), body: JSON.stringify(body), keepalive: true,
    }).catch(() => {});
  }
}

export function newId() {
  return (crypto.randomUUID ? crypto.randomUUID() : `${Date.now()}-${Math.random()}`).slice(0, 64);
}
