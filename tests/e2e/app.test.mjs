// End-to-end tests of the web app in headless Chromium (playwright-core + Debian chromium).
// Starts tools/serve.mjs on a free port, drives the page through its stable hooks
// (data-testid file-input / status / hex-count / min-scaled-jacobian, window.__hexmesh),
// compares against the native CLI (build/native/hexmesh), saves screenshots into
// tests/e2e/screenshots/, prints "N passed, M failed" and exits non-zero on any failure.
//
// Usage: node tests/e2e/app.test.mjs [--only name,name] [--keep-open]
// Env: HEXMESH_SHARED_DIR (default <repo>/../shared), CHROMIUM (default /usr/bin/chromium),
//      E2E_MODEL (default sphere), E2E_BIG_MODEL (default rocker_arm),
//      E2E_BIG_PARAMS (form fields for the long-task run, default none), E2E_LONGTASK_STRICT=1 (fail over 100 ms).
import { chromium } from 'playwright-core';
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { runAppStateTests } from './app_state.mjs';

const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
const SHARED = process.env.HEXMESH_SHARED_DIR || path.resolve(REPO, '../shared');
const SHOTS = path.join(REPO, 'tests/e2e/screenshots');
const CLI = path.join(REPO, 'build/native/hexmesh');
const WASM = path.join(REPO, 'build/wasm/hexmesh.mjs');
const MODEL = path.join(SHARED, 'corpus/public', `${process.env.E2E_MODEL || 'sphere'}.stl`);
const BIG_MODEL = path.join(SHARED, 'corpus/public', `${process.env.E2E_BIG_MODEL || 'rocker_arm'}.stl`);
const BAD_MODEL = path.join(SHARED, 'corpus/bad/truncated_binary_anchor.stl');
const EMPTY_MODEL = path.join(SHARED, 'corpus/bad/empty.stl');
// The 1M-hex responsiveness run (max-level=3, ~90 s) is a benchmark: tools/bench sets
// E2E_BIG_PARAMS=max-level=3,boundary-matching=0 E2E_LONGTASK_STRICT=1 (the 1M-hex core). In npm test the big model meshes at the
// defaults and the longest task is only reported.
const LONGTASK_STRICT = process.env.E2E_LONGTASK_STRICT === '1';
const BIG_PARAMS = (process.env.E2E_BIG_PARAMS ?? '').split(',').filter(Boolean)
  .map((kv) => kv.split('='));
const MESH_TIMEOUT = 300000;
const ONLY = argList('--only');

const results = [];
let server, ctx, page, baseUrl;
const consoleErrors = [];

function argList(flag) {
  const i = process.argv.indexOf(flag);
  return i > 0 ? process.argv[i + 1].split(',') : null;
}

function check(cond, message) {
  if (!cond) throw new Error(message);
}

async function test(name, fn) {
  if (ONLY && !ONLY.includes(name)) return;
  const t0 = Date.now();
  try {
    await fn();
    results.push({ name, ok: true });
    console.log(`ok   ${name} (${((Date.now() - t0) / 1000).toFixed(1)} s)`);
  } catch (e) {
    results.push({ name, ok: false, error: e.message });
    console.log(`FAIL ${name}: ${e.message}`);
    await shot(`fail_${name}`).catch(() => {});
  }
}

async function shot(name) {
  fs.mkdirSync(SHOTS, { recursive: true });
  await page.screenshot({ path: path.join(SHOTS, `${name}.png`) });
}

/** Starts tools/serve.mjs with PORT=0 and resolves with its URL. */
function startServer() {
  return new Promise((resolve, reject) => {
    const child = spawn(process.execPath, [path.join(REPO, 'tools/serve.mjs')], {
      env: { ...process.env, PORT: '0' }, stdio: ['ignore', 'pipe', 'inherit'],
    });
    const timer = setTimeout(() => reject(new Error('serve.mjs printed no URL')), 10000);
    child.stdout.on('data', (d) => {
      const m = /http:\/\/localhost:(\d+)\//.exec(String(d));
      if (m) { clearTimeout(timer); resolve({ child, url: `http://localhost:${m[1]}/` }); }
    });
    child.on('exit', (code) => reject(new Error(`serve.mjs exited (${code})`)));
  });
}

async function status() {
  return page.getByTestId('status').textContent();
}

