// The browser laboratory: submit (form from /api/schema), queue (live from /api/events), a page
// per test and per series, overlays, snapshots, and the liquefaction lesson. Hash routes:
// #/ (lab), #/tests/{id}, #/series/{id}, #/sweeps/{id}, #/compare?ids=1,2, #/teach.
import { api, onEvent, Curve, seconds, connection } from './api.js';
import { RequestForm } from './form.js';
import { XYPlot, curveKinds, curveMeta, criticalStateLine, COLORS } from './plots.js';

const $ = (sel, root = document) => root.querySelector(sel);
const el = (tag, props = {}, ...children) => {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(props)) {
    if (k === 'class') e.className = v;
    else if (k === 'text') e.textContent = v;
    else if (k.startsWith('on')) e.addEventListener(k.slice(2), v);
    else if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v === true ? '' : v);
  }
  e.append(...children.filter((c) => c !== null && c !== undefined));
  return e;
};
const app = $('#app');
let cleanup = [];  // what the current view stops when the route changes
const later = (fn) => cleanup.push(fn);

// ---- state shared by the views: the tests as the queue knows them --------------------------
const tests = new Map();  // id -> test view (GET /api/tests)
const watchers = new Set();
async function refreshTests() {
  const list = await api('/api/tests?limit=200');
  tests.clear();
  for (const t of list.tests) tests.set(t.id, t);
  for (const w of watchers) w();
}
onEvent((kind, data) => {
  if (kind === 'connection') {
    const s = $('#connection');
    s.textContent = data.open ? 'live' : 'reconnecting…';
    s.dataset.state = data.open ? 'open' : 'closed';
    if (data.open) refreshTests().catch(() => {});
    return;
  }
  const t = tests.get(data.id);
  if (!t || (kind === 'status' && !['running'].includes(data.status))) { refreshTests().catch(() => {}); if (!t) return; }
  Object.assign(t, data);
  for (const w of watchers) w(data.id);
});
function watch(fn) { watchers.add(fn); later(() => watchers.delete(fn)); }

