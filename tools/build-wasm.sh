#!/bin/sh
# Builds the WebAssembly core into build/wasm/ (hexmesh.mjs + hexmesh.wasm) with
# Emscripten 3.1.6. Called by tools/build; usable alone.
#   tools/build-wasm.sh                 # -> build/wasm
#   HEXMESH_WASM_BUILD=build/wasm-simd HEXMESH_WASM_CMAKE_ARGS=-DHEXMESH_WASM_SIMD=ON tools/build-wasm.sh
# Environment: HEXMESH_WASM_BUILD (build dir), HEXMESH_WASM_CMAKE_ARGS (extra configure
# arguments), JOBS (parallel jobs, default 2).
set -eu
root=$(cd "$(dirname "$0")/.." && pwd)
build=${HEXMESH_WASM_BUILD:-$root/build/wasm}
case $build in /*) ;; *) build=$root/$build ;; esac

# em++ -O2/-O3 runs its JS optimizer (acorn) under node and needs Debian's node modules.
export NODE_PATH=/usr/share/nodejs

if ! command -v emcmake >/dev/null 2>&1; then
  echo "build-wasm: emcmake not found (apt-get install emscripten)" >&2
  exit 1
fi

# The default emulator flag --experimental-wasm-threads is rejected by node 20, and node's
# fetch breaks wasm loading; see TOOLCHAIN.md.
# shellcheck disable=SC2086
emcmake cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release \
  "-DCMAKE_CROSSCOMPILING_EMULATOR=/usr/bin/node;--no-experimental-fetch" \
  ${HEXMESH_WASM_CMAKE_ARGS:-} >/dev/null
cmake --build "$build" --target hexmesh_wasm -j"${JOBS:-2}"
echo "build-wasm: $build/hexmesh.mjs $build/hexmesh.wasm"
