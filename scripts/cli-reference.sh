#!/usr/bin/env bash
# Rewrites docs/cli.md from the binaries' and scripts' --help (tests/docs.rs
# fails while it differs). Run after changing a flag.
set -euo pipefail
cd "$(dirname "$0")/.."
TANDEM_WRITE_CLI_REFERENCE=1 cargo test -p tandem-tests --test docs \
    the_command_line_reference_is_what_the_binaries_print
