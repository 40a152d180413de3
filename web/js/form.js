// The request form, generated from GET /api/schema (the parser's own field table): every field,
// grouped as a lab sheet is, in the units people write (x-shown), checked at the field against
// the schema's bounds before anything is sent. Only fields the preset gave or the user changed
// are sent; the parser fills the rest, so the form never freezes a default the server derives.

const GROUPS = [
  ['specimen', 'Specimen', ['specimen']],
  ['material', 'Material', ['material']],
  ['fluid', 'Pore fluid', ['fluid']],
  ['test', 'Test', ['test']],
  ['output', 'Output', ['output']],
  ['quality', 'Quality and numerics', ['name', 'quality', 'numerics']],
];
const ADVANCED = new Set(['test.consolidation', 'numerics', 'specimen.gradation', 'specimen.gradation_scale',
  'material.kn_n_per_m', 'material.ks_n_per_m', 'material.rolling_friction', 'material.viscous_damping',
  'fluid.max_bulk_modulus_ratio', 'fluid.solver', 'fluid.cell_size_m', 'specimen.seed']);

const CYCLIC = ['test.loading.deviator_amplitude_pa', 'test.loading.axial_strain_amplitude', 'test.loading.cycles',
  'test.loading.frequency_hz', 'test.loading.stop_double_amplitude_strain', 'test.loading.stop_pore_pressure_ratio'];
const isType = (node, t) => node.type === t || (Array.isArray(node.type) && node.type.includes(t));
const scaleOf = (node) => (node['x-shown'] ? node['x-shown'].scale : 1);
const unitOf = (node) => (node['x-shown'] ? node['x-shown'].unit : node['x-unit'] || '');
const shown = (v) => +(+v).toPrecision(10);

function get(obj, path) {
  return path.split('.').reduce((o, k) => (o && typeof o === 'object' ? o[k] : undefined), obj);
}
function put(obj, path, value) {
  const keys = path.split('.');
  let o = obj;
  for (const k of keys.slice(0, -1)) o = o[k] && typeof o[k] === 'object' ? o[k] : (o[k] = {});
  o[keys.at(-1)] = value;
}

// "in [20, 70] %" from a number node's bounds, in shown units.
function boundsText(node) {
  const s = scaleOf(node), u = unitOf(node);
  const b = node.oneOf ? node.oneOf[0] : node.items && !isType(node.items, 'array') ? node.items : node;
  const lo = b.minimum ?? b.exclusiveMinimum, hi = b.maximum ?? b.exclusiveMaximum;
  if (lo === undefined) return '';
  return `in ${b.minimum !== undefined ? '[' : '('}${shown(lo * s)}, ${shown(hi * s)}${b.maximum !== undefined ? ']' : ')'}${u ? ' ' + u : ''}`;
}
function inBounds(b, v) {
  if (b.minimum !== undefined && v < b.minimum) return false;
  if (b.exclusiveMinimum !== undefined && v <= b.exclusiveMinimum) return false;
  if (b.maximum !== undefined && v > b.maximum) return false;
  if (b.exclusiveMaximum !== undefined && v >= b.exclusiveMaximum) return false;
  return true;
}

export class RequestForm {
  constructor(root, schema, { onChange } = {}) {
    this.root = root;
    this.schema = schema;
    this.onChange = onChange || (() => {});
    this.fields = new Map();  // path -> {node, input, error, given}
    this.optionalObjects = new Map();  // "fluid", "test.b_check" -> checkbox
    this.render();
  }

