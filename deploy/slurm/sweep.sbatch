#!/usr/bin/env bash
# Monte Carlo sweep on Slurm: a job array (one shard per task) and a merge
# job that starts when every task has succeeded.
#
#   bash deploy/slurm/sweep.sbatch [SPEC] [OUT]     # submits both jobs
#
# Run from the repository (or set ORCHESTRATOR to the binary's path). Each
# array task reads SLURM_ARRAY_TASK_ID / SLURM_ARRAY_TASK_COUNT (and
# SLURM_ARRAY_TASK_MIN), flies the runs with index % COUNT == ID and writes
# OUT/shard-IIII-of-NNNN/; the merge job writes OUT/merged/ (runs.parquet,
# summary.md, plots/), identical to what one unsharded sweep writes.
# Change --array below to change the number of shards; nothing else.
#
#SBATCH --job-name=quadpipe-sweep
#SBATCH --array=0-15
#SBATCH --cpus-per-task=4
#SBATCH --mem=1G
#SBATCH --time=01:00:00
#SBATCH --output=quadpipe-sweep-%A_%a.out
set -euo pipefail

SPEC=${1:-sweeps/robustness.toml}
OUT=${2:-results/robustness}
ORCH=${ORCHESTRATOR:-target/release/orchestrator}

if [[ -z "${SLURM_ARRAY_TASK_ID:-}" ]]; then
    # Submitter: the array, then the merge once every task ended well.
    array=$(sbatch --parsable "$0" "$SPEC" "$OUT")
    array=${array%%;*}
    merge=$(sbatch --parsable --dependency="afterok:${array}" \
        --job-name=quadpipe-merge --cpus-per-task=1 --time=00:30:00 \
        --output=quadpipe-merge-%j.out \
        --wrap="$(printf '%q merge %q --out %q' "$ORCH" "$OUT" "$OUT/merged")")
    echo "submitted sweep array ${array} and merge job ${merge} (afterok)"
    exit 0
fi

# One array task: the shard comes from the Slurm variables (the sweep says so on stderr).
exec "$ORCH" sweep "$SPEC" --out "$OUT" --jobs "${SLURM_CPUS_PER_TASK:-1}" --no-plots
