// Runs the JavaScript API example of README.md (the ```js block between the markers
// <!-- api-example --> and <!-- /api-example -->) in node, in the calling thread.
// The example runs as written (node has no Worker global, so createHexMesher() runs the
// core in this thread), with two adaptations: its import of hexmesher.js is pointed at
// web/lib/hexmesher.js in this repository, and fetch(...) of a model reads the file from
// the repository, the public corpus or web/samples.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { test } from 'node:test';
import { pathToFileURL } from 'node:url';

import { PUBLIC_DIR, ROOT, WASM_MODULE, requireFile, tempDir } from './helpers.mjs';

// HEXMESH_README lets a draft of the example be checked before it goes into README.md.
const README = process.env.HEXMESH_README || path.join(ROOT, 'README.md');

/** The example's code, or null when README has no marked block yet. */
function extractExample() {
  if (!fs.existsSync(README)) return null;
  const text = fs.readFileSync(README, 'utf8');
  const m = /<!--\s*api-example\s*-->([\s\S]*?)<!--\s*\/api-example\s*-->/.exec(text);
  if (!m) return null;
  const code = /```js\n([\s\S]*?)```/.exec(m[1]);
  assert.ok(code, 'the api-example block must contain a ```js fence');
  return code[1];
}

/** A fetch that serves files of this repository and the corpus (node has no page origin). */
function localFetch(url) {
  const name = String(url).replace(/^\.?\//, '');
  const candidates = [path.join(ROOT, name), path.join(PUBLIC_DIR, path.basename(name)),
                      path.join(ROOT, 'web', 'samples', path.basename(name))];
  const file = candidates.find((p) => fs.existsSync(p));
  if (!file) return Promise.resolve(new Response(null, { status: 404 }));
  return Promise.resolve(new Response(fs.readFileSync(file)));
}

test('README JavaScript example runs', async (t) => {
  const code = extractExample();
  if (code === null) {
    t.skip('README.md has no <!-- api-example --> block yet (the lead adds it)');
    return;
  }
  requireFile(WASM_MODULE, 'build it with tools/build-wasm.sh');
  const api = pathToFileURL(path.join(ROOT, 'web', 'lib', 'hexmesher.js')).href;
  const source = code
      .replace(/(from\s+|import\s*\()(['"])[^'"]*hexmesher\.js\2/g, `$1'${api}'`);
  const dir = tempDir('hexmesh-readme-');
  const file = path.join(dir, 'example.mjs');
  fs.writeFileSync(file, source);
  const realFetch = globalThis.fetch;
  globalThis.fetch = localFetch;
  try {
    await import(pathToFileURL(file).href);
  } finally {
    globalThis.fetch = realFetch;
    fs.rmSync(dir, { recursive: true, force: true });
  }
});
