// The browser laboratory in a real browser: Debian's chromium driven by playwright-core, against
// `vgl serve` on a free loopback port with a temp database. Every wait is on the page's state.
// Run by ctest (tests/CMakeLists.txt) as: node --test tests/web/ui.test.mjs
// Env: VGL_BINARY (the vgl program), VGL_SOURCE_DIR, VGL_ARTIFACTS (screenshots go there).
import { test as nodeTest, before, after } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, readFileSync, readdirSync, writeFileSync, rmSync, existsSync } from 'node:fs';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';

const source = process.env.VGL_SOURCE_DIR || path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const binary = process.env.VGL_BINARY || path.join(source, 'build/bin/vgl');
const artifacts = process.env.VGL_ARTIFACTS || path.join(source, 'build/web-artifacts');
const chromiumPath = process.env.VGL_CHROMIUM || '/usr/bin/chromium';
const require = createRequire(path.join(source, 'web/package.json'));
for (const [what, where] of [['chromium (Debian package chromium; scripts/install-deps)', chromiumPath],
  ['web/node_modules (npm ci in web/; scripts/install-deps)', path.join(source, 'web/node_modules/playwright-core')],
  ['web/vendor/uplot (scripts/install-deps copies it)', path.join(source, 'web/vendor/uplot/uPlot.esm.js')]])
  if (!existsSync(where)) throw new Error(`the browser tests need ${what}: ${where} is missing`);
const { chromium } = require('playwright-core');
const axeSource = readFileSync(require.resolve('axe-core/axe.min.js'), 'utf8');

const WAIT = { timeout: 60_000 };
// Each step builds on the one before: after a failure the rest stop at once.
let failed = null;
const test = (name, fn) => nodeTest(name, async () => {
  if (failed) throw new Error(`not run: "${failed}" failed`);
  try {
    await fn();
    assert.deepEqual(pageErrors.splice(0), [], 'errors in the page');
  } catch (e) { failed = name; await shot(`failed-${name.slice(0, 30).replace(/\W+/g, '-')}`).catch(() => {}); throw e; }
});
let server, base, context, page, work;
const posts = [];  // every non-dry POST /api/tests the page sent
const pageErrors = [];  // uncaught errors in the page's scripts

// `vgl serve` on a loopback port (0: a free one) with the suite's database; answers its URL.
async function startServer(port) {
  server = spawn(binary, ['serve', '--port', String(port), '--db', path.join(work, 'vgl.sqlite'), '--workers', '2',
    '--web-root', path.join(source, 'web'), '--presets-dir', path.join(work, 'presets')],
  { stdio: ['ignore', 'ignore', 'pipe'], env: { ...process.env, OMP_NUM_THREADS: '1' } });
  return new Promise((resolve, reject) => {
    let err = '';
    server.stderr.on('data', (d) => {
      err += d;
      const m = err.match(/listening on (http:\/\/[\d.]+:\d+)/);
      if (m) resolve(m[1]);
    });
    server.on('exit', (code) => reject(new Error(`vgl serve exited (${code}): ${err}`)));
  });
}
async function stopServer() {
  const exited = new Promise((resolve) => server.once('exit', resolve));
  server.kill('SIGTERM');
  await exited;
}

