#!/usr/bin/env bash
# The main job: synthesize K by the paper's Theorem 4.1, certify it and the
# comparison gain, and run the paper's scenario with each, printing the
# synchronization error at 1, 5, 10 and 20 s.
set -euo pipefail
cd "$(dirname "$0")"

out=target/tandem-run
while (($#)); do
    case "$1" in
        --out) out=$2; shift 2 ;;
        -h|--help) echo "usage: ./run.sh [--out DIR]"; exit 0 ;;
        *) echo "run.sh: unknown argument $1" >&2; exit 2 ;;
    esac
done

./scripts/setup.sh
cargo build --release --workspace --examples --bins
bin=target/release
mkdir -p "$out"

echo "== synthesis: Theorem 4.1, alpha1 = 1e-4 (the paper's setting)"
"$bin/tandem-synth" solve --method theorem -o "$out/theorem.toml" | grep -v '^  '

for gains in "$out/theorem.toml" paper comparison; do
    name=$(basename "$gains" .toml)
    echo "== certify $name"
    if [ -f "$gains" ]; then
        "$bin/tandem-synth" certify --gains "$gains"
    else
        "$bin/tandem-synth" certify --preset "$gains"
    fi
    csv="$out/reference-$name.csv"
    "$bin/examples/simulate" --gains "$gains" > "$csv"
    echo "== $name: reference simulation -> $csv"
    awk -F, 'NR > 1 && ($1 == 1 || $1 == 5 || $1 == 10 || $1 == 20) {
        e = sqrt(($6-$2)^2 + ($7-$3)^2 + ($8-$4)^2 + ($9-$5)^2)
        printf "   t = %4s s   |e| = %.3e\n", $1, e }' "$csv"
done
