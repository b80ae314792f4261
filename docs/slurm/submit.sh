#!/usr/bin/env bash
# Submits a cordon sweep as a Slurm job array of SHARDS tasks and a merge
# job that runs once every task has succeeded:
#
#   docs/slurm/submit.sh SCENARIO RUNS SHARDS OUT [KEY=V1,V2,... ...]
#
# OUT must be on a file system every node sees.
set -euo pipefail
if [ $# -lt 4 ]; then
    echo "usage: $0 SCENARIO RUNS SHARDS OUT [KEY=V1,V2,... ...]" >&2
    exit 2
fi
here="$(cd "$(dirname "$0")" && pwd)"
export CORDON_SCENARIO="$1" CORDON_RUNS="$2" CORDON_OUT="$4"
shards="$3"
shift 4
export CORDON_VARY="$*"
mkdir -p "$CORDON_OUT/shards"
array=$(sbatch --parsable --export=ALL --array="1-$shards" "$here/sweep.sbatch")
sbatch --parsable --export=ALL --dependency="afterok:$array" "$here/merge.sbatch"
echo "submitted the array $array and its merge; the result goes to $CORDON_OUT/merged"