before(async () => {
  work = mkdtempSync(path.join(tmpdir(), 'vgl-web-'));
  rmSync(artifacts, { recursive: true, force: true });
  mkdirSync(artifacts, { recursive: true });
  // The shipped presets, the lesson's ones smaller (1000 grains to 6%), so that the suite stays
  // near a minute on 2 shared cores whatever their size; the UI sees the same names.
  const presets = path.join(work, 'presets');
  mkdirSync(presets);
  for (const f of readdirSync(path.join(source, 'presets')).filter((f) => f.endsWith('.json'))) {
    const p = JSON.parse(readFileSync(path.join(source, 'presets', f), 'utf8'));
    if (['loose-static-liquefaction', 'dense-dilation', 'cyclic-liquefaction'].includes(p.name)) {
      p.request.specimen.particles = 1000;
      if (p.request.test.loading.type !== 'cyclic') {
        p.request.test.loading.max_axial_strain = 0.06;
        const snaps = p.request.output?.snapshot_axial_strains;
        if (snaps) p.request.output.snapshot_axial_strains = snaps.filter((e) => e <= 0.06);
      }
      delete p.request.specimen.radius_min_m;
      delete p.request.specimen.radius_max_m;
    }
    writeFileSync(path.join(presets, f), JSON.stringify(p));
  }
  base = await startServer(0);
  context = await chromium.launchPersistentContext(path.join(work, 'profile'), {
    executablePath: chromiumPath,
    headless: true,
    acceptDownloads: true,
    viewport: { width: 1440, height: 1000 },
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
  });
  page = context.pages()[0] || await context.newPage();
  page.on('pageerror', (e) => pageErrors.push(e.message));
  page.on('request', (r) => { if (r.method() === 'POST' && /\/api\/tests$/.test(r.url())) posts.push(r.postDataJSON()); });
});

after(async () => {
  if (context) await context.close();
  if (server) server.kill('SIGTERM');
  if (work) rmSync(work, { recursive: true, force: true });
});

async function open(hash) {
  if (page.url() === `${base}/${hash}`) await page.reload();  // the same hash: no hashchange
  else await page.goto(`${base}/${hash}`);
  await page.waitForFunction((h) => {
    const app = document.querySelector('#app');
    return app.dataset.ready === 'true' && app.dataset.route === (h || '#/');
  }, hash, WAIT);
}

// axe-core on the page as it is: no serious or critical violation.
async function accessible(name) {
  await page.evaluate(axeSource);
  const result = await page.evaluate(() => window.axe.run(document, { resultTypes: ['violations'] }));
  const bad = result.violations.filter((v) => v.impact === 'serious' || v.impact === 'critical');
  assert.deepEqual(bad.map((v) => `${name}: ${v.id} (${v.impact}) ${v.nodes.slice(0, 3).map((n) => n.target.join(' ')).join(', ')}`), []);
}
const shot = (name) => page.screenshot({ path: path.join(artifacts, `${name}.png`), fullPage: true });
const api = async (p) => (await fetch(base + p)).json();

test('the lab page builds its form from /api/schema and passes axe', async () => {
  await open('#/');
  const schema = await api('/api/schema');
  // One input per schema leaf that the form shows (every field of the request).
  for (const p of ['specimen.porosity', 'material.friction', 'test.confining_pressure_pa', 'test.loading.max_axial_strain', 'fluid.bulk_modulus_pa', 'output.record_every_axial_strain', 'quality'])
    assert.equal(await page.locator(`[name="${p}"]`).count(), 1, p);
  assert.equal(schema.properties.specimen.properties.porosity.maximum, 0.7);
  assert.match(await page.textContent('label[for="f-test-confining_pressure_pa"]'), /kPa/);
  await page.waitForSelector('#estimate[data-state="ok"]', WAIT);
  assert.match(await page.textContent('#estimate'), /Estimate: \d+/);
  // The quick preset's 600-grain porosity search makes 1 to 6 trial specimens, seed by seed: the
  // estimate shows the span that gives, around its central figure.
  const [least, most] = (await page.getAttribute('#estimate', 'data-range')).split(',').map(Number);
  const central = Number(await page.getAttribute('#estimate', 'data-seconds'));
  assert.ok(least < central && central < most && most > 3 * least, `${least} < ${central} < ${most}`);
  assert.match(await page.textContent('#estimate'), /\(likely \d[\d.]* s–\d[\d.]* s\)/);
  await accessible('lab');
  await shot('lab');
});

test('a bad field is refused at the form, and nothing is sent', async () => {
  const before = posts.length;
  await page.fill('#f-specimen-porosity', '90');
  await page.locator('#f-specimen-porosity').blur();
  await page.waitForSelector('#f-specimen-porosity[aria-invalid="true"]');
  assert.match(await page.textContent('#f-specimen-porosity-error'), /Porosity must be in \[20, 70\] %/);
  await page.click('#submit');
  await page.waitForSelector('#problems p');
  assert.match(await page.textContent('#problems'), /Not sent: 1 field/);
  assert.equal(posts.length, before);
  await shot('lab-refused');
  await page.fill('#f-specimen-porosity', '40');
  await page.waitForSelector('#f-specimen-porosity[aria-invalid="false"]');
});

