// Plots of test curves: uPlot in its x-y mode (mode 2), so that loops and stress paths draw as
// they go, several tests overlaid. The legend, the hover readout and the downloads are ours.
import uPlot from '/vendor/uplot/uPlot.esm.js';

// Okabe-Ito: told apart by people with any colour vision.
export const COLORS = ['#0072B2', '#D55E00', '#009E73', '#CC79A7', '#E69F00', '#56B4E9', '#000000', '#F0E442'];

function range(values, pad = 0.05) {
  let lo = Infinity, hi = -Infinity;
  for (const v of values) if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
  if (lo === Infinity) return [0, 1];
  if (lo === hi) { const d = Math.abs(lo) * 0.1 || 1; return [lo - d, hi + d]; }
  const d = (hi - lo) * pad;
  return [lo - d, hi + d];
}

// Tick labels with as many decimals as the ticks' spacing needs (uPlot's default keeps three, so
// a sealed test's volumetric strain read 0.001, 0.001, 0, 0, ...); below 1e-3, powers of ten.
export function tickLabels(splits) {
  if (splits.length < 2) return splits.map((v) => fmt(v));
  const step = Math.abs(splits[1] - splits[0]) || 1;
  const big = Math.max(...splits.map((v) => Math.abs(v)));
  const decimals = Math.max(0, Math.ceil(-Math.log10(step) - 1e-9));
  if (decimals <= 4 || !(big > 0)) return splits.map((v) => (Object.is(v, -0) ? 0 : v).toFixed(Math.min(decimals, 4)));
  const digits = Math.max(0, Math.ceil(Math.log10(big / step) - 1e-9));
  return splits.map((v) => (v === 0 ? '0' : v.toExponential(digits)));
}

const fmt = (v) => (v == null || !Number.isFinite(v) ? '–' : Math.abs(v) >= 1000 || (Math.abs(v) < 0.01 && v !== 0) ? v.toPrecision(4) : (+v.toPrecision(4)).toString());

// spec: {id, title, x: {label}, y: {label}}; lines: [{label, x: [], y: [], dash}]; extra lines
// (a fitted critical state line) come as lines with dash set.
export class XYPlot {
  constructor(parent, spec) {
    this.spec = spec;
    this.lines = [];
    this.marker = null;  // an x value marked by a vertical line (the snapshot shown)
    const figure = document.createElement('figure');
    figure.className = 'plot';
    figure.dataset.plot = spec.id;
    const caption = document.createElement('figcaption');
    const title = document.createElement('span');
    title.className = 'plot-title';
    title.id = `plot-${spec.id}-${Math.random().toString(36).slice(2, 8)}`;
    title.textContent = spec.title;
    caption.append(title);
    const tools = document.createElement('span');
    tools.className = 'plot-tools';
    for (const [kind, text] of [['csv', 'CSV'], ['json', 'JSON'], ['png', 'PNG']]) {
      const b = document.createElement('button');
      b.type = 'button';
      b.className = 'small';
      b.textContent = text;
      b.setAttribute('aria-label', `Download ${spec.title} as ${text}`);
      b.addEventListener('click', () => this.download(kind));
      tools.append(b);
    }
    caption.append(tools);
    this.canvasBox = document.createElement('div');
    this.canvasBox.className = 'plot-canvas';
    this.canvasBox.setAttribute('role', 'img');
    this.canvasBox.setAttribute('aria-labelledby', title.id);
    // Keyboard: arrows step along a line (Shift: ten points), up and down change line.
    this.canvasBox.tabIndex = 0;
    this.canvasBox.setAttribute('aria-describedby', `${title.id}-keys`);
    this.at = { i: 0, k: -1 };
    this.canvasBox.addEventListener('keydown', (e) => this.key(e));
    this.legend = document.createElement('ul');
    this.legend.className = 'legend';
    this.readout = document.createElement('div');
    this.readout.className = 'readout';
    this.readout.textContent = 'Hover the plot, or focus it and use the arrow keys, to read values.';
    this.readout.id = `${title.id}-keys`;
    this.readout.setAttribute('aria-live', 'polite');
    figure.append(caption, this.canvasBox, this.legend, this.readout);
    parent.append(figure);
    this.figure = figure;
    this.u = null;
    // The axes' colours follow the high-contrast switch.
    const retheme = () => {
      if (!figure.isConnected) return removeEventListener('vgl-theme', retheme);
      if (this.u) { this.shape = null; this.set(this.lines); }
    };
    addEventListener('vgl-theme', retheme);
  }

  // Replaces every line (cheap at these sizes: a few thousand points per test).
  set(lines) {
    this.lines = lines;
    const shape = lines.map((l) => l.label + (l.dash ? '-' : '')).join('|');
    if (!this.u || shape !== this.shape) this.build(shape);
    else this.u.setData(this.data(), true);
    this.drawLegend();
    this.figure.dataset.points = String(lines.reduce((n, l) => n + l.x.length, 0));
  }

