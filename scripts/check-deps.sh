#!/usr/bin/env bash
# The dependency direction of SPEC.md §2: the transport crate and the running controller know
# no simulator. Fails if `ballbot-sim` is among the normal (non-dev, non-build) dependencies of
# `ballbot-io` or `ballbot-control`, on any target. The build fetches only the host's crates;
# `--target all` reads every platform's, so they are fetched first (locked), then read offline.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! cargo fetch --locked --quiet; then
    echo "check-deps: cargo fetch --locked failed (above): Cargo.lock is stale or the registry unreachable" >&2
    exit 2
fi

forbidden=ballbot-sim
status=0
for package in ballbot-io ballbot-control; do
    # One package per line ("name vX.Y.Z (path)").
    if ! tree=$(cargo tree --locked --offline --edges normal --target all --package "$package" --prefix none \
        --format '{p}'); then
        echo "check-deps: cargo tree of $package failed (above)" >&2
        exit 2
    fi
    if grep -q "^$forbidden " <<<"$tree"; then
        echo "check-deps: $package depends on $forbidden (SPEC.md §2: io and control know no simulator):" >&2
        cargo tree --locked --offline --edges normal --target all --package "$package" --invert "$forbidden" >&2
        status=1
    else
        echo "check-deps: $package does not depend on $forbidden"
    fi
done
exit "$status"
