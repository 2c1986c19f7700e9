#!/usr/bin/env bash
# Reproduces docs/RESULTS.md's advice tables: the restrictive and corrective grounding models,
# then M4 and M5 (3 seeds each), epochs chosen on dev with the advice-when-wrong protocol,
# reported on test. Usage: tools/scripts/reproduce_advice.sh [RUNS_DIR] (default: runs). Needs the M2 runs
# of tools/scripts/reproduce_baseline.sh for the comparison table.
set -euo pipefail
RUNS="${1:-runs}"
B=./build/tools/blocks
G="$RUNS/grounding"
$B train grounding --recipe quadrants --out "$G"  # the registry's recipes (experiments/recipes.h)
$B train grounding --recipe corrective --out "$G"
$B eval-grounding --models "$G" --points 100000
for seed in 1 2 3; do
  $B train advice --protocol M5 --grounding "$G/restrictive.blkm" --out "$RUNS/m5-seed$seed" --seed "$seed" --threads 2
  $B train advice --protocol M4 --out "$RUNS/m4-seed$seed" --seed "$seed" --threads 2
done
for seed in 1 2 3; do  # M5 on the board-aware variant
  $B train advice --protocol M5 --board-features 32 --grounding "$G/restrictive.blkm" --out "$RUNS/m5board-seed$seed" --seed "$seed" --threads 2
done
$B eval --models "$RUNS"/board-seed{1,2} "$RUNS"/m5board-seed{1,2} --split test --json "$RUNS/eval_m5board_test.json"
# M5 with advice on 75% of the training examples, epochs chosen by the following agent with the
# session-2 follow margin (half a block; the default is now 0.32 m).
for seed in 1 2 3; do
  $B train advice --protocol M5 --select-with-follow --follow-margin 0.0762 --advice-fraction 0.75 --name M5-fsel-af75 \
    --grounding "$G/restrictive.blkm" --out "$RUNS/m5fsel-af75-seed$seed" --seed "$seed" --threads 2
done
# The follow margin, chosen on dev over the nine M5 models (mean of the four numbers), then test
# with the chosen (default) margin, and the ablation that follows from the board centre.
ALL=("$RUNS"/m5-seed{1,2,3} "$RUNS"/m5fsel-af75-seed{1,2,3} "$RUNS"/m5board-seed{1,2,3})
for margin in 0.0762 0.12 0.16 0.2 0.24 0.26 0.28 0.3 0.32 0.34 0.36 0.38 0.4; do
  $B eval --models "${ALL[@]}" --split dev --follow-margin $margin --json "$RUNS/eval_follow_dev_m$margin.json"
done
$B eval --models "${ALL[@]}" --split test --json "$RUNS/eval_follow_margin_test.json"
$B eval --models "$RUNS"/m5-seed{1,2,3} "$RUNS"/m5board-seed{1,2,3} --split test --follow-from-centre \
  --json "$RUNS/eval_follow_from_centre_test.json"
$B eval --models "$RUNS"/m2-seed{1,2,3} "$RUNS"/m4-seed{1,2,3} "$RUNS"/m5-seed{1,2,3} --split test --json "$RUNS/eval_advice_test.json"
