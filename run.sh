#!/usr/bin/env bash
# The main job: the paper's scenario with the paper's gain and the comparison
# gain, and the synchronization error of each at 1, 5, 10 and 20 s.
set -euo pipefail
cd "$(dirname "$0")"

./scripts/setup.sh
cargo build --release --example simulate

out=${OUT:-target/tandem-run}
mkdir -p "$out"
for gains in paper comparison; do
    csv="$out/reference-$gains.csv"
    target/release/examples/simulate --gains "$gains" > "$csv"
    echo "== $gains: reference simulation -> $csv"
    awk -F, 'NR > 1 && ($1 == 1 || $1 == 5 || $1 == 10 || $1 == 20) {
        e = sqrt(($6-$2)^2 + ($7-$3)^2 + ($8-$4)^2 + ($9-$5)^2)
        printf "   t = %4s s   |e| = %.3e\n", $1, e }' "$csv"
done
