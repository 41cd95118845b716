#!/usr/bin/env python3
"""Measure issue 17's targets for the flight record, side by side in one sitting.

    python3 scripts/record_targets.py [--runs 6] [--rt-runs 2] [--bin target/release/orchestrator]

Run it on a quiet machine (nothing compiling): it only reads what the runs
write. It prints one table:

* bytes per tick of flight.mcap (`sim` and lockstep `launch`, scenario B, 30 s;
  target <= 800);
* `sim --scenario B --duration 30` time with the log over `--no-mcap` (the
  median of the flight loop's own time, which `sim` prints; target <= 1.3);
* lockstep `launch --scenario B --duration 20`: the orchestrator's time between
  a command and the next tick (latency.json `tick_breakdown.between_ticks_p50_us`)
  with the log over without (target <= 1.2), ticks/s and `record_waits`.

* real-time misses (latency.json `deadline_misses`) of
  `launch --scenario B --rate 1000 --duration 10` with the log, without it
  (`--no-mcap`), and with the log and `--live 127.0.0.1:0` with a client
  connected that subscribes to every channel and never reads (`--rt-runs`
  runs each, interleaved; the client needs `websockets`, which the
  project's `python[test]` installs: run the script with `.venv/bin/python`;
  without it that row is left out), each with its misses' causes as
  `latency.json` gives them (`late_ticks_by_cause`: the machine, when the
  stall probe has a core to watch from; a stall of a pipeline core; a
  stage's overrun; unexplained). Target: no added misses.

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
import threading
import time
from pathlib import Path
from typing import IO

ROOT = Path(__file__).resolve().parents[1]


def run(binary: Path, args: list[str], out: Path) -> str:
    """Run `binary` with `args` into `out`; what it printed."""
    cmd = [str(binary), *args, "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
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
    """A lockstep launch: between-ticks p50, ticks/s, record waits (and bytes per tick with the log)."""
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


def never_reads(uri: str, stop: threading.Event) -> None:
    """Connect to the live view at `uri`, subscribe to every channel, then never read until `stop`."""
    from websockets.sync.client import connect
    from websockets.typing import Subprotocol

    with connect(uri, subprotocols=[Subprotocol("foxglove.sdk.v1")], max_size=None) as ws:
        hello = json.loads(ws.recv(timeout=10))
        while hello.get("op") != "advertise":
            hello = json.loads(ws.recv(timeout=10))
        subs = [{"id": i, "channelId": c["id"]} for i, c in enumerate(hello["channels"])]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        stop.wait()


def watch_stderr(stderr: IO[str], found: list[str], lines: list[str]) -> None:
    """Collect `stderr`'s lines; the live view's address into `found` as soon as it is printed."""
    for line in stderr:
        lines.append(line)
        m = re.search(r"live view on (ws://\S+)", line)
        if m and not found:
            found.append(m.group(1))


def realtime(binary: Path, tmp: Path, mode: str) -> str:
    """Deadline misses of a 1 kHz real-time launch, with their causes as
    `latency.json` gives them (`late_ticks_by_cause.deadline_misses`), e.g.
    `23 (machine 0, core 20, stage 3, unexplained 0)`.

    `mode`: `log`, `nolog` or `live` (the log and a client that never reads).
    """
    out = tmp / f"rt-{mode}"
    args = [str(binary), "launch", "--scenario", "B", "--rate", "1000", "--duration", "10", "--out", str(out)]
    args += {"log": [], "nolog": ["--no-mcap"], "live": ["--live", "127.0.0.1:0"]}[mode]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    found: list[str] = []
    lines: list[str] = []
    reader = threading.Thread(target=watch_stderr, args=(proc.stderr, found, lines), daemon=True)
    reader.start()
    stop = threading.Event()
    client = None
    if mode == "live":
        until = time.monotonic() + 10
        while not found and proc.poll() is None and time.monotonic() < until:
            time.sleep(0.01)
        if found:
            client = threading.Thread(target=never_reads, args=(found[0], stop), daemon=True)
            client.start()
    code = proc.wait()
    stop.set()
    if client is not None:
        client.join(timeout=10)
    reader.join(timeout=10)
    if code != 0:
        raise SystemExit(f"{' '.join(args)} failed:\n{''.join(lines)}")
    if mode == "live" and not found:
        raise SystemExit(f"no live view address printed:\n{''.join(lines)}")
    lat = json.loads((out / "latency.json").read_text())
    causes = lat["late_ticks_by_cause"]["deadline_misses"]
    stage = sum(causes["stage_overrun"].values())
    return (
        f"{lat['deadline_misses']} (machine {causes['machine']}, core {causes['pipeline_core']}, "
        f"stage {stage}, unexplained {causes['unexplained']})"
    )


def can_watch() -> bool:
    """Whether the `websockets` client is importable (for the live row)."""
    try:
        import websockets.sync.client  # noqa: F401
    except ImportError:
        return False
    return True


def main() -> None:
    """Measure and print the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=6)
    p.add_argument("--rt-runs", type=int, default=2, help="real-time runs of each mode (0: none)")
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
    print(
        f"| sim B 30 s, flight loop [s] (median) | {med(sims[True]):.3f} | {med(sims[False]):.3f} "
        f"| {sim_ratio:.2f} | <= 1.3 |"
    )
    print(
        f"| lockstep between ticks p50 [us] (median) | {b_on:.2f} | {b_off:.2f} "
        f"| {b_on / b_off:.2f} | <= 1.2 |"
    )
    t_on = med(r["ticks_per_s"] for r in launches[True])
    t_off = med(r["ticks_per_s"] for r in launches[False])
    print(f"| lockstep ticks/s (median) | {t_on:.0f} | {t_off:.0f} | {t_on / t_off:.2f} | - |")
    waits = max(r["record_waits"] for r in launches[True])
    print(f"| record_waits, launch with the log (max) | {waits:.0f} | - | - | - |")
    modes = ["log", "nolog", *(["live"] if can_watch() else [])]
    misses: dict[str, list[str]] = {m: [] for m in modes}
    with tempfile.TemporaryDirectory(prefix="record-targets-rt-") as d:
        for _ in range(a.rt_runs):
            for m in modes:
                misses[m].append(realtime(a.bin, Path(d), m))
    if a.rt_runs > 0:
        each = {m: "; ".join(v) for m, v in misses.items()}
        row = "| real-time 1 kHz B 10 s, deadline misses per run (their causes)"
        print(f"{row} | {each['log']} | {each['nolog']} | - | no added |")
        if "live" in each:
            row = "| the same, and a live client that never reads"
            print(f"{row} | {each['live']} | {each['nolog']} | - | no added |")


if __name__ == "__main__":
    main()
