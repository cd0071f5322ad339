#!/usr/bin/env bash
# The main job: synthesize K by the paper's Theorem 4.1 (certified as it is
# made), certify the two published gains, then run the paper's scenario in
# real time as separate processes (tandem-recorder, tandem-slave,
# tandem-master over iceoryx2) three times: the paper's published K, our
# synthesized theorem K and the comparison gain; then once more on a 4x
# softer object (config/soft-object.toml) with the paper's K, which has no
# certificate there, and a robust K certified on the box k = 2.5..10; then
# Chua's circuit (config/chua.toml, a model file) twice: Theorem 4.1's K and
# the incremental synthesis' K under |K| <= 50; then the paper's run replayed
# from its file under the comparison K and the robust K (what if the gain had
# been another: tandem-recorder replay). Ends
# with the reports and each run verified (replayed from its file, its timing
# against its certificate, the file whole) against the verdict expected of
# it; a summary, one line a run, is the last thing printed. Exit codes as
# every Tandem binary's (docs/loop.md#exit-codes).
set -euo pipefail
cd "$(dirname "$0")"

usage() {
    cat <<'USAGE'
usage: ./run.sh [--duration S] [--rate HZ] [--out DIR] [--live] [--verify-only]

Synthesizes and certifies the gains, runs the paper's scenario three times
(paper, theorem and comparison gain), then a 4x softer object twice (the
paper's K and a robust K), then Chua's circuit twice (Theorem 4.1's K and an
incremental K), replays the paper's run under the comparison and the robust K
(paper@comparison, paper@robust), writes the four reports and verifies every
run: the softer object with the paper's K must be judged uncertified, every
other run ok.
  --duration S   length of each run in seconds (default 20)
  --rate HZ      loop rate (default 1000)
  --out DIR      where the recordings and the report go (default target/tandem-run)
  --live         also serve each run to Foxglove on ws://127.0.0.1:8765
  --verify-only  only verify the recordings already in --out, as the end of a run does
Exit codes:
  0  ok
  2  bad usage or bad input (flags, config, gains file, unreadable recording)
  3  no certificate (infeasible synthesis, or the gain has none for the object)
  6  a replay differs from its recording
  7  a recording is cut short
  8  a check failed (a broken invariant, a run judged other than expected)
A run judged other than expected ends run.sh with its verdict's code (8 when
it is judged ok); a step that fails ends it with that step's own code.
USAGE
}

duration=20
rate=1000
out=target/tandem-run
live=()
verify_only=0
while (($#)); do
    case "$1" in
        --duration) duration=$2; shift 2 ;;
        --rate) rate=$2; shift 2 ;;
        --out) out=$2; shift 2 ;;
        --live) live=(--live); shift ;;
        --verify-only) verify_only=1; shift ;;
        -h|--help) usage; exit 0 ;;
        *) echo "run.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done

runs=(paper theorem comparison soft-paper soft-robust chua-theorem chua-incremental
    paper@comparison paper@robust)
# What each run must be judged: the paper's K has no certificate for the
# softer object (the demonstration), every other run is certified.
expected_verdict() {
    case $1 in soft-paper) echo uncertified ;; *) echo ok ;; esac
}
# The verdict an exit code of tandem-recorder verify carries.
verdict_of_exit() {
    case $1 in
        0) echo ok ;; 2) echo unreadable ;; 3) echo uncertified ;;
        4) echo outside-certificate ;; 6) echo diverged ;; 7) echo incomplete ;;
        *) echo "failed-exit-$1" ;;
    esac
}
why_expected() {
    case $1 in
        soft-paper) echo "no certificate for this object, as intended: see report-soft" ;;
        *) echo "replayed bit for bit, timing inside its certificate, file whole" ;;
    esac
}