// ---- the lab: form, estimate, queue ------------------------------------------------------------
async function labView() {
  document.title = 'vgl — laboratory';
  const schema = await api('/api/schema');
  const presets = (await api('/api/presets')).presets;
  const picker = el('select', { id: 'preset' }, el('option', { value: '', text: 'from scratch (all defaults)' }),
    ...presets.map((p) => el('option', { value: p.name, text: p.name })));
  const presetHelp = el('p', { class: 'hint', id: 'preset-help' });
  const estimate = el('p', { class: 'estimate', id: 'estimate', 'aria-live': 'polite', text: 'Estimate: —' });
  const problems = el('div', { class: 'problems', id: 'problems', role: 'alert' });
  const formBox = el('div', { class: 'form-groups' });
  const submit = el('button', { type: 'submit', class: 'primary', id: 'submit', text: 'Queue the test' });
  const form = el('form', { id: 'request-form', novalidate: true, 'aria-labelledby': 'submit-title' },
    el('div', { class: 'preset-row' }, el('label', { for: 'preset', text: 'Start from preset' }), picker, presetHelp),
    formBox, el('div', { class: 'actions' }, submit, estimate), problems);
  const queueBody = el('tbody');
  const compare = el('button', { type: 'button', id: 'compare', text: 'Overlay selected', disabled: true });
  const queue = el('section', { class: 'queue', 'aria-labelledby': 'queue-title' },
    el('div', { class: 'section-head' }, el('h2', { id: 'queue-title', text: 'Queue and results' }), compare),
    el('table', { class: 'tests' }, el('caption', { class: 'sr-only', text: 'Tests, newest first' }),
      el('thead', {}, el('tr', {}, ...['Select', 'Test', 'Status', 'Progress', 'Actions'].map((h) => el('th', { scope: 'col', text: h })))),
      queueBody));
  app.replaceChildren(el('h1', { class: 'sr-only', text: 'Laboratory' }), el('section', { class: 'submit', 'aria-labelledby': 'submit-title' },
    el('h2', { id: 'submit-title', text: 'Submit a test' }), form), queue);

  let timer = null, asked = 0;
  const rf = new RequestForm(formBox, schema, { onChange: () => scheduleEstimate() });
  const choose = async () => {
    const p = presets.find((x) => x.name === picker.value);
    presetHelp.textContent = p ? p.description : 'Every field at its default: a drained test at 100 kPa.';
    rf.load(p ? (await api(p.url)).request : {});
    scheduleEstimate();
  };
  picker.addEventListener('change', choose);
  picker.value = presets.some((p) => p.name === 'quick') ? 'quick' : '';
  await choose();

  function scheduleEstimate() { clearTimeout(timer); estimate.dataset.state = 'pending'; timer = setTimeout(runEstimate, 250); }
  later(() => clearTimeout(timer));
  async function runEstimate() {
    const r = rf.request();
    if (r.invalid) { estimate.textContent = 'Estimate: fix the marked fields first'; estimate.dataset.state = 'invalid'; return; }
    const n = ++asked;
    try {
      const d = await api('/api/tests?dry_run=true', { method: 'POST', body: r.request });
      if (n !== asked) return;
      // A cyclic test stops at liquefaction, which no request foretells: its estimate is the longest it may run.
      const most = d.estimate.upper_bound ? 'at most ' : '';
      const why = d.estimate.upper_bound ? ' (it stops earlier where the specimen liquefies)' : '';
      // A specimen the server has prepared before is restored, not made: the estimate leaves it out.
      const ready = d.tests.filter((t) => t.estimate.cache_holds === 'specimen').length;
      const cached = !ready ? '' : d.tests.length === 1 ? '; its specimen is ready (prepared before)'
        : `; ${ready} of ${d.tests.length} specimens ready (prepared before)`;
      // The span it may take: a state search's trials on few grains scatter from seed to seed, and the estimate errs.
      const [least, longest] = d.estimate.seconds_range || [];
      const span = !d.estimate.upper_bound && longest > 0 ? ` (likely ${seconds(least)}–${seconds(longest)})` : '';
      estimate.textContent = `Estimate: ${most}${seconds(d.estimate.seconds)}` + (d.tests.length > 1 ? ` for ${d.tests.length} tests (a series)` : '') + span + why + cached;
      estimate.dataset.cached = ready;
      estimate.dataset.state = 'ok';
      estimate.dataset.seconds = d.estimate.seconds;
      estimate.dataset.range = (d.estimate.seconds_range || []).join(',');
    } catch (e) {
      if (n !== asked) return;
      const rest = rf.showErrors(e.errors).map((x) => `${x.path || 'request'}: ${x.message}`);
      estimate.textContent = `Estimate: ${rest.length ? rest.join('; ') : e.message}`;
      estimate.dataset.state = 'invalid';
      estimate.dataset.cached = '';
    }
  }

  form.addEventListener('submit', async (ev) => {
    ev.preventDefault();
    const r = rf.request();
    problems.textContent = '';
    if (r.invalid) {
      problems.append(el('p', { text: `Not sent: ${r.invalid.length} field(s) need fixing.` }));
      rf.fields.get(r.invalid[0]).input.focus();
      return;
    }
    submit.disabled = true;
    try {
      const res = await api('/api/tests', { method: 'POST', body: r.request });
      problems.append(el('p', { class: 'ok', text: `Queued: test ${res.ids.join(', ')}.` }));
      await refreshTests();
    } catch (e) {
      problems.append(el('p', { text: e.message }));
      for (const rest of rf.showErrors(e.errors)) problems.append(el('p', { text: `${rest.path || 'request'}: ${rest.message}` }));
    } finally { submit.disabled = false; }
  });

  const selected = new Set();
  compare.addEventListener('click', () => { location.hash = `#/compare?ids=${[...selected].join(',')}`; });
  const rows = new Map();
  const drawQueue = (onlyId) => {
    const list = [...tests.values()].sort((a, b) => b.id - a.id);
    if (onlyId === undefined || !rows.has(onlyId)) {
      queueBody.textContent = '';
      rows.clear();
      if (!list.length) queueBody.append(el('tr', {}, el('td', { colspan: 5, text: 'No tests yet.' })));
      for (const t of list) { const row = queueRow(t, selected, () => { compare.disabled = selected.size < 2; }); rows.set(t.id, row); queueBody.append(row.tr); }
    } else rows.get(onlyId).update(tests.get(onlyId));
  };
  watch(drawQueue);
  await refreshTests();
}

