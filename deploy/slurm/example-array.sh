#!/usr/bin/env bash
# Example: a TASKS-task array job plus a dependent (afterok) job that gathers the results.
# Needs a running cluster started by deploy/slurm/local-cluster.sh and SLURM_CONF exported:
#
#   eval "$(deploy/slurm/local-cluster.sh start "$DIR")"
#   deploy/slurm/example-array.sh OUTDIR [TASKS] [FAIL_TASK]
#
# FAIL_TASK (optional) makes that array task exit 3, to show how failure surfaces:
# the task ends FAILED, the gather job is CANCELLED (DependencyNeverSatisfied), and
# this script exits 1.
set -euo pipefail

HERE=$(cd "$(dirname "$0")" && pwd)
: "${SLURM_CONF:?export SLURM_CONF (printed by local-cluster.sh start)}"
CLUSTER_DIR=$(dirname "$SLURM_CONF")
OUT=$(realpath -m -- "${1:?usage: $0 OUTDIR [TASKS] [FAIL_TASK]}")
TASKS=${2:-4}
FAIL=${3:--1}
mkdir -p "$OUT"
rm -f "$OUT"/task-*.txt "$OUT"/all.txt "$OUT"/*.log

t0=$(date +%s.%N)

# Array: one CPU per task; in --output %A = array job id, %a = task id.
# --parsable prints "JOBID" (or "JOBID;cluster"). The script comes on stdin.
ARRAY=$(sbatch --parsable --job-name=ex-array --array=0-$((TASKS - 1)) \
  --ntasks=1 --cpus-per-task=1 --chdir="$OUT" \
  --output="$OUT/array-%A_%a.log" --export=ALL,FAIL_TASK="$FAIL" <<'EOF'
#!/bin/bash
echo "$SLURM_ARRAY_TASK_ID $SLURM_ARRAY_TASK_COUNT" >"task-$SLURM_ARRAY_TASK_ID.txt"
echo "task $SLURM_ARRAY_TASK_ID of $SLURM_ARRAY_TASK_COUNT (min $SLURM_ARRAY_TASK_MIN max $SLURM_ARRAY_TASK_MAX) job $SLURM_JOB_ID array $SLURM_ARRAY_JOB_ID on $(hostname) cpus=$(nproc) user=$(id -un) start=$(date +%T.%N)"
sleep 1
[ "$SLURM_ARRAY_TASK_ID" != "$FAIL_TASK" ] || exit 3
EOF
)
ARRAY=${ARRAY%%;*}

# Gather: runs only when every array task exited 0. If one fails, the cluster's
# DependencyParameters=kill_invalid_depend cancels it instead of leaving it pending
# forever (--kill-on-invalid-dep=yes does the same per job on other clusters).
GATHER=$(sbatch --parsable --job-name=ex-gather --dependency=afterok:"$ARRAY" \
  --kill-on-invalid-dep=yes --chdir="$OUT" --output="$OUT/gather-%j.log" <<'EOF'
#!/bin/bash
cat $(ls task-*.txt | sort -t- -k2 -n) >all.txt
EOF
)
GATHER=${GATHER%%;*}
echo "array job $ARRAY, gather job $GATHER submitted"

# Wait for both and check every task's final state (no slurmdbd, so no sacct).
set +e
"$HERE/local-cluster.sh" wait "$CLUSTER_DIR" "$ARRAY" "$GATHER"
rc=$?
set -e
echo "finished $(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN{printf "%.1f", b-a}')s after submit, wait exit $rc"
[ "$rc" -eq 0 ] || { echo "FAILED: some job or task did not complete" >&2; exit 1; }

expected=$(for i in $(seq 0 $((TASKS - 1))); do echo "$i $TASKS"; done)
if [ "$(cat "$OUT/all.txt")" != "$expected" ]; then
  echo "FAILED: unexpected all.txt:" >&2
  cat "$OUT/all.txt" >&2
  exit 1
fi
echo "OK: all.txt ="
cat "$OUT/all.txt"
