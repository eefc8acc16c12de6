// Shared helpers of the node:test suites in tests/js (not a test file itself).
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

export const ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
export const SHARED = process.env.HEXMESH_SHARED_DIR || path.resolve(ROOT, '..', 'shared');
export const PUBLIC_DIR = path.join(SHARED, 'corpus', 'public');
export const BAD_DIR = path.join(SHARED, 'corpus', 'bad');
export const WASM_MODULE = process.env.HEXMESH_WASM_MODULE ||
    path.join(ROOT, 'build', 'wasm', 'hexmesh.mjs');
/** build/native/hexmesh, or build/native/tools/hexmesh where CMake puts it. */
export const NATIVE_CLI = process.env.HEXMESH_NATIVE_CLI ||
    [path.join(ROOT, 'build', 'native', 'hexmesh'), path.join(ROOT, 'build', 'native', 'tools', 'hexmesh')]
        .find((p) => fs.existsSync(p)) || path.join(ROOT, 'build', 'native', 'hexmesh');
export const WASM_CLI = path.join(ROOT, 'tools', 'hexmesh.mjs');

/** Sorted *.stl paths in a corpus folder. */
export function stlFiles(dir) {
  return fs.readdirSync(dir).filter((f) => f.endsWith('.stl')).sort()
      .map((f) => path.join(dir, f));
}

/** True when the environment variable CI is set to anything but "", "0" or "false". */
export const IN_CI = !['', '0', 'false'].includes(process.env.CI ?? '');

/**
 * A tool the test needs is missing: skips the node:test context `t` outside CI, throws in
 * CI (tools/bootstrap installs every tool there, so a missing one is a failure).
 */
export function skipUnlessCi(t, message) {
  if (IN_CI) throw new Error(`required in CI (tools/bootstrap installs it): ${message}`);
  t.skip(`${message} (skipped: CI is not set; in CI this fails)`);
}

/** Fails with a message saying how to build what is missing. */
export function requireFile(p, how) {
  if (!fs.existsSync(p)) throw new Error(`${p} is missing: ${how}`);
}

export function tempDir(prefix) {
  return fs.mkdtempSync(path.join(os.tmpdir(), prefix));
}

/**
 * Runs a command; resolves to {code, stdout, stderr, seconds}. Never rejects on a non-zero
 * exit (the exit code is part of what the tests compare).
 */
export function run(cmd, args, { cwd = ROOT, timeoutMs = 300000 } = {}) {
  return new Promise((resolve, reject) => {
    const t0 = process.hrtime.bigint();
    const child = spawn(cmd, args, { cwd, stdio: ['ignore', 'pipe', 'pipe'] });
    let stdout = '', stderr = '';
    child.stdout.on('data', (d) => { stdout += d; });
    child.stderr.on('data', (d) => { stderr += d; });
    const timer = setTimeout(() => child.kill('SIGKILL'), timeoutMs);
    child.on('error', reject);
    child.on('close', (code, signal) => {
      clearTimeout(timer);
      const seconds = Number(process.hrtime.bigint() - t0) / 1e9;
      resolve({ code: signal ? `signal ${signal}` : code, stdout, stderr, seconds });
    });
  });
}

/** The native CLI with `args`. */
export const runNative = (args, opts) => run(NATIVE_CLI, args, opts);
/** The WASM CLI (node tools/hexmesh.mjs) with `args`. */
export const runWasm = (args, opts) => run(process.execPath, [WASM_CLI, ...args], opts);

/** stderr without the per-stage timing lines ("hexmesh: grid     done in 0.123 s"). */
export function stripTimings(stderr) {
  return stderr.split('\n').filter((l) => !/ done in [0-9.]+ s$/.test(l)).join('\n');
}

/** Whether two text mesh files hold the same mesh: byte-identical, or differing only where
    one number is written with more digits than the other and both parse to the same
    double (Emscripten's libc++ has no floating-point std::to_chars, so the writer's %g
    fallback sometimes writes 17 digits where the native build writes the shortest 16).
    Returns null when they are the same, else the first differing token pair. */
export function meshFileDifference(a, b) {
  const x = fs.readFileSync(a), y = fs.readFileSync(b);
  if (x.equals(y)) return null;
  const tx = x.toString('latin1').split(/\s+/), ty = y.toString('latin1').split(/\s+/);
  if (tx.length !== ty.length) return `token counts ${tx.length} vs ${ty.length}`;
  for (let i = 0; i < tx.length; ++i) {
    if (tx[i] === ty[i]) continue;
    const u = Number(tx[i]), v = Number(ty[i]);
    if (!(Number.isFinite(u) && u === v)) return `token ${i}: '${tx[i]}' vs '${ty[i]}'`;
  }
  return null;
}

/** A report with wall-clock fields removed (they are the only ones allowed to differ). */
export function withoutTimings(report) {
  const r = structuredClone(report);
  if (Array.isArray(r.stages)) for (const s of r.stages) delete s.seconds;
  if (r.matching) delete r.matching.seconds;
  for (const m of r.core?.margins_tried ?? []) delete m.match_seconds;
  return r;
}

/**
 * Differences between two JSON values: numbers may differ by `tol` (absolute, or relative
 * to the larger magnitude when that is above 1), everything else must be equal.
 * @returns {string[]} paths with what differs; empty when equal
 */
export function jsonDiff(a, b, tol = 1e-9, where = '$') {
  if (typeof a === 'number' && typeof b === 'number') {
    const scale = Math.max(1, Math.abs(a), Math.abs(b));
    return Math.abs(a - b) <= tol * scale || (Number.isNaN(a) && Number.isNaN(b)) ?
        [] : [`${where}: ${a} vs ${b}`];
  }
  if (Array.isArray(a) && Array.isArray(b)) {
    if (a.length !== b.length) return [`${where}: length ${a.length} vs ${b.length}`];
    return a.flatMap((x, i) => jsonDiff(x, b[i], tol, `${where}[${i}]`));
  }
  if (a && b && typeof a === 'object' && typeof b === 'object' &&
      !Array.isArray(a) && !Array.isArray(b)) {
    const keys = [...new Set([...Object.keys(a), ...Object.keys(b)])].sort();
    return keys.flatMap((k) => (k in a && k in b) ?
        jsonDiff(a[k], b[k], tol, `${where}.${k}`) : [`${where}.${k}: only in one`]);
  }
  return a === b ? [] : [`${where}: ${JSON.stringify(a)} vs ${JSON.stringify(b)}`];
}

/** Runs `fn` over `items` with at most `limit` at a time; results in order. */
export async function mapLimit(items, limit, fn) {
  const out = new Array(items.length);
  let next = 0;
  const worker = async () => {
    while (next < items.length) {
      const i = next++;
      out[i] = await fn(items[i], i);
    }
  };
  await Promise.all(Array.from({ length: Math.min(limit, items.length) }, worker));
  return out;
}