function queueRow(t, selected, onSelect) {
  const box = el('input', { type: 'checkbox', 'aria-label': `Select test ${t.id} to overlay`, checked: selected.has(t.id) });
  box.addEventListener('change', () => { if (box.checked) selected.add(t.id); else selected.delete(t.id); onSelect(); });
  const status = el('span', { class: 'status' });
  const bar = el('progress', { max: 1, value: 0, 'aria-label': `Progress of test ${t.id}` });
  const pct = el('span', { class: 'pct' });
  const actions = el('td', { class: 'row-actions' });
  const link = el('a', { href: `#/tests/${t.id}` });
  const tr = el('tr', { 'data-test': t.id }, el('td', {}, box), el('td', {}, link, t.series_id ? el('a', { class: 'series', href: `#/series/${t.series_id}`, text: `series ${t.series_id}` }) : null),
    el('td', {}, status), el('td', { class: 'progress' }, bar, pct), actions);
  const update = (v) => {
    link.textContent = `#${v.id} ${v.name}`;
    status.textContent = v.status + (v.status === 'running' && v.phase ? ` · ${v.phase}` : '');
    tr.dataset.status = v.status;
    bar.value = v.progress || 0;
    pct.textContent = `${Math.round((v.progress || 0) * 100)}%` + (v.status === 'running' ? ` · ETA ${seconds(v.eta_s)}` : '');
    tr.dataset.progress = v.progress || 0;
    actions.textContent = '';
    const active = v.status === 'queued' || v.status === 'running';
    actions.append(el('button', { type: 'button', class: 'small', text: active ? 'Cancel' : 'Delete', 'aria-label': `${active ? 'Cancel' : 'Delete'} test ${v.id}`,
      onclick: async () => { try { await api(`/api/tests/${v.id}`, { method: 'DELETE' }); } catch (e) { alert(e.message); } await refreshTests(); } }));
  };
  update(t);
  return { tr, update };
}

// ---- curves of several tests -------------------------------------------------------------------
// Loads each test's curve (only the new rows each time) and draws every kind of plot overlaid.
class CurveBoard {
  // csl: fit the critical state line over the tests' last points (a series, the lesson).
  constructor(parent, { kinds, csl = false } = {}) {
    this.csl = csl;
    this.grid = el('div', { class: 'plots' });
    parent.append(this.grid);
    this.entries = [];  // {id, view, curve}
    this.kinds = kinds;
    this.plots = new Map();
    this.onResize = () => { for (const p of this.plots.values()) p.resize(); };
    addEventListener('resize', this.onResize);
    later(() => removeEventListener('resize', this.onResize));
  }
  add(view) { this.entries.push({ id: view.id, view, curve: new Curve(view.id) }); }
  async update() {
    let rows = 0;
    for (const e of this.entries) rows += await e.curve.update();
    this.draw();
    return rows;
  }
  draw() {
    const cyclic = this.entries.some((e) => e.view.request?.test?.loading?.type === 'cyclic');
    // Pore pressure only where a test has it (undrained, constant volume, or a pore fluid).
    const water = this.entries.some((e) => e.view.request?.fluid || e.view.request?.test?.drainage !== 'drained');
    const kinds = curveKinds(cyclic).filter((k) => (!this.kinds || this.kinds.includes(k.id)) && (water || !['u', 'ru'].includes(k.id)));
    const meta = this.entries.map((e) => curveMeta(e.curve.data, e.view.request?.test));
    for (const k of kinds) {
      if (!this.plots.has(k.id)) this.plots.set(k.id, new XYPlot(this.grid, { id: k.id, title: k.title, x: { label: k.x }, y: { label: k.y } }));
      const lines = this.entries.map((e, i) => {
        const [x, y] = e.curve.data ? k.f(e.curve.data, meta[i]) : [[], []];
        return { label: this.label(e), x, y, color: COLORS[i % COLORS.length] };
      });
      if (k.csl && this.csl) {
        const csl = criticalStateLine(meta.filter((m) => m.curve));
        if (csl) lines.push({ label: `critical state line, M = ${csl.M.toFixed(2)} (\u03c6\u2032cs = ${csl.phi.toFixed(1)}\u00b0)`, x: csl.x, y: csl.y, dash: true, color: '#555555' });
      }
      this.plots.get(k.id).set(lines);
    }
  }
  label(e) { return `#${e.id} ${e.view.name}`; }
  setMarker(x) { for (const p of this.plots.values()) if (p.spec.x.label.startsWith('\u03b5a')) p.setMarker(x); }
}

