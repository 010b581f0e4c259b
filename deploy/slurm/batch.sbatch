#!/usr/bin/env bash
# An hvs batch as a Slurm array job (one shard a task) plus a dependent merge job.
#
# Submit (from a login node, with `hvs` on the PATH of the compute nodes, or HVS=/path/to/hvs):
#   deploy/slurm/batch.sbatch OUT_DIR SHARDS [hvs batch arguments...]
#   deploy/slurm/batch.sbatch /shared/out/batch 16 assets/batch.toml --runs 200 --methods hvs,ibvs
# OUT_DIR must be on a file system every node sees; the jobs run in the directory of the
# submission (relative paths in the arguments are taken from there). Each array task runs
#   hvs batch --shard env --out OUT_DIR --jobs $SLURM_CPUS_PER_TASK [arguments...]
# (the shard index and count come from SLURM_ARRAY_TASK_ID / _COUNT), and the merge job, once
# every task has succeeded,
#   hvs merge OUT_DIR --out OUT_DIR [--min-success $HVS_MIN_SUCCESS]
# Environment: HVS (the binary), HVS_CPUS (CPUs per task, default 2), HVS_MIN_SUCCESS (the merge
# job's gate), HVS_SBATCH_ARGS (more sbatch options, e.g. "--partition=cpu --time=02:00:00").
# The submission prints the two job ids. A task that fails leaves the merge job cancelled
# (--kill-on-invalid-dep); rerunning the same submission resumes: every shard skips the episodes
# it has recorded.
#SBATCH --job-name=hvs-batch
set -euo pipefail

HVS=${HVS:-hvs}
[ $# -ge 2 ] || { echo "usage: $0 OUT_DIR SHARDS [hvs batch arguments...]" >&2; exit 2; }
OUT=$1
SHARDS=$2
shift 2

if [ -n "${SLURM_ARRAY_TASK_ID:-}" ]; then
  exec "$HVS" batch --shard env --out "$OUT" --jobs "${SLURM_CPUS_PER_TASK:-1}" "$@"
elif [ -n "${HVS_MERGE:-}" ]; then
  exec "$HVS" merge "$OUT" --out "$OUT" ${HVS_MIN_SUCCESS:+--min-success "$HVS_MIN_SUCCESS"}
fi

case "$SHARDS" in
  ''|*[!0-9]*|0) echo "$0: SHARDS must be a positive whole number, got '$SHARDS'" >&2; exit 2 ;;
esac
OUT=$(realpath -m -- "$OUT")
mkdir -p "$OUT"
SELF=$(realpath "$0")
# shellcheck disable=SC2086 # HVS_SBATCH_ARGS is a list of options
array=$(sbatch --parsable ${HVS_SBATCH_ARGS:-} --array=0-$((SHARDS - 1)) \
  --cpus-per-task="${HVS_CPUS:-2}" --output="$OUT/hvs-batch-%A_%a.log" --export=ALL,HVS="$HVS" \
  "$SELF" "$OUT" "$SHARDS" "$@")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${HVS_SBATCH_ARGS:-} --job-name=hvs-merge --cpus-per-task=1 \
  --dependency=afterok:"$array" --kill-on-invalid-dep=yes \
  --output="$OUT/hvs-merge-%j.log" --export=ALL,HVS="$HVS",HVS_MERGE=1 \
  "$SELF" "$OUT" "$SHARDS" "$@")
merge=${merge%%;*}
echo "array job $array ($SHARDS shards), merge job $merge; results in $OUT"
