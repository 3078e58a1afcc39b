#!/usr/bin/env bash
# The whole test suite: every Rust crate's unit and integration tests (release build, the
# simulator needs the speed), then the Python package built by maturin and its pytest suite,
# in the test environment that scripts/venv.sh makes or reuses (target/venv).
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck source=scripts/venv.sh
source scripts/venv.sh
echo "== cargo test (release, all crates but the Python extension)"
cargo test --release --locked
echo "== Python bindings"
bash scripts/test-python.sh