let first;
test('the quick preset from the form: the bar moves and the plot fills while it runs', async () => {
  assert.equal(await page.inputValue('#preset'), 'quick');
  // The quick preset runs in about a second; more grains and strain give the page time to
  // show it running (about 5 s on 2 shared cores).
  await page.fill('#f-specimen-particles', '1200');
  await page.fill('#f-test-loading-max_axial_strain', '12');
  await page.waitForSelector('#estimate[data-state="ok"]', WAIT);
  await page.click('#submit');
  await page.waitForSelector('#problems p.ok', WAIT);
  first = +(await page.textContent('#problems p.ok')).match(/test (\d+)/)[1];
  assert.equal(posts.at(-1).name, 'Quick drained demo');
  assert.equal(posts.at(-1).specimen.particles, 1200);
  assert.equal(posts.at(-1).test.loading.max_axial_strain, 0.12);
  // The progress bar moves: the row is running with 0 < progress < 1.
  await page.waitForFunction((id) => {
    const row = document.querySelector(`tr[data-test="${id}"]`);
    return row && row.dataset.status === 'running' && +row.dataset.progress > 0 && +row.dataset.progress < 1;
  }, first, WAIT);
  await shot('queue-running');
  // The test's page: the q plot has points while the test still runs, more once it is done.
  await open(`#/tests/${first}`);
  const running = await page.waitForFunction(() => {
    const n = +(document.querySelector('figure[data-plot="q"]')?.dataset.points || 0);
    const s = document.querySelector('.status-line .status')?.textContent;
    return n > 0 && (s === 'running' || s === 'done') ? { n, s } : null;
  }, null, WAIT).then((h) => h.jsonValue());
  await page.waitForSelector('.status-line .status[data-status="done"]', WAIT);
  await page.waitForFunction((n) => +document.querySelector('figure[data-plot="q"]').dataset.points > n, running.s === 'running' ? running.n : 0, WAIT);
  const rows = (await api(`/api/tests/${first}/curve`)).rows;
  await page.waitForFunction((rows) => +document.querySelector('figure[data-plot="q"]').dataset.points === rows, rows, WAIT);
  assert.ok(running.s === 'running', `the plot should fill while the test runs; it first had points when the test was ${running.s}`);
});

test('the same request again: its estimate says the specimen is ready', async () => {
  await open('#/');
  await page.waitForSelector('#estimate[data-state="ok"]', WAIT);
  // The request the lab sent above (its porosity left at 40% by the refusal's test).
  assert.equal(posts.at(-1).specimen.porosity, 0.4);
  await page.fill('#f-specimen-porosity', '40');
  await page.fill('#f-specimen-particles', '1200');
  await page.fill('#f-test-loading-max_axial_strain', '12');
  await page.waitForFunction(() => document.querySelector('#estimate').dataset.cached === '1', null, WAIT);
  assert.match(await page.textContent('#estimate'), /its specimen is ready \(prepared before\)/);
  await shot('lab-estimate-cached');
  // Another state of these grains was not prepared: estimated in full.
  await page.fill('#f-specimen-porosity', '43');
  await page.waitForFunction(() => { const e = document.querySelector('#estimate'); return e.dataset.state === 'ok' && e.dataset.cached === '0'; }, null, WAIT);
  assert.doesNotMatch(await page.textContent('#estimate'), /ready/);
  await open(`#/tests/${first}`);
});

