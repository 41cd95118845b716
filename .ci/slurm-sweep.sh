#!/usr/bin/env bash
# CI: deploy/slurm/sweep.sbatch submitted for real to a one-node Slurm
# cluster on this machine (deploy/slurm/local-cluster.sh; Debian's
# slurm-wlm and munge, installed when missing), and its merged result
# checked against the unsharded sweep, byte for byte.
#
# One submission: a stepped array (--array=0-4:2, shards 0, 1, 2 of 3)
# and the merge job that depends on it (afterany). While array task 0
# runs, `scontrol requeue` stops it (SIGTERM: the sweep writes its
# finished runs and exits 143) and Slurm starts it again; task 2 gets the
# time limit's warning (USR1) and requeues itself. Both resume
# (`--resume`: they fly only the missing runs), and the merged
# runs.parquet must still equal the unsharded one. Prints the sbatch ids
# and the jobs' states (sacct, from the job-completion file, and
# scontrol). Then a second sweep with a task cancelled before it ran: its
# merge must fail naming that shard. Waits at most SLURM_CI_DEADLINE_S
# seconds (default 900), then cancels everything and fails. The cluster
# is always brought down.
#
#   .ci/slurm-sweep.sh [ORCHESTRATOR]    # default target/release/orchestrator
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$PWD
orch=$(realpath "${1:-target/release/orchestrator}")
deadline_s=${SLURM_CI_DEADLINE_S:-900}
spec=$repo/sweeps/robustness.toml
runs=${SLURM_CI_RUNS:-90}
cluster=$repo/deploy/slurm/local-cluster.sh
work=$(mktemp -d /tmp/ci-slurm.XXXXXX)

say() { echo "slurm-ci: $*"; }
finish() {
  local rc=$?
  bash "$cluster" down || true
  if [ "$rc" -eq 0 ]; then rm -rf "$work"; else say "kept $work for a look"; fi
}
trap finish EXIT

bash "$cluster" up
eval "$(bash "$cluster" env)"

say "the unsharded sweep ($runs runs of sweeps/robustness.toml)"
"$orch" sweep "$spec" --runs "$runs" --no-plots --jobs 2 --out "$work/whole" >"$work/whole.log" 2>&1 \
  || { cat "$work/whole.log"; exit 1; }

out=$work/sharded
say "\$ SBATCH_ARGS='--cpus-per-task=1 --array=0-4:2' bash deploy/slurm/sweep.sbatch ..."
sub=$(cd "$work" && ORCHESTRATOR=$orch SBATCH_ARGS="--cpus-per-task=1 --array=0-4:2" \
  SWEEP_ARGS="--runs $runs --flush-every 0.2 --progress-every 2" \
  bash "$repo/deploy/slurm/sweep.sbatch" "$spec" "$out")
echo "$sub"
array=$(sed -n 's/^submitted sweep array \([0-9]*\) and merge job \([0-9]*\).*/\1/p' <<<"$sub")
merge=$(sed -n 's/^submitted sweep array \([0-9]*\) and merge job \([0-9]*\).*/\2/p' <<<"$sub")
[ -n "$array" ] && [ -n "$merge" ] || { say "FAIL: no job ids in: $sub"; exit 1; }
say "sbatch ids: array $array, merge $merge"

t0=$(date +%s)
late() { [ $(($(date +%s) - t0)) -gt "$deadline_s" ]; }
give_up() {
  say "FAIL: $1 after ${deadline_s} s:"
  squeue -a -o '%i %j %T %r' || true
  scancel "$array" "$merge" || true
  tail -n 20 "$work"/quadpipe-*.out || true
  exit 1
}

# The requeue: task 0 once it has a part on disk and still runs.
parts0=$out/shard-0000-of-0003/parts
until [ "$(squeue -h -j "${array}_0" -o %T 2>/dev/null)" = RUNNING ] && compgen -G "$parts0/part-*.parquet" >/dev/null; do
  late && give_up "array task ${array}_0 never ran with a part on disk"
  [ -f "$out/shard-0000-of-0003/sweep.json" ] && { say "FAIL: task 0 ended before it could be requeued (raise SLURM_CI_RUNS)"; exit 1; }
  sleep 0.2
done
say "\$ scontrol requeue ${array}_0   (running, $(ls "$parts0" | grep -c '^part-') part(s) on disk)"
scontrol requeue "${array}_0"

# The time limit's warning (--signal=B:USR1@120), sent by hand to task 2
# (shard 1): the script stops the sweep and requeues its own task.
parts1=$out/shard-0001-of-0003/parts
until [ "$(squeue -h -j "${array}_2" -o %T 2>/dev/null)" = RUNNING ] && compgen -G "$parts1/part-*.parquet" >/dev/null; do
  late && give_up "array task ${array}_2 never ran with a part on disk"
  [ -f "$out/shard-0001-of-0003/sweep.json" ] && { say "FAIL: task 2 ended before it could be signalled (raise SLURM_CI_RUNS)"; exit 1; }
  sleep 0.2
