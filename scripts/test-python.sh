#!/usr/bin/env bash
# Build the `ballbot` Python wheel (bindings/, maturin), install it into the test environment
# (scripts/venv.sh: target/venv with bindings/pyproject.toml's test dependencies), and run its
# pytest suite.
#
# Usage, from anywhere in the repository:   scripts/test-python.sh [extra pytest arguments]
# Needs: a Rust toolchain and a Python >= 3.9 with its venv module. Pinocchio and
# example-robot-data come with the default `pinocchio` extra (scripts/venv.sh); without them
# (BALLBOT_TEST_EXTRAS=) the live comparison tests skip and the JSON-fixture comparison still runs.
#
# maturin shares target/ with `cargo test --release`: the third-party crates that build once
# serve both (the wheel's build took 5.4 min from scratch in CI, 1.6 min after the tests), and
# the two builds' own artifacts live side by side, so neither rebuilds the other's.
set -euo pipefail

cd "$(dirname "$0")/.."
# shellcheck source=scripts/venv.sh
source scripts/venv.sh
WHEELS=target/wheels

echo "== building the wheel (maturin, release)"
mkdir -p "$WHEELS"
rm -f "$WHEELS"/ballbot-*.whl
"$PYTHON" -m maturin build --release -m bindings/Cargo.toml \
    --interpreter "$PYTHON" -o "$WHEELS"
wheel=$(ls "$WHEELS"/ballbot-*.whl | head -n 1)

echo "== installing $wheel"
"$PYTHON" -m pip install --disable-pip-version-check --no-input -q --force-reinstall --no-deps "$wheel"

echo "== pytest bindings/tests"
# Run outside bindings/python so that the installed package, not the source tree, is imported.
"$PYTHON" -m pytest bindings/tests -q "$@"
