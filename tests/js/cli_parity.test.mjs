// The WASM CLI (node tools/hexmesh.mjs) and the native CLI (build/native/hexmesh) give the
// same results: on every public model the same report (node and hex counts exactly,
// quality figures to 1e-9; only stage timings may differ) and the same mesh files (byte-identical,
// or a number written with 17 digits on one side where both parse to the same double);
// on every bad file the same exit code and the same messages.
// Every public model must mesh (exit 0) on both sides: a failure on either side fails the
// test, whatever the other side did. A bad file must be rejected (exit 2) or meshed (exit 0)
// as ../shared/corpus/bad/README.md says; exit 1 (internal error) or a signal fails.
//
// What runs, and why: every public model is compared, but only DEFAULT_MODELS (small ones,
// about 1 s each natively) at the default options; the others at --max-level 1, or at
// --max-level 2 where level 1 leaves no core (LEVEL_2_MODELS; the test fails if they stop
// meshing there). tests/cli/cli_test.py already meshes and judges every public model at the
// defaults natively; comparing all 19 at the defaults here as well took 449 s of the suite's
// 742 s (2 cores), and the lead's later stages make default runs slower still. The cheap runs
// still cover every model through read, features, grid and core. Bad files run at
// --max-level 2 to the core (--stage core), where the README's reject/repair outcome holds
// for each of them (at level 1 the non-manifold example017 has no core); their repairs and
// messages come from the read stage, and the later stages are compared on the public models
// (running them to the end as well took 28 s for degenerate_triangles_joint alone). HEXMESH_PARITY_DEFAULTS=all runs every file at
// the default options (the full comparison, ~12 min); HEXMESH_PARITY_ARGS adds options to
// every run.
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { test } from 'node:test';

import {
  BAD_DIR, NATIVE_CLI, PUBLIC_DIR, WASM_MODULE, jsonDiff, mapLimit, meshFileDifference, requireFile, runNative,
  runWasm, stlFiles, stripTimings, tempDir, withoutTimings,
} from './helpers.mjs';

const MESH_ARGS = (process.env.HEXMESH_PARITY_ARGS ?? '').split(/\s+/).filter(Boolean);
const ALL_DEFAULTS = process.env.HEXMESH_PARITY_DEFAULTS === 'all';
const DEFAULT_MODELS = ['dragknob.stl', 'sphere.stl', 'u_block.stl'];
const LEVEL_2_MODELS = ['mech_test.stl', 'scad_example019.stl'];
const BAD_ARGS = ['--max-level', '2', '--stage', 'core'];

/** Options for a public model (see the header). */
function publicArgs(name) {
  if (ALL_DEFAULTS || DEFAULT_MODELS.includes(name)) return [];
  return ['--max-level', LEVEL_2_MODELS.includes(name) ? '2' : '1'];
}

function checkBuilds() {
  requireFile(NATIVE_CLI, 'build it with tools/build native');
  requireFile(WASM_MODULE, 'build it with tools/build-wasm.sh');
}

/** Runs both CLIs on `stl`, each in its own folder with the same relative output names
    (the CLI names its outputs in messages); returns both results. */
async function runBoth(stl, dir, extra = []) {
  const outs = {}, cwd = {};
  for (const kind of ['native', 'wasm']) {
    cwd[kind] = path.join(dir, kind);
    fs.mkdirSync(cwd[kind], { recursive: true });
    outs[kind] = { mesh: path.join(cwd[kind], 'out.vtk'), report: path.join(cwd[kind], 'report.json') };
  }
  const args = [stl, '-o', 'out.vtk', '--report', 'report.json', ...extra, ...MESH_ARGS];
  const [native, wasm] = await Promise.all([runNative(args, { cwd: cwd.native }),
                                            runWasm(args, { cwd: cwd.wasm })]);
  return { native, wasm, outs };
}

/** Bad files the README says to reject (exit 2); the others are meshed (0) or, for the open
    models, may be rejected with a clear message (2). */
