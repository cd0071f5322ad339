#!/usr/bin/env bash
# The whole test suite: system packages, format, lints, tests.
set -euo pipefail
cd "$(dirname "$0")"

./scripts/setup.sh
scripts/disk.sh check

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== unused dependencies (cargo-machete)"
scripts/unused-deps.sh
# One release build serves the lints, the tests and the soak: clippy-driver
# wraps rustc for the workspace's crates (as `cargo clippy` does for its
# check), so the build that the tests run on is the one linted, and the
# tests run on the binaries users run (docs/performance.md, build time).
export RUSTC_WORKSPACE_WRAPPER
RUSTC_WORKSPACE_WRAPPER="$(rustc --print sysroot)/bin/clippy-driver"
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
# The gate must bite: a known lint, through the same wrapper, fails.
lint_probe=$(mktemp -d)
printf 'fn main() {\n    let v = vec![1];\n    let _ = v.len() == 0;\n}\n' >"$lint_probe/lint.rs"
if "$RUSTC_WORKSPACE_WRAPPER" rustc --edition 2024 --emit=metadata \
    --out-dir "$lint_probe" "$lint_probe/lint.rs" 2>/dev/null; then
    echo "test.sh: clippy-driver let a known lint through: the lint gate would not bite" >&2
    exit 1
fi
rm -rf "$lint_probe"
echo "== cargo clippy -D warnings, in the release build of every target"
cargo test --release --workspace --all-targets --no-run
echo "== cargo test --release"
cargo test --release --workspace
echo "== soak: master, slave, recorder for ${SOAK_SECONDS:-120} s at ${SOAK_RATE:-1000} Hz"
cargo build --release --workspace --bins --tests
target/release/tandem-soak
echo "== reading a long recording: memory and time of report and verify"
scripts/long-recording.sh
scripts/disk.sh report
echo "== all tests passed"
