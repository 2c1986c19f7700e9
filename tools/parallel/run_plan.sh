#!/usr/bin/env bash
# Runs a plan written by `blocks table --plan` with GNU parallel: the steps of each level at once
# (a step's dependencies are all in earlier levels; within a level the longest chain starts
# first), then the plan's assembling command (`blocks table --no-train`).
#
# Usage: tools/parallel/run_plan.sh PLAN_DIR [GNU parallel options]
#   tools/parallel/run_plan.sh out/table/plan --jobs 2
#   tools/parallel/run_plan.sh out/table/plan --jobs 1 --sshloginfile machines.txt   (several machines)
# With --sshloginfile every machine must see the program, the corpus and the table's folder at the
# paths the plan names (a shared file system) and reach the others' locks (flock on that file
# system). A failed step stops the run after the running ones end; run the script again to resume
# (done steps return at once; an interrupted one resumes from its checkpoints).
set -euo pipefail
plan=${1:?usage: run_plan.sh PLAN_DIR [GNU parallel options]}
shift
[ -f "$plan/plan.json" ] || { echo "run_plan.sh: $plan/plan.json: no plan there (blocks table --plan writes one)" >&2; exit 2; }
for level in "$plan"/level-*.txt; do
  echo "run_plan.sh: $(basename "$level" .txt): $(wc -l < "$level") step(s)"
  parallel --will-cite --halt soon,fail=1 "$@" < "$level"
done
echo "run_plan.sh: assembling"
bash -c "$(cat "$plan/assemble.txt")"