// Polls the curves while any test runs: a progress event says new rows may be there.
function liveCurves(board, ids, onView) {
  let busy = false, again = false;
  const tick = async () => {
    if (busy) { again = true; return; }
    busy = true;
    try {
      for (const e of board.entries) { const v = await api(`/api/tests/${e.id}`); e.view = v; onView && onView(v); }
      await board.update();
    } catch { /* the next event retries */ }
    busy = false;
    if (again) { again = false; tick(); }
  };
  watch((id) => { if (id === undefined || ids.includes(id)) tick(); });
  return tick;
}

// ---- a test's page -------------------------------------------------------------------------
async function testView(id) {
  const view = await api(`/api/tests/${id}`);
  document.title = `vgl — test ${id}: ${view.name}`;
  const head = el('div', { class: 'test-head' });
  const summary = el('section', { class: 'summary', 'aria-labelledby': 'summary-title' });
  const plots = el('section', { class: 'curves', 'aria-labelledby': 'curves-title' }, el('h2', { id: 'curves-title', text: 'Curves' }));
  const snaps = el('section', { class: 'snapshots', 'aria-labelledby': 'snaps-title' }, el('h2', { id: 'snaps-title', text: 'Snapshots' }));
  const request = el('section', { class: 'request', 'aria-labelledby': 'request-title' }, el('h2', { id: 'request-title', text: 'Request as submitted (resolved)' }),
    el('pre', { tabindex: 0, text: JSON.stringify(view.request, null, 2) }));
  app.replaceChildren(el('p', { class: 'crumbs' }, el('a', { href: '#/', text: '← laboratory' }), view.series_id ? el('a', { href: `#/series/${view.series_id}`, text: `series ${view.series_id}` }) : null), head, plots, snaps, summary, request);
  const board = new CurveBoard(plots);
  board.add(view);
  const drawHead = (v) => {
    head.replaceChildren(el('h1', { text: `Test #${v.id}: ${v.name}` }),
      el('p', { class: 'status-line' }, el('span', { class: 'status', 'data-status': v.status, text: v.status }), ' ',
        el('progress', { max: 1, value: v.progress || 0, 'aria-label': 'progress' }), ` ${Math.round((v.progress || 0) * 100)}%`,
        v.status === 'running' ? ` · ${v.phase} · ETA ${seconds(v.eta_s)}` : '', v.error ? el('span', { class: 'error', text: ` ${v.error}` }) : null));
    drawSummary(summary, v);
  };
  drawHead(view);
  const tick = liveCurves(board, [id], drawHead);
  await tick();
  await snapshotViewer(snaps, id, board);
}

