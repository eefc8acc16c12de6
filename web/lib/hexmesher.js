// hexmesh JavaScript API: adaptive all-hex meshing of an STL model, running the WebAssembly
// core (build/wasm/hexmesh.mjs) in a module Web Worker (default) or in the calling thread.
//
//   import { createHexMesher } from './web/lib/hexmesher.js';
//   const mesher = await createHexMesher();                 // in node: the calling thread
//   const result = await mesher.mesh(stlArrayBuffer, {options: {maxLevel: 2},
//                                    onProgress: ({stage, fraction}) => {}, signal});
//   result.meshes.final.hexes;                              // Uint32Array, 8 per hex
//   const vtk = await mesher.exportMesh('final', 'vtk');    // Uint8Array (file bytes)
//   mesher.dispose();
//
// Errors reject with HexMeshError: `.code` is the core's status name ('invalid_stl',
// 'empty_input', 'too_large', 'invalid_option', 'not_implemented', 'too_many_cells',
// 'cancelled', 'internal') or 'disposed'; `.message` is the core's message (it names the
// byte offset, line, triangle or option). The mesher stays usable after any error.
//
// State: the core keeps the loaded model and every stage's result between calls, so
// mesh(null, {options}) re-meshes from the first stage whose options changed. The state
// is freed by dispose() (the C++ session is disposed, the worker terminated). Cancelling a
// call that runs in a worker terminates that worker; the next call starts a fresh one, so
// the loaded model is lost and must be passed again.

import { Reply, Request, transferablesOf } from './protocol.js';

/** Stages a caller can run to, in pipeline order. */
export const STAGES = Object.freeze(['features', 'grid', 'core', 'matched', 'final']);
/** Stages whose result is a hex mesh. */
export const MESH_STAGES = Object.freeze(['grid', 'core', 'matched', 'final']);
/** Export formats of exportMesh (file extensions). */
export const EXPORT_FORMATS = Object.freeze(['vtk', 'vtu', 'mesh', 'msh', 'inp']);

const DEFAULT_MODULE_URL = new URL('../../build/wasm/hexmesh.mjs', import.meta.url);

/**
 * @typedef {object} MeshArrays
 * @property {Float64Array} positions       3 * #N node coordinates
 * @property {Uint32Array} hexes            8 * #H node indices, VTK_HEXAHEDRON order
 * @property {Uint32Array} boundaryQuads    4 * #Q node indices, counter-clockwise seen from outside
 * @property {Uint8Array} level             #H refinement level
 * @property {Uint8Array} origin            #H 0 grid, 1 core, 2 buffer
 * @property {Float32Array} scaledJacobian  #H scaled Jacobian (empty when not computed)
 * @property {Uint8Array} template          #H 3-refinement template (0 zero, 1 node, 2 edge, 3 face)
 */
/**
 * @typedef {object} FeatureArrays
 * @property {number} surfaces          number of surface patches (SF)
 * @property {number} featureEdges      number of feature-curve (CL) edges
 * @property {Uint32Array} surfaceId    #T patch id per surface triangle
 * @property {Float64Array} curvePoints 3 * #P polyline points of every curve
 * @property {Uint32Array} curveOffsets #C + 1; curve c is points [off[c], off[c+1])
 * @property {Float64Array} corners     3 * #CV corner points
 */
/**
 * @typedef {object} MeshResult
 * @property {object} report            the --report JSON, parsed
 * @property {string} reportJson        the same, as text
 * @property {{positions: Float64Array, triangles: Uint32Array}} surface  repaired input surface
 * @property {FeatureArrays|null} features
 * @property {{grid: MeshArrays|null, core: MeshArrays|null, matched: MeshArrays|null,
 *             final: MeshArrays|null}} meshes   each stage's mesh, null when not run
 * @property {{features: boolean, grid: boolean, core: boolean, matched: boolean,
 *             final: boolean}} available         which stages this core runs with the call's
 *             options (matched and final unless boundaryMatching: 0)
 * @property {{stage: string, seconds: number}[]} timings
 * @property {{code: string, message: string}[]} warnings
 */
/**
 * @typedef {object} OptionInfo
 * @property {string} name     CLI flag without "--" ("feature-angle")
 * @property {string} jsName   key in the options object ("featureAngle")
 * @property {string} kind     "number", "integer" or "json"
 * @property {string} help
 * @property {string} usedBy   the stage that reads it
 * @property {*} default
 * @property {number} [min]    numbers: the core's inclusive range (SetOption refuses the rest)
 * @property {number} [max]
 * @property {string} [range]  that range as the core's messages write it ("[1, 2000000000]")
 */
