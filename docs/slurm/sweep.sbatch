#!/usr/bin/env bash
# One shard of a cordon sweep per Slurm array task. Submitted by submit.sh
# (which sets the variables below and runs merge.sbatch after the array).
#SBATCH --job-name=cordon-sweep
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
#SBATCH --output=cordon-sweep-%A_%a.out
#
# CORDON          the cordon binary (default: cordon on PATH)
# CORDON_SCENARIO scenario file or preset name
# CORDON_RUNS     seeds per grid point
# CORDON_OUT      directory for the shards (OUT/shards/I) and the result
# CORDON_VARY     optional: KEY=V1,V2,... specifications, separated by spaces
# CORDON_SAFE     optional: 1 runs every point in the safe mode (--safe), 0 or unset not
set -euo pipefail
cordon="${CORDON:-cordon}"
i="${SLURM_ARRAY_TASK_ID:?run as a Slurm array task (sbatch --array=1-N)}"
n="${SLURM_ARRAY_TASK_COUNT:?run as a Slurm array task (sbatch --array=1-N)}"
vary=()
for spec in ${CORDON_VARY:-}; do
    vary+=(--vary "$spec")
done
safe=()
case "${CORDON_SAFE:-0}" in
    1) safe=(--safe) ;;
    0) ;;
    *) echo "CORDON_SAFE must be 1 or 0, got \"$CORDON_SAFE\"" >&2; exit 2 ;;
esac
"$cordon" sweep "$CORDON_SCENARIO" --runs "$CORDON_RUNS" "${vary[@]}" "${safe[@]}" \
    --shard "$i/$n" --threads "${SLURM_CPUS_PER_TASK:-1}" \
    --out "$CORDON_OUT/shards/$i" --quiet
