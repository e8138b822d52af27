// The REST client: every request carries this tab's client id; writes run one after another, in order, so each
// one is sent with the version the previous one returned.

export class Api {
  constructor(client) {
    this.client = client;
    this.queue = Promise.resolve();
    this.pending = 0;
    this.onPendingChange = () => {};
  }

  // One request; resolves to {status, data} (data = parsed JSON, or null).
  async request(method, url, body) {
    const headers = { "X-Detta-Client": this.client };
    const options = { method, headers };
    if (body !== undefined) {
      headers["Content-Type"] = "application/json";
      options.body = JSON.stringify(body);
    }
    const response = await fetch(url, options);
    const text = await response.text();
    let data = null;
    if (text) {
      try { data = JSON.parse(text); } catch { data = { detail: text }; }
    }
    return { status: response.status, data };
  }

  get(url) { return this.request("GET", url); }

  // Queues a write: ``job`` is an async function run after every earlier write has finished.
  write(job) {
    this.pending += 1;
    this.onPendingChange(this.pending);
    const run = this.queue.then(job);
    this.queue = run.catch(() => {}).finally(() => {
      this.pending -= 1;
      this.onPendingChange(this.pending);
    });
    return run;
  }

  // Resolves when every queued write has finished.
  idle() { return this.queue; }
}

// A message for a non-2xx response: FastAPI's {detail: string | [{loc, msg}]}.
export function describeError(result) {
  const detail = result.data && result.data.detail;
  if (Array.isArray(detail)) {
    return detail.map((d) => `${(d.loc || []).filter((p) => p !== "body").join(".")}: ${d.msg}`).join("; ");
  }
  return detail ? String(detail) : `HTTP ${result.status}`;
}
