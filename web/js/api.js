// The REST API, as the UI uses it (docs/api.yaml). Every call answers parsed JSON or throws an
// Error carrying the server's message and its errors list.
export async function api(path, { method = 'GET', body } = {}) {
  const res = await fetch(path, {
    method,
    headers: body === undefined ? {} : { 'Content-Type': 'application/json' },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch { data = { error: text }; }
  if (!res.ok) {
    const e = new Error((data && data.error) || `${method} ${path}: HTTP ${res.status}`);
    e.status = res.status;
    e.errors = (data && data.errors) || [];
    e.body = data;
    throw e;
  }
  return data;
}

// One event stream for the page; the browser reconnects by itself and sends Last-Event-ID, so
// the server replays what was missed. listeners get (kind, data).
const listeners = new Set();
let source = null;
export const connection = { open: false };
export function onEvent(fn) {
  listeners.add(fn);
  if (!source) {
    source = new EventSource('/api/events');
    const fire = (kind) => (ev) => {
      let data;
      try { data = JSON.parse(ev.data); } catch { return; }
      for (const l of listeners) l(kind, data);
    };
    source.addEventListener('status', fire('status'));
    source.addEventListener('progress', fire('progress'));
    source.addEventListener('open', () => { connection.open = true; for (const l of listeners) l('connection', { open: true }); });
    source.addEventListener('error', () => { connection.open = false; for (const l of listeners) l('connection', { open: false }); });
  }
  return () => listeners.delete(fn);
}

// A test's curve, fetched in pieces with ?since= as it grows.
export class Curve {
  constructor(id) { this.id = id; this.next = 0; this.data = null; }
  async update() {
    const c = await api(`/api/tests/${this.id}/curve?since=${this.next}`);
    if (!this.data) this.data = Object.fromEntries(c.columns.map((k) => [k, []]));
    for (const k of c.columns) this.data[k].push(...c.data[k]);
    this.next = c.next;
    return c.rows;
  }
}

export function seconds(s) {
  if (s == null || !Number.isFinite(s)) return '–';
  if (s < 10) return `${s.toFixed(1)} s`;
  if (s < 90) return `${Math.round(s)} s`;
  if (s < 5400) return `${Math.round(s / 60)} min`;
  return `${(s / 3600).toFixed(1)} h`;
}