/** Waits until the status is 'done' / 'error: ...' / 'cancelled' and returns it. */
async function waitSettled(prevRuns, timeout = MESH_TIMEOUT) {
  await page.waitForFunction((n) => {
    const h = window.__hexmesh;
    return h && h.runs > n && /^(done|error|cancelled)/.test(h.status);
  }, prevRuns, { timeout, polling: 100 });
  return status();
}

/** Opens the app without the bundled model (web/?model=none) and waits until it is ready:
    for the tests that mesh a file of their own (the bundled fandisk takes ~30 s to mesh in
    the browser, and default_model checks it once). */
async function openWithoutModel() {
  await page.goto(new URL('web/?model=none', baseUrl).href);
  await page.waitForFunction(() => window.__hexmesh && window.__hexmesh.ready && /^ready/.test(window.__hexmesh.status),
    null, { timeout: 60000 });
}

async function runs() {
  return page.evaluate(() => window.__hexmesh.runs);
}

async function meshFile(file) {
  const n = await runs();
  await page.getByTestId('file-input').setInputFiles(file);
  return waitSettled(n);
}

/** Drops a file on the 3D view through a synthetic DataTransfer drop event. */
async function dropFile(file) {
  const n = await runs();
  const b64 = fs.readFileSync(file).toString('base64');
  const dt = await page.evaluateHandle(([data, name]) => {
    const d = new DataTransfer();
    const bytes = Uint8Array.from(atob(data), (c) => c.charCodeAt(0));
    d.items.add(new File([bytes], name, { type: 'model/stl' }));
    return d;
  }, [b64, path.basename(file)]);
  await page.dispatchEvent('#viewport', 'drop', { dataTransfer: dt });
  return waitSettled(n);
}

/** Hex count and quality of the native CLI on the same model with default options. */
function nativeReport(model) {
  check(fs.existsSync(CLI), `native CLI not built: ${CLI} is missing (build it with cmake first)`);
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'hexmesh-e2e-'));
  const out = path.join(dir, 'x.vtk'), rep = path.join(dir, 'r.json');
  const r = spawnSync(CLI, [model, '-o', out, '--report', rep], { encoding: 'utf8', timeout: 300000 });
  check(fs.existsSync(rep), `native CLI wrote no report (exit ${r.status}): ${(r.stderr || '').slice(0, 400)}`);
  const report = JSON.parse(fs.readFileSync(rep, 'utf8'));
  fs.rmSync(dir, { recursive: true, force: true });
  return report;
}

async function waitViews() {
  await page.waitForFunction(() => !window.__hexmesh.viewerBusy(), null, { timeout: 60000 });
  await page.waitForTimeout(150);
}

/**
 * Parses a legacy VTK unstructured grid (ASCII or BINARY): returns {points, cells, types}
 * after checking the header and that every section is complete.
 */
