#!/usr/bin/env node
// The hexmesh command line running the WebAssembly build (build/wasm/hexmesh.mjs):
//   node tools/hexmesh.mjs INPUT.stl -o OUTPUT.vtk [options]     (see --help)
// Flags, outputs, report and exit codes are those of the native CLI by construction: both
// call hex::pipeline::RunCommandLine (core/pipeline/cli.h); only file and console I/O are
// supplied here, with node's fs.
// HEXMESH_WASM_MODULE may point at another build's hexmesh.mjs (e.g. a -msimd128 build).
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';
import v8 from 'node:v8';

// V8 first runs wasm in its baseline compiler (Liftoff) and cannot switch a running call
// to optimized code; the core's stages are single long calls, so they would stay up to
// several times slower (TOOLCHAIN.md, "Speed"). Compile the whole module with the
// optimizing tier up front instead (about 0.5-1.5 s of start-up on 2 busy cores, outside
// the stage timings). HEXMESH_WASM_LIFTOFF=1 keeps V8's defaults.
if (!process.env.HEXMESH_WASM_LIFTOFF) {
  v8.setFlagsFromString('--no-liftoff');
  v8.setFlagsFromString('--no-wasm-lazy-compilation');
}

const here = path.dirname(fileURLToPath(import.meta.url));
const modulePath = process.env.HEXMESH_WASM_MODULE ||
    path.join(here, '..', 'build', 'wasm', 'hexmesh.mjs');

// strerror(3) texts of glibc, so file errors read as in the native CLI.
const STRERROR = {
  ENOENT: 'No such file or directory', EISDIR: 'Is a directory', ENOTDIR: 'Not a directory',
  EACCES: 'Permission denied', EPERM: 'Operation not permitted', EBUSY: 'Device or resource busy',
  EROFS: 'Read-only file system', ENOSPC: 'No space left on device', EEXIST: 'File exists',
  EMFILE: 'Too many open files', ELOOP: 'Too many levels of symbolic links',
  ENAMETOOLONG: 'File name too long', EIO: 'Input/output error', EXDEV: 'Invalid cross-device link',
  ENOTEMPTY: 'Directory not empty', EINVAL: 'Invalid argument', EFBIG: 'File too large',
};

/** The native CLI's text for a failed fs call (strerror of its errno). */
function fsReason(e) {
  return STRERROR[e.code] ?? e.message;
}

/** Writes all of `text` to fd (stdout 1 / stderr 2), retrying on EAGAIN (pipes). */
function writeAll(fd, text) {
  const buf = Buffer.from(text, 'utf8');
  let off = 0;
  while (off < buf.length) {
    try {
      off += fs.writeSync(fd, buf, off);
    } catch (e) {
      if (e.code !== 'EAGAIN') throw e;
    }
  }
}

const io = {
  readFile(p) {
    try {
      return p === '-' ? fs.readFileSync(0) : fs.readFileSync(p);
    } catch (e) {
      return fsReason(e);
    }
  },
  // As the native CLI: write PATH.part, then rename, so a failed write leaves no output.
  writeFile(p, bytes) {
    const tmp = `${p}.part`;
    try {
      fs.writeFileSync(tmp, bytes);
      fs.renameSync(tmp, p);
      return undefined;
    } catch (e) {
      fs.rmSync(tmp, { force: true });
      return fsReason(e);
    }
  },
  err: (text) => writeAll(2, text),
  out: (text) => writeAll(1, text),
};

async function main() {
  if (!fs.existsSync(modulePath)) {
    io.err(`hexmesh: error: ${modulePath} not found; build it with tools/build-wasm.sh\n`);
    return 1;
  }
  const { default: createHexmeshModule } = await import(pathToFileURL(modulePath).href);
  const module = await createHexmeshModule();
  return module._runCommandLine(process.argv.slice(2), io);
}

process.exitCode = await main();