/**
 * @typedef {object} MeshCallOptions
 * @property {string} [name]      file name used in messages (default 'model.stl')
 * @property {object} [options]   {jsName or CLI name: value}; unset keys take the defaults
 * @property {string} [stage]     last stage to run. Default: every stage this build of the
 *           core has (result.available says which). A stage named explicitly that the core
 *           does not have rejects with 'not_implemented' (error.partial has the rest).
 * @property {(p: {stage: string, fraction: number}) => (boolean|void)} [onProgress]
 *           returning false cancels the run (like aborting the signal)
 * @property {AbortSignal} [signal]
 */

/** Error of the hexmesh API. */
export class HexMeshError extends Error {
  /**
   * @param {string} code  status name ('invalid_stl', 'cancelled', ...)
   * @param {string} message
   * @param {MeshResult} [partial]  results of the stages that did complete
   */
  constructor(code, message, partial) {
    super(message || code);
    this.name = 'HexMeshError';
    this.code = code;
    if (partial) this.partial = partial;
  }
}

/**
 * Loads the WASM core and returns a mesher.
 * @param {object} [config]
 * @param {boolean} [config.inWorker=true]  run the core in a module Web Worker (browsers);
 *        false runs it in the calling thread (node, tests, the worker itself). When not
 *        given and there is no Worker global (node), the calling thread is used.
 * @param {string|URL} [config.moduleUrl]   URL of hexmesh.mjs (default build/wasm/hexmesh.mjs)
 * @param {string|URL} [config.wasmUrl]     URL of hexmesh.wasm when it is not next to the module
 * @returns {Promise<HexMesher>}
 */
export async function createHexMesher({ inWorker, moduleUrl = DEFAULT_MODULE_URL, wasmUrl } = {}) {
  const urls = { moduleUrl: String(moduleUrl), wasmUrl: wasmUrl ? String(wasmUrl) : undefined };
  const useWorker = inWorker ?? typeof Worker !== 'undefined';
  const backend = useWorker ? await WorkerBackend.create(urls) : await LocalCore.create(urls);
  return new HexMesher(backend);
}

/** A mesher; all calls are queued and run one at a time. */
export class HexMesher {
  /** @param {LocalCore|WorkerBackend} backend (use createHexMesher) */
  constructor(backend) {
    this._backend = backend;
    this._queue = Promise.resolve();
    this._disposed = false;
  }

  /**
   * Meshes an STL (or re-meshes the loaded one when `stl` is null) up to `stage`.
   * Rejects with HexMeshError; for 'not_implemented' and other stage failures,
   * `error.partial` holds the results of the stages that completed.
   * @param {ArrayBuffer|Uint8Array|null} stl
   * @param {MeshCallOptions} [call]
   * @returns {Promise<MeshResult>}
   */
  mesh(stl, { name = 'model.stl', options = {}, stage, onProgress, signal } = {}) {
    return this._enqueue(() =>
      this._backend.mesh(stl, { name, options, stage, onProgress, signal }), signal);
  }

  /**
   * The mesh of a completed stage as a file.
   * @param {string} stage   'grid', 'core', 'matched' or 'final'
   * @param {string} format  'vtk', 'vtu', 'mesh', 'msh' or 'inp'
   * @returns {Promise<Uint8Array>}
   */
  exportMesh(stage, format) {
    return this._enqueue(() => this._backend.exportMesh(stage, format));
  }

  /** The report of the last run (parsed --report JSON), or null before any model.
   *  @returns {Promise<object|null>} */
  report() {
    return this._enqueue(() => this._backend.report());
  }

  /** Size of the core's WebAssembly heap in bytes (for memory checks).
   *  @returns {Promise<number>} */
  memoryBytes() {
    return this._enqueue(() => this._backend.memoryBytes());
  }

  /** Every option with its CLI name, JS name, kind, help, stage, default and, for
   *  numbers, the core's own range (min, max, and range: its text as the core's
   *  messages write it).
   *  @returns {OptionInfo[]} */
  optionTable() {
    return this._backend.optionTable().map((o) => ({ ...o }));
  }

  /** The stages this build of the core has, in pipeline order (e.g. ['features', 'grid',
   *  'core']): a run with no `stage` ends at the last of them.
   *  @returns {string[]} */
  stagesAvailable() {
    return [...this._backend.stagesAvailable()];
  }

  /** Frees the core's state (C++ session, worker). Later calls reject with 'disposed'. */
  dispose() {
    if (this._disposed) return;
    this._disposed = true;
    this._backend.dispose();
  }

