#!/bin/sh
# Real time at 1 kHz against lockstep: tick.end_to_end p50 per mode, interleaved.
# Usage: scripts/rt_vs_lockstep.sh target/release/orchestrator OUTDIR [REPEATS]
# Modes: lockstep (the default), rt-idle (the real-time default: wait ahead), rt-block
# (--wait block: every process sleeps until woken), rt-busy (--cpu-budget busy).
# Prints a table of tick.end_to_end p50 per mode and the ratios to lockstep (the goal: real
# time at most 1.3 times lockstep). Run it on a quiet machine. Its figures go in
# docs/performance.md, "The `ahead` wait: real time against lockstep".
B=$1; O=$2; N=${3:-3}
mkdir -p "$O"
i=1
while [ $i -le $N ]; do
  "$B" launch --scenario A --duration 5 --out "$O/lockstep-$i" > /dev/null 2>&1 || echo "lockstep $i failed"
  "$B" launch --scenario A --duration 5 --rate 1000 --out "$O/rt-idle-$i" > /dev/null 2>&1 || echo "rt-idle $i failed"
  "$B" launch --scenario A --duration 5 --rate 1000 --wait block --out "$O/rt-block-$i" > /dev/null 2>&1 || echo "rt-block $i failed"
  "$B" launch --scenario A --duration 5 --rate 1000 --cpu-budget busy --out "$O/rt-busy-$i" > /dev/null 2>&1 || echo "rt-busy $i failed"
  i=$((i+1))
done
python3 - "$O" <<'PY'
import json, sys, pathlib, statistics
o = pathlib.Path(sys.argv[1])
rows = {}
for d in sorted(o.iterdir()):
    if not (d / "latency.json").exists():
        continue
    j = json.loads((d / "latency.json").read_text())
    h = j["histograms"]["tick.end_to_end"]
    mode = d.name.rsplit("-", 1)[0]
    rows.setdefault(mode, []).append((h["p50_ns"] / 1e3, h["p99_ns"] / 1e3, j["placement_name"], j["wait_strategy"], j["event"], j["deadline_misses"]))
print("| mode | runs | e2e p50 [us] (each) | e2e p99 [us] (each) | shapes flown | misses |")
print("|---|---:|---|---|---|---|")
for m, r in rows.items():
    print(f"| {m} | {len(r)} | {', '.join(f'{x[0]:.1f}' for x in r)} | {', '.join(f'{x[1]:.1f}' for x in r)} | {'; '.join(sorted(set(f'{x[2]}/{x[3]}/{x[4]}' for x in r)))} | {', '.join(str(x[5]) for x in r)} |")
med = {m: statistics.median(x[0] for x in r) for m, r in rows.items()}
for m in med:
    if m != "lockstep":
        print(f"\n{m}: median e2e p50 {med[m]:.1f} us = {med[m] / med['lockstep']:.2f} x lockstep's {med['lockstep']:.1f} us")
PY
