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
# maturin gets its own target dir (target/maturin): sharing target/ with `cargo build` would
# rebuild pyo3 on every switch between the two.
set -euo pipefail

cd "$(dirname "$0")/.."
# shellcheck source=scripts/venv.sh
source scripts/venv.sh
WHEELS=target/wheels

echo "== building the wheel (maturin, release)"
mkdir -p "$WHEELS"
rm -f "$WHEELS"/ballbot-*.whl
"$PYTHON" -m maturin build --release -m bindings/Cargo.toml --target-dir target/maturin \
    --interpreter "$PYTHON" -o "$WHEELS"
wheel=$(ls "$WHEELS"/ballbot-*.whl | head -n 1)

echo "== installing $wheel"
"$PYTHON" -m pip install --disable-pip-version-check --no-input -q --force-reinstall --no-deps "$wheel"

echo "== pytest bindings/tests"
# Run outside bindings/python so that the installed package, not the source tree, is imported.
"$PYTHON" -m pytest bindings/tests -q "$@"
