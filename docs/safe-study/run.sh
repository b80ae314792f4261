#!/usr/bin/env bash
# The safe-mode study of docs/safe-mode.md: the plain BLF law beside the
# safe mode on paper-circle-noisy, over the noise level, the control rate
# and the A1-A2 bound width, then the 10,000-seed figures. Writes the sweeps
# under OUT (default target/safe-study) and prints the tables of the study.
#
#   docs/safe-study/run.sh [OUT] [RUNS]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="${1:-$root/target/safe-study}"
runs="${2:-1000}"
cargo build --release -q -p cordon-cli --manifest-path "$root/Cargo.toml"
cordon="$root/target/release/cordon"
sweep() { "$cordon" sweep paper-circle-noisy -q --runs "$runs" --out "$out/$1" "${@:2}"; }
sweep noise --vary noise.distance=0.005,0.01,0.02,0.04,0.08 --vary control.safe=false,true
sweep rate --vary control.rate=25,50,100,200,400 --vary control.safe=false,true
sweep bounds --vary edges.0.lower=1.7,1.75,1.8,1.85,1.9 --vary control.safe=false,true
sweep both-noises --vary noise.distance=0.02,0.04,0.08 --vary noise.target_velocity=0.02,0.04,0.08 \
    --vary control.safe=false,true
sweep filter --vary noise.distance=0.01,0.02,0.04 --vary filter.alpha=1,0.3 \
    --vary filter.velocity_alpha=1,0.1 --vary control.safe=false,true
python3 "$here/table.py" "$out"/noise "$out"/rate "$out"/bounds "$out"/both-noises "$out"/filter
