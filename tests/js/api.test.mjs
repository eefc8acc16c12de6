// The public JavaScript API (web/lib/hexmesher.js) in the calling thread (inWorker: false):
// result shapes, options by JS and CLI name, errors, recovery after an error, cancel,
// re-mesh with stl = null, export, heap stability across runs, dispose.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, test } from 'node:test';

import { createHexMesher, HexMeshError, MESH_STAGES, STAGES } from '../../web/lib/hexmesher.js';
import { BAD_DIR, PUBLIC_DIR, WASM_MODULE, requireFile, runWasm, tempDir } from './helpers.mjs';

const SMALL = path.join(PUBLIC_DIR, 'u_block.stl');
const bytesOf = (p) => new Uint8Array(fs.readFileSync(p));
let mesher;
// Runs go to the last stage this core implements ('final' once it exists), max-level 1.
let LAST = 'final';
let FAST = { maxLevel: 1 };

before(async () => {
  requireFile(WASM_MODULE, 'build it with tools/build-wasm.sh');
  mesher = await createHexMesher({ inWorker: false });
  const probe = await mesher.mesh(bytesOf(SMALL), { stage: 'features' });
  LAST = STAGES.filter((s) => probe.available[s]).pop();
});
after(() => mesher?.dispose());


/** Asserts the code of the HexMeshError that `promise` rejects with; returns the error. */
async function rejectsWith(promise, code) {
  let err = null;
  await promise.catch((e) => { err = e; });
  assert.ok(err instanceof HexMeshError, `expected HexMeshError ${code}, got ${err}`);
  assert.equal(err.code, code, err.message);
  assert.ok(err.message.length > 0);
  return err;
}

function checkMeshArrays(m) {
  assert.ok(m.positions instanceof Float64Array && m.hexes instanceof Uint32Array);
  assert.ok(m.boundaryQuads instanceof Uint32Array && m.level instanceof Uint8Array);
  assert.ok(m.origin instanceof Uint8Array && m.scaledJacobian instanceof Float32Array);
  const n = m.positions.length / 3, h = m.hexes.length / 8;
  assert.equal(m.positions.length % 3, 0);
  assert.equal(m.hexes.length % 8, 0);
  assert.equal(m.boundaryQuads.length % 4, 0);
  assert.ok(h > 0 && m.boundaryQuads.length > 0);
  assert.equal(m.level.length, h);
  assert.equal(m.origin.length, h);
  assert.ok(m.scaledJacobian.length === 0 || m.scaledJacobian.length === h);
  assert.ok(m.hexes.every((i) => i < n) && m.boundaryQuads.every((i) => i < n));
}

test('option table: CLI and JS names, kinds, defaults', () => {
  const table = mesher.optionTable();
  assert.ok(table.length >= 5);
  for (const o of table) {
    for (const k of ['name', 'jsName', 'kind', 'help', 'usedBy']) assert.equal(typeof o[k], 'string');
    assert.ok('default' in o);
  }
  const maxLevel = table.find((o) => o.jsName === 'maxLevel');
  assert.equal(maxLevel.name, 'max-level');
  assert.equal(typeof maxLevel.default, 'number');
  table[0].name = 'changed';
  assert.notEqual(mesher.optionTable()[0].name, 'changed', 'a copy is returned');
});