function drawSummary(box, v) {
  const s = v.summary || {};
  const rows = [];
  const add = (k, val) => { if (val !== undefined && val !== null && val !== '') rows.push([k, val]); };
  const kPa = (x) => (Number.isFinite(x) ? `${(x / 1e3).toFixed(1)} kPa` : undefined);
  const deg = (x) => (Number.isFinite(x) ? `${x.toFixed(1)}°` : undefined);
  // The figures a lab report leads with first, then the rest as the run wrote them.
  const first = ['peak_q_pa', 'friction_angle_peak_deg', 'friction_angle_end_deg', 'skempton_b', 'cycles_to_liquefaction', 'cycles_done'];
  const keys = [...first.filter((k) => k in s), ...Object.keys(s).filter((k) => !first.includes(k))];
  for (const key of keys) {
    const val = s[key];
    if (val === null || typeof val === 'object') continue;
    const label = key.replace(/_(pa|deg)$/, '').replace(/_/g, ' ');
    add(label, key.endsWith('_pa') ? kPa(val) : key.includes('angle') || key.includes('phi') ? deg(val) : typeof val === 'number' ? (+val.toPrecision(4)).toString() : String(val));
  }
  for (const group of ['state', 'error_indicators', 'fluid']) if (s[group] && typeof s[group] === 'object')
    for (const [key, val] of Object.entries(s[group])) if (typeof val !== 'object') add(`${group.replace(/_/g, ' ')}: ${key.replace(/_/g, ' ')}`, typeof val === 'number' ? (+val.toPrecision(4)).toString() : String(val));
  if (v.cost && typeof v.cost === 'object') for (const [key, val] of Object.entries(v.cost)) if (typeof val === 'number') add(`cost: ${key.replace(/_/g, ' ')}`, (+val.toPrecision(4)).toString());
  // Where the time went: each phase's wall time and steps (cost.phases in result.json).
  for (const [phase, c] of Object.entries(v.cost?.phases || {}))
    if (c && typeof c === 'object' && Number.isFinite(c.wall_s))
      add(`time: ${phase.replace(/_/g, ' ')}`, `${seconds(c.wall_s)}${Number.isFinite(c.steps) && c.steps > 0 ? `, ${c.steps.toLocaleString('en')} steps` : ''}${c.reused ? ' (specimen reused)' : ''}`);
  add('estimate', seconds(v.estimate?.seconds));
  // The run's own estimate of the work it did, with its span: where the measured time fell.
  const own = v.cost?.estimate;
  const span = own?.seconds_range_for_work_done;
  if (Number.isFinite(own?.seconds_for_work_done) && Array.isArray(span) && Number.isFinite(v.cost.wall_s)) {
    const where = v.cost.wall_s < span[0] ? 'quicker than that' : v.cost.wall_s > span[1] ? 'longer than that' : 'within it';
    add('estimate of the work done', `${seconds(own.seconds_for_work_done)} (likely ${seconds(span[0])}–${seconds(span[1])}); measured ${seconds(v.cost.wall_s)}, ${where}`);
  }
  const table = el('table', { class: 'kv' }, el('tbody', {}, ...rows.map(([k, val]) => el('tr', {}, el('th', { scope: 'row', text: k }), el('td', { text: val })))));
  const notes = (v.notes || []).map((n) => el('li', { text: typeof n === 'string' ? n : `${n.path ? n.path + ': ' : ''}${n.message || JSON.stringify(n)}` }));
  box.replaceChildren(el('h2', { id: 'summary-title', text: 'Summary' }), rows.length ? table : el('p', { text: 'The summary comes when the test is done.' }),
    el('h3', { text: 'Notes' }), notes.length ? el('ul', {}, ...notes) : el('p', { text: 'None.' }));
}

