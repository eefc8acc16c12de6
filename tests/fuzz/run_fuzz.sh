#!/usr/bin/env bash
# Builds the STL libFuzzer target (clang++-14, ASan + UBSan) into build/fuzz/ and runs it
# for $FUZZ_SECONDS (default 30), seeded with copies of the shared corpus plus three small
# generated seeds and an STL keyword dictionary. Exits non-zero on any crash, leak, timeout
# or sanitizer report. Usage (from anywhere): tests/fuzz/run_fuzz.sh
#   env: FUZZ_SECONDS, HEXMESH_SHARED_DIR (default ../shared), FUZZ_KEEP_CORPUS=1, FUZZ_CXX
set -euo pipefail
cd "$(dirname "$0")/../.."
SHARED="${HEXMESH_SHARED_DIR:-../shared}"
SECONDS_TO_RUN="${FUZZ_SECONDS:-30}"
OUT=build/fuzz
CXX="${FUZZ_CXX:-clang++-14}"

# Start from the seeds each run (reproducible, and a grown corpus of 1 MB inputs would eat
# the time budget just being re-read); FUZZ_KEEP_CORPUS=1 keeps what earlier runs found.
if [ "${FUZZ_KEEP_CORPUS:-0}" != 1 ]; then rm -rf "$OUT/corpus"; fi
mkdir -p "$OUT/corpus" "$OUT/artifacts"
sources=(core/io/stl.cpp core/geometry/surface_repair.cpp)
shopt -s nullglob
for f in core/util/*.cpp; do sources+=("$f"); done
shopt -u nullglob

echo "building $OUT/stl_fuzz with $CXX"
"$CXX" -std=c++20 -g -O1 -fno-omit-frame-pointer -ffp-contract=off \
  -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
  -I. -I/usr/include/eigen3 \
  tests/fuzz/stl_fuzz.cpp "${sources[@]}" -o "$OUT/stl_fuzz"

# Seeds: copies only; the shared folder is read-only for us.
for f in "$SHARED"/corpus/public/*.stl "$SHARED"/corpus/bad/*.stl; do
  [ -f "$f" ] && cp -f "$f" "$OUT/corpus/seed_$(basename "$f")"
done

# Small seeds reach deep paths far faster than the 1 MB corpus files.
printf 'solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n  endloop\n endfacet\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 0 1 0\n   vertex 0 0 1\n  endloop\n endfacet\nendsolid t\n' \
  > "$OUT/corpus/seed_small_ascii.stl"
printf 'SOLID\r\nFACET NORMAL 0 0 0\r\nOUTER LOOP\r\nVERTEX 1.5E+02 -2e-3 .5\r\nVERTEX 1 1 1\r\nVERTEX 0 0 1\r\nENDLOOP\r\nENDFACET\r\nENDSOLID\r\n' \
  > "$OUT/corpus/seed_small_crlf.stl"
{ printf 'solid tetra binary%62s' ''; printf '\004\000\000\000'
  for t in "0 0 0 0 1 0 1 0 0" "0 0 0 1 0 0 0 0 1" "0 0 0 0 0 1 0 1 0" "1 0 0 0 1 0 0 0 1"; do
    printf '%012d' 0 | tr 0 '\000'
    for c in $t; do if [ "$c" = 1 ]; then printf '\000\000\200\077'; else printf '\000\000\000\000'; fi; done
    printf '\000\000'
  done; } > "$OUT/corpus/seed_small_binary.stl"
cat > "$OUT/stl.dict" <<'DICT'
"solid"
"endsolid"
"facet"
"normal"
"outer"
"loop"
"vertex"
"endloop"
"endfacet"
"nan"
"inf"
"1e39"
"-0"
"\xef\xbb\xbf"
"\x0d\x0a"
DICT

echo "fuzzing for ${SECONDS_TO_RUN}s"
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:${ASAN_OPTIONS:-}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:${UBSAN_OPTIONS:-}"
set +e
"$OUT/stl_fuzz" "$OUT/corpus" -max_total_time="$SECONDS_TO_RUN" -max_len=1000000 \
  -rss_limit_mb=4096 -timeout=20 -dict="$OUT/stl.dict" -artifact_prefix="$OUT/artifacts/" -print_final_stats=1 \
  2>&1 | tee "$OUT/fuzz.log"
status=${PIPESTATUS[0]}
set -e
if [ "$status" -ne 0 ] || grep -qE "ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer)|runtime error:|SUMMARY: " "$OUT/fuzz.log"; then
  echo "FUZZ FAILURE (exit $status); artifacts in $OUT/artifacts" >&2
  exit 1
fi
echo "fuzz OK: no crash, leak or sanitizer report in ${SECONDS_TO_RUN}s"
