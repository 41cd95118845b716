#!/usr/bin/env python3
"""Measure issue 18's sweep throughput against the in-process tick bench of the same build.

    python3 scripts/sweep_throughput.py [--runs 5] [--jobs 2] [--bin target/release/orchestrator]

Run it on a quiet machine (nothing compiling). It runs, in this order:

* `cargo bench -p quad-flight --bench tick -- tick/a_`: the per-tick cost of
  each of the four flights of `sweeps/throughput-a.toml` (scenario A,
  Dormand-Prince, criterion's estimate); their mean is the sweep's per-tick cost;
* `orchestrator sweep sweeps/throughput-a.toml --no-plots --jobs J`, `--runs`
  times, each into a fresh folder that is removed afterwards.

It prints every sweep's flights/s, the median, the ideal
`J / (ticks x per-tick cost)` and the median's share of it (issue 18: at least
500 flights/s with two threads, within 80 % of the ideal). `--bench-us US`
gives the per-tick cost instead of running the bench (e.g. to measure another
binary against the same figure).
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "sweeps" / "throughput-a.toml"
UNITS = {"ns": 1e-3, "µs": 1.0, "us": 1.0, "ms": 1e3, "s": 1e6}
BENCH_RE = re.compile(r"(tick/a_\S+)\s+time:\s+\[\S+ \S+ ([0-9.]+) (ns|µs|us|ms|s) ")
SWEEP_RE = re.compile(r"(\d+) flights in ([0-9.]+) s: ([0-9.]+) flights/s")


def bench_costs() -> dict[str, float]:
    """Per-tick cost [us] of each `tick/a_*` bench."""
    out = subprocess.run(
        ["cargo", "bench", "-p", "quad-flight", "--bench", "tick", "--", "tick/a_"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    costs = {m.group(1): float(m.group(2)) * UNITS[m.group(3)] for m in BENCH_RE.finditer(out)}
    if len(costs) != 4:
        raise SystemExit(f"expected the four tick/a_* benches, got {sorted(costs)}:\n{out}")
    return costs


def sweep(binary: Path, jobs: int, out: Path) -> float:
    """One sweep's flights/s as it prints it."""
    res = subprocess.run(
        [str(binary), "sweep", str(SPEC), "--out", str(out), "--no-plots", "--jobs", str(jobs)],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    )
    m = SWEEP_RE.search(res.stdout + res.stderr)
    if m is None:
        raise SystemExit(f"the sweep printed no throughput:\n{res.stdout}{res.stderr}")
    return float(m.group(3))


def main() -> None:
    """Parse the options, measure, print."""
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--ticks", type=int, default=5000, help="ticks per flight of the spec (5 s at 1 ms)")
    p.add_argument("--bin", type=Path, default=ROOT / "target" / "release" / "orchestrator")
    p.add_argument("--bench-us", type=float, default=None, help="per-tick cost [us]; skips the bench")
    a = p.parse_args()
    if a.runs < 1 or a.jobs < 1:
        raise SystemExit("--runs and --jobs: at least 1")
    if a.bench_us is None:
        costs = bench_costs()
        for name, us in sorted(costs.items()):
            print(f"{name}: {us:.3f} us/tick")
        cost_us = statistics.mean(costs.values())
    else:
        cost_us = a.bench_us
    print(f"per-tick cost (mean): {cost_us:.3f} us")
    rates = []
    with tempfile.TemporaryDirectory(prefix="sweep-throughput-") as d:
        for i in range(a.runs):
            rate = sweep(a.bin, a.jobs, Path(d) / f"run-{i}")
            print(f"sweep {i + 1}: {rate:.1f} flights/s")
            rates.append(rate)
    med = statistics.median(rates)
    ideal = a.jobs / (a.ticks * cost_us * 1e-6)
    print(
        f"median {med:.1f} flights/s with {a.jobs} threads; ideal {a.jobs} / ({a.ticks} x {cost_us:.3f} us)"
        f" = {ideal:.1f} flights/s; share {100 * med / ideal:.0f} % (targets: >= 500 flights/s, >= 80 %)"
    )


if __name__ == "__main__":
    main()
