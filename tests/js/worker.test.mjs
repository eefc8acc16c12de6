// The Worker path of web/lib/hexmesher.js (the browser default), in node: a Worker global
// backed by node:worker_threads runs the real web/lib/worker.js, with its message protocol,
// transfer lists and terminate(). Checks results equal the in-thread path, abort rejects
// at once and the mesher recovers with a fresh worker, errors keep the worker usable.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { after, before, test } from 'node:test';
import { Worker as ThreadWorker } from 'node:worker_threads';

import { createHexMesher, HexMeshError, STAGES } from '../../web/lib/hexmesher.js';
import { BAD_DIR, PUBLIC_DIR, WASM_MODULE, jsonDiff, requireFile, withoutTimings } from './helpers.mjs';

// What a browser gives a module worker: `self`, self.postMessage and self.onmessage.
const BOOT = `
const { parentPort, workerData } = require('node:worker_threads');
globalThis.self = globalThis;
self.postMessage = (msg, transfer) => parentPort.postMessage(msg, transfer);
const early = [];
parentPort.on('message', (data) => (self.onmessage ? self.onmessage({ data }) : early.push(data)));
import(workerData.url).then(() => { for (const data of early.splice(0)) self.onmessage({ data }); });
`;

/** Minimal stand-in for the browser's Worker constructor ({type: 'module'} only). */
class NodeModuleWorker {
  static started = 0;
  constructor(url, options) {
    assert.equal(options?.type, 'module');
    NodeModuleWorker.started += 1;
    this._thread = new ThreadWorker(BOOT, { eval: true, workerData: { url: String(url) } });
    this._thread.on('message', (data) => this.onmessage?.({ data }));
    this._thread.on('error', (e) => this.onerror?.({ message: e.message }));
  }
  postMessage(msg, transfer) { this._thread.postMessage(msg, transfer); }
  terminate() { this._thread.terminate(); }
}

const SMALL = path.join(PUBLIC_DIR, 'u_block.stl');
const BIG = path.join(PUBLIC_DIR, 'rocker_arm.stl');
const bytesOf = (p) => new Uint8Array(fs.readFileSync(p));
let mesher;
let LAST = 'final';  // the last stage this core implements
const fast = (extra = {}) => ({ options: { maxLevel: 1 }, stage: LAST, ...extra });

before(async () => {
  requireFile(WASM_MODULE, 'build it with tools/build-wasm.sh');
  globalThis.Worker = NodeModuleWorker;
  mesher = await createHexMesher();
  const probe = await mesher.mesh(bytesOf(SMALL), { stage: 'features' });
  LAST = STAGES.filter((s) => probe.available[s]).pop();
});
after(() => {
  mesher?.dispose();
  delete globalThis.Worker;
});

async function rejectsWith(promise, code) {
  const err = await promise.then(() => null, (e) => e);
  assert.ok(err instanceof HexMeshError, `expected HexMeshError ${code}, got ${err}`);
  assert.equal(err.code, code, err.message);
  return err;
}

test('worker results equal the in-thread results; caller buffer not detached', async () => {
  const local = await createHexMesher({ inWorker: false });
  const stl = bytesOf(SMALL);
  const progress = [];
  const w = await mesher.mesh(stl.buffer, fast({ onProgress: (p) => progress.push(p) }));
  const l = await local.mesh(stl, fast());
  assert.equal(stl.byteLength, fs.statSync(SMALL).size, 'the caller keeps its bytes');
  assert.deepEqual(jsonDiff(withoutTimings(w.report), withoutTimings(l.report), 0), []);
  assert.ok(progress.length > 0);
  for (const s of Object.keys(l.meshes)) {
    if (!l.meshes[s]) continue;
    assert.ok(w.meshes[s].hexes instanceof Uint32Array);
    assert.deepEqual(w.meshes[s].hexes, l.meshes[s].hexes);
    assert.deepEqual(w.meshes[s].positions, l.meshes[s].positions);
  }
  const stage = l.report.output_stage;
  assert.deepEqual(await mesher.exportMesh(stage, 'vtk'), await local.exportMesh(stage, 'vtk'));
  assert.deepEqual(await mesher.report(), w.report);
  assert.equal(typeof await mesher.memoryBytes(), 'number');
  assert.deepEqual(mesher.optionTable(), local.optionTable());
  local.dispose();
});

test('worker: a bad file rejects and the same worker meshes the next file', async () => {
  const before = NodeModuleWorker.started;
  await rejectsWith(mesher.mesh(bytesOf(path.join(BAD_DIR, 'truncated_binary_anchor.stl'))),
                    'invalid_stl');
  await rejectsWith(mesher.mesh(bytesOf(SMALL), { options: { maxLevel: -1 } }), 'invalid_option');
  const r = await mesher.mesh(bytesOf(SMALL), fast());
  assert.ok(r.report.mesh.hexes > 0);
  assert.equal(NodeModuleWorker.started, before, 'no worker restart for ordinary errors');
});

test('worker: abort mid-run rejects at once; the next call starts a fresh worker', async () => {
  const ac = new AbortController();
  let abortedAt = 0;
  const run = mesher.mesh(bytesOf(BIG), {
    signal: ac.signal, stage: LAST,
    onProgress: ({ stage }) => {
      if (stage !== 'read' && !abortedAt) {
        abortedAt = performance.now();
        ac.abort();
      }
    },
  });
  await rejectsWith(run, 'cancelled');
  const latency = performance.now() - abortedAt;
  assert.ok(latency < 200, `rejected ${latency.toFixed(0)} ms after abort`);
  const before = NodeModuleWorker.started;
  // The terminated worker took the model with it.
  await rejectsWith(mesher.mesh(null), 'empty_input');
  assert.equal(NodeModuleWorker.started, before + 1);
  const r = await mesher.mesh(bytesOf(SMALL), fast());
  assert.ok(r.report.mesh.hexes > 0);
});

test('worker: progress returning false cancels; queued calls after it still run', async () => {
  const cancelled = mesher.mesh(bytesOf(SMALL), fast({ onProgress: () => false }));
  const next = mesher.mesh(bytesOf(SMALL), fast());
  await rejectsWith(cancelled, 'cancelled');
  assert.ok((await next).report.mesh.hexes > 0);
});

test('worker: dispose rejects pending and later calls', async () => {
  const m = await createHexMesher();
  const pending = m.mesh(bytesOf(BIG), { stage: LAST });
  m.dispose();
  await rejectsWith(pending, 'disposed');
  await rejectsWith(m.mesh(bytesOf(SMALL)), 'disposed');
});
