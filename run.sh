#!/usr/bin/env bash
# The main job: synthesize K by the paper's Theorem 4.1 (certified as it is
# made), certify the two published gains, then run the paper's scenario in
# real time as separate processes (tandem-recorder, tandem-slave,
# tandem-master over iceoryx2) three times: the paper's published K, our
# synthesized theorem K and the comparison gain; then once more on a 4x
# softer object (config/soft-object.toml) with the paper's K, which has no
# certificate there, and a robust K certified on the box k = 2.5..10. Ends
# with the reports, each run verified (replayed from its file, its timing
# against its certificate) and the paths of the MCAP files.
set -euo pipefail
cd "$(dirname "$0")"

usage() {
    cat <<'USAGE'
usage: ./run.sh [--duration S] [--rate HZ] [--out DIR] [--live]

Synthesizes and certifies the gains, runs the paper's scenario three times
(paper, theorem and comparison gain), then a 4x softer object twice (the
paper's K and a robust K), and writes the two reports.
  --duration S   length of each run in seconds (default 20)
  --rate HZ      loop rate (default 1000)
  --out DIR      where the recordings and the report go (default target/tandem-run)
  --live         also serve each run to Foxglove on ws://127.0.0.1:8765
USAGE
}

duration=20
rate=1000
out=target/tandem-run
live=()
while (($#)); do
    case "$1" in
        --duration) duration=$2; shift 2 ;;
        --rate) rate=$2; shift 2 ;;
        --out) out=$2; shift 2 ;;
        --live) live=(--live); shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "run.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

./scripts/setup.sh
# The binaries run.sh starts (not tandem-bridge: only two hosts need Zenoh).
cargo build --release -p tandem-synth -p tandem-master -p tandem-slave -p tandem-recorder
bin=target/release
mkdir -p "$out"

pids=()
stop_all() {
    for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
    for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
    pids=()
}
trap 'echo "run.sh: interrupted, stopping processes" >&2; stop_all; exit 130' INT TERM

echo "== synthesis: Theorem 4.1, alpha1 = 1e-4 (the paper's setting)"
"$bin/tandem-synth" solve --method theorem -o "$out/theorem.toml" | grep -v '^  '
for preset in paper comparison; do
    echo "== certificate of the published $preset gain"
    "$bin/tandem-synth" certify --preset "$preset" -o "$out/$preset.toml"
done
soft=config/soft-object.toml box=k=2.5:10
echo "== robust synthesis: one K certified for every object with $box, |K| <= |K_paper|"
"$bin/tandem-synth" solve --method robust --uncertain "$box" -o "$out/robust.toml" | grep -v '^  '
echo "== the paper's K on the softer object ($soft): stable, but certified?"
"$bin/tandem-synth" certify --preset paper --config "$soft" --allow-plant-mismatch | sed -n 1,3p

# run_pair NAME CONFIG GAIN-FLAGS...: recorder, slave, then master (which
# waits for both); stopped in that order by their own ends; all must exit 0.
run_pair() {
    local name=$1 config=$2; shift 2
    local id="run-$name-$$"
    echo "== run $name: $duration s at $rate Hz (run id $id)"
    "$bin/tandem-recorder" record -o "$out/$name.mcap" --run-id "$id" --rate "$rate" \
        --config "$config" "$@" \
        --progress --duration "$duration" ${live[@]+"${live[@]}"} &
    local recorder=$!
    # Watchdog at 50 periods: this VM stalls a few ms now and then.
    "$bin/tandem-slave" --config "$config" "$@" --run-id "$id" --rate "$rate" --duration "$duration" \
        --watchdog-periods 50 --stats-json "$out/$name-slave.json" &
    local slave=$!
    "$bin/tandem-master" --config "$config" --run-id "$id" --rate "$rate" --duration "$duration" \
        --wait-subscribers 2 --stats-json "$out/$name-master.json" &
    local master=$!
    pids=("$master" "$slave" "$recorder")
    local failed=0 name_of
    for pid in "$master" "$slave" "$recorder"; do
        case $pid in "$master") name_of=master ;; "$slave") name_of=slave ;; *) name_of=recorder ;; esac
        wait "$pid" || { echo "run.sh: tandem-$name_of ($name) failed with exit $?" >&2; failed=1; }
    done
    pids=()
    if ((failed)); then exit 1; fi
}

for name in paper theorem comparison; do
    run_pair "$name" config/paper.toml --gains "$out/$name.toml"
done
# On the softer object: the paper's K runs outside its certificate (the
# slave and the recording say so); the robust K's box holds the object.
run_pair soft-paper "$soft" --gains "$out/paper.toml" --allow-plant-mismatch
run_pair soft-robust "$soft" --gains "$out/robust.toml"

echo "== report"
"$bin/tandem-recorder" report "$out/paper.mcap" "$out/theorem.mcap" "$out/comparison.mcap" \
    --out "$out/report"
echo "== report: the softer object"
"$bin/tandem-recorder" report "$out/soft-paper.mcap" "$out/soft-robust.mcap" --out "$out/report-soft"
echo "== verify: each run replayed from its file alone, its timing against its certificate"
# The verdicts are the output: the paper's K on the softer object has no
# certificate, so its verdict is FAILED by design; run.sh goes on.
"$bin/tandem-recorder" verify "$out/paper.mcap" "$out/theorem.mcap" "$out/comparison.mcap" \
    "$out/soft-paper.mcap" "$out/soft-robust.mcap" || true
for name in paper theorem comparison soft-paper soft-robust; do echo "mcap: $out/$name.mcap"; done
echo "open them in Foxglove with the layout foxglove/tandem-layout.json (docs/recording.md, 'Inspecting a run in Foxglove')"
