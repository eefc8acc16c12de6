#!/usr/bin/env node
// Benchmark: the WASM CLI (node tools/hexmesh.mjs) against the native CLI
// (build/native/hexmesh) on every public model, full pipeline, and the .wasm size.
//   node tools/bench_wasm.mjs [--reps N] [--models a,b,...] [--variant DIR]... [-- CLI args]
// Prints per model the pipeline time (sum of the report's stage seconds, i.e. without
// process start-up and wasm compilation), the process wall time, and WASM/native ratios
// (best of N runs each). --variant adds another WASM build folder (e.g. build/h-wasm-simd,
// made by HEXMESH_WASM_BUILD=build/h-wasm-simd HEXMESH_WASM_CMAKE_ARGS=-DHEXMESH_WASM_SIMD=ON
// tools/build-wasm.sh); build/h-wasm-simd is added automatically when it exists.
// Targets (issue 4): ratio <= 1.6 on the full pipeline, .wasm <= 1.5 MB gzipped.
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import zlib from 'node:zlib';

const ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
const SHARED = process.env.HEXMESH_SHARED_DIR || path.resolve(ROOT, '..', 'shared');
const NATIVE = process.env.HEXMESH_NATIVE_CLI ||
    [path.join(ROOT, 'build', 'native', 'hexmesh'), path.join(ROOT, 'build', 'native', 'tools', 'hexmesh')]
        .find((p) => fs.existsSync(p)) || path.join(ROOT, 'build', 'native', 'hexmesh');

function parseArgs(argv) {
  const a = { reps: 1, models: null, variants: [path.join(ROOT, 'build', 'wasm')], cli: [] };
  for (let i = 0; i < argv.length; ++i) {
    if (argv[i] === '--') { a.cli = argv.slice(i + 1); break; }
    if (argv[i] === '--reps') a.reps = Number(argv[++i]);
    else if (argv[i] === '--models') a.models = argv[++i].split(',');
    else if (argv[i] === '--variant') a.variants.push(path.resolve(argv[++i]));
    else throw new Error(`unknown argument ${argv[i]}`);
  }
  const simd = path.join(ROOT, 'build', 'h-wasm-simd');
  if (fs.existsSync(path.join(simd, 'hexmesh.wasm')) && !a.variants.includes(simd)) a.variants.push(simd);
  return a;
}

/** One CLI run; {wall, pipeline, hexes} or {error}. */
function runOnce(cmd, args, env) {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'hexmesh-bench-'));
  const report = path.join(dir, 'r.json');
  const t0 = process.hrtime.bigint();
  const r = spawnSync(cmd, [...args, '-o', path.join(dir, 'o.vtk'), '--report', report, '--quiet'],
                      { env: { ...process.env, ...env }, encoding: 'utf8' });
  const wall = Number(process.hrtime.bigint() - t0) / 1e9;
  try {
    if (r.status !== 0) return { error: (r.stderr || `exit ${r.status}`).trim() };
    const rep = JSON.parse(fs.readFileSync(report, 'utf8'));
    const pipeline = rep.stages.reduce((s, st) => s + st.seconds, 0);
    return { wall, pipeline, hexes: rep.mesh?.hexes ?? 0 };
  } finally {
    fs.rmSync(dir, { recursive: true, force: true });
  }
}

/** Best (minimum by pipeline time) of `reps` runs of every command, interleaved so that
    load changes on a shared machine hit all of them alike. */
function bestOf(commands, reps) {
  const best = commands.map(() => null);
  for (let i = 0; i < reps; ++i) {
    commands.forEach(([cmd, args, env], k) => {
      if (best[k]?.error) return;
      const r = runOnce(cmd, args, env);
      if (r.error || !best[k] || r.pipeline < best[k].pipeline) best[k] = r;
    });
  }
  return best;
}

function gzSize(file) {
  return zlib.gzipSync(fs.readFileSync(file), { level: 9 }).length;
}

const pad = (s, n) => String(s).padStart(n);
const f3 = (x) => x.toFixed(3);

function main() {
  const a = parseArgs(process.argv.slice(2));
  if (!fs.existsSync(NATIVE)) throw new Error(`${NATIVE} missing: tools/build native`);
  const dir = path.join(SHARED, 'corpus', 'public');
  const models = (a.models ?? fs.readdirSync(dir).filter((f) => f.endsWith('.stl')).sort()
      .map((f) => f.replace(/\.stl$/, '')));
  const names = a.variants.map((v) => path.relative(ROOT, v));
  console.log(`options: ${a.cli.join(' ') || '(defaults)'}; best of ${a.reps}; ratios = wasm / native`);
  console.log(['model'.padEnd(18), pad('hexes', 9), pad('native s', 9),
               ...names.flatMap((n) => [pad(`${path.basename(n)} s`, 12), pad('ratio', 6), pad('wall', 6)])].join(' '));
  const ratios = names.map(() => []);
  for (const m of models) {
    const args = [path.join(dir, `${m}.stl`), ...a.cli];
    const wasmCli = path.join(ROOT, 'tools', 'hexmesh.mjs');
    const [n, ...ws] = bestOf([[NATIVE, args, {}], ...a.variants.map((v) =>
        [process.execPath, [wasmCli, ...args], { HEXMESH_WASM_MODULE: path.join(v, 'hexmesh.mjs') }])],
                              a.reps);
    const cells = [m.padEnd(18)];
    if (n.error) { console.log(`${cells[0]} native error: ${n.error}`); continue; }
    cells.push(pad(n.hexes, 9), pad(f3(n.pipeline), 9));
    ws.forEach((w, i) => {
      if (w.error) { cells.push(`error: ${w.error}`); return; }
      const ratio = w.pipeline / n.pipeline;
      ratios[i].push({ ratio, t: n.pipeline });
      const same = w.hexes === n.hexes ? '' : ` (hexes ${w.hexes}: different source?)`;
      cells.push(pad(f3(w.pipeline), 12), pad(ratio.toFixed(2), 6), pad((w.wall / n.wall).toFixed(2), 6) + same);
    });
    console.log(cells.join(' '));
  }
  console.log('');
  names.forEach((n, i) => {
    const r = ratios[i];
    if (!r.length) return;
    const geo = Math.exp(r.reduce((s, x) => s + Math.log(x.ratio), 0) / r.length);
    const big = r.filter((x) => x.t >= 0.2);
    const worst = Math.max(...(big.length ? big : r).map((x) => x.ratio));
    const wasm = path.join(a.variants[i], 'hexmesh.wasm');
    console.log(`${n}: ratio geomean ${geo.toFixed(2)}, worst ${worst.toFixed(2)} ` +
                `(models >= 0.2 s native), target <= 1.6; ` +
                `hexmesh.wasm ${(fs.statSync(wasm).size / 1e6).toFixed(3)} MB, ` +
                `gzip ${(gzSize(wasm) / 1e6).toFixed(3)} MB (target <= 1.5 MB)`);
  });
}

main();
