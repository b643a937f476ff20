#!/usr/bin/env bash
# The paper report on a Slurm cluster: one array task per shard, then one merge.
#
#   sbatch --array=1-16 tools/scripts/report_slurm.sbatch            # 16 shards, budget 1500
#   sbatch --dependency=afterok:JOBID tools/scripts/report_slurm.sbatch merge
#
# Every task runs `zo report paper --shard i/N` into its own folder under $ZO_SHARDS
# (default results/paper-shards), resumable: a task that is preempted and requeued
# continues where it stopped. The merge folds them into $ZO_REPORT (default
# results/paper-1500), identical to a one-process run. Extra report flags (the same for
# every task, or `merge` refuses the shards naming the field that differs): $ZO_FLAGS.
# Cost at budget 1500 on one 2-core machine: see the README's cost table.
#SBATCH --job-name=zo-report
#SBATCH --cpus-per-task=2
#SBATCH --time=08:00:00
#SBATCH --requeue
#SBATCH --output=zo-report-%A_%a.log
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-$(dirname "$0")/../..}"
zo=${ZO:-target/release/zo}
shards=${ZO_SHARDS:-results/paper-shards}
report=${ZO_REPORT:-results/paper-1500}
flags=(--protocols design,paper ${ZO_FLAGS:-})
if [ "${1:-}" = merge ]; then
  exec "$zo" report merge "$shards"/shard-* --out "$report"
fi
: "${SLURM_ARRAY_TASK_ID:?run this as a job array: sbatch --array=1-N $0}"
: "${SLURM_ARRAY_TASK_COUNT:?run this as a job array: sbatch --array=1-N $0}"
i=$SLURM_ARRAY_TASK_ID
n=$SLURM_ARRAY_TASK_COUNT
mkdir -p "$shards"
out="$shards/shard-$i"
resume=()
[ -f "$out/settings.json" ] && resume=(--resume)
exec "$zo" report paper "${flags[@]}" --shard "$i/$n" --threads "${SLURM_CPUS_PER_TASK:-2}" --out "$out" "${resume[@]}"