done
say "\$ scancel --batch --signal=USR1 ${array}_2   (as Slurm does 120 s before the time limit)"
scancel --batch --signal=USR1 "${array}_2"

while [ -n "$(squeue -h -j "$array,$merge" -o %i 2>/dev/null)" ]; do
  late && give_up "the jobs did not end"
  sleep 1
done

say "jobs' states (sacct --completion):"
sacct --completion -o JobID,JobName%16,State,ExitCode,End 2>/dev/null
say "jobs' states (scontrol):"
{ scontrol show job "$array" -o; scontrol show job "$merge" -o; } | while read -r line; do
  tr ' ' '\n' <<<"$line" | grep -E '^(JobId|ArrayJobId|ArrayTaskId|JobName|JobState|Restarts|ExitCode)=' | paste -sd' '
done

fail=0
state() { scontrol show job "$1" -o | tr ' ' '\n' | sed -n "s/^$2=//p" | sort -u | paste -sd,; }
[ "$(state "$array" JobState)" = COMPLETED ] || { say "FAIL: array tasks not all COMPLETED: $(state "$array" JobState)"; fail=1; }
[ "$(state "$merge" JobState)" = COMPLETED ] || { say "FAIL: merge job not COMPLETED: $(state "$merge" JobState)"; fail=1; }
restarts=$(scontrol show job "${array}_0" -o | tr ' ' '\n' | sed -n 's/^Restarts=//p')
[ "${restarts:-0}" -ge 1 ] || { say "FAIL: task ${array}_0 was not requeued (Restarts=${restarts:-?})"; fail=1; }
log0=$(ls "$work"/quadpipe-sweep-"${array}"_0.out)
if grep -q -- '--resume: [0-9]* runs on disk in' "$log0"; then
  say "ok: task ${array}_0 was requeued (Restarts=$restarts) and resumed: $(grep -m1 -- '--resume: [0-9]* runs on disk in' "$log0")"
else
  say "FAIL: task ${array}_0 did not resume from its parts"; cat "$log0"; fail=1
fi
log2=$(ls "$work"/quadpipe-sweep-"${array}"_2.out)
if grep -q 'stopped before the time limit' "$log2" && grep -q -- '--resume: [0-9]* runs on disk in' "$log2"; then
  say "ok: task ${array}_2 requeued itself on USR1 and resumed: $(grep -m1 -- '--resume: [0-9]* runs on disk in' "$log2")"
else
  say "FAIL: task ${array}_2 did not requeue itself on USR1 and resume"; cat "$log2"; fail=1
fi
for f in runs.parquet summary.md; do
  if cmp -s "$work/whole/$f" "$out/merged/$f"; then
    say "ok: the merged $f equals the unsharded sweep's, byte for byte"
  else
    say "FAIL: the merged $f differs from the unsharded sweep's"; fail=1
  fi
done

# A task that never runs (cancelled while pending): the merge still starts
# (afterany), fails, and names the shard.
out2=$work/cancelled
sub=$(cd "$work" && ORCHESTRATOR=$orch SBATCH_ARGS="--cpus-per-task=1 --array=0-2" \
  SWEEP_ARGS="--runs 6" bash "$repo/deploy/slurm/sweep.sbatch" "$spec" "$out2")
array2=$(sed -n 's/^submitted sweep array \([0-9]*\) and merge job \([0-9]*\).*/\1/p' <<<"$sub")
merge2=$(sed -n 's/^submitted sweep array \([0-9]*\) and merge job \([0-9]*\).*/\2/p' <<<"$sub")
scancel "${array2}_2"
say "sbatch ids: array $array2, merge $merge2; \$ scancel ${array2}_2"
while [ -n "$(squeue -h -j "$array2,$merge2" -o %i 2>/dev/null)" ]; do
  late && give_up "the jobs did not end"
  sleep 1
done
mstate=$(state "$merge2" JobState)
mlog=$work/quadpipe-merge-$merge2.out
if [ "$mstate" = FAILED ] && grep -Eq 'not done: 2 \((missing|partial)\)' "$mlog"; then
  say "ok: merge job $merge2 $mstate: $(grep -m1 'not done' "$mlog")"
else
  say "FAIL: merge job $merge2 $mstate, expected FAILED naming shard 2:"; cat "$mlog" || true; fail=1
fi

# A job asking for more CPUs than the node has pends, and says why.
cpus=$(sinfo -h -o %c | head -1)
if big=$(sbatch --parsable --cpus-per-task=$((cpus + 1)) --wrap=true 2>&1); then
  sleep 2
  say "a job asking for $((cpus + 1)) CPUs on this ${cpus}-CPU node: $(squeue -h -j "$big" -o '%T, reason %r')"
  scancel "$big"
else
  say "a job asking for $((cpus + 1)) CPUs on this ${cpus}-CPU node: refused: $big"
fi
[ "$fail" -eq 0 ] || { tail -n 30 "$work"/quadpipe-*.out || true; exit 1; }