  data() {
    return [null, ...this.lines.map((l) => [l.x, l.y])];
  }

  build(shape) {
    this.shape = shape;
    if (this.u) this.u.destroy();
    const width = Math.max(280, this.canvasBox.clientWidth || 420);
    const dark = document.documentElement.classList.contains('contrast');
    const ink = dark ? '#ffffff' : '#222222';
    const grid = dark ? '#555555' : '#e3e3e3';
    // Axis type follows the page's (the lesson's projector size, the larger-text switch).
    const fs = parseFloat(getComputedStyle(this.figure).fontSize) || 16;
    // The y axis as wide as its longest tick label needs (0.0006, 2.0e-6), its title clear of them.
    const widthFor = (values) => Math.round(fs * 2.3 + fs * 0.52 * Math.max(3, ...(values || []).map((v) => String(v).length)));
    const axis = (label, vertical) => ({ label, stroke: ink, grid: { stroke: grid, width: 1 }, ticks: { stroke: grid }, values: (u, splits) => tickLabels(splits),
      labelSize: Math.round(fs * 1.5), size: vertical ? (u, values) => widthFor(values) : Math.round(fs * 3.5),
      font: `${Math.round(fs * 0.85)}px system-ui`, labelFont: `${Math.round(fs * 0.95)}px system-ui` });
    const self = this;
    this.u = new uPlot({
      mode: 2,
      width,
      height: Math.round(width * 0.62),
      legend: { show: false },
      cursor: { drag: { x: false, y: false, setScale: false }, points: { show: false } },
      scales: {
        x: { time: false, range: () => range(this.lines.flatMap((l) => l.x)) },
        y: { range: () => range(this.lines.flatMap((l) => l.y)) },
      },
      axes: [axis(this.spec.x.label, false), axis(this.spec.y.label, true)],
      series: [{}, ...this.lines.map((l, i) => ({
        label: l.label,
        stroke: l.color || COLORS[i % COLORS.length],
        width: l.dash ? 2 : 2.5,
        dash: l.dash ? [8, 6] : undefined,
        paths: uPlot.paths.linear(),
        points: { show: false },
        facets: [{ scale: 'x', auto: true }, { scale: 'y', auto: true }],
      }))],
      hooks: {
        draw: [(u) => self.drawMarker(u)],
      },
    }, this.data(), this.canvasBox);
    this.u.over.addEventListener('mousemove', (e) => self.hover(e.offsetX, e.offsetY));
  }

  drawLegend() {
    this.legend.textContent = '';
    this.lines.forEach((l, i) => {
      const li = document.createElement('li');
      const sw = document.createElement('span');
      sw.className = 'swatch' + (l.dash ? ' dashed' : '');
      sw.style.borderColor = l.color || COLORS[i % COLORS.length];
      li.append(sw, document.createTextNode(l.label));
      this.legend.append(li);
    });
  }

  // The nearest point of any line, in screen distance.
  hover(left, top) {
    const u = this.u;
    let best = null;
    this.lines.forEach((l, i) => {
      for (let k = 0; k < l.x.length; k++) {
        const dx = u.valToPos(l.x[k], 'x') - left, dy = u.valToPos(l.y[k], 'y') - top;
        const d = dx * dx + dy * dy;
        if (!best || d < best.d) best = { d, i, k };
      }
    });
    if (!best) return;
    this.at = { i: best.i, k: best.k };
    this.read();
  }

  read() {
    const l = this.lines[this.at.i];
    if (!l || !l.x.length) return;
    this.readout.textContent = `${l.label}: ${this.spec.x.label} ${fmt(l.x[this.at.k])}, ${this.spec.y.label} ${fmt(l.y[this.at.k])}`;
  }

  key(e) {
    const step = { ArrowRight: 1, ArrowLeft: -1, Home: -Infinity, End: Infinity }[e.key];
    const line = { ArrowUp: -1, ArrowDown: 1 }[e.key];
    if (step === undefined && line === undefined) return;
    e.preventDefault();
    const n = this.lines.length;
    if (!n) return;
    if (line) this.at.i = (this.at.i + line + n) % n;
    const len = this.lines[this.at.i].x.length;
    if (step) this.at.k = Math.max(0, Math.min(len - 1, (this.at.k < 0 ? 0 : this.at.k) + step * (e.shiftKey ? 10 : 1)));
    this.at.k = Math.max(0, Math.min(len - 1, this.at.k));
    this.read();
  }

  setMarker(x) {
    this.marker = x;
    this.figure.dataset.marker = x ?? '';
    if (this.u) this.u.redraw(false);
  }

