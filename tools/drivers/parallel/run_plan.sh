#!/usr/bin/env bash
# Runs a plan written by `blocks table --plan` with GNU parallel: the steps of each level at once
# (a step's dependencies are all in earlier levels; within a level the longest chain starts
# first), then the plan's assembling command (`blocks table --no-train`).
#
# Usage: tools/drivers/parallel/run_plan.sh PLAN_DIR [GNU parallel options]
#   tools/drivers/parallel/run_plan.sh out/table/plan --jobs 2
#   tools/drivers/parallel/run_plan.sh out/table/plan --jobs 1 --sshloginfile machines.txt   (several machines)
# With --sshloginfile every machine must see the program, the corpus and the table's folder at the
# paths the plan names (a shared file system) and reach the others' locks (flock on that file
# system). A failed step stops the run after the running ones end; run the script again to resume
# (done steps return at once; an interrupted one resumes from its checkpoints).
# It runs the level files; plan.json is for other engines and is not read here. In a dry run (GNU
# parallel's --dry-run under any spelling it takes: --dryrun, --dr, an abbreviation such as --dry, or
# given in $PARALLEL or a profile) the steps and the assembling command are printed, none run.
set -euo pipefail
fail() { echo "run_plan.sh: $*" >&2; exit 2; }
[ $# -ge 1 ] || fail "usage: run_plan.sh PLAN_DIR [GNU parallel options]"
plan=$1
shift
[ -f "$plan/plan.json" ] || fail "$plan/plan.json: no plan there (blocks table --plan writes one)"
shopt -s nullglob
levels=("$plan"/level-*.txt)
# The level files hold every step of steps.txt once (a folder cut short or edited by hand is not run).
[ ${#levels[@]} -gt 0 ] && [ -f "$plan/steps.txt" ] && [ -f "$plan/assemble.txt" ] &&
  [ "$(cat "${levels[@]}" | sort)" = "$(sort "$plan/steps.txt")" ] ||
  fail "$plan: not a whole plan (its level files, steps.txt and assemble.txt disagree or are missing); write it again with --plan"
# GNU parallel's options are checked before any step runs.
parallel --will-cite --dry-run "$@" true ::: check < /dev/null > /dev/null 2>&1 ||
  fail "GNU parallel refuses the options '$*' (see parallel --help)"
# Whether this is a dry run, as GNU parallel itself reads the options (it has several spellings,
# abbreviations, $PARALLEL and profiles): the probe's command runs only when it is not one.
probe=$(parallel --will-cite "$@" echo "run-plan-probe-\$((6 * 7))" ::: ran < /dev/null 2> /dev/null) ||
  fail "GNU parallel refuses the options '$*' (see parallel --help)"
dry=1
case "$probe" in *run-plan-probe-42*) dry=0 ;; esac
for level in "${levels[@]}"; do
  echo "run_plan.sh: $(basename "$level" .txt): $(wc -l < "$level") step(s)"
  parallel --will-cite --halt soon,fail=1 "$@" < "$level"
done
echo "run_plan.sh: assembling"
if [ $dry = 1 ]; then cat "$plan/assemble.txt"; else bash -c "$(cat "$plan/assemble.txt")"; fi