// The snapshot list; with the renderer (fields, views and png links in the list), images with
// field and view pickers and a strain slider that moves a marker on the strain plots.
async function snapshotViewer(box, id, board) {
  let list;
  try { list = await api(`/api/tests/${id}/snapshots`); } catch (e) { box.append(el('p', { text: e.message })); return; }
  const snaps = list.snapshots || [];
  if (!snaps.length) { box.append(el('p', { text: 'No snapshots yet (they are taken at the strains in output.snapshot_axial_strains).' })); return; }
  const images = snaps.some((s) => s.png) && (list.fields || []).length && (list.views || []).length;
  if (!images) {
    box.append(el('p', { class: 'hint', text: 'Images need the off-screen renderer; until this server has it, download the VTK files and open them in ParaView.' }),
      el('ul', { class: 'snap-list' }, ...snaps.map((s) => el('li', {}, el('a', { href: s.vtk || s.url, text: `snapshot ${s.index}` }), ` at axial strain ${(s.axial_strain * 100).toFixed(1)}%`))));
    return;
  }
  const field = el('select', { id: 'snap-field' }, ...list.fields.map((f) => el('option', { value: f.name, text: f.label + (f.units ? ` (${f.units})` : '') })));
  const viewSel = el('select', { id: 'snap-view' }, ...list.views.map((v) => el('option', { value: v.name, text: v.label })));
  const slider = el('input', { type: 'range', id: 'snap-strain', min: 0, max: snaps.length - 1, step: 1, value: 0 });
  const out = el('output', { for: 'snap-strain' });
  const img = el('img', { class: 'snapshot', alt: '' });
  const msg = el('p', { class: 'hint', 'aria-live': 'polite' });
  img.addEventListener('error', () => { msg.textContent = 'This image could not be rendered; the VTK file is linked below.'; });
  img.addEventListener('load', () => { msg.textContent = ''; });
  const show = () => {
    const s = snaps[+slider.value];
    out.textContent = `${(s.axial_strain * 100).toFixed(1)}% (${s.stage || 'snapshot ' + s.index})`;
    img.src = `${s.png}?field=${field.value}&view=${viewSel.value}&width=640&height=480`;
    img.alt = `Specimen at axial strain ${(s.axial_strain * 100).toFixed(1)}%, ${field.selectedOptions[0].textContent}, ${viewSel.selectedOptions[0].textContent} view`;
    vtk.href = s.vtk || s.url;
    board && board.setMarker(s.axial_strain * 100);
  };
  const vtk = el('a', { text: 'VTK file of this snapshot' });
  for (const c of [field, viewSel, slider]) c.addEventListener('input', show);
  box.append(el('div', { class: 'snap-controls' },
    el('label', { for: 'snap-field', text: 'Field' }), field, el('label', { for: 'snap-view', text: 'View' }), viewSel,
    el('label', { for: 'snap-strain', text: 'Axial strain' }), slider, out), img, msg, el('p', {}, vtk));
  show();
}

// ---- overlays: chosen tests, or a series --------------------------------------------------------
async function compareView(ids, title, { csl = false } = {}) {
  document.title = `vgl — ${title}`;
  const plots = el('section', { class: 'curves', 'aria-labelledby': 'cmp-title' });
  const list = el('ul', { class: 'members' });
  app.replaceChildren(el('p', { class: 'crumbs' }, el('a', { href: '#/', text: '← laboratory' })), el('h1', { id: 'cmp-title', text: title }), list, plots);
  const board = new CurveBoard(plots, { csl });
  for (const id of ids) {
    const v = await api(`/api/tests/${id}`);
    board.add(v);
    list.append(el('li', {}, el('a', { href: `#/tests/${id}`, text: `#${id} ${v.name}` }), ` — ${v.status}`));
  }
  const tick = liveCurves(board, ids);
  await tick();
}

async function seriesView(sid) {
  const list = await api(`/api/tests?series=${sid}&limit=100`);
  await compareView(list.tests.map((t) => t.id).sort((a, b) => a - b), `Series ${sid}: ${list.tests.length} tests`, { csl: true });
}

// A sweep (POST /api/sweeps, vgl sweep --server): its tests overlaid, then a table of the varied
// values, status and summary numbers of each test (GET /api/sweeps/{id}).
async function sweepView(id) {
  const sweep = await api(`/api/sweeps/${id}`);
  const over = sweep.axes.map((a) => a.path).join(' \u00d7 ');
  await compareView(sweep.tests.map((t) => t.id), `Sweep ${id}: ${sweep.tests.length} tests over ${over}`);
  const { columns, rows } = sweep.table;
  const cell = (v, k) => {
    if (k === 0) return el('td', {}, el('a', { href: `#/tests/${v}`, text: `#${v}` }));
    if (typeof v === 'number') return el('td', { class: 'num', text: Number.isInteger(v) ? String(v) : v.toPrecision(4) });
    return el('td', { text: v === null || v === undefined ? '\u2014' : String(v) });
  };
  const table = el('table', { class: 'sweep-table', 'data-rows': String(rows.length) },
    el('caption', { text: `Each test of sweep ${id}: the values varied, its status and its summary` }),
    el('thead', {}, el('tr', {}, ...columns.map((c) => el('th', { scope: 'col', text: c })))),
    el('tbody', {}, ...rows.map((r) => el('tr', {}, ...r.map(cell)))));
  app.append(el('section', { class: 'sweep-summary', 'aria-labelledby': 'sweep-table-title' },
    el('h2', { id: 'sweep-table-title', text: 'Summary table' }), el('div', { class: 'table-scroll' }, table)));
}