test('mesh: result shape (up to the last stage the core has)', async () => {
  const progress = [];
  const r = await mesher.mesh(bytesOf(SMALL).buffer, {
    name: 'u_block.stl', options: FAST, stage: LAST, onProgress: (p) => { progress.push(p); },
  });
  assert.equal(typeof r.reportJson, 'string');
  assert.deepEqual(r.report, JSON.parse(r.reportJson));
  assert.equal(r.report.status, 'ok');
  assert.equal(r.report.input.name, 'u_block.stl');
  assert.ok(r.surface.positions instanceof Float64Array && r.surface.positions.length > 0);
  assert.ok(r.surface.triangles instanceof Uint32Array && r.surface.triangles.length > 0);
  assert.deepEqual(Object.keys(r.available).sort(), [...STAGES].sort());
  assert.deepEqual(Object.keys(r.meshes).sort(), [...MESH_STAGES].sort());
  let last = null;
  for (const s of MESH_STAGES) {
    if (!r.available[s]) continue;
    checkMeshArrays(r.meshes[s]);
    last = s;
  }
  assert.ok(last, 'at least one mesh stage is available');
  assert.equal(r.meshes[last].hexes.length / 8, r.report.mesh.hexes);
  assert.equal(r.meshes[last].positions.length / 3, r.report.mesh.nodes);
  if (r.available.features) {
    const f = r.features;
    assert.equal(f.surfaceId.length, r.surface.triangles.length / 3);
    assert.ok(f.curvePoints instanceof Float64Array && f.corners instanceof Float64Array);
    assert.ok(f.curveOffsets instanceof Uint32Array);
  }
  assert.ok(r.timings.length > 0 && r.timings.every((t) => typeof t.seconds === 'number'));
  assert.ok(Array.isArray(r.warnings));
  assert.ok(progress.length > 0 && progress.every((p) => STAGES.includes(p.stage) || p.stage === 'read'));
  assert.ok(progress.every((p) => p.fraction >= 0 && p.fraction <= 1));
});

test('options by JS name and by CLI name give the same run', async () => {
  const opts = (options) => ({ options, stage: LAST });
  const a = await mesher.mesh(bytesOf(SMALL), opts({ maxLevel: 1, featureAngle: 40 }));
  const b = await mesher.mesh(bytesOf(SMALL), opts({ 'max-level': 1, 'feature-angle': '40' }));
  assert.deepEqual(a.report.options, b.report.options);
  assert.equal(a.report.options['feature-angle'], 40);
  assert.equal(a.report.mesh.hexes, b.report.mesh.hexes);
});

test('the API gives what the WASM CLI gives (report and exported file)', async () => {
  const dir = tempDir('hexmesh-api-');
  const out = path.join(dir, 'out.vtk'), rep = path.join(dir, 'r.json');
  const cli = await runWasm([SMALL, '-o', out, '--report', rep, '--quiet', '--max-level', '1']);
  assert.equal(cli.code, 0, cli.stderr);
  const r = await mesher.mesh(bytesOf(SMALL), { name: SMALL, options: FAST, stage: LAST });
  const cliReport = JSON.parse(fs.readFileSync(rep, 'utf8'));
  assert.equal(r.report.mesh.hexes, cliReport.mesh.hexes);
  assert.deepEqual(r.report.quality, cliReport.quality);
  const stage = cliReport.output_stage;
  const vtk = await mesher.exportMesh(stage, 'vtk');
  assert.ok(vtk instanceof Uint8Array);
  assert.ok(Buffer.from(vtk).equals(fs.readFileSync(out)), 'exportMesh == CLI -o out.vtk');
  for (const format of ['vtu', 'mesh', 'msh', 'inp']) {
    assert.ok((await mesher.exportMesh(stage, format)).length > 100, format);
  }
  await rejectsWith(mesher.exportMesh(stage, 'obj'), 'invalid_option');
  await rejectsWith(mesher.exportMesh('surface', 'vtk'), 'invalid_option');
  fs.rmSync(dir, { recursive: true, force: true });
});

test('re-mesh with stl = null re-uses the loaded model', async () => {
  const a = await mesher.mesh(bytesOf(SMALL), { options: { maxLevel: 1 }, stage: LAST });
  const b = await mesher.mesh(null, { options: FAST, stage: LAST });
  const c = await mesher.mesh(null, { options: { maxLevel: 1 }, stage: LAST });
  assert.equal(b.report.input.triangles, a.report.input.triangles);
  assert.ok(b.report.grid.cells >= a.report.grid.cells);
  assert.equal(c.report.mesh.hexes, a.report.mesh.hexes);
  assert.deepEqual(await mesher.report(), c.report);
});

