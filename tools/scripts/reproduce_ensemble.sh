#!/usr/bin/env bash
# Reproduces docs/RESULTS.md's no-person ensemble "auto x5": 25 seeds of `train auto` (the table's
# recipe and epochs), pooled into 5 ensembles of 5 members (ensemble s of seeds s, s+5, ..., s+20),
# read by the geometric median of their pooled mixtures; evaluated on dev, then on test (which the
# ledger beside the models records), with the single seeds 1-5 beside them.
# Usage: tools/scripts/reproduce_ensemble.sh [RUNS_DIR] [JOBS]   (default: runs 2). An interrupted run is
# resumed: each training resumes from its checkpoint, an ensemble already written is kept.
set -euo pipefail
RUNS="${1:-runs}"
JOBS="${2:-2}"
B=./build/tools/blocks
mkdir -p "$RUNS"
# Two trainings at once fill two cores (each model's source finishes before its target).
seq 1 25 | xargs -P "$JOBS" -I{} sh -c "$B train recipe --family auto --seed {} --out '$RUNS/auto-seed{}' > '$RUNS/auto-seed{}.log' 2>&1 || { echo 'train auto --seed {} failed: $RUNS/auto-seed{}.log' >&2; exit 255; }"
ensembles=()
for s in 1 2 3 4 5; do
  out="$RUNS/auto-x5-seed$s"
  [ -e "$out/ensemble.json" ] || $B ensemble --out "$out" --members "$RUNS"/auto-seed{$s,$((s+5)),$((s+10)),$((s+15)),$((s+20))}
  ensembles+=("$out")
done
$B eval --split dev --models "${ensembles[@]}" "$RUNS"/auto-seed{1,2,3,4,5} --json "$RUNS/eval_ensemble_dev.json"
$B eval --split test --models "${ensembles[@]}" "$RUNS"/auto-seed{1,2,3,4,5} --json "$RUNS/eval_ensemble_test.json"