// ---- the lesson --------------------------------------------------------------------------------
const LESSON = [
  {
    id: 'static', title: '1. Loose against dense, sheared undrained',
    presets: ['loose-static-liquefaction', 'dense-dilation'],
    // Both sheared undrained (at constant volume, as the loose preset is), whatever the preset's drainage.
    overrides: { 'dense-dilation': { name: 'Dense, sheared undrained', test: { drainage: 'constant_volume' } } },
    kinds: ['q', 'u', 'path'],
    text: [
      'Both specimens are the same sand, saturated and sealed: the water cannot leave, so the volume stays constant while we shear.',
      'The loose specimen wants to contract. The water takes the load instead: pore pressure rises (r_u goes up), the effective stress p\u2032 falls, and the strength collapses. That is static liquefaction.',
      'The dense specimen wants to dilate. The water is pulled into tension: pore pressure falls, p\u2032 grows and the specimen grows stronger as it is sheared.',
      'Watch the stress path: loose heads left towards the origin, dense climbs right along the critical state line.',
    ],
  },
  {
    id: 'cyclic', title: '2. A loose specimen under cyclic loading',
    presets: ['cyclic-liquefaction'],
    kinds: ['q', 'ru', 'path'],
    text: [
      'An earthquake loads the ground back and forth, far below the static strength.',
      'Each cycle the loose grains settle a little; undrained, that shows as a ratchet of pore pressure (r_u against cycles).',
      'When r_u nears 1 the effective stress is gone: the grains float in the water, the stress path reaches the origin and the strain loops open up. The specimen has liquefied.',
    ],
  },
];

function merge(base, over) {
  const out = structuredClone(base);
  for (const [k, v] of Object.entries(over))
    out[k] = v && typeof v === 'object' && !Array.isArray(v) && out[k] && typeof out[k] === 'object' ? merge(out[k], v) : v;
  return out;
}

async function teachView() {
  document.title = 'vgl — how liquefaction happens';
  const presets = (await api('/api/presets')).presets.map((p) => p.name);
  app.replaceChildren(el('div', { class: 'teach' },
    el('h1', { text: 'How liquefaction happens' }),
    el('p', { class: 'lead', text: 'Sand is grains touching grains; the water between them carries pressure. Shear it without letting the water out, and what the grains want to do decides whether the sand gets stronger or flows.' }),
    ...LESSON.map((step) => lessonStep(step, presets))));
}

function lessonStep(step, known) {
  const missing = step.presets.filter((p) => !known.includes(p));
  const status = el('p', { class: 'step-status', 'aria-live': 'polite', id: `step-${step.id}-status` });
  const run = el('button', { type: 'button', class: 'primary big', id: `run-${step.id}`, text: step.presets.length > 1 ? 'Run both specimens' : 'Run the test', disabled: missing.length > 0 });
  const plots = el('div', { class: 'lesson-plots' });
  const snaps = el('div', { class: 'lesson-snaps' });
  const section = el('section', { class: 'step', id: `step-${step.id}`, 'aria-labelledby': `step-${step.id}-title` },
    el('div', { class: 'explain' }, el('h2', { id: `step-${step.id}-title`, text: step.title }), ...step.text.map((t) => el('p', { text: t })),
      el('p', { class: 'hint', text: `Preset${step.presets.length > 1 ? 's' : ''}: ${step.presets.join(', ')}${step.overrides ? ' (each sheared at constant volume here)' : ''}` }), run, status,
      missing.length ? el('p', { class: 'error', text: `This server lacks the preset ${missing.join(', ')}.` }) : null),
    el('div', { class: 'live' }, plots, snaps));
  run.addEventListener('click', async () => {
    run.disabled = true;
    status.textContent = 'Queuing…';
    try {
      const ids = [];
      for (const name of step.presets) {
        const p = await api(`/api/presets/${name}`);
        const res = await api('/api/tests', { method: 'POST', body: merge(p.request, step.overrides?.[name] || {}) });
        ids.push(res.id);
      }
      await refreshTests();
      plots.textContent = '';
      const board = new CurveBoard(plots, { kinds: step.kinds, csl: true });
      board.label = (e) => (e.view.name || '').replace(/^.*?:\s*/, '') || `#${e.id}`;
      for (const id of ids) board.add(await api(`/api/tests/${id}`));
      const show = () => {
        const vs = ids.map((id) => tests.get(id)).filter(Boolean);
        status.textContent = vs.map((v) => `${v.name}: ${v.status}${v.status === 'running' ? ` ${Math.round(v.progress * 100)}%` : ''}`).join(' · ');
        section.dataset.state = vs.every((v) => v.status === 'done') ? 'done' : vs.some((v) => v.status === 'failed') ? 'failed' : 'running';
        if (section.dataset.state !== 'running') { run.disabled = false; run.textContent = 'Run again'; showSnaps(ids); }
      };
      watch(show);
      const tick = liveCurves(board, ids);
      await tick();
      show();
    } catch (e) { status.textContent = e.message; run.disabled = false; }
  });
  let snapsShown = false;
  async function showSnaps(ids) {
    if (snapsShown) return;
    snapsShown = true;
    for (const id of ids) {
      const box = el('div', { class: 'lesson-snap' }, el('h3', { text: tests.get(id)?.name || `#${id}` }));
      snaps.append(box);
      await snapshotViewer(box, id, null);
    }
  }
  return section;
}