  render() {
    this.root.textContent = '';
    for (const [key, title, tops] of GROUPS) {
      const fs = document.createElement('fieldset');
      fs.className = `group group-${key}`;
      const legend = document.createElement('legend');
      legend.textContent = title;
      fs.append(legend);
      const grid = document.createElement('div');
      grid.className = 'fields';
      fs.append(grid);
      const advanced = document.createElement('details');
      advanced.className = 'advanced';
      const summary = document.createElement('summary');
      summary.textContent = `More ${title.toLowerCase()} settings`;
      const advGrid = document.createElement('div');
      advGrid.className = 'fields';
      advanced.append(summary, advGrid);
      for (const top of tops) {
        const node = this.schema.properties[top];
        if (isType(node, 'object')) this.addObject(top, node, grid, advGrid);
        else this.addField(top, node, ADVANCED.has(top) ? advGrid : grid);
      }
      if (advGrid.children.length) fs.append(advanced);
      this.root.append(fs);
    }
  }

  addObject(path, node, grid, advGrid) {
    if (ADVANCED.has(path)) grid = advGrid;
    let target = grid;
    if (isType(node, 'null')) {
      // An optional object: a switch, and its fields shown while it is on.
      const id = `opt-${path.replace(/\./g, '-')}`;
      const wrap = document.createElement('div');
      wrap.className = 'field switch';
      const box = document.createElement('input');
      box.type = 'checkbox';
      box.id = id;
      const label = document.createElement('label');
      label.htmlFor = id;
      label.textContent = `With ${node.title.toLowerCase()}`;
      const help = document.createElement('small');
      help.textContent = node.description;
      wrap.append(box, label, help);
      grid.append(wrap);
      const inner = document.createElement('div');
      inner.className = 'fields nested';
      inner.hidden = true;
      grid.append(inner);
      box.addEventListener('change', () => { inner.hidden = !box.checked; this.changed(); });
      this.optionalObjects.set(path, { box, inner });
      target = inner;
      advGrid = inner;
    }
    for (const key of node['x-order']) {
      const child = node.properties[key];
      const p = `${path}.${key}`;
      if (isType(child, 'object')) this.addObject(p, child, target, advGrid);
      else this.addField(p, child, ADVANCED.has(p) ? advGrid : target);
    }
  }

  addField(path, node, grid) {
    const id = `f-${path.replace(/\./g, '-')}`;
    const wrap = document.createElement('div');
    wrap.className = 'field';
    const label = document.createElement('label');
    label.htmlFor = id;
    const unit = unitOf(node);
    label.textContent = node.title + (unit && unit !== '%' ? ` (${unit})` : unit === '%' ? ' (%)' : '');
    let input;
    if (node.enum) {
      input = document.createElement('select');
      for (const v of node.enum) {
        const o = document.createElement('option');
        o.value = v;
        o.textContent = v.replace(/_/g, ' ');
        input.append(o);
      }
    } else if (node.items && node.items.prefixItems) {
      input = document.createElement('textarea');
      input.rows = 3;
    } else if (node.oneOf || isType(node, 'array')) {
      input = document.createElement('input');
      input.type = 'text';
      input.inputMode = 'decimal';
    } else {
      input = document.createElement('input');
      input.type = isType(node, 'string') ? 'text' : 'text';
      if (!isType(node, 'string')) input.inputMode = 'decimal';
    }
    input.id = id;
    input.name = path;
    const help = document.createElement('small');
    help.id = `${id}-help`;
    const range = boundsText(node);
    const list = node.oneOf ? '; several, comma-separated, make a series' : isType(node, 'array') && !node.items?.prefixItems ? '; comma-separated' : '';
    help.textContent = [node.description, range && range + list].filter(Boolean).join('; ');
    if (node.items && node.items.prefixItems) help.textContent = `${node.description}; one "diameter mm, percent passing" point per line (or ; between points)`;
    const error = document.createElement('span');
    error.className = 'error';
    error.id = `${id}-error`;
    error.setAttribute('aria-live', 'polite');
    input.setAttribute('aria-describedby', `${help.id} ${error.id}`);
    if (node['x-default-from']) input.placeholder = `from ${node['x-default-from']}`;
    else if (isType(node, 'null') && node.default === undefined) input.placeholder = 'not given';
    wrap.append(label, input);
    if (path.endsWith('friction') && path !== 'specimen.preparation_friction' && path.startsWith('material.friction')) {
      // The coefficient next to its angle, degrees: either one may be typed.
      const deg = document.createElement('input');
      deg.id = `${id}-deg`;
      deg.inputMode = 'decimal';
      deg.className = 'angle';
      const dl = document.createElement('label');
      dl.htmlFor = deg.id;
      dl.textContent = 'or (°)';
      dl.className = 'inline';
      const row = document.createElement('div');
      row.className = 'pair';
      input.replaceWith(row);
      row.append(input, dl, deg);
      wrap.append(row);
      const sync = () => { const mu = parseFloat(input.value); deg.value = Number.isFinite(mu) ? shown((Math.atan(mu) * 180 / Math.PI).toFixed(1)) : ''; };
      input.addEventListener('input', sync);
      deg.addEventListener('input', () => {
        const d = parseFloat(deg.value);
        if (Number.isFinite(d) && d >= 0 && d < 90) { input.value = shown(Math.tan(d * Math.PI / 180).toFixed(4)); this.edited(path); }
      });
      this.syncAngle = sync;
    }
    wrap.append(help, error);
    grid.append(wrap);
    const f = { node, input, error, given: false, wrap };
    this.fields.set(path, f);
    input.addEventListener(node.enum ? 'change' : 'input', () => this.edited(path));
    input.addEventListener('blur', () => this.check(path));
  }

