#!/usr/bin/env bash
# Fuzzes the NRRD header parser and readers with libFuzzer (clang-14, ASan + UBSan).
# Builds fuzz/nrrd_header_fuzz.cc against the parser's sources directly (not the CMake build),
# runs it for SECONDS on a fresh copy of tests/data/nrrd_corpus + tests/data/nrrd_crashes, and
# prints what it found (crash-*, leak-*, timeout-*, oom-* files in the artifacts folder).
#
# Usage: scripts/fuzz.sh [SECONDS=60] [extra libFuzzer flags...]
#        scripts/fuzz.sh --merge        # prune the last run's corpus into OUT/merged (-merge=1)
#        scripts/fuzz.sh --reproduce F  # run one input under the sanitizers
# Environment: FUZZ_OUT (default build-fuzz/), JOBS (default 1).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${FUZZ_OUT:-$root/build-fuzz}
jobs=${JOBS:-1}
binary=$out/nrrd_header_fuzz
mkdir -p "$out"

sources=("$root/fuzz/nrrd_header_fuzz.cc" "$root/geometry/oct/nrrd.cc" "$root/geometry/oct/volume.cc")
needs_build=0
[ -x "$binary" ] || needs_build=1
for s in "${sources[@]}" "$root"/geometry/oct/*.h; do
  [ "$s" -nt "$binary" ] && needs_build=1
done
if [ "$needs_build" = 1 ]; then
  echo "fuzz: building $binary"
  clang++-14 -std=c++20 -g -O1 -fno-omit-frame-pointer \
    -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
    -I"$root" -isystem /usr/include/eigen3 \
    "${sources[@]}" -lz -o "$binary"
fi

# NRRD words the mutator splices in, so it reaches deep into the header checks quickly.
dict=$out/nrrd.dict
cat >"$dict" <<'DICT'
"NRRD0001"
"NRRD0004"
"NRRD0005"
"\x0a\x0a"
"\x0d\x0a"
"# "
":="
"type: "
"uint8"
"unsigned char"
"ushort"
"uint16"
"float"
"double"
"int32"
"dimension: "
"sizes: "
"encoding: "
"raw"
"gzip"
"endian: "
"little"
"big"
"space: "
"left-posterior-superior"
"RAS"
"scanner-xyz"
"space dimension: "
"space directions: "
"(1,0,0)"
"(0,0.01,0)"
"none"
"nan"
"inf"
"-1"
"1e308"
"space origin: "
"space units: "
"\"mm\""
"spacings: "
"kinds: "
"domain"
"units: "
"byte skip: "
"line skip: "
"data file: "
"a.raw"
"a.raw.gz"
"LIST"
"%03d"
"sample units: "
"mm"
"\x1f\x8b\x08\x00"
DICT
flags=(-timeout=5 -rss_limit_mb=2048 -malloc_limit_mb=1024 -max_len=16384 -print_final_stats=1
       -dict="$dict")

case "${1:-}" in
  --merge)
    rm -rf "$out/merged" && mkdir -p "$out/merged"
    "$binary" -merge=1 "${flags[@]}" "$out/merged" "$out/corpus"
    echo "fuzz: merged corpus: $(ls "$out/merged" | wc -l) files, $(du -sh "$out/merged" | cut -f1)"
    exit 0
    ;;
  --reproduce)
    shift
    exec "$binary" "${flags[@]}" "$@"
    ;;
esac

seconds=${1:-60}
shift || true
rm -rf "$out/corpus" "$out/artifacts"
mkdir -p "$out/corpus" "$out/artifacts"
cp "$root"/tests/data/nrrd_corpus/* "$out/corpus/"
find "$root/tests/data/nrrd_crashes" -type f ! -name README.md -exec cp {} "$out/corpus/" \;

echo "fuzz: running for ${seconds}s on $(ls "$out/corpus" | wc -l) seeds"
status=0
if [ "$jobs" -gt 1 ]; then
  "$binary" "${flags[@]}" -max_total_time="$seconds" -jobs="$jobs" -workers="$jobs" \
    -artifact_prefix="$out/artifacts/" "$@" "$out/corpus" >"$out/fuzz.log" 2>&1 || status=$?
  tail -n 30 "$out"/fuzz-*.log 2>/dev/null || true
else
  "$binary" "${flags[@]}" -max_total_time="$seconds" -artifact_prefix="$out/artifacts/" "$@" \
    "$out/corpus" 2>&1 | tee "$out/fuzz.log" | grep -E "^#[0-9]+ +(DONE|pulse)|ERROR|SUMMARY|stat::" || true
  status=${PIPESTATUS[0]}
fi

found=$(find "$out/artifacts" -type f | sort)
if [ -z "$found" ]; then
  echo "fuzz: nothing found in ${seconds}s (exit $status); corpus now $(ls "$out/corpus" | wc -l) files"
else
  echo "fuzz: FOUND (exit $status):"
  for f in $found; do
    echo "  $f ($(stat -c %s "$f") bytes)"
  done
  echo "fuzz: reproduce with: scripts/fuzz.sh --reproduce FILE; keep it in tests/data/nrrd_crashes/"
  grep -E "ERROR: |SUMMARY: |==ERROR|runtime error" "$out/fuzz.log" | head -n 20 || true
  exit 1
fi