test('the test page: request, summary, hover readout, downloads; axe', async () => {
  await page.waitForSelector('.summary table.kv tr', WAIT);
  assert.match(await page.textContent('.request pre'), /Quick drained demo/);
  // The run's own estimate of its work, its span, and where the measured time fell.
  const view = await api(`/api/tests/${first}`);
  const [lo, hi] = view.cost.estimate.seconds_range_for_work_done;
  assert.ok(lo < view.cost.estimate.seconds_for_work_done && view.cost.estimate.seconds_for_work_done < hi, `${lo} ${hi}`);
  const row = await page.textContent('.summary tr:has(th:text-is("estimate of the work done")) td');
  assert.match(row, /\(likely [\d.]+ s–[\d.]+ s\); measured [\d.]+ s, (within it|quicker than that|longer than that)/);
  assert.ok(row.endsWith(view.cost.wall_s < lo ? 'quicker than that' : view.cost.wall_s > hi ? 'longer than that' : 'within it'), row);
  const over = page.locator('figure[data-plot="q"] .u-over');
  const box = await over.boundingBox();
  await over.hover({ position: { x: box.width * 0.6, y: box.height * 0.4 } });
  await page.waitForFunction(() => /q \(kPa\) [\d.]+/.test(document.querySelector('figure[data-plot="q"] .readout').textContent));
  // And by keyboard: End reads the last point, the curve's last row.
  const lastStrain = (await api(`/api/tests/${first}/curve`)).data.axial_strain.at(-1) * 100;
  await page.focus('figure[data-plot="q"] .plot-canvas');
  await page.keyboard.press('End');
  const read = await page.textContent('figure[data-plot="q"] .readout');
  assert.ok(Math.abs(parseFloat(read.match(/\(%\) ([\d.e+-]+)/)[1]) - lastStrain) < 1e-3 * Math.max(1, lastStrain), read);
  const [download] = await Promise.all([page.waitForEvent('download'), page.click('figure[data-plot="q"] button:has-text("CSV")')]);
  assert.equal(download.suggestedFilename(), 'q.csv');
  const csv = readFileSync(await download.path(), 'utf8').split('\n');
  assert.equal(csv[0], 'line,x,y');
  assert.equal(csv.filter((l) => l.startsWith('"#')).length, (await api(`/api/tests/${first}/curve`)).rows);
  const [png] = await Promise.all([page.waitForEvent('download'), page.click('figure[data-plot="path"] button:has-text("PNG")')]);
  assert.equal(readFileSync(await png.path()).subarray(1, 4).toString(), 'PNG');
  await page.waitForSelector('.snapshots li, .snapshots img, .snapshots p', WAIT);
  await accessible('test');
  await shot('test');
});

test('snapshots as the renderer will serve them: field and view pickers, a strain slider tied to the curves', async () => {
  // The renderer's list and images (notes/contracts.md), stood in for by the browser's router,
  // so that the viewer is checked before the renderer lands.
  const png = Buffer.from('iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mNkYPhfDwAChwGA60e6kgAAAABJRU5ErkJggg==', 'base64');
  const list = {
    id: first,
    fields: [{ name: 'pore_pressure', label: 'Pore pressure', units: 'kPa' }, { name: 'displacement', label: 'Displacement', units: 'mm' }],
    views: [{ name: 'perspective', label: 'Perspective, near half cut away' }, { name: 'section', label: 'Section' }],
    snapshots: [0, 0.05, 0.1].map((e, n) => ({ index: n, axial_strain: e, stage: 'shearing', png: `/api/tests/${first}/snapshots/${n}.png`, vtk: `/api/tests/${first}/snapshots/${n}.vtu` })),
  };
  const asked = [];
  await page.route(`**/api/tests/${first}/snapshots`, (r) => r.fulfill({ json: list }));
  await page.route(/\/snapshots\/\d+\.png/, (r) => { asked.push(r.request().url()); return r.fulfill({ body: png, contentType: 'image/png' }); });
  await open(`#/tests/${first}`);
  await page.waitForFunction(() => document.querySelector('img.snapshot')?.complete && document.querySelector('img.snapshot').naturalWidth > 0, null, WAIT);
  assert.match(asked.at(-1), /0\.png\?field=pore_pressure&view=perspective&width=640&height=480$/);
  await page.selectOption('#snap-field', 'displacement');
  await page.selectOption('#snap-view', 'section');
  await page.locator('#snap-strain').focus();
  await page.keyboard.press('ArrowRight');
  await page.keyboard.press('ArrowRight');
  await page.waitForFunction(() => /10\.0%/.test(document.querySelector('output[for="snap-strain"]').textContent));
  await page.waitForFunction(() => document.querySelector('figure[data-plot="q"]').dataset.marker === '10', null, WAIT);
  assert.match(asked.at(-1), /2\.png\?field=displacement&view=section/);
  assert.match(await page.getAttribute('img.snapshot', 'alt'), /10\.0%.*Displacement.*Section/);
  await accessible('test with snapshots');
  await shot('test-snapshots');
  await page.unrouteAll();
});

