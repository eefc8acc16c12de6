// Module Web Worker running the hexmesh WebAssembly core for web/lib/hexmesher.js.
// Started as new Worker(new URL('./worker.js', import.meta.url), {type: 'module'}).
// Messages: see ./protocol.js. One LocalCore (one C++ session) per worker; it holds the
// loaded model between 'mesh' calls and is freed when the main thread terminates us.

import { HexMeshError, LocalCore } from './hexmesher.js';
import { Reply, Request, transferablesOf } from './protocol.js';

/** @type {LocalCore|null} */
let core = null;

/** One handler per request type; each returns [value, transfer list]. */
const handlers = {
  async [Request.INIT](msg) {
    core = await LocalCore.create({ moduleUrl: msg.moduleUrl, wasmUrl: msg.wasmUrl });
    return [{ optionTable: core.optionTable(), stagesAvailable: core.stagesAvailable() }, [], Reply.READY];
  },
  [Request.MESH](msg) {
    const onProgress = ({ stage, fraction }) => {
      self.postMessage({ type: Reply.PROGRESS, id: msg.id, stage, fraction });
    };
    const result = core.mesh(msg.stl, { name: msg.name, options: msg.options,
                                        stage: msg.stage, onProgress });
    return [result, transferablesOf(result)];
  },
  [Request.EXPORT](msg) {
    const bytes = core.exportMesh(msg.stage, msg.format);
    return [bytes, [bytes.buffer]];
  },
  [Request.REPORT]() {
    return [core.report(), []];
  },
  [Request.MEMORY]() {
    return [core.memoryBytes(), []];
  },
};

self.onmessage = async (event) => {
  const msg = event.data;
  try {
    const handler = handlers[msg.type];
    if (!handler) throw new HexMeshError('internal', `unknown request type '${msg.type}'`);
    if (!core && msg.type !== Request.INIT) throw new HexMeshError('internal', 'core not loaded');
    const [value, transfer, type = Reply.RESULT] = await handler(msg);
    if (type === Reply.READY) self.postMessage({ type, id: msg.id, ...value });
    else self.postMessage({ type, id: msg.id, value }, transfer);
  } catch (e) {
    const partial = e instanceof HexMeshError ? e.partial : undefined;
    self.postMessage({ type: Reply.ERROR, id: msg.id, code: e?.code || 'internal',
                       message: String(e?.message || e), partial },
                     transferablesOf(partial));
  }
};