test('errors: bad STL, bad option, bad stage; the instance keeps working', async () => {
  const empty = await rejectsWith(mesher.mesh(new Uint8Array(0)), 'empty_input');
  assert.match(empty.message, /empty|0 bytes|zero/i);
  const trunc = await rejectsWith(
      mesher.mesh(bytesOf(path.join(BAD_DIR, 'truncated_binary_anchor.stl'))), 'invalid_stl');
  assert.match(trunc.message, /1050/);
  await rejectsWith(mesher.mesh(bytesOf(path.join(BAD_DIR, 'nan_coords_cube.stl'))), 'invalid_stl');
  // After a failed load the model is gone: re-meshing needs bytes again.
  await rejectsWith(mesher.mesh(null), 'empty_input');
  await rejectsWith(mesher.mesh(bytesOf(SMALL), { options: { maxLevel: 99 } }), 'invalid_option');
  await rejectsWith(mesher.mesh(bytesOf(SMALL), { options: { noSuchOption: 1 } }), 'invalid_option');
  await rejectsWith(mesher.mesh(bytesOf(SMALL), { stage: 'surface' }), 'invalid_option');
  await rejectsWith(mesher.mesh('not bytes'), 'invalid_option');
  const ok = await mesher.mesh(bytesOf(SMALL), { options: FAST, stage: LAST });
  assert.equal(ok.report.status, 'ok');
  assert.ok(ok.report.mesh.hexes > 0);
});

test('stages this core lacks: not_implemented with the earlier stages in error.partial', async (t) => {
  const probe = await mesher.mesh(bytesOf(SMALL), { options: FAST, stage: 'features' });
  const missing = STAGES.filter((s) => !probe.available[s]);
  if (missing.length === 0) {
    t.skip('every stage is implemented');
    return;
  }
  const err = await rejectsWith(mesher.mesh(null, { options: FAST, stage: missing[0] }),
                                'not_implemented');
  assert.ok(err.partial, 'partial results attached');
  assert.equal(err.partial.available[missing[0]], false);
  assert.ok(err.partial.surface.positions.length > 0);
});

test('no stage given: runs every stage the core has, warns about the rest', async () => {
  const r = await mesher.mesh(bytesOf(SMALL), { options: FAST });
  const have = STAGES.filter((s) => r.available[s]);
  const last = have[have.length - 1];
  assert.equal(r.report.output_stage, last);
  for (const s of have) if (s !== 'features') assert.ok(r.meshes[s], `${s} mesh present`);
  for (const s of STAGES.filter((x) => !r.available[x])) {
    assert.equal(r.meshes[s] ?? null, null, `${s} is not faked`);
  }
  if (have.length < STAGES.length) {
    assert.ok(r.warnings.some((w) => w.code === 'stage_not_implemented'));
  }
});

test('cancel: progress returning false, and AbortSignal; then the same instance meshes', async () => {
  let calls = 0;
  await rejectsWith(mesher.mesh(bytesOf(SMALL), {
    options: FAST, stage: LAST, onProgress: () => { calls += 1; return false; },
  }), 'cancelled');
  assert.ok(calls >= 1);
  const ac = new AbortController();
  ac.abort();
  await rejectsWith(mesher.mesh(bytesOf(SMALL), { options: FAST, stage: LAST, signal: ac.signal }), 'cancelled');
  const ac2 = new AbortController();
  await rejectsWith(mesher.mesh(bytesOf(SMALL), {
    options: FAST, stage: LAST, signal: ac2.signal, onProgress: ({ stage }) => { if (stage !== 'read') ac2.abort(); },
  }), 'cancelled');
  const thrown = await mesher.mesh(bytesOf(SMALL), {
    options: FAST, stage: LAST, onProgress: () => { throw new RangeError('from the callback'); },
  }).catch((e) => e);
  assert.ok(thrown instanceof RangeError, 'a throwing callback rethrows its own error');
  const ok = await mesher.mesh(bytesOf(SMALL), { options: FAST, stage: LAST });
  assert.ok(ok.report.mesh.hexes > 0);
  // Cancelled runs keep the model: re-meshing from it works.
  const again = await mesher.mesh(null, { options: FAST, stage: LAST });
  assert.equal(again.report.mesh.hexes, ok.report.mesh.hexes);
});

