#!/usr/bin/env bash
# Installs the system packages Tandem needs, only when they are missing.
# Sourced-safe: run it as a script; it exits non-zero if an install fails.
set -euo pipefail
cd "$(dirname "$0")/.."

need=()
# OpenBLAS for Clarabel's SDP path (tandem-synth).
dpkg -s libopenblas-dev >/dev/null 2>&1 || need+=(libopenblas-dev)
dpkg -s pkg-config >/dev/null 2>&1 || need+=(pkg-config)
# zstd for the recordings' chunks (mcap), linked rather than compiled.
dpkg -s libzstd-dev >/dev/null 2>&1 || need+=(libzstd-dev)
# A font for the report's plot labels (tandem-recorder report).
dpkg -s fonts-dejavu-core >/dev/null 2>&1 || need+=(fonts-dejavu-core)
# Node for the Foxglove checks (foxglove/check: the app's own libraries).
command -v node >/dev/null 2>&1 || need+=(nodejs)
command -v npm >/dev/null 2>&1 || need+=(npm)
# /usr/bin/time for the memory figures of scripts/long-recording.sh.
[ -x /usr/bin/time ] || need+=(time)
# ip(8) for the two-hosts test's network namespaces (scripts/two-hosts.sh).
command -v ip >/dev/null 2>&1 || need+=(iproute2)

if ((${#need[@]})); then
    echo "setup: installing ${need[*]}"
    sudo_cmd=()
    [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
    "${sudo_cmd[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq "${need[@]}"
fi

if ! command -v cargo >/dev/null 2>&1; then
    echo "setup: cargo not found; install Rust (rustup) first" >&2
    exit 1
fi
for component in rustfmt clippy; do
    if ! cargo "${component/rustfmt/fmt}" --version >/dev/null 2>&1; then
        rustup component add "$component"
    fi
done

# The Foxglove checks' packages, pinned by package-lock.json, from the npm
# registry; reinstalled when the lock file changes.
check=foxglove/check
if [ ! -f "$check/node_modules/.package-lock.json" ] \
    || ! cmp -s "$check/package-lock.json" "$check/node_modules/.tandem-lock"; then
    echo "setup: npm ci in $check"
    (cd "$check" && npm ci --no-audit --no-fund --loglevel=error)
    cp "$check/package-lock.json" "$check/node_modules/.tandem-lock"
fi
