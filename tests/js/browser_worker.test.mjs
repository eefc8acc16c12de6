// The public API in headless Chromium with its default module Web Worker: the ES6 glue
// finds hexmesh.wasm from inside the worker, results arrive as transferred typed arrays,
// a bad file rejects with HexMeshError and the worker meshes the next file, aborting
// rejects with 'cancelled' and the next call runs in a fresh worker.
// Serves the repository (and the corpus under /__corpus/) from a local HTTP server.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { test } from 'node:test';

import { BAD_DIR, PUBLIC_DIR, ROOT, WASM_MODULE, requireFile, skipUnlessCi } from './helpers.mjs';

const TYPES = { '.js': 'text/javascript', '.mjs': 'text/javascript', '.wasm': 'application/wasm',
                '.html': 'text/html', '.stl': 'application/octet-stream' };

const PAGE = `<!doctype html><meta charset=utf-8><title>hexmesher worker test</title>
<script type=module>
import { createHexMesher, HexMeshError } from '/web/lib/hexmesher.js';
const get = async (p) => new Uint8Array(await (await fetch(p)).arrayBuffer());
const out = {};
try {
  const mesher = await createHexMesher();
  const stl = await get('/__corpus/public/u_block.stl');
  const probe = await mesher.mesh(stl, { stage: 'features' });
  const last = Object.keys(probe.available).filter((s) => probe.available[s]).pop();
  const r = await mesher.mesh(stl, { options: { maxLevel: 1 }, stage: last });
  const m = r.meshes[last];
  out.first = { hexes: m.hexes.length / 8, reportHexes: r.report.mesh.hexes,
                types: [m.positions.constructor.name, m.hexes.constructor.name,
                        m.scaledJacobian.constructor.name], stlKept: stl.byteLength };
  try {
    await mesher.mesh(await get('/__corpus/bad/truncated_binary_anchor.stl'));
  } catch (e) {
    out.bad = { isHexMeshError: e instanceof HexMeshError, code: e.code, message: e.message };
  }
  const again = await mesher.mesh(null, { options: { maxLevel: 1 }, stage: last }).catch((e) => e);
  out.afterBad = again.code ?? again.report.mesh.hexes;
  const ac = new AbortController();
  const big = await get('/__corpus/public/rocker_arm.stl');
  const t0 = performance.now();
  const aborted = mesher.mesh(big, { signal: ac.signal, stage: last,
    onProgress: ({ stage }) => { if (stage !== 'read') ac.abort(); } }).catch((e) => e);
  const e = await aborted;
  out.abort = { code: e.code, ms: performance.now() - t0 };
  const fresh = await mesher.mesh(stl, { options: { maxLevel: 1 }, stage: last });
  out.afterAbort = fresh.report.mesh.hexes;
  out.vtkBytes = (await mesher.exportMesh(last, 'vtk')).length;
  mesher.dispose();
} catch (e) {
  out.error = String(e && e.stack || e);
}
window.__result = out;
</script>`;

function serve() {
  const server = http.createServer((req, res) => {
    const url = new URL(req.url, 'http://x');
    let file;
    if (url.pathname === '/__test.html') {
      res.writeHead(200, { 'content-type': 'text/html' });
      res.end(PAGE);
      return;
    }
    if (url.pathname.startsWith('/__corpus/public/')) file = path.join(PUBLIC_DIR, path.basename(url.pathname));
    else if (url.pathname.startsWith('/__corpus/bad/')) file = path.join(BAD_DIR, path.basename(url.pathname));
    else file = path.join(ROOT, path.normalize(url.pathname));
    if (!file.startsWith(ROOT) && !file.startsWith(path.dirname(PUBLIC_DIR)) || !fs.existsSync(file)) {
      res.writeHead(404);
      res.end();
      return;
    }
    res.writeHead(200, { 'content-type': TYPES[path.extname(file)] || 'application/octet-stream' });
    fs.createReadStream(file).pipe(res);
  });
  return new Promise((resolve) => server.listen(0, '127.0.0.1', () => resolve(server)));
}

test('createHexMesher() in Chromium: module worker, errors, abort', async (t) => {
  requireFile(WASM_MODULE, 'build it with tools/build-wasm.sh');
  let chromium;
  try {
    ({ chromium } = await import('playwright-core'));
  } catch {
    skipUnlessCi(t, 'playwright-core is not installed (npm ci)');
    return;
  }
  const server = await serve();
  const profile = fs.mkdtempSync(path.join(os.tmpdir(), 'hexmesh-chromium-'));
  const ctx = await chromium.launchPersistentContext(profile, {
    executablePath: '/usr/bin/chromium', headless: true,
    args: ['--no-sandbox', '--disable-gpu', '--no-first-run', '--disable-background-networking',
           '--disable-component-update', '--disable-sync'],
  });
  try {
    const page = ctx.pages()[0] || await ctx.newPage();
    const logs = [];
    page.on('console', (m) => logs.push(m.text()));
    page.on('pageerror', (e) => logs.push(String(e)));
    await page.goto(`http://127.0.0.1:${server.address().port}/__test.html`);
    await page.waitForFunction(() => window.__result, null, { timeout: 120000 });
    const r = await page.evaluate(() => window.__result);
    assert.equal(r.error, undefined, `${r.error}\n${logs.join('\n')}`);
    assert.ok(r.first.hexes > 0);
    assert.equal(r.first.hexes, r.first.reportHexes);
    assert.deepEqual(r.first.types, ['Float64Array', 'Uint32Array', 'Float32Array']);
    assert.ok(r.first.stlKept > 0, 'the page keeps its STL bytes');
    assert.deepEqual([r.bad.isHexMeshError, r.bad.code], [true, 'invalid_stl']);
    assert.match(r.bad.message, /1050/);
    assert.equal(r.afterBad, 'empty_input', 'the failed load dropped the model');
    assert.equal(r.abort.code, 'cancelled');
    assert.equal(r.afterAbort, r.first.hexes);
    assert.ok(r.vtkBytes > 1000);
  } finally {
    await ctx.close();
    server.close();
    fs.rmSync(profile, { recursive: true, force: true });
  }
});
