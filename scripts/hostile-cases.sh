#!/bin/bash
# The hostile-environment cases of issue 22 on one set of binaries, with
# what each printed: another user after root, a small /dev/shm, inputs that
# are not files, a drive above Nyquist, a recorder stopped as it starts.
# Needs root (runuser, unshare -m).
#
#   sudo scripts/hostile-cases.sh [BINDIR] [LABEL]   (default target/release, now)
set -u
config=$(realpath "$(dirname "$0")/../config/paper.toml")
B=$(realpath "${1:-target/release}"); L=${2:-now}; W=/tmp/cases-$L; rm -rf $W; mkdir -p $W; chmod 755 $W
cp $B/tandem-master $B/tandem-slave $B/tandem-recorder $B/tandem-synth $W/; chmod 755 $W/*
cd $W
echo "== [$L] 1. root runs, then user nobody"
$W/tandem-slave --preset paper --run-id u1-$L --duration 0.5 2>/dev/null & $W/tandem-master --run-id u1-$L --duration 0.5 2>/dev/null; wait
mkdir -p /tmp/iceoryx2 && chmod 750 /tmp/iceoryx2
runuser -u nobody -- $W/tandem-slave --preset paper --run-id u2-$L --duration 0.5 2>$W/nobody-slave.err & s=$!
runuser -u nobody -- $W/tandem-master --run-id u2-$L --duration 0.5 2>$W/nobody-master.err; echo "nobody master exit $?: $(tail -1 $W/nobody-master.err | cut -c1-150)"
wait $s; echo "nobody slave exit $?: $(tail -1 $W/nobody-slave.err | cut -c1-150)"
echo "== [$L] 2. small /dev/shm"
for mib in 8 16; do
  unshare -m sh -c "mount -t tmpfs -o size=${mib}m tmpfs /dev/shm; $W/tandem-master --run-id shm-$L --duration 0.3 --wait-subscribers 0 2>$W/shm.err; echo \"$mib MiB: master exit \$?\"; tail -1 $W/shm.err | cut -c1-200"
done
echo "== [$L] 3. report on a FIFO and /dev/zero"
mkfifo $W/pipe
for f in $W/pipe /dev/zero; do timeout 20 $W/tandem-recorder report $f --out $W/rep >/dev/null 2>$W/rep.err; echo "report $f: exit $? (124 = still running at 20 s): $(tail -1 $W/rep.err | cut -c1-150)"; done
timeout 20 $W/tandem-master --config $W/pipe --duration 0.1 --wait-subscribers 0 2>$W/cfg.err; echo "master --config FIFO: exit $?: $(tail -1 $W/cfg.err | cut -c1-150)"
echo "== [$L] 4. omega = 1e12 at 1 kHz"
sed "s/omega = 1.5/omega = 1e12/" "$config" > $W/aliased.toml
timeout 60 $W/tandem-synth certify --preset paper --config $W/aliased.toml >/dev/null 2>$W/o.err; echo "synth certify: exit $? $(tail -1 $W/o.err | cut -c1-120)"
timeout 20 $W/tandem-master --config $W/aliased.toml --run-id om-$L --duration 0.2 --wait-subscribers 0 >/dev/null 2>$W/o.err; echo "master: exit $? $(tail -1 $W/o.err | cut -c1-120)"
timeout 5 $W/tandem-slave --preset paper --config $W/aliased.toml --run-id om2-$L --start-timeout 1 >/dev/null 2>$W/o.err; echo "slave: exit $? $(tail -1 $W/o.err | cut -c1-120)"
echo "== [$L] 5. recorder stopped as it starts, 2 s lockstep run"
$W/tandem-recorder record -o $W/s.mcap --run-id st-$L 2>$W/rec.err & r=$!
for i in $(seq 1 2000); do ls /dev/shm | grep -q "tandem_st-${L}_" && break; sleep 0.001; done; sleep 0.05
kill -STOP $r
$W/tandem-slave --preset paper --run-id st-$L --duration 2 2>/dev/null & s=$!
$W/tandem-master --run-id st-$L --duration 2 --lockstep --wait-subscribers 2 2>/dev/null; echo "master exit $?"; wait $s
sleep 2; kill -CONT $r
for i in $(seq 1 450); do kill -0 $r 2>/dev/null || break; sleep 0.1; done
kill -0 $r 2>/dev/null && { echo "recorder still running 45 s after the run"; kill $r; }
wait $r; echo "recorder exit $?: $(grep -o '([0-9]* master, [0-9]* slave samples; recorder lost [0-9]* master, [0-9]* slave' $W/rec.err)"
