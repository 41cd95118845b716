#!/usr/bin/env python3
"""Measure issue 17's targets for the flight record, side by side in one sitting.

    python3 scripts/record_targets.py [--runs 6] [--bin target/release/orchestrator]

Run it on a quiet machine (nothing compiling): it only reads what the runs
write. It prints one table:

* bytes per tick of flight.mcap (`sim` and lockstep `launch`, scenario B, 30 s;
  target <= 800);
* `sim --scenario B --duration 30` time with the log over `--no-mcap` (the
  median of the flight loop's own time, which `sim` prints; target <= 1.3);
* lockstep `launch --scenario B --duration 20`: the orchestrator's time between
  a command and the next tick (latency.json `tick_breakdown.between_ticks_p50_us`)
  with the log over without (target <= 1.2), ticks/s and `record_waits`.

Not measured here (run by hand, see the README's Foxglove section): real-time
misses with the log, without it and with a live client, e.g.
`launch --scenario B --rate 1000 --duration 10` with and without `--no-mcap`,
and with `--live 127.0.0.1:0` and a client connected that never reads.

Runs with and without the log are interleaved so that a change of the
machine's load hits both alike. Every output folder is removed afterwards.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(binary: Path, args: list[str], out: Path) -> str:
    done = subprocess.run([str(binary), *args, "--out", str(out)], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{done.stderr}")
    return done.stdout + done.stderr


def sim(binary: Path, tmp: Path, log: bool) -> tuple[float, float | None]:
    """Seconds of the flight loop, and bytes per tick of the log."""
    out = tmp / f"sim-{log}"
    extra = [] if log else ["--no-mcap"]
    text = run(binary, ["sim", "--scenario", "B", "--duration", "30", *extra], out)
    m = re.search(r"(\d+) ticks in ([0-9.]+) s", text)
    if m is None:
        raise SystemExit(f"sim printed no timing:\n{text}")
    ticks, secs = int(m.group(1)), float(m.group(2))
    size = (out / "flight.mcap").stat().st_size / ticks if log else None
    return secs, size


def launch(binary: Path, tmp: Path, log: bool) -> dict[str, float]:
    out = tmp / f"launch-{log}"
    extra = [] if log else ["--no-mcap"]
    run(binary, ["launch", "--scenario", "B", "--duration", "20", *extra], out)
    lat = json.loads((out / "latency.json").read_text())
    row = {
        "between_us": lat["tick_breakdown"]["between_ticks_p50_us"],
        "ticks_per_s": lat["ticks_per_s"],
        "record_waits": lat["record_waits"],
    }
    if log:
        row["bytes_per_tick"] = (out / "flight.mcap").stat().st_size / lat["ticks_completed"]
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=6)
    p.add_argument("--bin", type=Path, default=ROOT / "target" / "release" / "orchestrator")
    a = p.parse_args()
    if a.runs < 1:
        raise SystemExit("--runs: at least 1")
    sims: dict[bool, list[float]] = {True: [], False: []}
    launches: dict[bool, list[dict[str, float]]] = {True: [], False: []}
    sim_bytes = 0.0
    with tempfile.TemporaryDirectory(prefix="record-targets-") as d:
        tmp = Path(d)
        for _ in range(a.runs):
            for log in (True, False):
                secs, size = sim(a.bin, tmp, log)
                sims[log].append(secs)
                sim_bytes = size or sim_bytes
                launches[log].append(launch(a.bin, tmp, log))
    med = statistics.median
    sim_ratio = med(sims[True]) / med(sims[False])
    b_on = med(r["between_us"] for r in launches[True])
    b_off = med(r["between_us"] for r in launches[False])
    print(f"| figure ({a.runs} interleaved runs each) | with the log | without | ratio | target |")
    print("|---|---:|---:|---:|---|")
    print(f"| flight.mcap bytes per tick, sim B 30 s | {sim_bytes:.0f} | - | - | <= 800 |")
    lb = med(r["bytes_per_tick"] for r in launches[True])
    print(f"| flight.mcap bytes per tick, launch B 20 s | {lb:.0f} | - | - | <= 800 |")
    print(f"| sim B 30 s, flight loop [s] (median) | {med(sims[True]):.3f} | {med(sims[False]):.3f} "
          f"| {sim_ratio:.2f} | <= 1.3 |")
    print(f"| lockstep between ticks p50 [us] (median) | {b_on:.2f} | {b_off:.2f} | {b_on / b_off:.2f} | <= 1.2 |")
    t_on = med(r["ticks_per_s"] for r in launches[True])
    t_off = med(r["ticks_per_s"] for r in launches[False])
    print(f"| lockstep ticks/s (median) | {t_on:.0f} | {t_off:.0f} | {t_on / t_off:.2f} | - |")
    waits = max(r["record_waits"] for r in launches[True])
    print(f"| record_waits, launch with the log (max) | {waits:.0f} | - | - | - |")


if __name__ == "__main__":
    main()
