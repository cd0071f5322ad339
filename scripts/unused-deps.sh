#!/usr/bin/env bash
# No crate declares a dependency it does not use: cargo-machete over the
# workspace (a dependency only linked for its features, such as zstd-sys,
# is listed under [package.metadata.cargo-machete] with its reason).
# Installs the pinned cargo-machete on first use (1.5 min of CI); 0.10
# needs a newer rustc than the workspace's.
set -euo pipefail
cd "$(dirname "$0")/.."

version=0.9.1
if ! cargo machete --version 2>/dev/null | grep -q "$version"; then
    echo "unused-deps: installing cargo-machete $version"
    cargo install --quiet --locked "cargo-machete@$version"
fi
# The check must bite: a crate with a dependency it never names fails.
probe=$(mktemp -d)
trap 'rm -rf "$probe"' EXIT
mkdir -p "$probe/src"
printf '[package]\nname = "probe"\nversion = "0.1.0"\nedition = "2024"\n\n[dependencies]\nserde = "1"\n' \
    >"$probe/Cargo.toml"
printf 'fn main() {}\n' >"$probe/src/main.rs"
if cargo machete "$probe" >/dev/null 2>&1; then
    echo "unused-deps: cargo-machete passed a crate with an unused dependency" >&2
    exit 1
fi
cargo machete