const BAD_REJECTED = ['empty.stl', 'truncated_binary_anchor.stl', 'nan_coords_cube.stl'];
const BAD_MAY_REJECT = ['open_holes_elephant.stl', 'open_teapot.stl'];

function expectedBadExits(name) {
  if (BAD_REJECTED.includes(name)) return [2];
  return BAD_MAY_REJECT.includes(name) ? [0, 2] : [0];
}

function readIfExists(p) {
  return fs.existsSync(p) ? fs.readFileSync(p) : null;
}

test('WASM and native CLI agree on every public model', async (t) => {
  checkBuilds();
  const names = stlFiles(PUBLIC_DIR).map((p) => path.basename(p));
  for (const n of [...DEFAULT_MODELS, ...LEVEL_2_MODELS]) assert.ok(names.includes(n), `${n} is not in the corpus`);
  const dir = tempDir('hexmesh-parity-');
  for (const stl of stlFiles(PUBLIC_DIR)) {
    const name = path.basename(stl);
    const extra = publicArgs(name);
    await t.test(`${name} ${extra.join(' ') || '(defaults)'}`, async () => {
      const { native, wasm, outs } = await runBoth(stl, path.join(dir, name), extra);
      assert.equal(native.code, 0, `native CLI failed:\n${native.stderr}`);
      assert.equal(wasm.code, 0, `WASM CLI failed:\n${wasm.stderr}`);
      assert.equal(stripTimings(wasm.stderr), stripTimings(native.stderr));
      const rn = JSON.parse(fs.readFileSync(outs.native.report, 'utf8'));
      const rw = JSON.parse(fs.readFileSync(outs.wasm.report, 'utf8'));
      assert.ok(rn.mesh && rn.mesh.hexes > 0, 'native produced a mesh');
      assert.equal(rw.mesh.nodes, rn.mesh.nodes);
      assert.equal(rw.mesh.hexes, rn.mesh.hexes);
      assert.deepEqual(jsonDiff(withoutTimings(rw), withoutTimings(rn), 1e-9), []);
      assert.equal(meshFileDifference(outs.wasm.mesh, outs.native.mesh), null, 'the same mesh file (see meshFileDifference)');
    });
  }
  fs.rmSync(dir, { recursive: true, force: true });
});

// The matched and final stages (the default run) on blobby, where the quality stage runs
// the global untangling (kept) and then the staged fit for the boundary nodes it left off
// the STL: same report, byte-identical final mesh, no inverted element.
test('WASM and native CLI agree on the matched and final stages', async () => {
  checkBuilds();
  const dir = tempDir('hexmesh-final-');
  const { native, wasm, outs } = await runBoth(path.join(PUBLIC_DIR, 'blobby.stl'), dir, []);
  assert.equal(native.code, 0, `native CLI failed:\n${native.stderr}`);
  assert.equal(wasm.code, 0, `WASM CLI failed:\n${wasm.stderr}`);
  const rn = JSON.parse(fs.readFileSync(outs.native.report, 'utf8'));
  const rw = JSON.parse(fs.readFileSync(outs.wasm.report, 'utf8'));
  assert.equal(rn.output_stage, 'final');
  assert.ok(rn.final && rn.final.elastic.kept, 'the global untangling was kept');
  assert.ok(rn.final.fit_moves > 0, 'the staged fit moved nodes');
  assert.equal(rn.quality.inverted, 0);
  assert.ok(rn.warnings.some((w) => w.code === 'final_below_target') === (rn.quality.min_scaled_jacobian < 0.3));
  assert.deepEqual(jsonDiff(withoutTimings(rw), withoutTimings(rn), 1e-9), []);
  assert.equal(meshFileDifference(outs.wasm.mesh, outs.native.mesh), null, 'the same mesh file (see meshFileDifference)');
  fs.rmSync(dir, { recursive: true, force: true });
});

