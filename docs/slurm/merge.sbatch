#!/usr/bin/env bash
# Joins the shards of sweep.sbatch's array into OUT/merged: runs.csv,
# sweep.json and the plot, row for row those of the unsharded sweep.
# A missing or incomplete shard fails the job, and nothing is written.
#SBATCH --job-name=cordon-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=00:20:00
#SBATCH --output=cordon-merge-%j.out
set -euo pipefail
cordon="${CORDON:-cordon}"
"$cordon" merge "$CORDON_OUT/merged" "$CORDON_OUT"/shards/*
