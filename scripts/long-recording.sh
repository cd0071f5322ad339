#!/usr/bin/env bash
# What reading a long recording costs: a lockstep run of MINUTES (default
# 10) at 1 kHz is recorded, then `tandem-recorder report` and `verify` read
# it under /usr/bin/time (peak resident memory, the figure `-v` prints as
# "Maximum resident set size"), each against 200 MB; a 20 s run at 1 kHz
# is reported once and verified three times (against 2 s). Prints every
# figure; exit 1 past a target. Needs the release binaries.
set -euo pipefail
cd "$(dirname "$0")/.."

minutes=${1:-10}
memory_budget_kb=$((200 * 1024))
verify_budget_s=2
bin=target/release
dir=$(mktemp -d "${TMPDIR:-/tmp}/tandem-long.XXXXXX")
trap 'rm -rf "$dir"' EXIT

# record SECONDS FILE: a lockstep run with the paper's K (it runs as fast
# as the slave answers, so 10 min take under a minute here).
record() {
    local seconds=$1 file=$2 id
    id="long-$$-$(basename "$file" .mcap)"
    "$bin/tandem-recorder" record -o "$file" --run-id "$id" --preset paper 2>>"$dir/log" &
    local recorder=$!
    "$bin/tandem-slave" --preset paper --run-id "$id" --duration "$seconds" >>"$dir/log" 2>&1 &
    local slave=$!
    "$bin/tandem-master" --lockstep --wait-subscribers 2 --run-id "$id" \
        --duration "$seconds" >>"$dir/log" 2>&1
    wait "$slave"
    wait "$recorder"
}

# measure NAME COMMAND...: prints NAME, seconds and peak KB; sets $seconds, $kb.
measure() {
    local name=$1; shift
    /usr/bin/time -f '%e %M' -o "$dir/time" "$@" >"$dir/out" 2>>"$dir/log" || {
        echo "long-recording: $name failed:" >&2
        cat "$dir/out" "$dir/log" >&2
        exit 1
    }
    read -r seconds kb <"$dir/time"
    printf '  %-34s %6s s  %7s KB resident\n' "$name" "$seconds" "$kb"
}

failed=0
over() { # what figure budget
    echo "long-recording: $1 over its budget: $2 > $3" >&2
    failed=1
}

echo "== a ${minutes} min lockstep recording at 1 kHz"
start=$(date +%s%N)
record $((minutes * 60)) "$dir/long.mcap"
elapsed_ms=$((($(date +%s%N) - start) / 1000000))
echo "  recorded in $((elapsed_ms / 1000)).$((elapsed_ms % 1000 / 100)) s: $(stat -c %s "$dir/long.mcap") bytes"
measure "report" "$bin/tandem-recorder" report "$dir/long.mcap" --out "$dir/report"
((kb <= memory_budget_kb)) || over "report's memory" "$kb KB" "$memory_budget_kb KB"
measure "verify" "$bin/tandem-recorder" verify "$dir/long.mcap"
((kb <= memory_budget_kb)) || over "verify's memory" "$kb KB" "$memory_budget_kb KB"
grep -q "verdict: ok" "$dir/out" || over "verify's verdict" "$(tail -1 "$dir/out")" "ok"

echo "== a 20 s lockstep recording at 1 kHz: the same reading, 30 times shorter"
record 20 "$dir/short.mcap"
measure "report" "$bin/tandem-recorder" report "$dir/short.mcap" --out "$dir/report-short"
for i in 1 2 3; do
    measure "verify (run $i)" "$bin/tandem-recorder" verify "$dir/short.mcap"
    awk -v s="$seconds" -v b="$verify_budget_s" 'BEGIN { exit !(s <= b) }' \
        || over "verify's time" "$seconds s" "$verify_budget_s s"
done
exit "$failed"