export function parseVtk(bytes) {
  const buf = Buffer.from(bytes);
  let pos = 0;
  const line = () => {
    if (pos >= buf.length) throw new Error('VTK: file ends early');
    const end = buf.indexOf(10, pos);
    const s = buf.toString('latin1', pos, end < 0 ? buf.length : end).trim();
    pos = end < 0 ? buf.length : end + 1;
    return s;
  };
  check(line().startsWith('# vtk DataFile Version'), 'VTK: bad header line');
  line();
  const mode = line().toUpperCase();
  check(mode === 'ASCII' || mode === 'BINARY', `VTK: expected ASCII or BINARY, got ${mode}`);
  const ascii = mode === 'ASCII';
  let s = line();
  while (s === '') s = line();
  check(/^DATASET UNSTRUCTURED_GRID/i.test(s), `VTK: expected DATASET UNSTRUCTURED_GRID, got ${s}`);
  const nextKey = () => { let t = line(); while (t === '') t = line(); return t; };
  const readNumbers = (count, size, reader) => {
    const out = [];
    if (ascii) {
      while (out.length < count) {
        const t = line();
        if (t) out.push(...t.split(/\s+/).map(Number));
      }
      return out;
    }
    check(pos + count * size <= buf.length, 'VTK: binary data ends early');
    for (let i = 0; i < count; i++) out.push(reader(pos + i * size));
    pos += count * size;
    if (buf[pos] === 10) pos++;
    return out;
  };
  const pts = nextKey().split(/\s+/);
  check(pts[0].toUpperCase() === 'POINTS', `VTK: expected POINTS, got ${pts[0]}`);
  const nPoints = Number(pts[1]);
  const dsize = /double/i.test(pts[2]) ? 8 : 4;
  const xyz = readNumbers(nPoints * 3, dsize, (o) => (dsize === 8 ? buf.readDoubleBE(o) : buf.readFloatBE(o)));
  check(xyz.every(Number.isFinite), 'VTK: non-finite coordinate');
  let cl = nextKey().split(/\s+/);
  if (/^OFFSETS/i.test(cl[0])) throw new Error('VTK 5 OFFSETS/CONNECTIVITY layout not handled by this parser');
  check(cl[0].toUpperCase() === 'CELLS', `VTK: expected CELLS, got ${cl[0]}`);
  const nCells = Number(cl[1]), size = Number(cl[2]);
  const conn = readNumbers(size, 4, (o) => buf.readInt32BE(o));
  for (let i = 0, c = 0; c < nCells; c++) {
    check(conn[i] === 8, `VTK: cell ${c} has ${conn[i]} nodes, expected 8`);
    for (let k = 1; k <= 8; k++) check(conn[i + k] >= 0 && conn[i + k] < nPoints, `VTK: cell ${c} node out of range`);
    i += 9;
  }
  const ct = nextKey().split(/\s+/);
  check(ct[0].toUpperCase() === 'CELL_TYPES' && Number(ct[1]) === nCells, `VTK: bad CELL_TYPES line ${ct.join(' ')}`);
  const types = readNumbers(nCells, 4, (o) => buf.readInt32BE(o));
  check(types.every((t) => t === 12), 'VTK: a cell type is not 12 (VTK_HEXAHEDRON)');
  return { points: nPoints, cells: nCells };
}

async function main() {
  check(fs.existsSync(MODEL), `model missing: ${MODEL}`);
  if (!fs.existsSync(WASM)) console.log(`note: ${WASM} is missing, the page cannot load the core (tests will fail)`);
  ({ child: server, url: baseUrl } = await startServer());
  const userDataDir = fs.mkdtempSync(path.join(os.tmpdir(), 'hexmesh-chromium-'));
  ctx = await chromium.launchPersistentContext(userDataDir, {
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true, acceptDownloads: true,
    args: ['--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
      '--disable-background-networking', '--disable-component-update', '--disable-sync'],
    viewport: { width: 1440, height: 900 },
  });
  page = ctx.pages()[0] || await ctx.newPage();
  page.on('pageerror', (e) => consoleErrors.push(`pageerror: ${e.message}`));
  page.on('console', (m) => { if (m.type() === 'error') consoleErrors.push(m.text()); });
  try {
    await runTests();
  } finally {
    await ctx.close().catch(() => {});
    server.kill();
    fs.rmSync(userDataDir, { recursive: true, force: true });
  }
}

