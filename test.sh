#!/usr/bin/env bash
# The whole test suite: system packages, format, lints, tests.
set -euo pipefail
cd "$(dirname "$0")"

./scripts/setup.sh
scripts/disk.sh check

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets -- -D warnings
echo "== cargo test"
cargo test --workspace
echo "== soak: master, slave, recorder for ${SOAK_SECONDS:-120} s at ${SOAK_RATE:-1000} Hz"
cargo build --release --workspace --bins
target/release/tandem-soak
echo "== reading a long recording: memory and time of report and verify"
scripts/long-recording.sh
scripts/disk.sh report
echo "== all tests passed"