test('the queue reconnects after the server restarts, sending Last-Event-ID, and loses no state', async () => {
  await open('#/');
  await page.waitForSelector('#connection[data-state="open"]', WAIT);
  // A test run while the page listens: its status frames carry ids.
  const quick = async () => (await (await fetch(`${base}/api/tests`, { method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify((await api('/api/presets/quick')).request) })).json()).id;
  const before = await quick();
  await page.waitForSelector(`tr[data-test="${before}"][data-status="done"]`, WAIT);
  const reconnect = page.waitForRequest((r) => r.url().endsWith('/api/events'), WAIT);
  const port = new URL(base).port;
  await stopServer();
  await page.waitForSelector('#connection[data-state="closed"]', WAIT);
  await startServer(port);
  await page.waitForSelector('#connection[data-state="open"]', WAIT);
  // The browser sent the id of the last status event it had (a stored event's row).
  const lastEventId = (await (await reconnect).allHeaders())['last-event-id'];
  assert.match(lastEventId || '', /^\d+$/, `Last-Event-ID: ${lastEventId}`);
  // A test submitted after the restart shows up and finishes in the queue, through the new stream.
  const id = await quick();
  await page.waitForSelector(`tr[data-test="${id}"][data-status="done"]`, WAIT);
  for (const t of (await api('/api/tests')).tests)
    assert.equal(await page.getAttribute(`tr[data-test="${t.id}"]`, 'data-status'), t.status, `test ${t.id}`);
});

test('a series from the form, and two tests overlaid', async () => {
  await open('#/');
  await page.fill('#f-test-confining_pressure_pa', '50, 150');
  await page.waitForFunction(() => /for 2 tests \(a series\)/.test(document.querySelector('#estimate').textContent), null, WAIT);
  await page.click('#submit');
  await page.waitForSelector('#problems p.ok', WAIT);
  const ids = (await page.textContent('#problems p.ok')).match(/test ([\d, ]+)/)[1].split(',').map((s) => +s.trim());
  assert.equal(ids.length, 2);
  assert.deepEqual(posts.at(-1).test.confining_pressure_pa, [50e3, 150e3]);
  for (const id of ids) await page.waitForSelector(`tr[data-test="${id}"][data-status="done"]`, WAIT);
  // Overlay: the first test and one of the series, chosen in the queue.
  await page.check(`tr[data-test="${first}"] input[type="checkbox"]`);
  await page.check(`tr[data-test="${ids[1]}"] input[type="checkbox"]`);
  await page.click('#compare');
  await page.waitForSelector('#app[data-view="compare"][data-ready="true"]', WAIT);
  await page.waitForFunction(() => document.querySelectorAll('figure[data-plot="q"] .legend li').length === 2, null, WAIT);
  await page.waitForFunction(() => [...document.querySelectorAll('figure[data-plot="q"]')].every((f) => +f.dataset.points > 20), null, WAIT);
  assert.doesNotMatch(await page.textContent('figure[data-plot="path"] .legend'), /critical state/);  // only over a series
  await accessible('compare');
  await shot('compare');
  // The series page: both members and the critical state line fitted over them.
  await open(`#/series/${ids[0]}`);
  await page.waitForFunction(() => /critical state line, M = [\d.]+/.test(document.querySelector('figure[data-plot="path"] .legend')?.textContent || ''), null, WAIT);
  await accessible('series');
  await shot('series');
});

