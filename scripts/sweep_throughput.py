#!/usr/bin/env python3
"""Measure issue 18's sweep throughput against the in-process tick bench of the same build.

    python3 scripts/sweep_throughput.py [--runs 5] [--jobs 2] [--bin target/release/orchestrator]

Run it on a quiet machine (nothing compiling). It runs, in this order:

* `cargo bench -p quad-flight --bench tick -- tick/a_`: the per-tick cost of
  each of the four flights of `sweeps/throughput-a.toml` (scenario A,
  Dormand-Prince, criterion's estimate); their mean is the sweep's per-tick
  cost (`tick/a_*`: the flight's step alone, issue 18's figure), and the mean
  of `tick/a_*_metrics` (the step with the incremental metrics the sweep
  computes every tick) its whole per-tick work;
* `orchestrator sweep sweeps/throughput-a.toml --no-plots --jobs J`, `--runs`
  times, each into a fresh folder that is removed afterwards.

It prints every sweep's flights/s, the median, the ideal
`J / (ticks x per-tick cost)` and the median's share of it (issue 18: at least
500 flights/s with two threads, within 80 % of the ideal), against both bench
rows. `--bench-us US` (and `--bench-metrics-us US`) give the per-tick costs
instead of running the bench (e.g. to measure another binary against the
same figures).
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
    """Per-tick cost [us] of each `tick/a_*` bench (with and without `_metrics`)."""
    out = subprocess.run(
        ["cargo", "bench", "-p", "quad-flight", "--bench", "tick", "--", "tick/a_"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    costs = {m.group(1): float(m.group(2)) * UNITS[m.group(3)] for m in BENCH_RE.finditer(out)}
    if len(costs) != 8:
        raise SystemExit(f"expected the eight tick/a_* benches, got {sorted(costs)}:\n{out}")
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
    p.add_argument(
        "--bench-metrics-us",
        type=float,
        default=None,
        help="per-tick cost with the metrics [us] (with --bench-us)",
    )
    a = p.parse_args()
    if a.runs < 1 or a.jobs < 1:
        raise SystemExit("--runs and --jobs: at least 1")
    rows: list[tuple[str, float]] = []
    if a.bench_us is None:
        costs = bench_costs()
        for name, us in sorted(costs.items()):
            print(f"{name}: {us:.3f} us/tick")
        step = [us for n, us in costs.items() if not n.endswith("_metrics")]
        full = [us for n, us in costs.items() if n.endswith("_metrics")]
        rows = [
            ("tick/a_* (step)", statistics.mean(step)),
            ("tick/a_*_metrics (step + metrics)", statistics.mean(full)),
        ]
    else:
        rows = [("tick/a_* (step, given)", a.bench_us)]
        if a.bench_metrics_us is not None:
            rows.append(("tick/a_*_metrics (given)", a.bench_metrics_us))
    for name, us in rows:
        print(f"per-tick cost (mean of {name}): {us:.3f} us")
    rates = []
    with tempfile.TemporaryDirectory(prefix="sweep-throughput-") as d:
        for i in range(a.runs):
            rate = sweep(a.bin, a.jobs, Path(d) / f"run-{i}")
            print(f"sweep {i + 1}: {rate:.1f} flights/s")
            rates.append(rate)
    med = statistics.median(rates)
    print(f"median {med:.1f} flights/s with {a.jobs} threads (target >= 500 flights/s)")
    for name, us in rows:
        ideal = a.jobs / (a.ticks * us * 1e-6)
        print(
            f"against {name}: ideal {a.jobs} / ({a.ticks} x {us:.3f} us) = {ideal:.1f} flights/s;"
            f" share {100 * med / ideal:.0f} % (target >= 80 %)"
        )


if __name__ == "__main__":
    main()
