// Messages between web/lib/hexmesher.js (main thread) and web/lib/worker.js (module Web
// Worker). Every request carries an `id`; every reply to it carries the same `id`.
// Typed arrays in results travel in the transfer list (no copy).
//
// main -> worker
//   {type: 'init',   id, moduleUrl, wasmUrl?}                 load the WASM core
//   {type: 'mesh',   id, stl: ArrayBuffer|null, name, options, stage}
//   {type: 'export', id, stage, format}
//   {type: 'report', id}
//   {type: 'memory', id}                                      wasm heap size in bytes
// worker -> main
//   {type: 'ready',    id, optionTable, stagesAvailable}
//   {type: 'progress', id, stage, fraction}
//   {type: 'result',   id, value}                             MeshResult, Uint8Array, object, number
//   {type: 'error',    id, code, message, partial?}           partial: MeshResult of the stages done
//
// Cancelling: the core cannot read messages while it runs, so the main thread terminates
// the worker and starts a new one on the next call (the loaded model is lost with it).

/** Request types (main -> worker). */
export const Request = Object.freeze({
  INIT: 'init',
  MESH: 'mesh',
  EXPORT: 'export',
  REPORT: 'report',
  MEMORY: 'memory',
});

/** Reply types (worker -> main). */
export const Reply = Object.freeze({
  READY: 'ready',
  PROGRESS: 'progress',
  RESULT: 'result',
  ERROR: 'error',
});

/**
 * Every typed array's buffer inside `value` (a MeshResult or any plain object tree), for a
 * postMessage transfer list. Each buffer appears once.
 * @param {*} value
 * @returns {ArrayBuffer[]}
 */
export function transferablesOf(value) {
  const out = new Set();
  const visit = (v) => {
    if (!v || typeof v !== 'object') return;
    if (ArrayBuffer.isView(v)) {
      if (v.buffer instanceof ArrayBuffer) out.add(v.buffer);
      return;
    }
    for (const k of Object.keys(v)) visit(v[k]);
  };
  visit(value);
  return [...out];
}
