#!/bin/sh
# How far `compare-latency` can be trusted with one run a side, and with repeats.
#
# Usage: scripts/compare_latency_repeats.sh [ORCHESTRATOR] [OUTDIR] [REPEATS]
#   (defaults: target/release/orchestrator, a fresh temporary folder, 5)
#
# Flies REPEATS rounds of three lockstep flights of the `slow-controller`
# test binary (`launch --scenario A --duration 3`: 20 log intervals each),
# interleaved: base (no added compute), again (the same build once more) and
# slowed (50 us of spin added to every controller step). Then it compares, with
# `--fail-on-regression 20`, each base with its again and its slowed run one
# run a side, and all bases against all agains and all slowed runs as repeats,
# and prints each comparison's tick.end_to_end line, verdict and exit code.
# It needs `cargo build --release --workspace` first. Run it on a quiet machine.
set -u
B=${1:-target/release/orchestrator}
O=${2:-$(mktemp -d)}
N=${3:-5}
SLOW=$(dirname "$B")/slow-controller
fly() { # fly NAME SPIN_US
  SLOW_CONTROLLER_US=0 SLOW_CONTROLLER_SPIN_US=$2 "$B" launch --scenario A --duration 3 \
    --tick-timeout-ms 10000 --controller-cmd "$SLOW" --out "$O/$1" > /dev/null 2>&1 \
    || echo "flight $1 failed"
}
compare() { # compare LABEL BASE NEW
  out=$("$B" compare-latency "$2" "$3" --fail-on-regression 20 2>&1)
  rc=$?
  line=$(printf '%s\n' "$out" | grep 'tick.end_to_end' | head -1)
  printf '%s: exit %s\n  %s\n' "$1" "$rc" "$line"
}
i=1
while [ "$i" -le "$N" ]; do
  fly "base-$i" 0
  fly "again-$i" 0
  fly "slowed-$i" 50
  i=$((i + 1))
done
bases= agains= sloweds=
i=1
while [ "$i" -le "$N" ]; do
  compare "base-$i vs again-$i" "$O/base-$i" "$O/again-$i"
  compare "base-$i vs slowed-$i" "$O/base-$i" "$O/slowed-$i"
  bases=${bases:+$bases,}$O/base-$i
  agains=${agains:+$agains,}$O/again-$i
  sloweds=${sloweds:+$sloweds,}$O/slowed-$i
  i=$((i + 1))
done
compare "bases vs agains, repeats" "$bases" "$agains"
compare "bases vs slowed, repeats" "$bases" "$sloweds"
echo "runs in $O"
