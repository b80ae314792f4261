#!/usr/bin/env bash
# The whole test suite: the Rust tests (with the `fleet` feature: mavlink,
# zenoh and mcap, so the workspace builds once), then the Python tests that check
# cordon against implementations it did not write (RotorPy, pymavlink,
# eclipse-zenoh, the mcap reader) and the Python package `cordon` (its
# bindings against the command line, Ray, the Slurm scripts). Makes its own virtual environment in .venv-test from
# tests/python/requirements*.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
# One feature list for the build, clippy (.ci/run) and the tests.
features="${CORDON_FEATURES:-cordon-cli/fleet}"
cargo test --workspace --features "$features"
# The binary the Python MAVLink and MCAP tests drive: built by the line above.
export CORDON_BIN="$PWD/target/debug/cordon"
cargo build -q -p cordon-vehicle --example body_accelerations
venv=.venv-test
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install -q --disable-pip-version-check -r tests/python/requirements.txt
"$venv/bin/python" -m pip install -q --disable-pip-version-check --no-deps -r tests/python/requirements-nodeps.txt
# The Python package `cordon` (what `pip install .` builds, here unoptimised
# and with the features above, so it reuses the build of the line above).
VIRTUAL_ENV="$PWD/$venv" "$venv/bin/maturin" develop --quiet --profile dev --features "$features"
"$venv/bin/python" -m pytest -q tests/python