  _enqueue(fn, signal) {
    if (this._disposed) return Promise.reject(new HexMeshError('disposed', 'mesher disposed'));
    const run = async () => {
      if (this._disposed) throw new HexMeshError('disposed', 'mesher disposed');
      if (signal?.aborted) throw cancelledError();
      return fn();
    };
    const p = this._queue.then(run, run);
    this._queue = p.catch(() => {});
    if (!signal) return p;
    // Reject at once on abort, even while queued behind another call.
    return new Promise((resolve, reject) => {
      const onAbort = () => reject(cancelledError());
      signal.addEventListener('abort', onAbort, { once: true });
      const settle = (f) => (v) => { signal.removeEventListener('abort', onAbort); f(v); };
      p.then(settle(resolve), settle(reject));
    });
  }
}

function cancelledError() {
  return new HexMeshError('cancelled', 'meshing cancelled');
}

/** @param {ArrayBuffer|ArrayBufferView} stl */
function asBytes(stl) {
  if (stl instanceof Uint8Array) return stl;
  if (ArrayBuffer.isView(stl)) return new Uint8Array(stl.buffer, stl.byteOffset, stl.byteLength);
  if (stl instanceof ArrayBuffer) return new Uint8Array(stl);
  throw new HexMeshError('invalid_option', 'stl must be an ArrayBuffer, a typed array or null');
}

/** Option value as the text the core parses (same as the CLI argument). */
function optionText(value) {
  if (typeof value === 'string') return value;
  if (typeof value === 'number' || typeof value === 'boolean') return String(value);
  return JSON.stringify(value);
}

/** [[name, text], ...] for the core; null/undefined values mean "default". */
function optionPairs(options) {
  if (!options || typeof options !== 'object') {
    throw new HexMeshError('invalid_option', 'options must be an object');
  }
  return Object.entries(options)
    .filter(([, v]) => v !== undefined && v !== null)
    .map(([k, v]) => [k, optionText(v)]);
}

/** @internal The core in this thread (one C++ session). Used directly by node and the worker. */
export class LocalCore {
  /** @param {{moduleUrl: string, wasmUrl?: string}} urls */
  static async create({ moduleUrl, wasmUrl }) {
    const { default: factory } = await import(/* @vite-ignore */ moduleUrl);
    const config = wasmUrl ? { locateFile: () => wasmUrl } : {};
    return new LocalCore(await factory(config));
  }

  constructor(module) {
    this._m = module;
    this._session = module._createSession();
    this._optionTable = module._optionTable();
  }

  optionTable() { return this._optionTable; }

  stagesAvailable() { return STAGES.filter((st) => this._m._stageAvailable(st)); }

  memoryBytes() { return this._m.HEAP8.buffer.byteLength; }

  /** Throws HexMeshError unless the bound call's {status} is 'ok'. */
  _check(r, partial) {
    if (r.status !== 'ok') throw new HexMeshError(r.status, r.message, partial);
    return r;
  }

  /**
   * Runs the pipeline synchronously (see HexMesher.mesh). `signal` is checked at each
   * progress tick, since nothing else can run while the core does.
   * @returns {MeshResult}
   */
  mesh(stl, { name = 'model.stl', options = {}, stage: asked, onProgress, signal } = {}) {
    const m = this._m, id = this._session;
    const stage = asked ?? 'final';
    if (!STAGES.includes(stage)) {
      throw new HexMeshError('invalid_option', `unknown stage '${stage}' (${STAGES.join(', ')})`);
    }
    this._check(m._setOptions(id, optionPairs(options)));
    let thrown = null;
    const progress = (s, fraction) => {
      if (signal?.aborted) return false;
      if (!onProgress) return true;
      try {
        return onProgress({ stage: s, fraction }) !== false;
      } catch (e) {
        thrown = e;  // a JS exception must not unwind through C++ frames
        return false;
      }
    };
    if (stl !== null && stl !== undefined) {
      // The read stage runs inside _load; report its start and end like the other stages.
      const go = progress('read', 0);
      if (thrown) throw thrown;
      if (!go) throw cancelledError();
      this._check(m._load(id, asBytes(stl), name));
      progress('read', 1);
    }
    const r = m._runTo(id, stage, progress);
    if (thrown) throw thrown;
    if (r.status === 'empty_input') this._check(r);
    const result = this._collect();
    if (signal?.aborted) throw cancelledError();
    this._check(r, result);
    if (asked !== undefined && !result.available[stage]) {
      // The core runs what it has and warns; a stage asked for by name that the core lacks
      // is an error here (by default the call simply ends at the last stage there is).
      const w = result.warnings.find((x) => x.code === 'stage_not_implemented');
      throw new HexMeshError('not_implemented',
                             w?.message ?? `stage '${stage}' is not implemented in this build`,
                             result);
    }
    return result;
  }