async function runTests() {
  let native = null;

  await test('default_model', async () => {
    await page.goto(baseUrl);
    check(page.url().endsWith('/web/'), `/ did not redirect to /web/ (${page.url()})`);
    await page.waitForFunction(() => window.__hexmesh && /^(done|error)/.test(window.__hexmesh.status),
      null, { timeout: MESH_TIMEOUT, polling: 200 });
    const st = await status();
    check(st === 'done', `default model did not mesh: status '${st}'`);
    const hexes = Number(await page.getByTestId('hex-count').textContent());
    check(hexes > 0, `hex-count is ${hexes}`);
    await waitViews();
    await shot('default_model');
  });

  await test('file_input_matches_native_cli', async () => {
    const st = await meshFile(MODEL);
    check(st === 'done', `status '${st}'`);
    native = nativeReport(MODEL);
    const web = Number(await page.getByTestId('hex-count').textContent());
    check(native.mesh && Number.isFinite(native.mesh.hexes), 'native report has no mesh.hexes');
    check(web === native.mesh.hexes, `web hex-count ${web} != native CLI ${native.mesh.hexes}`);
    const sjText = await page.getByTestId('min-scaled-jacobian').textContent();
    const nq = native.quality && native.quality.min_scaled_jacobian;
    check(Number.isFinite(nq), `native report has no quality.min_scaled_jacobian (${JSON.stringify(native.quality)})`);
    check(sjText.trim() !== '' && Number.isFinite(Number(sjText)), `web min SJ is '${sjText}', not a number`);
    check(Math.abs(Number(sjText) - nq) < 1e-3, `min SJ web ${sjText} vs native ${nq}`);
    // The stage's own estimate of the fit, as the native report gives it.
    const fitText = await page.getByTestId('fit-stats').textContent();
    const nf = native.final && native.final.fit;
    check(nf && Number.isFinite(nf.gap), `native report has no final.fit (${JSON.stringify(native.final && native.final.fit)})`);
    check(fitText.includes(`${(100 * nf.gap).toFixed(2)} %`), `fit panel '${fitText}' lacks the native gap ${nf.gap}`);
    await waitViews();
    await shot('file_input');
  });

  await test('view_toggles', async () => {
    const av = await page.evaluate(() => window.__hexmesh.available());
    for (const name of ['surface', 'features', 'grid', 'core', 'matched', 'final']) {
      const box = page.getByTestId(`view-${name}`);
      if (!av[name]) {
        check(await box.isDisabled(), `${name} is not available but its toggle is enabled`);
        const label = await page.locator(`label[for=view-${name}]`).textContent();
        check(/not available/.test(label), `${name}: no 'not available' badge`);
        continue;
      }
      const before = await box.isChecked();
      await box.click();
      await waitViews();
      const views = await page.evaluate(() => window.__hexmesh.views());
      check(views[name] === !before, `${name} toggle did not change the view state`);
      if (!before && ['grid', 'core', 'matched', 'final'].includes(name)) {
        const b = await page.evaluate((s) => window.__hexmesh.builds()[s], name);
        check(b && b.faceCount > 0, `${name}: no faces built after enabling`);
        await shot(`view_${name}`);
      }
      await box.click();
      await waitViews();
    }
    const top = ['final', 'matched', 'core', 'grid'].find((s) => av[s]);
    check(top, 'no hex stage available at all');
    const shown = await page.evaluate(() => window.__hexmesh.views());
    check(shown[top], `${top} not shown after the toggles round trip`);
  });

  await test('clipping_and_filter', async () => {
    const av = await page.evaluate(() => window.__hexmesh.available());
    const top = ['final', 'matched', 'core', 'grid'].find((s) => av[s]);
    const full = await page.evaluate((s) => window.__hexmesh.builds()[s], top);
    await page.check('#clip-on');
    await waitViews();
    const half = await page.evaluate((s) => window.__hexmesh.builds()[s], top);
    check(half.shownCells < full.shownCells && half.shownCells > 0,
      `clip at the middle kept ${half.shownCells} of ${full.shownCells} cells`);
    check(half.faceCount > 0, 'clipped view has no faces');
    await shot('clip_x');
    await page.check('input[name=clip-axis][value="2"]');
    // Moving the plane along z keeps one side: the shown count must change strictly
    // monotonically (all up or all down) and stay strictly between 0 and the whole mesh.
    const alongZ = [];
    for (const pos of ['750', '500', '250']) {
      await page.fill('#clip-pos', pos);
      await page.dispatchEvent('#clip-pos', 'input');
      await waitViews();
      alongZ.push((await page.evaluate((s) => window.__hexmesh.builds()[s], top)).shownCells);
    }
    const quarter = { shownCells: alongZ[2] };
    const up = alongZ[0] < alongZ[1] && alongZ[1] < alongZ[2];
    const down = alongZ[0] > alongZ[1] && alongZ[1] > alongZ[2];
    check((up || down) && alongZ.every((c) => c > 0 && c < full.shownCells),
      `z clip at 75/50/25% showed ${alongZ.join('/')} of ${full.shownCells} cells (not strictly monotone inside (0, all))`);
    await page.check('#clip-flip');
    await waitViews();
    const flipped = await page.evaluate((s) => window.__hexmesh.builds()[s], top);
    check(flipped.shownCells + quarter.shownCells === full.shownCells,
      `flip: ${flipped.shownCells} + ${quarter.shownCells} != ${full.shownCells}`);
    await shot('clip_z_flip');
    await page.uncheck('#clip-on');
    await page.check('#filter-on');
    await waitViews();
    const filtered = await page.evaluate((s) => window.__hexmesh.builds()[s], top);
    // The default threshold 0.5 is a bin edge of the report's 20-bin histogram over [-1, 1]:
    // the cells below it are the first 15 bins, counted by the native CLI on the same model.
    check(Number(await page.locator('#filter-sj').inputValue()) === 0.5, 'filter threshold is not 0.5');
    const hist = native && native.output_stage === top && native.quality && native.quality.sj_histogram;
    check(Array.isArray(hist) && hist.length === 20,
      `no native ${top} sj_histogram to compare the filter with (native output_stage ${native && native.output_stage})`);
    const below = hist.slice(0, 15).reduce((a, b) => a + b, 0);
    check(filtered.shownCells === below,
      `filter 'SJ < 0.5' shows ${filtered.shownCells} of ${full.shownCells} cells; the native report has ${below} below 0.5`);
    // Every scaled Jacobian is <= 1, so a threshold above 1 must show the whole mesh.
    await page.evaluate(() => window.__hexmesh._viewer.setFilter({ on: true, maxSj: 1.01 }));
    await waitViews();
    const all = await page.evaluate((s) => window.__hexmesh.builds()[s], top);
    check(all.shownCells === full.shownCells, `filter 'SJ < 1.01' shows ${all.shownCells} of ${full.shownCells} cells`);
    await page.evaluate(() => window.__hexmesh._viewer.setFilter({ on: true, maxSj: 0.5 }));
    await page.selectOption('#colour-mode', 'level');
    await waitViews();
    check(/Refinement level/.test(await page.locator('#legend').textContent()), 'no level legend');
    await shot('filter_level_colours');
    await page.uncheck('#filter-on');
    await page.selectOption('#colour-mode', 'sj');
    await waitViews();
    check(/Scaled Jacobian/.test(await page.locator('#legend').textContent()), 'no SJ legend');
  });

  await test('export_vtk', async () => {
    const stage = await page.locator('#export-stage').inputValue();
    check(stage, 'no stage to export');
    const [dl] = await Promise.all([page.waitForEvent('download', { timeout: 60000 }),
      page.locator('#export-buttons button[data-format=vtk]').click()]);
    const file = await dl.path();
    const vtk = parseVtk(fs.readFileSync(file));
    const expect = await page.evaluate((s) => window.__hexmesh.last.meshHexes[s], stage);
    check(vtk.cells === expect, `exported ${stage} .vtk has ${vtk.cells} cells, the ${stage} mesh has ${expect}`);
    console.log(`     exported ${dl.suggestedFilename()}: ${vtk.points} points, ${vtk.cells} hexes`);
  });

  await test('bad_file_drop_then_good', async () => {
    const st = await dropFile(BAD_MODEL);
    check(/^error: .+/.test(st), `bad file: status '${st}'`);
    check(await page.getByTestId('hex-count').textContent() === '—', 'stale hex count shown after an error');
    console.log(`     ${st}`);
    await shot('bad_file');
    const st2 = await meshFile(EMPTY_MODEL);
    check(/^error: .+/.test(st2), `empty file: status '${st2}'`);
    console.log(`     ${st2}`);
    const st3 = await dropFile(MODEL);
    check(st3 === 'done', `good file after bad: status '${st3}'`);
    if (native) {
      const web = Number(await page.getByTestId('hex-count').textContent());
      check(web === native.mesh.hexes, `after the bad file: ${web} != native ${native.mesh.hexes}`);
    }
  });

  await test('parameters_validation', async () => {
    await page.locator('#params-card summary').click();
    const first = page.locator('#params input[data-kind=number], #params input[data-kind=integer]').first();
    check(await first.count() === 1, 'no numeric parameter field');
    const orig = await first.inputValue();
    await first.fill('-1e9');
    const invalid = await first.evaluate((el) => !el.checkValidity());
    check(invalid, `out-of-range value -1e9 accepted by the form field ${await first.getAttribute('id')}`);
    let n = await runs();
    await page.click('#remesh');
    let st = await waitSettled(n);
    check(/^error: /.test(st), `invalid parameter not refused: status '${st}'`);
    await first.fill(orig);
    // The level range: max-level above the core's limit is refused by the form.
    const level = page.locator('#opt-max-level');
    const levelOrig = await level.inputValue();
    await level.fill('99');
    await level.dispatchEvent('input');
    check(await level.evaluate((el) => !el.checkValidity()), 'max-level 99 accepted by the form');
    n = await runs();
    await page.click('#remesh');
    st = await waitSettled(n);
    check(/^error: .*max-level/.test(st), `max-level 99 not refused, naming the field: status '${st}'`);
    await level.fill(levelOrig);
    await level.dispatchEvent('input');
    n = await runs();
    await page.click('#remesh');
    st = await waitSettled(n);
    check(st === 'done', `re-mesh with defaults: status '${st}'`);
    await page.locator('#params-card summary').click();
  });

  // A run far too long to finish before the click (max-level 3 on the big model, ~90 s), so
  // the cancel must land while it meshes and the page must say 'cancelled'.
  await test('cancel_then_remesh', async () => {
    await page.evaluate(() => { document.getElementById('params-card').open = true; });
    const level = page.locator('#opt-max-level');
    const levelOrig = await level.inputValue();
    await level.fill('3');
    await level.dispatchEvent('input');
    const n = await runs();
    const t0 = Date.now();
    await page.getByTestId('file-input').setInputFiles(BIG_MODEL);
    await page.waitForFunction(() => /meshing/.test(window.__hexmesh.status), null, { timeout: 30000 });
    await page.click('#cancel');
    const st = await waitSettled(n, 60000);
    check(st === 'cancelled', `after cancel: status '${st}'`);
    check(Date.now() - t0 < 30000, `cancel took ${((Date.now() - t0) / 1000).toFixed(1)} s to settle`);
    await level.fill(levelOrig);
    await level.dispatchEvent('input');
    await page.evaluate(() => { document.getElementById('params-card').open = false; });
    const st2 = await meshFile(MODEL);
    check(st2 === 'done', `mesh after cancel: status '${st2}'`);
    if (native) {
      const web = Number(await page.getByTestId('hex-count').textContent());
      check(web === native.mesh.hexes, `after the cancel: ${web} != native ${native.mesh.hexes}`);
    }
  });

  // Own browser with GPU compositing (SwiftShader through ANGLE): with --disable-gpu the
  // compositor reads every WebGL frame back with a blocking ReadPixels (software
  // compositing), which shows up as a main-thread task of the size of the GPU work.
  await test('long_tasks_while_meshing', async () => {
    const browser = await chromium.launch({
      executablePath: process.env.CHROMIUM || '/usr/bin/chromium', headless: true,
      args: ['--no-sandbox', '--disable-quic', '--no-first-run', '--disable-background-networking',
        '--disable-component-update', '--disable-sync', '--use-angle=swiftshader', '--enable-unsafe-swiftshader'],
    });
    try {
      const p = await browser.newPage({ viewport: { width: 1440, height: 900 } });
      await p.goto(new URL('web/?model=none', baseUrl).href);
      await p.waitForFunction(() => window.__hexmesh && window.__hexmesh.ready, null, { timeout: 60000 });
      await p.locator('#params-card summary').click();
      for (const [name, value] of BIG_PARAMS) await p.fill(`#opt-${name}`, value);
      await p.evaluate(() => { window.__hexmesh.longTasks.length = 0; });
      const t0 = Date.now();
      await p.getByTestId('file-input').setInputFiles(BIG_MODEL);
      await p.waitForFunction(() => window.__hexmesh.runs > 0 && /^(done|error|cancelled)/.test(window.__hexmesh.status),
        null, { timeout: MESH_TIMEOUT, polling: 200 });
      const st = await p.getByTestId('status').textContent();
      check(st === 'done', `big model: status '${st}'`);
      await p.waitForFunction(() => !window.__hexmesh.viewerBusy(), null, { timeout: 60000 });
      await p.waitForTimeout(1500);
      const info = await p.evaluate(() => ({ tasks: window.__hexmesh.longTasks, last: window.__hexmesh.last,
        renderer: window.__hexmesh.renderInfo() }));
      const during = info.tasks.filter((t) => t.phase === 'meshing');
      const after = info.tasks.filter((t) => t.phase !== 'meshing');
      const worst = (l) => l.reduce((m, t) => Math.max(m, t.duration), 0);
      const sizes = Object.entries(info.last.meshHexes).map(([k, v]) => `${k} ${v}`).join(', ');
      console.log(`     ${path.basename(BIG_MODEL)} (${BIG_PARAMS.map((q) => q.join('=')).join(' ') || 'defaults'}): ` +
        `${sizes} hexes in ${((Date.now() - t0) / 1000).toFixed(1)} s; longest main-thread task while meshing ` +
        `${worst(during).toFixed(0)} ms (${during.length} over 50 ms), while showing the result ${worst(after).toFixed(0)} ms ` +
        `(${after.length} over 50 ms); frames ${info.renderer.frameMs.map((x) => x.toFixed(0)).join('/')} ms`);
      await p.screenshot({ path: path.join(SHOTS, 'big_model.png') });
      if (LONGTASK_STRICT) check(worst(during) < 100, `a main-thread task of ${worst(during).toFixed(0)} ms while meshing`);
    } finally {
      await browser.close();
    }
  });

  await test('embedding_example', async () => {
    await page.goto(new URL('web/examples/embed.html', baseUrl).href);
    await page.waitForFunction(() => !document.getElementById('mesh').disabled, null, { timeout: 60000 });
    await page.click('#mesh');
    await page.waitForFunction(() => /done|error/.test(document.getElementById('log').textContent),
      null, { timeout: MESH_TIMEOUT, polling: 200 });
    const text = await page.locator('#log').textContent();
    check(/done$/.test(text), `embed example: '${text}'`);
    await page.waitForTimeout(300);
    await shot('embed_example');
  });

  // Issue 13, "the app shows a state that is not true" (tests/e2e/app_state.mjs). A fresh
  // page without the bundled model (its first test meshes MODEL itself).
  await openWithoutModel();
  await runAppStateTests({
    test, check, shot, status, waitSettled, runs, meshFile, dropFile, waitViews, parseVtk,
    page: () => page, context: () => ctx, baseUrl: () => baseUrl,
    CLI, SHARED, SHOTS, MODEL, BIG_MODEL, MESH_TIMEOUT,
  });

  // The matched and final stages (the default): the page shows the final mesh (the top
  // view), built, with no inverted element in the report; with boundary-matching 0 in the
  // Parameters form the next run ends at the core, and set back to 1 it has the final again.
  await test('default_run_shows_the_final_mesh', async () => {
    await openWithoutModel();
    await page.locator('#params-card summary').click();
    const field = page.locator('#opt-boundary-matching');
    check(await field.count() === 1, 'no boundary-matching field in the Parameters form');
    const sphere = path.join(SHARED, 'corpus/public', 'sphere.stl');
    let st = await meshFile(sphere);
    check(st === 'done', `sphere: status '${st}'`);
    await waitViews();
    const av = await page.evaluate(() => window.__hexmesh.available());
    check(av.matched && av.final, `matched/final not available: ${JSON.stringify(av)}`);
    const views = await page.evaluate(() => window.__hexmesh.views());
    check(views.final, `the final mesh is not the view shown: ${JSON.stringify(views)}`);
    const b = await page.evaluate(() => window.__hexmesh.builds().final);
    check(b && b.faceCount > 0, 'final: no faces built');
    const last = await page.evaluate(() => window.__hexmesh.last);
    check(last && last.meshHexes.final > 0 && last.minScaledJacobian > 0,
          `final: ${last && last.meshHexes.final} hexes, min SJ ${last && last.minScaledJacobian}`);
    check(last.warnings.some((w) => w.code === 'final_below_target') === (last.minScaledJacobian < 0.3),
          'final_below_target warning does not follow the minimum scaled Jacobian');
    await shot('final');
    await field.fill('0');
    await field.dispatchEvent('input');
    const n = await runs();
    await page.click('#remesh');
    st = await waitSettled(n);
    check(st === 'done', `boundary-matching 0: status '${st}'`);
    const av2 = await page.evaluate(() => window.__hexmesh.available());
    check(!av2.final && av2.core, `with 0 the run still has the final stage: ${JSON.stringify(av2)}`);
    await field.fill('1');
    await field.dispatchEvent('input');
    await page.locator('#params-card summary').click();
  });

  await test('no_page_errors', async () => {
    const real = consoleErrors.filter((e) => !/GPU stall|favicon/.test(e) && !/^(Failed to load resource)/.test(e));
    check(real.length === 0, `console errors: ${real.slice(0, 5).join(' | ')}`);
  });
}

main().then(() => {
  const passed = results.filter((r) => r.ok).length;
  const failed = results.length - passed;
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed ? 1 : 0);
}).catch((e) => {
  console.error(`e2e setup failed: ${e.stack || e}`);
  console.log(`0 passed, ${results.length + 1} failed`);
  if (server) server.kill();
  process.exit(1);
});
