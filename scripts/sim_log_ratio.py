#!/usr/bin/env python3
"""Issue 17's `sim` ratio for several builds, side by side in one sitting.

    python3 scripts/sim_log_ratio.py [--rounds 11] BIN [BIN ...]

For each round and each binary, in turn: `BIN sim --scenario B --duration 30`
with the log, then with `--no-mcap` right after it. It prints, per binary,
the medians of the flight loop's time (what `sim` prints: the flight and
its record, until the recorder has written the last row) with and without
the log and their ratio, and the median of the per-round ratios (each
with-log run over the run without it that followed it: on a VM whose speed
changes from one second to the next, the pair shares the machine's state).

Issue 17's target is a ratio of at most 1.3. Every output folder is
removed afterwards.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import tempfile
from pathlib import Path

TIME_RE = re.compile(r"ticks in ([0-9.]+) s")


def flight_loop_s(binary: str, log: bool, out: Path) -> float:
    """The flight loop's time [s] of one `sim` run, as it prints it."""
    cmd = [binary, "sim", "--scenario", "B", "--duration", "30", "--out", str(out)]
    if not log:
        cmd.append("--no-mcap")
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    m = TIME_RE.search(done.stdout + done.stderr)
    if done.returncode != 0 or m is None:
        raise SystemExit(f"{' '.join(cmd)} failed (rc {done.returncode}):\n{done.stderr}")
    return float(m.group(1))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=11)
    p.add_argument("bins", nargs="+", help="orchestrator binaries to compare")
    a = p.parse_args()
    with_log: dict[str, list[float]] = {b: [] for b in a.bins}
    without: dict[str, list[float]] = {b: [] for b in a.bins}
    pairs: dict[str, list[float]] = {b: [] for b in a.bins}
    with tempfile.TemporaryDirectory(prefix="sim-log-ratio-") as tmp:
        for _ in range(a.rounds):
            for b in a.bins:
                t_log = flight_loop_s(b, True, Path(tmp) / "log")
                t_no = flight_loop_s(b, False, Path(tmp) / "nolog")
                with_log[b].append(t_log)
                without[b].append(t_no)
                pairs[b].append(t_log / t_no)
    print(
        f"| binary | with the log [s] | without [s] | ratio of medians | median of the {a.rounds} "
        "paired ratios (min-max) |"
    )
    print("|---|---:|---:|---:|---:|")
    for b in a.bins:
        lg, no = statistics.median(with_log[b]), statistics.median(without[b])
        pr = pairs[b]
        print(
            f"| {b} | {lg:.3f} | {no:.3f} | {lg / no:.2f} | {statistics.median(pr):.2f} "
            f"({min(pr):.2f}-{max(pr):.2f}) |"
        )


if __name__ == "__main__":
    main()
