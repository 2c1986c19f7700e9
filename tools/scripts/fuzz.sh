#!/usr/bin/env bash
# Fuzzes the loaders and the advice language with libFuzzer (clang, ASan + UBSan).
# Usage: tools/scripts/fuzz.sh [SECONDS_PER_TARGET [TARGET...]]   (default 600; targets: corpus scene
#        model_file advice predictions sha256sums request)
# Builds build-fuzz/, makes seed corpora from the real files (corpus lines, scenes/*.json, small
# model files, the advice templates), runs each target for SECONDS and writes
# build-fuzz/fuzz-report.txt: target, seconds, executions, findings. A crashing input lands in
# build-fuzz/artifacts/TARGET/; copy it to tests/fuzz/regressions/TARGET/ and commit it, where it
# runs as a test in every build (FuzzRegressions.TARGET).
set -euo pipefail
SECS="${1:-600}"
shift || true
TARGETS=("$@")
[ ${#TARGETS[@]} -gt 0 ] || TARGETS=(corpus scene model_file advice predictions sha256sums request)
cd "$(dirname "$0")/../.."
ROOT="$PWD"
if ! command -v clang++ >/dev/null; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get install -y clang libclang-rt-dev
fi
B=build-fuzz
cmake -S . -B "$B" -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ -DBLOCKS_FUZZ=ON \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DBLOCKS_BUILD_TESTS=ON > /dev/null
cmake --build "$B" -j"$(nproc)" --target fuzz_corpus fuzz_scene fuzz_model_file fuzz_advice fuzz_predictions fuzz_sha256sums fuzz_request fuzz_make_seeds
DATA="${BLOCKS_DATA:-}"
for d in "$DATA" data ../shared/data/bisk2016; do
  if [ -n "$d" ] && [ -f "$d/devset_blank.json.gz" ]; then DATA="$d"; break; fi
done
SEEDS="$B/seeds"
rm -rf "$SEEDS" && mkdir -p "$SEEDS"/{corpus,scene,sha256sums}
"$B/tests/fuzz/fuzz_make_seeds" "$SEEDS"
if [ -n "$DATA" ] && [ -f "$DATA/devset_blank.json.gz" ]; then
  i=0
  for f in devset_blank testset_blank; do
    zcat "$DATA/$f.json.gz" | head -n 20 | while IFS= read -r line; do printf '%s\n' "$line" > "$SEEDS/corpus/$f-$((i++))"; done
  done
  # Two tasks in one text, so that the duplicate checks are reached.
  zcat "$DATA/devset_blank.json.gz" | sed -n 1,2p > "$SEEDS/corpus/two-tasks"
  [ -f "$DATA/SHA256SUMS" ] && cp "$DATA/SHA256SUMS" "$SEEDS/sha256sums/published"
fi
cp scenes/*.json "$SEEDS/scene/"
REPORT="$B/fuzz-report.txt"
[ -f "$REPORT" ] && cat "$REPORT" >> "$B/fuzz-report-history.txt"
echo "# tools/scripts/fuzz.sh $SECS ${TARGETS[*]} on $(date -u +%Y-%m-%dT%H:%MZ), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)" > "$REPORT"
printf '%-12s %8s %14s %s\n' target seconds executions findings >> "$REPORT"
# libFuzzer stops at the first crash: "seconds" is the time it actually ran.
for t in "${TARGETS[@]}"; do
  rm -rf "$B/artifacts/$t"  # findings of this run only (earlier ones are committed regressions)
  mkdir -p "$B/corpus/$t" "$B/artifacts/$t"
  seeds="$SEEDS/$t"; [ -d "$seeds" ] || seeds=""
  log="$B/fuzz-$t.log"
  set +e
  t0=$(date +%s)
  "$B/tests/fuzz/fuzz_$t" -max_total_time="$SECS" -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 \
    -artifact_prefix="$B/artifacts/$t/" "$B/corpus/$t" $seeds "$ROOT/tests/fuzz/regressions/$t" > "$log" 2>&1
  set -e
  ran=$(( $(date +%s) - t0 ))
  execs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  found=$(ls "$B/artifacts/$t" | wc -l)
  printf '%-12s %8s %14s %s\n' "$t" "$ran" "$execs" "$found" >> "$REPORT"
done
cat "$REPORT"
