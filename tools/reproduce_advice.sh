#!/usr/bin/env bash
# Reproduces docs/RESULTS.md's advice tables: the restrictive and corrective grounding models,
# then M4 and M5 (3 seeds each), epochs chosen on dev with the advice-when-wrong protocol,
# reported on test. Usage: tools/reproduce_advice.sh [RUNS_DIR] (default: runs). Needs the M2 runs
# of tools/reproduce_baseline.sh for the comparison table.
set -euo pipefail
RUNS="${1:-runs}"
B=./build/tools/blocks
G="$RUNS/grounding"
$B train grounding --kind restrictive --out "$G" --steps 100000 --coordinate-scale 200 --final-lr 0.01
$B train grounding --kind corrective --out "$G" --steps 5000
$B eval-grounding --models "$G" --points 100000
for seed in 1 2 3; do
  $B train advice --protocol M5 --grounding "$G/restrictive.blkm" --out "$RUNS/m5-seed$seed" --seed "$seed" --threads 2
  $B train advice --protocol M4 --out "$RUNS/m4-seed$seed" --seed "$seed" --threads 2
done
for seed in 1 2 3; do  # M5 on the board-aware variant
  $B train advice --protocol M5 --board-features 32 --grounding "$G/restrictive.blkm" --out "$RUNS/m5board-seed$seed" --seed "$seed" --threads 2
done
$B eval --models "$RUNS"/board-seed{1,2} "$RUNS"/m5board-seed{1,2} --split test --json "$RUNS/eval_m5board_test.json"
# M5 with advice on 75% of the training examples, epochs chosen by the following agent (dev-chosen).
for seed in 1 2 3; do
  $B train advice --protocol M5 --select-with-follow --advice-fraction 0.75 --name M5-fsel-af75 \
    --grounding "$G/restrictive.blkm" --out "$RUNS/m5fsel-af75-seed$seed" --seed "$seed" --threads 2
done
$B eval --models "$RUNS"/m5fsel-af75-seed{1,2,3} --split dev --json "$RUNS/eval_af75_dev.json"
$B eval --models "$RUNS"/m5fsel-af75-seed{1,2,3} --split test --json "$RUNS/eval_af75_test.json"
# Following the advice (+follow rows), dev then test.
for split in dev test; do
  $B eval --models "$RUNS"/m5-seed{1,2,3} "$RUNS"/m5board-seed{1,2,3} --split $split --json "$RUNS/eval_follow_$split.json"
done
$B eval --models "$RUNS"/m2-seed{1,2,3} "$RUNS"/m4-seed{1,2,3} "$RUNS"/m5-seed{1,2,3} --split test --json "$RUNS/eval_advice_test.json"
