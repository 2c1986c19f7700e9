#!/usr/bin/env bash
# Submits a plan written by `blocks table --plan` to Slurm: one job per step, each with
# --dependency=afterok on the jobs of the steps it reads, and the assembling command
# (`blocks table --no-train`) after all of them. Prints "NAME JOBID" per job.
#
# Usage: tools/drivers/slurm/submit_plan.sh PLAN_DIR [sbatch options for every job]
#   tools/drivers/slurm/submit_plan.sh out/table/plan --cpus-per-task=2 --output='logs/%x-%j.out'
# The nodes must see the program, the corpus and the table's folder at the paths the plan names
# (a shared file system). A failed step leaves its dependents pending for ever
# (--kill-on-invalid-dep=yes cancels them instead); submit again once fixed: done steps return
# at once, an interrupted one resumes from its checkpoints.
set -euo pipefail
plan=${1:?usage: submit_plan.sh PLAN_DIR [sbatch options]}
shift
[ -f "$plan/steps.tsv" ] || { echo "submit_plan.sh: $plan/steps.tsv: no plan there (blocks table --plan writes one)" >&2; exit 2; }
declare -A job
all=""
# steps.tsv: a header, then name, level, depends ('-' or comma-separated), cost, command; a step
# follows the steps it depends on.
while IFS=$'\t' read -r name _level depends _cost command; do
  after=""
  if [ "$depends" != "-" ]; then
    for d in ${depends//,/ }; do after+=":${job[$d]}"; done
  fi
  id=$(sbatch --parsable --job-name="$name" ${after:+--dependency=afterok$after --kill-on-invalid-dep=yes} "$@" --wrap="$command")
  job[$name]=${id%%;*}  # (--parsable prints "id" or "id;cluster")
  all+=":${job[$name]}"
  echo "$name ${job[$name]}"
done < <(tail -n +2 "$plan/steps.tsv")
id=$(sbatch --parsable --job-name=assemble ${all:+--dependency=afterok$all --kill-on-invalid-dep=yes} "$@" --wrap="$(cat "$plan/assemble.txt")")
echo "assemble ${id%%;*}"
