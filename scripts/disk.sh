#!/usr/bin/env bash
# Disk space for the build: `check` fails early, naming the need, when the
# filesystem holding target/ is nearly full (a full disk otherwise fails
# rustc mid-build with "No space left on device"); `report` prints what the
# build used, for the record.
set -euo pipefail
cd "$(dirname "$0")/.."

# A clean clone's whole test run left a 4.5 GB target/ (CI, 2026-12-15).
need_gib=${TANDEM_DISK_NEED_GIB:-6}

free_gib() { df -P --block-size=1G . | awk 'NR == 2 { print $4 }'; }

case "${1:-}" in
check)
    free=$(free_gib)
    echo "== disk: ${free} GiB free where target/ lives (need about ${need_gib})"
    if ((free < need_gib)); then
        echo "disk: only ${free} GiB free on $(df -P . | awk 'NR == 2 { print $6 }'); the build needs about ${need_gib} GiB (set TANDEM_DISK_NEED_GIB to override)" >&2
        exit 1
    fi
    ;;
report)
    echo "== disk: target/ is $(du -sh target 2>/dev/null | cut -f1), $(free_gib) GiB left"
    ;;
*)
    echo "usage: scripts/disk.sh check|report" >&2
    exit 2
    ;;
esac