  drawMarker(u) {
    if (this.marker == null) return;
    const px = u.valToPos(this.marker, 'x', true);
    const ctx = u.ctx;
    ctx.save();
    ctx.strokeStyle = '#c00000';
    ctx.lineWidth = 2 * devicePixelRatio;
    ctx.setLineDash([4 * devicePixelRatio, 4 * devicePixelRatio]);
    ctx.beginPath();
    ctx.moveTo(px, u.bbox.top);
    ctx.lineTo(px, u.bbox.top + u.bbox.height);
    ctx.stroke();
    ctx.restore();
  }

  download(kind) {
    const name = `${this.spec.id}`;
    if (kind === 'png') {
      const canvas = this.canvasBox.querySelector('canvas');
      if (canvas) save(canvas.toDataURL('image/png'), `${name}.png`);
      return;
    }
    if (kind === 'json') {
      const body = { title: this.spec.title, x: this.spec.x.label, y: this.spec.y.label, lines: this.lines.map((l) => ({ label: l.label, x: l.x, y: l.y })) };
      save(URL.createObjectURL(new Blob([JSON.stringify(body, null, 1)], { type: 'application/json' })), `${name}.json`);
      return;
    }
    const rows = ['line,x,y'];
    for (const l of this.lines) for (let k = 0; k < l.x.length; k++) rows.push(`"${l.label.replace(/"/g, '""')}",${l.x[k]},${l.y[k]}`);
    save(URL.createObjectURL(new Blob([rows.join('\n') + '\n'], { type: 'text/csv' })), `${name}.csv`);
  }

  resize() {
    if (!this.u) return;
    const width = Math.max(280, this.canvasBox.clientWidth || 420);
    this.u.setSize({ width, height: Math.round(width * 0.62) });
  }
}

function save(href, filename) {
  const a = document.createElement('a');
  a.href = href;
  a.download = filename;
  document.body.append(a);
  a.click();
  a.remove();
}

// What the curves need of a test besides its curve: the effective confining pressure and the back
// pressure (the curve's pore pressure is absolute over the atmosphere: u0 = back pressure, so
// r_u = (u - u_back) / sigma'_3c), and the cyclic frequency.
export function curveMeta(curve, test = {}) {
  const back = test.back_pressure_pa || 0;
  return { curve, backPressure: back, effectiveConfining: (test.confining_pressure_pa || 1) - back, frequency: test.loading?.frequency_hz || 1 };
}
const excessRatio = (c, t) => c.pore_pressure_pa.map((u) => (u - t.backPressure) / t.effectiveConfining);

// The curves a test page shows: [id, title, x label, y label, (test) => {x, y}] from the
// curve's columns (SI) to the units people read.
const kPa = (v) => v / 1e3, pct = (v) => v * 100;
export function curveKinds(cyclic) {
  const list = [
    { id: 'q', title: 'Deviator stress q against axial strain', x: '\u03b5a (%)', y: 'q (kPa)', f: (c) => [c.axial_strain.map(pct), c.q_pa.map(kPa)] },
    { id: 'u', title: 'Excess pore pressure ratio r_u against axial strain', x: '\u03b5a (%)', y: 'r_u = \u0394u / \u03c3\u2032\u2083c', f: (c, t) => [c.axial_strain.map(pct), excessRatio(c, t)] },
    { id: 'ev', title: 'Volumetric strain against axial strain', x: '\u03b5a (%)', y: '\u03b5v (%)', f: (c) => [c.axial_strain.map(pct), c.volumetric_strain.map(pct)] },
    { id: 'path', title: 'Effective stress path q against p\u2032', x: 'p\u2032 (kPa)', y: 'q (kPa)', f: (c) => [c.p_eff_pa.map(kPa), c.q_pa.map(kPa)], csl: true },
    { id: 'ratio', title: 'Stress ratio q/p\u2032 against axial strain', x: '\u03b5a (%)', y: 'q / p\u2032', f: (c) => [c.axial_strain.map(pct), c.stress_ratio] },
  ];
  if (cyclic) list.push({ id: 'ru', title: 'r_u against cycles', x: 'cycles', y: 'r_u', f: (c, t) => [c.time_s.map((s) => (s - c.time_s[0]) * t.frequency), excessRatio(c, t)] });
  return list;
}

// The critical state line through the origin, q = M p', fitted (least squares) to each test's
// last point; with M, phi'_cs = asin(3M / (6 + M)).
export function criticalStateLine(tests) {
  let sxy = 0, sxx = 0, pmax = 0;
  for (const t of tests) {
    const c = t.curve;
    if (!c || !c.q_pa || c.q_pa.length < 2) continue;
    const p = c.p_eff_pa.at(-1) / 1e3, q = c.q_pa.at(-1) / 1e3;
    sxy += p * q; sxx += p * p; pmax = Math.max(pmax, ...c.p_eff_pa.map((v) => v / 1e3));
  }
  if (sxx === 0 || tests.length < 2) return null;
  const M = sxy / sxx;
  return { M, phi: Math.asin((3 * M) / (6 + M)) * 180 / Math.PI, x: [0, pmax], y: [0, M * pmax] };
}