# verify_runs: each run verified on its own file, then the summary, one line
# a run; exits with the first unexpected verdict's code (8 when it is ok).
verify_runs() {
    echo "== verify: each run replayed from its file alone, its timing against its certificate"
    local name code verdict want first_code=0 first_name= first_verdict= lines=()
    for name in "${runs[@]}"; do
        code=0
        # Its closing error line is shown only when the verdict is not the expected one.
        "$bin/tandem-recorder" verify "$out/$name.mcap" 2>"$out/$name-verify.err" || code=$?
        verdict=$(verdict_of_exit "$code")
        want=$(expected_verdict "$name")
        [ "$verdict" = "$want" ] || cat "$out/$name-verify.err" >&2
        rm -f "$out/$name-verify.err"
        if [ "$verdict" = "$want" ]; then
            lines+=("$(printf '  %-16s %-20s as expected: %s' "$name" "$verdict" "$(why_expected "$name")")")
        else
            lines+=("$(printf '  %-16s %-20s NOT AS EXPECTED (expected %s): %s' "$name" "$verdict" "$want" "$out/$name.mcap")")
            if [ -z "$first_name" ]; then
                first_name=$name
                first_verdict=$verdict
                first_code=$code
                if [ "$code" -eq 0 ]; then first_code=8; fi
            fi
        fi
    done
    echo "== summary: each run's verdict against the one run.sh expects"
    printf '%s\n' "${lines[@]}"
    if [ -n "$first_name" ]; then
        echo "run.sh: FAILED: run $first_name was judged $first_verdict where $(expected_verdict "$first_name") was expected (exit $first_code)" >&2
        exit "$first_code"
    fi
    echo "run.sh: all ${#runs[@]} runs judged as expected; recordings $out/*.mcap (Foxglove: layout foxglove/tandem-layout.json, a model's from tandem-recorder layout; docs/recording.md), reports $out/report, $out/report-soft, $out/report-chua and $out/report-what-if"
}

bin=target/release
if ((verify_only)); then
    for name in "${runs[@]}"; do
        [ -f "$out/$name.mcap" ] || { echo "run.sh: --verify-only: no $out/$name.mcap (run ./run.sh --out $out first)" >&2; exit 2; }
    done
    [ -x "$bin/tandem-recorder" ] && [ -x "$bin/tandem-synth" ] || {
        echo "run.sh: --verify-only: $bin/tandem-recorder or tandem-synth missing (run ./run.sh first)" >&2; exit 2; }
    verify_runs
    exit 0
fi

./scripts/setup.sh
# The binaries run.sh starts (not tandem-bridge: only two hosts need Zenoh).
cargo build --release -p tandem-synth -p tandem-master -p tandem-slave -p tandem-recorder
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
chua=config/chua.toml
echo "== Chua's circuit ($chua, a model file): Theorem 4.1, then the incremental synthesis under |K| <= 50"
"$bin/tandem-synth" solve --config "$chua" --method theorem -o "$out/chua-theorem.toml"
"$bin/tandem-synth" solve --config "$chua" --method incremental --max-gain 50 \
    -o "$out/chua-incremental.toml"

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
    local failed=0 name_of code
    for pid in "$master" "$slave" "$recorder"; do
        case $pid in "$master") name_of=master ;; "$slave") name_of=slave ;; *) name_of=recorder ;; esac
        code=0
        wait "$pid" || code=$?
        if ((code)); then
            echo "run.sh: tandem-$name_of ($name) failed with exit $code" >&2
            ((failed)) || failed=$code
        fi
    done
    pids=()
    if ((failed)); then exit "$failed"; fi
}

for name in paper theorem comparison; do
    run_pair "$name" config/paper.toml --gains "$out/$name.toml"
done
# On the softer object: the paper's K runs outside its certificate (the
# slave and the recording say so); the robust K's box holds the object.
run_pair soft-paper "$soft" --gains "$out/paper.toml" --allow-plant-mismatch
run_pair soft-robust "$soft" --gains "$out/robust.toml"
for name in chua-theorem chua-incremental; do
    run_pair "$name" "$chua" --gains "$out/$name.toml"
done

echo "== what if: the paper's run replayed from its file under the comparison K and the robust K"
"$bin/tandem-recorder" replay "$out/paper.mcap" \
    --gains "$out/comparison.toml" -o "$out/paper@comparison.mcap" \
    --gains "$out/robust.toml" -o "$out/paper@robust.mcap" --out "$out/report-what-if" |
    grep -v '^plot: '

echo "== report: the live runs, and the paper's run replayed beside them"
"$bin/tandem-recorder" report "$out/paper.mcap" "$out/theorem.mcap" "$out/comparison.mcap" \
    "$out/paper@comparison.mcap" "$out/paper@robust.mcap" --out "$out/report"
echo "== report: the softer object"
"$bin/tandem-recorder" report "$out/soft-paper.mcap" "$out/soft-robust.mcap" --out "$out/report-soft"
echo "== report: Chua's circuit"
"$bin/tandem-recorder" report "$out/chua-theorem.mcap" "$out/chua-incremental.mcap" \
    --out "$out/report-chua"
verify_runs