test('WASM and native CLI agree on every bad file (message and exit code)', async (t) => {
  checkBuilds();
  const dir = tempDir('hexmesh-bad-');
  for (const stl of stlFiles(BAD_DIR)) {
    const extra = ALL_DEFAULTS ? [] : BAD_ARGS;
    await t.test(`${path.basename(stl)} ${extra.join(' ') || '(defaults)'}`, async () => {
      const { native, wasm, outs } = await runBoth(stl, path.join(dir, path.basename(stl)), extra);
      const expected = expectedBadExits(path.basename(stl));
      assert.ok(expected.includes(native.code), `native exit ${native.code}, expected ${expected}:\n${native.stderr}`);
      assert.ok(expected.includes(wasm.code), `WASM exit ${wasm.code}, expected ${expected}:\n${wasm.stderr}`);
      assert.equal(wasm.code, native.code, `exit codes; wasm stderr:\n${wasm.stderr}`);
      assert.equal(stripTimings(wasm.stderr), stripTimings(native.stderr));
      assert.equal(wasm.stdout, native.stdout);
      if (native.code !== 0) {
        assert.match(native.stderr, /hexmesh: error: /);
        assert.equal(readIfExists(outs.native.mesh), null, 'no native output file after an error');
        assert.equal(readIfExists(outs.wasm.mesh), null, 'no output file after an error');
        return;
      }
      const rn = JSON.parse(fs.readFileSync(outs.native.report, 'utf8'));
      const rw = JSON.parse(fs.readFileSync(outs.wasm.report, 'utf8'));
      assert.ok(rn.mesh && rn.mesh.hexes > 0, 'native produced a mesh');
      assert.deepEqual(jsonDiff(withoutTimings(rw), withoutTimings(rn), 1e-9), []);
      assert.equal(meshFileDifference(outs.wasm.mesh, outs.native.mesh), null, 'the same mesh file (see meshFileDifference)');
    });
  }
  fs.rmSync(dir, { recursive: true, force: true });
});

test('WASM and native CLI agree on usage and file errors and --help', async (t) => {
  checkBuilds();
  const sphere = path.join(PUBLIC_DIR, 'sphere.stl');
  const cases = [
    [], ['--help'], ['x.stl'], ['/nonexistent/model.stl', '-o', 'x.vtk'], [BAD_DIR, '-o', 'x.vtk'],
    [sphere, '-o', 'x.txt'], [sphere], [sphere, '-o'], [sphere, 'second.stl', '-o', 'x.vtk'],
    [sphere, '-o', 'x.vtk', '--max-level', '99'], [sphere, '-o', 'x.vtk', '--max-level'],
    [sphere, '-o', 'x.vtk', '--feature-angle=abc'], [sphere, '-o', 'x.vtk', '--stage', 'read'],
    [sphere, '-o', 'x.vtk', '--no-such-flag', '1'], [sphere, '-o', 'x.vtk', '-q'],
    [sphere, '-o', 'x.vtk', '--sizing', '/nonexistent.json'],
    [sphere, '-o', '/nonexistent/dir/x.vtk', '--max-level', '0'],
    [sphere, '-o', 'x.vtk', '--max-level', '0', '--report', '/'],
  ];
  const dir = tempDir('hexmesh-usage-');
  // Each WASM CLI start costs ~2 s (compiling the module), so two cases run at a time.
  const runs = await mapLimit(cases, 2, async (args, k) => {
    const cwd = { native: path.join(dir, `${k}n`), wasm: path.join(dir, `${k}w`) };
    fs.mkdirSync(cwd.native);
    fs.mkdirSync(cwd.wasm);
    const [native, wasm] = await Promise.all([runNative(args, { cwd: cwd.native }),
                                              runWasm(args, { cwd: cwd.wasm })]);
    return { native, wasm, cwd };
  });
  for (const [k, args] of cases.entries()) {
    await t.test(args.join(' ') || '(no arguments)', async () => {
      const { native, wasm, cwd } = runs[k];
      assert.equal(wasm.code, native.code);
      assert.equal(wasm.stdout, native.stdout);
      assert.equal(stripTimings(wasm.stderr), stripTimings(native.stderr));
      assert.deepEqual(fs.readdirSync(cwd.wasm), fs.readdirSync(cwd.native), 'same files written');
    });
  }
  fs.rmSync(dir, { recursive: true, force: true });
});