test('a sweep (POST /api/sweeps) has its page: the tests overlaid and a summary table; axe', async () => {
  const preset = await api('/api/presets/quick');
  const request = preset.request || preset;
  request.specimen.particles = 300;
  // The sweep's page, not a state: a fixed preparation (a state search scatters on 300 grains).
  request.specimen.porosity = 0.40;
  request.specimen.preparation_friction = 0.1;
  request.test.loading.max_axial_strain = 0.01;
  const r = await fetch(base + '/api/sweeps', {
    method: 'POST', headers: { 'Content-Type': 'application/json' },
    body: JSON.stringify({ request, vary: [{ path: 'material.friction', values: [0.3, 0.6] }] }),
  });
  assert.equal(r.status, 201);
  const { id } = await r.json();
  for (;;) {  // bounded by the test runner's timeout; each poll waits on the server's answer
    const sweep = await api(`/api/sweeps/${id}`);
    if (sweep.tests.every((t) => t.status === 'done')) break;
    assert.ok(sweep.tests.every((t) => t.status !== 'failed'), JSON.stringify(sweep.tests));
    await new Promise((done) => setTimeout(done, 200));
  }
  await open(`#/sweeps/${id}`);
  await page.waitForSelector('table.sweep-table[data-rows="2"]', WAIT);
  const header = await page.$$eval('table.sweep-table th', (ths) => ths.map((th) => th.textContent));
  assert.deepEqual(header.slice(0, 3), ['id', 'material.friction', 'status']);
  const statuses = await page.$$eval('table.sweep-table tbody tr td:nth-child(3)', (tds) => tds.map((td) => td.textContent));
  assert.deepEqual(statuses, ['done', 'done']);
  await page.waitForFunction(() => document.querySelectorAll('figure[data-plot="q"] .legend li').length === 2, null, WAIT);
  await accessible('sweep');
  await shot('sweep');
});

test('the first teaching step runs loose and dense side by side; high contrast', async () => {
  await open('#/teach');
  await accessible('teach');
  await page.click('#run-static');
  await page.waitForFunction(() => document.querySelectorAll('#step-static figure[data-plot="u"] .legend li').length === 2, null, WAIT);
  await page.waitForSelector('#step-static[data-state="done"]', { timeout: 120_000 });
  await page.waitForFunction(() => [...document.querySelectorAll('#step-static figure')].every((f) => +f.dataset.points > 10), null, WAIT);
  // Contractive against dilative, as the lesson says: at the end the loose specimen's excess
  // pore pressure is up, the dense one's down (the presets' names are in the tests' requests).
  const list = (await api('/api/tests?limit=10')).tests;
  const last = {};
  for (const name of ['loose', 'dense']) {
    const t = list.find((x) => x.name.toLowerCase().includes(name));
    assert.ok(t, `a ${name} test in ${list.map((x) => x.name).join(', ')}`);
    last[name] = (await api(`/api/tests/${t.id}/curve`)).data.pore_pressure_pa.at(-1);
  }
  assert.ok(last.loose > 0 && last.dense < last.loose, `loose ends at ${last.loose} Pa, dense at ${last.dense} Pa`);
  await shot('teach');
  await page.click('#contrast');
  await page.waitForSelector('html.contrast #step-static[data-state="done"]', WAIT);
  await accessible('teach, high contrast');
  await shot('teach-contrast');
  await page.click('#contrast');
});