  // A cylinder shows its diameter, a cuboid its width; the cyclic fields show for cyclic loading.
  showShape() {
    const shape = this.fields.get('specimen.shape');
    if (shape) {
      this.fields.get('specimen.diameter_m').wrap.hidden = shape.input.value !== 'cylinder';
      this.fields.get('specimen.width_m').wrap.hidden = shape.input.value !== 'cuboid';
    }
    const type = this.fields.get('test.loading.type');
    if (type) for (const p of CYCLIC) this.fields.get(p).wrap.hidden = type.input.value !== 'cyclic';
  }

  edited(path) {
    if (path === 'specimen.shape' || path === 'test.loading.type') this.showShape();
    // An undrained test needs the coupled pore fluid: switch it on with the drainage.
    const fluid = this.optionalObjects.get('fluid');
    if (path === 'test.drainage' && this.fields.get(path).input.value === 'undrained' && fluid && !fluid.box.checked) {
      fluid.box.checked = true;
      fluid.inner.hidden = false;
    }
    const f = this.fields.get(path);
    f.given = true;
    this.check(path, true);
    if (this.syncAngle && path === 'material.friction') this.syncAngle();
    this.changed();
  }
  changed() { this.onChange(this); }

  // Fills the form from a request (a preset's or {}): what it gives is marked as given.
  load(request) {
    for (const [path, f] of this.fields) {
      const v = get(request, path);
      f.given = v !== undefined && v !== null;
      this.show(f, f.given ? v : f.node.default);
      this.setError(path, '');
    }
    for (const [path, o] of this.optionalObjects) {
      o.box.checked = get(request, path) != null;
      o.inner.hidden = !o.box.checked;
    }
    if (this.syncAngle) this.syncAngle();
    this.showShape();
  }

  show(f, v) {
    const { node, input } = f;
    if (v === undefined || v === null) { input.value = node.enum ? node.enum[0] : ''; return; }
    const s = scaleOf(node);
    if (node.enum || isType(node, 'string')) input.value = v;
    else if (node.items && node.items.prefixItems) input.value = v.map(([d, p]) => `${shown(d * 1e3)}, ${p}`).join('\n');
    else if (Array.isArray(v)) input.value = v.map((x) => shown(x * s)).join(', ');
    else input.value = shown(v * s);
  }