  /** Copies every current stage result out of the heap. @returns {MeshResult} */
  _collect() {
    const m = this._m, id = this._session;
    const reportJson = m._reportJson(id);
    const meshes = {}, available = {};
    for (const s of MESH_STAGES) meshes[s] = m._mesh(id, s);
    for (const s of STAGES) available[s] = m._sessionStageAvailable(id, s);
    return {
      report: reportJson ? JSON.parse(reportJson) : null,
      reportJson,
      surface: m._surface(id),
      features: m._features(id),
      meshes,
      available,
      timings: m._timings(id),
      warnings: m._warnings(id),
    };
  }

  /** @returns {Uint8Array} */
  exportMesh(stage, format) {
    return this._check(this._m._exportMesh(this._session, String(stage), String(format))).bytes;
  }

  /** @returns {object|null} */
  report() {
    const text = this._m._reportJson(this._session);
    return text ? JSON.parse(text) : null;
  }

  dispose() {
    this._m._disposeSession(this._session);
    this._session = -1;
  }
}

/** The core in a module Web Worker (web/lib/worker.js), restarted after a cancel. */
class WorkerBackend {
  static async create(urls) {
    if (typeof Worker === 'undefined') {
      throw new HexMeshError('not_implemented',
                             'no Web Worker here; use createHexMesher({inWorker: false})');
    }
    const b = new WorkerBackend(urls);
    await b._start();
    return b;
  }

  constructor(urls) {
    this._urls = urls;
    this._worker = null;
    this._pending = new Map();  // id -> {resolve, reject, onProgress}
    this._nextId = 1;
    this._optionTable = [];
    this._stagesAvailable = [];
  }

  async _start() {
    const worker = new Worker(new URL('./worker.js', import.meta.url), { type: 'module' });
    worker.onmessage = (e) => this._onMessage(e.data);
    worker.onerror = (e) => this._fail(worker, new HexMeshError(
        'internal', `hexmesh worker failed: ${e.message || 'error loading the worker'}`));
    this._worker = worker;
    const ready = await this._request(Request.INIT, this._urls);
    this._optionTable = ready.optionTable;
    this._stagesAvailable = ready.stagesAvailable || [];
  }

  _request(type, payload, { transfer = [], onProgress, signal } = {}) {
    const id = this._nextId++;
    return new Promise((resolve, reject) => {
      const onAbort = () => this._cancel();
      signal?.addEventListener('abort', onAbort, { once: true });
      const done = (f) => (v) => { signal?.removeEventListener('abort', onAbort); f(v); };
      this._pending.set(id, { resolve: done(resolve), reject: done(reject), onProgress });
      this._worker.postMessage({ ...payload, type, id }, transfer);
    });
  }

  _onMessage(msg) {
    const p = this._pending.get(msg.id);
    if (!p) return;
    if (msg.type === Reply.PROGRESS) {
      let keepGoing = true;
      try {
        keepGoing = p.onProgress?.({ stage: msg.stage, fraction: msg.fraction }) !== false;
      } catch (e) {
        keepGoing = false;
      }
      if (!keepGoing) this._cancel();
      return;
    }
    this._pending.delete(msg.id);
    if (msg.type === Reply.ERROR) p.reject(new HexMeshError(msg.code, msg.message, msg.partial));
    else p.resolve(msg.type === Reply.READY ? msg : msg.value);
  }

  /** Rejects everything pending on `worker` and drops it. */
  _fail(worker, error) {
    if (worker !== this._worker) return;
    worker.terminate();
    this._worker = null;
    const pending = [...this._pending.values()];
    this._pending.clear();
    for (const p of pending) p.reject(error);
  }

  _cancel() {
    if (this._worker) this._fail(this._worker, cancelledError());
  }

  async _call(type, payload, opts) {
    if (!this._worker) await this._start();
    return this._request(type, payload, opts);
  }

  mesh(stl, { name, options, stage, onProgress, signal }) {
    let buffer = null;
    if (stl !== null && stl !== undefined) {
      const bytes = asBytes(stl);
      buffer = new Uint8Array(bytes).buffer;  // a copy (the caller keeps its bytes; Buffer-safe)
    }
    return this._call(Request.MESH, { stl: buffer, name, options, stage },
                      { transfer: buffer ? [buffer] : [], onProgress, signal });
  }

  exportMesh(stage, format) { return this._call(Request.EXPORT, { stage, format }); }

  report() { return this._call(Request.REPORT, {}); }

  memoryBytes() { return this._call(Request.MEMORY, {}); }

  optionTable() { return this._optionTable; }

  stagesAvailable() { return this._stagesAvailable; }

  dispose() {
    if (this._worker) this._fail(this._worker, new HexMeshError('disposed', 'mesher disposed'));
  }
}

export { transferablesOf };
