#!/usr/bin/env bash
# The main job: synthesize K by the paper's Theorem 4.1, then run the paper's
# scenario in real time as two processes (tandem-slave, tandem-master over
# iceoryx2) twice: with the synthesized gain and with the comparison gain.
# Prints each run's statistics and the synchronization error.
#
#   ./run.sh [--duration S] [--rate HZ] [--out DIR]
set -euo pipefail
cd "$(dirname "$0")"

duration=20
rate=1000
out=target/tandem-run
while (($#)); do
    case "$1" in
        --duration) duration=$2; shift 2 ;;
        --rate) rate=$2; shift 2 ;;
        --out) out=$2; shift 2 ;;
        -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
        *) echo "run.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

./scripts/setup.sh
cargo build --release --workspace --bins --examples
bin=target/release
mkdir -p "$out"

pids=()
cleanup() {
    for pid in "${pids[@]}"; do
        kill -TERM "$pid" 2>/dev/null || true
    done
    for pid in "${pids[@]}"; do
        wait "$pid" 2>/dev/null || true
    done
    pids=()
}
trap 'echo "run.sh: interrupted, stopping processes" >&2; cleanup; exit 130' INT TERM

echo "== synthesis: Theorem 4.1, alpha1 = 1e-4 (the paper's setting)"
"$bin/tandem-synth" solve --method theorem -o "$out/theorem.toml" | grep -v '^  '

# run NAME GAIN-FLAGS...: slave first, then master; both must exit 0.
run_pair() {
    local name=$1; shift
    local id="run-$name-$$"
    echo "== run $name: $duration s at $rate Hz (run id $id)"
    "$bin/tandem-slave" "$@" --run-id "$id" --rate "$rate" --duration "$duration" \
        --stats-json "$out/$name-slave.json" --trace "$out/$name-trace.csv" &
    local slave=$!
    pids=("$slave")
    "$bin/tandem-master" --run-id "$id" --rate "$rate" --duration "$duration" \
        --stats-json "$out/$name-master.json" &
    local master=$!
    pids+=("$master")
    local failed=0
    wait "$master" || { echo "run.sh: tandem-master ($name) failed with $?" >&2; failed=1; }
    wait "$slave" || { echo "run.sh: tandem-slave ($name) failed with $?" >&2; failed=1; }
    pids=()
    if ((failed)); then exit 1; fi
    awk -F, -v d="$duration" 'NR > 1 && ($1 == 1 || $1 == 5 || $1 == 10 || $1 == 20 || $1 == d) {
        e = sqrt(($6-$2)^2 + ($7-$3)^2 + ($8-$4)^2 + ($9-$5)^2)
        printf "   t = %5s s   |e| = %.3e\n", $1, e }' "$out/$name-trace.csv"
}

run_pair theorem --gains "$out/theorem.toml"
run_pair comparison --preset comparison

echo "== outputs in $out: gains, per-run statistics (JSON) and traces (CSV)"