  // The field's value in SI, or {error}; undefined where empty.
  read(path) {
    const { node, input } = this.fields.get(path);
    const text = input.value.trim();
    if (text === '') return undefined;
    if (node.enum || isType(node, 'string')) return text;
    const s = scaleOf(node);
    const num = (t) => (/^[-+]?(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$/i.test(t.trim()) ? parseFloat(t) / s : NaN);
    if (node.items && node.items.prefixItems) return text.split(/[\n;]+/).filter((l) => l.trim()).map((l) => l.split(/[ ,;]+/).filter(Boolean).map(parseFloat)).map(([d, p]) => [d / 1e3, p]);
    if (node.oneOf || isType(node, 'array')) {
      const values = text.split(/[,;\s]+/).filter(Boolean).map(num);
      return node.oneOf && values.length === 1 ? values[0] : values;
    }
    const v = num(text);
    return isType(node, 'integer') && Number.isFinite(v) ? v : v;
  }

  // Checks one field against its schema; shows the message; answers whether it passes.
  check(path, quietWhileTyping = false) {
    const { node } = this.fields.get(path);
    const v = this.read(path);
    let message = '';
    const bad = `${node.title} must be ${boundsText(node)}`;
    if (v === undefined) message = '';
    else if (node.enum) message = node.enum.includes(v) ? '' : `${node.title} must be one of ${node.enum.join(', ')}`;
    else if (isType(node, 'string')) message = v.length > (node.maxLength || 200) ? `${node.title} is too long` : '';
    else if (node.items && node.items.prefixItems) message = v.every((p) => p.length === 2 && p.every(Number.isFinite)) && v.length >= 2 ? '' : `${node.title}: give at least two "diameter mm, percent" points`;
    else {
      const b = node.oneOf ? node.oneOf[0] : node.items || node;
      const values = Array.isArray(v) ? v : [v];
      if (values.some((x) => !Number.isFinite(x))) message = `${node.title} must be a number${Array.isArray(v) ? ' list' : ''} ${boundsText(node)}`;
      else if (values.some((x) => !inBounds(b, x))) message = bad;
      else if (isType(node, 'integer') && !Number.isInteger(v)) message = `${node.title} must be a whole number`;
      else if (node.oneOf && new Set(values).size !== values.length) message = `${node.title}: a series needs distinct values`;
    }
    if (!(quietWhileTyping && message && message.includes('must be a number') && /[.eE+-]$/.test(this.fields.get(path).input.value))) this.setError(path, message);
    return !message;
  }

  setError(path, message) {
    const f = this.fields.get(path);
    if (!f) return false;
    f.error.textContent = message;
    f.input.setAttribute('aria-invalid', message ? 'true' : 'false');
    f.wrap.classList.toggle('invalid', !!message);
    if (message) { const d = f.wrap.closest('details'); if (d) d.open = true; }
    return true;
  }

  // Server errors ({path, message}) shown at their fields; answers those that had no field.
  showErrors(errors) {
    const rest = [];
    for (const e of errors) {
      const path = e.path.replace(/\[\d+\].*$/, '');
      const f = this.fields.get(path);
      if (f) this.setError(path, e.message.startsWith(f.node.title) ? e.message : `${e.message}`);
      else rest.push(e);
    }
    return rest;
  }

  // {request} when every given field passes, else {invalid: [paths]}.
  request() {
    const out = {}, invalid = [];
    for (const [path, f] of this.fields) {
      const objectPath = [...this.optionalObjects.keys()].find((o) => path.startsWith(o + '.'));
      if (objectPath && !this.optionalObjects.get(objectPath).box.checked) continue;
      if (!f.given || f.wrap.hidden) continue;  // hidden: not this shape's or this loading's field
      if (!this.check(path)) { invalid.push(path); continue; }
      const v = this.read(path);
      if (v !== undefined) put(out, path, v);
    }
    for (const [path, o] of this.optionalObjects)
      if (o.box.checked && get(out, path) === undefined) put(out, path, {});
    return invalid.length ? { invalid } : { request: out };
  }
}
