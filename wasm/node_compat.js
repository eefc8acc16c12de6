// --pre-js of the WebAssembly build: lets the ES6 glue of Emscripten 3.1.6 run in Node 20
// without any set-up by the caller (TOOLCHAIN.md, "Loading in node 20").
//  - The glue's node branch reads `__dirname` and calls `require`, neither of which exists
//    in an ES module; both are defined here, in the factory's scope only (no globals).
//  - Node 20 has a global fetch that cannot load file: URLs, which the glue would try;
//    reading the .wasm next to this module synchronously avoids it.
// `_scriptDir` is the glue's own copy of import.meta.url (the 3.1.6 JS optimizer rejects
// import.meta in a --pre-js). In browsers and workers none of this runs.
var __hexmeshIsNode = typeof process == 'object' && typeof process.versions == 'object' &&
    typeof process.versions.node == 'string';
var require = __hexmeshIsNode && typeof process.getBuiltinModule == 'function' ?
    (id) => process.getBuiltinModule(id) :
    (typeof globalThis.require == 'function' ? globalThis.require : undefined);
var __dirname = __hexmeshIsNode ?
    require('path').dirname(require('url').fileURLToPath(_scriptDir)) : undefined;
if (__hexmeshIsNode && !Module['wasmBinary'] && !Module['instantiateWasm']) {
  Module['wasmBinary'] = require('fs').readFileSync(
      require('url').fileURLToPath(new URL('hexmesh.wasm', _scriptDir)));
}
