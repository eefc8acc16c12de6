// Running out of memory in WebAssembly: a run whose grid the heap cannot hold stops at once
// with status too_large and a message that says how much it needs and which option to
// change (core/pipeline/memory.h), in the WASM command line and the JS API; the same
// mesher then meshes as usual. Before the estimate, such a run ended after tens of seconds
// with "internal error: std::bad_alloc".
import assert from 'node:assert/strict';
import path from 'node:path';
import { test } from 'node:test';

import { PUBLIC_DIR, WASM_MODULE, requireFile, runWasm, tempDir } from './helpers.mjs';
import { createHexMesher } from '../../web/lib/hexmesher.js';
import fs from 'node:fs';

const MODEL = path.join(PUBLIC_DIR, 'fandisk.stl');  // 12.9k triangles
// fandisk's coarse grid is 9 x 9 x 6 cells; 27^4 times that is 1.3e8 cells (tens of GB).
const HUGE = ['--max-level', '4', '--max-cells', '1000000000'];
const MESSAGE = /this run may need about [\d.]+ GB of memory \(up to \d+ grid cells at about \d+ bytes each\), more than the [\d.]+ GB this build can use \(the WebAssembly heap\); lower --max-(level|cells) to \d+/;

test('WASM CLI: a grid the heap cannot hold stops early with too_large advice', async () => {
  requireFile(WASM_MODULE, 'build it with tools/build-wasm.sh');
  const dir = tempDir('hexmesh-mem-');
  const out = path.join(dir, 'out.vtk'), rep = path.join(dir, 'r.json');
  const r = await runWasm([MODEL, '-o', out, '--report', rep, ...HUGE], { timeoutMs: 120000 });
  assert.equal(r.code, 2, `exit ${r.code}: ${r.stderr}`);
  assert.match(r.stderr, /hexmesh: error: /);
  assert.match(r.stderr, MESSAGE);
  assert.doesNotMatch(r.stderr, /bad_alloc|internal error/);
  assert.ok(r.seconds < 60, `took ${r.seconds.toFixed(1)} s: the check must come before the grid`);
  assert.ok(!fs.existsSync(out), 'no mesh file after a failed run');
  fs.rmSync(dir, { recursive: true, force: true });
});

test('API: too_large with the core message, then the same mesher meshes', async () => {
  requireFile(WASM_MODULE, 'build it with tools/build-wasm.sh');
  const mesher = await createHexMesher({ inWorker: false });
  try {
    const stl = fs.readFileSync(MODEL);
    const before = await mesher.memoryBytes();
    const err = await mesher.mesh(stl, { options: { maxLevel: 4, maxCells: 1e9 } }).catch((e) => e);
    assert.equal(err && err.code, 'too_large', `got ${err && err.code}: ${err && err.message}`);
    assert.match(err.message, MESSAGE);
    const after = await mesher.memoryBytes();
    assert.ok(after - before < 256 * 2 ** 20, `heap grew by ${((after - before) / 2 ** 20).toFixed(0)} MiB before stopping`);
    const report = await mesher.report();
    assert.equal(report.status, 'too_large');
    const ok = await mesher.mesh(null, { options: { maxLevel: 1 } });
    assert.ok(ok.report.mesh.hexes > 0, 'the mesher meshes after too_large');
  } finally {
    mesher.dispose();
  }
});
