#!/usr/bin/env bash
# Reproduces docs/RESULTS.md's baseline tables: the faithful baseline (M2) and the
# board-aware variant (M2-board), 3 seeds each, epochs chosen on dev, reported on test.
# Usage: tools/scripts/reproduce_baseline.sh [RUNS_DIR]   (default: runs). Resumes interrupted runs.
set -euo pipefail
RUNS="${1:-runs}"
B=./build/tools/blocks
for seed in 1 2 3; do
  $B train recipe --family m2 --out "$RUNS/m2-seed$seed" --seed "$seed"  # the table's recipes (experiments/recipes.h)
  $B train recipe --family board --out "$RUNS/board-seed$seed" --seed "$seed"
done
models=("$RUNS"/m2-seed{1,2,3} "$RUNS"/board-seed{1,2,3})
$B eval --models "${models[@]}" --split dev --json "$RUNS/eval_dev.json"
$B eval --models "${models[@]}" --split test --json "$RUNS/eval_test.json"
