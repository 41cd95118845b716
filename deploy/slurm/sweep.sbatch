#!/usr/bin/env bash
# Monte Carlo sweep on Slurm: a job array (one shard per task) and a merge
# job that starts when every task has ended, however it ended.
#
#   bash deploy/slurm/sweep.sbatch [SPEC] [OUT]     # submits both jobs
#
# Run from the repository (or set ORCHESTRATOR to the binary's path).
# Each array task is shard (SLURM_ARRAY_TASK_ID - SLURM_ARRAY_TASK_MIN) /
# SLURM_ARRAY_TASK_STEP of SLURM_ARRAY_TASK_COUNT (so --array=0-4:2 is
# shards 0, 1, 2 of 3), flies the runs with index % COUNT == shard and
# writes OUT/shard-IIII-of-NNNN/; the merge job writes OUT/merged/
# (runs.parquet, summary.md), identical to what one unsharded sweep writes.
# Change --array below to change the number of shards; nothing else.
#
# Surviving the scheduler: a task writes its finished runs to disk every
# few seconds and always runs with --resume. Slurm sends SIGUSR1 to this
# script 120 s before the time limit (--signal=B:USR1@120); the script
# passes SIGTERM on to the sweep, which writes what is done and exits 143,
# and the script requeues its task, which then flies only the missing
# runs. A preempted task (SIGTERM) resumes the same way (--requeue).
#
# The merge depends on the array with `afterany`: if a task failed or was
# cancelled, the merge exits non-zero naming the shards that are not done
# (`orchestrator sweep-status OUT` lists them) instead of waiting forever.
# Both jobs carry one sweep id (SWEEP_ID, made at submission), so the
# merge takes only this submission's shards.
#
# Environment of the submitter: SBATCH_ARGS (extra sbatch options for the
# array, e.g. "--cpus-per-task=1 --array=0-4:2"), SWEEP_ARGS (extra sweep
# options for each task, e.g. "--runs 100 --flush-every 2").
#
#SBATCH --job-name=quadpipe-sweep
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --mem=1G
#SBATCH --time=01:00:00
#SBATCH --signal=B:USR1@120
#SBATCH --requeue
#SBATCH --open-mode=append
#SBATCH --output=quadpipe-sweep-%A_%a.out
set -euo pipefail

SPEC=${1:-sweeps/robustness.toml}
OUT=${2:-results/robustness}
ORCH=${ORCHESTRATOR:-target/release/orchestrator}

if [[ -z "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    # Submitter: the array, then the merge once every task has ended.
    export SWEEP_ID=${SWEEP_ID:-$(date -u +%Y%m%dT%H%M%SZ)-$$}
    read -r -a extra <<<"${SBATCH_ARGS:-}"
    array=$(sbatch --parsable --export=ALL "${extra[@]}" "$0" "$SPEC" "$OUT")
    array=${array%%;*} # --parsable prints `id;cluster` on a multi-cluster setup
    merge=$(sbatch --parsable --export=ALL --dependency="afterany:${array}" \
        --job-name=quadpipe-merge --cpus-per-task=1 --time=00:30:00 \
        --output=quadpipe-merge-%j.out \
        --wrap="$(printf '%q merge %q --out %q --no-plots --sweep-id %q' "$ORCH" "$OUT" "$OUT/merged" "$SWEEP_ID")")
    merge=${merge%%;*}
    echo "submitted sweep array ${array} and merge job ${merge} (afterany), sweep id ${SWEEP_ID}"
    exit 0
fi

# One array task: the shard comes from the Slurm variables (the sweep says so on stderr).
read -r -a sweep_extra <<<"${SWEEP_ARGS:-}"
# USR1 (the time limit is near): stop the sweep and requeue this task.
# TERM (preemption, `scontrol requeue`, scancel): stop the sweep; Slurm
# itself requeues the task or not.
requeue=
stop() { kill -TERM "$child" 2>/dev/null || true; }
trap 'requeue=1; stop' USR1
trap stop TERM
"$ORCH" sweep "$SPEC" --out "$OUT" --jobs "${SLURM_CPUS_PER_TASK:-1}" --no-plots \
    --resume --sweep-id "${SWEEP_ID:-none}" "${sweep_extra[@]}" &
child=$!
set +e
while :; do
    wait "$child"
    rc=$?
    kill -0 "$child" 2>/dev/null || break # `wait` returns early when a trapped signal arrives
done
set -e
if [[ -n "$requeue" && ( $rc -eq 143 || $rc -eq 130 ) ]]; then
    task="${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}"
    echo "sweep task ${task}: stopped before the time limit with its finished runs on disk: requeued (restart ${SLURM_RESTART_COUNT:-0})"
    scontrol requeue "$task"
fi
exit "$rc"
