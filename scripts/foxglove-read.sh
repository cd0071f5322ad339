#!/usr/bin/env bash
# What loading a long recording into Foxglove costs, v1 against v2: a
# lockstep run of MINUTES (default 10) at 1 kHz recorded in each format,
# then read whole by foxglove/check/read_all.mjs (Foxglove's own reader and
# decoding, every message kept as its viewers keep them) under
# /usr/bin/time: seconds and peak resident memory of each, side by side.
# Needs the release binaries and `npm ci` in foxglove/check (setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."

minutes=${1:-10}
bin=target/release
dir=$(mktemp -d "${TMPDIR:-/tmp}/tandem-fox-read.XXXXXX")
trap 'rm -rf "$dir"' EXIT

# record FORMAT FILE: a lockstep run of the paper's K in that format.
record() {
    local format=$1 file=$2 id="fox-read-$$-$1"
    "$bin/tandem-recorder" record -o "$file" --run-id "$id" --preset paper \
        --format "$format" 2>>"$dir/log" &
    local recorder=$!
    "$bin/tandem-slave" --preset paper --run-id "$id" --duration $((minutes * 60)) \
        >>"$dir/log" 2>&1 &
    local slave=$!
    "$bin/tandem-master" --lockstep --wait-subscribers 2 --run-id "$id" \
        --duration $((minutes * 60)) >>"$dir/log" 2>&1
    wait "$slave"
    wait "$recorder"
}

echo "== ${minutes} min at 1 kHz, read whole as Foxglove reads it"
printf '  %-10s %12s %10s %8s %12s\n' format bytes messages seconds "peak KB"
for format in json protobuf; do
    record "$format" "$dir/$format.mcap"
    /usr/bin/time -f '%M' -o "$dir/time" node foxglove/check/read_all.mjs \
        "$dir/$format.mcap" >"$dir/out" 2>>"$dir/log" || {
        echo "foxglove-read: reading the $format recording failed:" >&2
        cat "$dir/out" "$dir/log" >&2
        exit 1
    }
    read -r kb <"$dir/time"
    messages=$(sed -E 's/.*"messages":([0-9]+).*/\1/' "$dir/out")
    seconds=$(sed -E 's/.*"seconds":([0-9.]+).*/\1/' "$dir/out")
    printf '  %-10s %12s %10s %8.2f %12s\n' "$format" "$(stat -c %s "$dir/$format.mcap")" \
        "$messages" "$seconds" "$kb"
done