test('r_u is the excess over the back pressure: a back-pressured test starts at 0', async () => {
  // The curve's pore pressure is the absolute over the atmosphere (u0 = the back pressure); the
  // bonded clay preset (500 kPa of back pressure, 200 kPa effective) had plotted r_u from 2.5.
  await open('#/');
  const ru = await page.evaluate(async () => {
    const { curveKinds, curveMeta } = await import('/js/plots.js');
    const curve = { axial_strain: [0, 0.01, 0.02], time_s: [0, 0.1, 0.2], pore_pressure_pa: [500e3, 560e3, 540e3] };
    const test = { confining_pressure_pa: 700e3, back_pressure_pa: 500e3, loading: { frequency_hz: 2 } };
    const meta = curveMeta(curve, test);
    const pick = (id) => curveKinds(true).find((k) => k.id === id).f(curve, meta);
    return { u: pick('u'), cycles: pick('ru'), plain: curveKinds(false).find((k) => k.id === 'u').f(curve, curveMeta(curve, { confining_pressure_pa: 100e3 }))[1] };
  });
  assert.deepEqual(ru.u[1].map((v) => +v.toFixed(6)), [0, 0.3, 0.2]);
  assert.deepEqual(ru.cycles[0].map((v) => +v.toFixed(6)), [0, 0.2, 0.4]);
  assert.deepEqual(ru.cycles[1].map((v) => +v.toFixed(6)), [0, 0.3, 0.2]);
  assert.deepEqual(ru.plain.map((v) => +v.toFixed(6)), [5, 5.6, 5.4]);  // no back pressure: u / sigma'_3c
});

test('tick labels keep the decimals their spacing needs: a sealed test\'s tiny volumetric strain reads', async () => {
  await open('#/');
  const labels = await page.evaluate(async () => {
    const { tickLabels } = await import('/js/plots.js');
    return [tickLabels([0, 0.0002, 0.0004, 0.0006]), tickLabels([0, 2e-6, 4e-6]), tickLabels([0, 10, 20]), tickLabels([0, 0.05, 0.1])];
  });
  for (const l of labels) assert.equal(new Set(l).size, l.length, `labels told apart: ${l}`);
  assert.deepEqual(labels[0], ['0.0000', '0.0002', '0.0004', '0.0006']);
  assert.deepEqual(labels[1], ['0', '2.0e-6', '4.0e-6']);
  assert.deepEqual(labels[2], ['0', '10', '20']);
});

test('a cyclic preset\'s estimate says it is the longest the test may run', async () => {
  await open('#/');
  await page.selectOption('#preset', 'cyclic-liquefaction');
  await page.waitForFunction(() => /at most .* \(it stops earlier where the specimen liquefies\)/.test(document.querySelector('#estimate').textContent), null, WAIT);
  await shot('lab-cyclic-estimate');
  await page.selectOption('#preset', 'quick');
  await page.waitForFunction(() => { const e = document.querySelector('#estimate'); return e.dataset.state === 'ok' && !/at most/.test(e.textContent); }, null, WAIT);
});

test('the second teaching step: the cyclic specimen liquefies, its r_u ratchets up to the criterion', async () => {
  await open('#/teach');
  await page.click('#run-cyclic');
  await page.waitForSelector('#step-cyclic[data-state="done"]', { timeout: 120_000 });
  await page.waitForFunction(() => [...document.querySelectorAll('#step-cyclic figure')].every((f) => +f.dataset.points > 10), null, WAIT);
  assert.equal(await page.locator('#step-cyclic figure[data-plot="ru"]').count(), 1);
  // What the lesson says happens: the test stops at liquefaction, r_u near 1, after several cycles.
  const t = (await api('/api/tests?limit=10')).tests.find((x) => /cyclic/i.test(x.name));
  assert.ok(t, 'the cyclic test is in the queue');
  const view = await api(`/api/tests/${t.id}`);
  assert.equal(view.status, 'done');
  assert.ok(view.summary.cycles_to_liquefaction > 2, `liquefied after ${view.summary.cycles_to_liquefaction} cycles`);
  const u = (await api(`/api/tests/${t.id}/curve`)).data.pore_pressure_pa;
  const p0 = view.request.test.confining_pressure_pa - view.request.test.back_pressure_pa;
  assert.ok(u.at(-1) / p0 >= 0.9, `r_u at the end ${u.at(-1) / p0}`);
  assert.ok(Math.max(...u.slice(0, Math.floor(u.length / 3))) < 0.9 * p0, 'r_u builds up over the cycles, not at once');
  await accessible('teach, cyclic step');
  await shot('teach-cyclic');
});