// ---- routing and the page frame --------------------------------------------------------------
async function route() {
  for (const fn of cleanup) fn();
  cleanup = [];
  const hash = location.hash || '#/';
  for (const a of document.querySelectorAll('nav a')) a.setAttribute('aria-current', hash.startsWith(a.getAttribute('href')) && (a.getAttribute('href') !== '#/' || hash === '#/') ? 'page' : 'false');
  app.dataset.view = 'loading';
  scrollTo(0, 0);
  try {
    let m;
    if ((m = hash.match(/^#\/tests\/(\d+)/))) { app.dataset.view = 'test'; await testView(+m[1]); }
    else if ((m = hash.match(/^#\/series\/(\d+)/))) { app.dataset.view = 'series'; await seriesView(+m[1]); }
    else if ((m = hash.match(/^#\/sweeps\/(\d+)/))) { app.dataset.view = 'sweep'; await sweepView(+m[1]); }
    else if ((m = hash.match(/^#\/compare\?ids=([\d,]+)/))) { app.dataset.view = 'compare'; await compareView(m[1].split(',').map(Number), 'Overlay'); }
    else if (hash.startsWith('#/teach')) { app.dataset.view = 'teach'; await teachView(); }
    else { app.dataset.view = 'lab'; await labView(); }
    app.dataset.route = hash;
    app.dataset.ready = 'true';
  } catch (e) {
    app.replaceChildren(el('h1', { text: 'Something went wrong' }), el('p', { class: 'error', text: e.message }));
    app.dataset.ready = 'error';
  }
  const h = app.querySelector('h1, h2');
  if (h && document.activeElement === document.body) h.setAttribute('tabindex', '-1');
}

const contrast = $('#contrast');
const setContrast = (on) => {
  document.documentElement.classList.toggle('contrast', on);
  contrast.setAttribute('aria-pressed', String(on));
  localStorage.setItem('vgl-contrast', on ? '1' : '0');
};
contrast.addEventListener('click', () => { setContrast(!document.documentElement.classList.contains('contrast')); dispatchEvent(new Event('vgl-theme')); });
setContrast(localStorage.getItem('vgl-contrast') === '1');
const setLarger = (on) => {
  document.documentElement.classList.toggle('large', on);
  $('#larger').setAttribute('aria-pressed', String(on));
  localStorage.setItem('vgl-large', on ? '1' : '0');
};
$('#larger').addEventListener('click', () => { setLarger(!document.documentElement.classList.contains('large')); dispatchEvent(new Event('vgl-theme')); });
setLarger(localStorage.getItem('vgl-large') === '1');
addEventListener('hashchange', () => { app.dataset.ready = 'false'; route(); });
route();
void connection;