/** Bytes the C++ side of an in-thread mesher holds in malloc'd blocks now
    (wasm/bindings.cpp _liveHeapBytes, dlmalloc's mallinfo). */
function liveHeapBytes(m) {
  const module = m._backend._m;  // the in-thread backend's Emscripten module (tests only)
  assert.equal(typeof module?._liveHeapBytes, 'function', 'the module exports _liveHeapBytes');
  return module._liveHeapBytes();
}

test('no heap growth across 20 runs on one instance', async () => {
  // blobby and u_block: two of the quickest public models at max-level 1 (0.7 and 0.9 s
  // natively; with the sphere, 2.5 s there, this test took 72 s of the suite, now about 28 s).
  const stl = bytesOf(path.join(PUBLIC_DIR, 'blobby.stl'));
  const first = await mesher.mesh(stl, { options: FAST, stage: LAST });
  const warm = await mesher.memoryBytes();
  const live = liveHeapBytes(mesher);
  assert.ok(live > 0);
  for (let i = 0; i < 20; ++i) {
    const r = await mesher.mesh(i % 2 ? stl : bytesOf(SMALL), { options: FAST, stage: LAST });
    assert.ok(r.report.mesh.hexes > 0);
    if (i % 2) assert.equal(r.report.mesh.hexes, first.report.mesh.hexes);
  }
  // The last run was blobby again, so the session holds what it held after the first.
  // Loading the same bytes again moves dlmalloc's in-use count by up to 16 bytes either way
  // (measured on the sphere: 5673352..5673384 over repeated loads, not growing); a leak of 16 bytes
  // or more per run adds at least 320 bytes over these 20 runs, which the bound catches.
  const after20 = liveHeapBytes(mesher);
  assert.ok(Math.abs(after20 - live) <= 64,
            `C++ live heap bytes after 20 runs ${after20} vs after the first ${live}`);
  // Re-meshing the held model (no new bytes) comes back to the same count within 16 bytes
  // (measured on blobby: 8 bytes more after 10 re-meshes, once; on the sphere it was exact):
  // a leak of one 16-byte chunk per run adds 160 bytes over these 10.
  await mesher.mesh(null, { options: FAST, stage: LAST });
  const held = liveHeapBytes(mesher);
  for (let i = 0; i < 10; ++i) await mesher.mesh(null, { options: FAST, stage: LAST });
  const again = liveHeapBytes(mesher);
  assert.ok(Math.abs(again - held) <= 16, `C++ live heap bytes after 10 re-meshes of one model: ${again} vs ${held}`);
  assert.equal(await mesher.memoryBytes(), warm, 'wasm heap grew after the warm-up run');
});

test('a disposed session frees what it held', async () => {
  const m = await createHexMesher({ inWorker: false });
  const empty = liveHeapBytes(m);
  await m.mesh(bytesOf(SMALL), { options: FAST, stage: LAST });
  const full = liveHeapBytes(m);
  assert.ok(full > empty + 100000, `a meshed session holds its results (${empty} -> ${full} bytes)`);
  const module = m._backend._m;
  m.dispose();
  const left = module._liveHeapBytes();
  // The module keeps one thing past the session: the 3-refinement template table
  // (core/mesh/templates.cpp, about 40 KB), built on first use and shared by all sessions.
  // The 20-run test above checks that nothing grows from run to run.
  assert.ok(left <= empty + 65536, `after dispose ${left} bytes are live, ${empty} before the run`);
});

test('dispose: later calls reject with disposed', async () => {
  const m = await createHexMesher({ inWorker: false });
  m.dispose();
  await rejectsWith(m.mesh(bytesOf(SMALL)), 'disposed');
  m.dispose();
});

test('without a Worker global: default runs in this thread, inWorker: true says what to do', async () => {
  if (typeof Worker !== 'undefined') return;
  await rejectsWith(createHexMesher({ inWorker: true }), 'not_implemented');
  const m = await createHexMesher();
  assert.ok(m.optionTable().length > 0);
  m.dispose();
});
