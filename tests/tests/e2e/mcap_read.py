"""Read flight.mcap files back with the PyPI `mcap` reader and its protobuf
decoder (`mcap-protobuf-support`) and report what they hold, as one JSON
document on stdout (the Rust test asserts on it).

Usage: python mcap_read.py RUN_DIR [RUN_DIR ...]
Each RUN_DIR holds flight.mcap and trajectory.csv of one run.
"""

import csv
import json
import math
import os
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

# (topic, message field, trajectory.csv column): compared exactly, every tick.
AGAINST_CSV = [
    ("/state", "phi_rad", "phi"),
    ("/state", "thetadot_rad_s", "thetadot"),
    ("/state", "x_m", "x"),
    ("/state", "z_m", "z"),
    ("/measurement", "theta_rad", "theta_meas"),
    ("/estimate", "phi_rad", "phi_hat"),
    ("/estimate", "psidot_rad_s", "psidot_hat"),
    ("/command", "u1_N", "u1"),
    ("/command", "u4_N", "u4"),
    ("/command", "omega_rad_s", "Omega"),
    ("/command", "theta_d_rad", "theta_d"),
    ("/command", "s_z", "s_z"),
    ("/reference", "x_m", "x_ref"),
    ("/reference", "z_m", "z_ref"),
]


def trajectory(path):
    with open(path, newline="") as f:
        return {int(r["tick"]): r for r in csv.DictReader(f)}


def field(msg, path):
    for k in path.split("."):
        msg = msg[k]
    return msg


def to_dict(msg):
    """A decoded protobuf message as plain values, every field (zeros included)."""
    out = {}
    for f in msg.DESCRIPTOR.fields:
        v = getattr(msg, f.name)
        # protobuf >= 5 has `is_repeated` (and 7 no `label` any more).
        repeated = f.is_repeated if hasattr(f, "is_repeated") else f.label == f.LABEL_REPEATED
        if f.type == f.TYPE_MESSAGE:
            v = [to_dict(x) for x in v] if repeated else to_dict(v)
        elif repeated:
            v = list(v)
        out[f.name] = v
    return out


def check_pose(msg, row, problems):
    """/pose and /tf: position = true (x, y, z); a unit quaternion whose
    thrust axis is eq (4)'s (ux, uy, cos phi cos theta)."""
    p = msg["pose"]["position"] if "pose" in msg else msg["translation"]
    q = msg["pose"]["orientation"] if "pose" in msg else msg["rotation"]
    for axis in "xyz":
        if p[axis] != float(row[axis]):
            problems.append(f"tick {row['tick']}: position {axis} {p[axis]} != {row[axis]}")
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    phi, theta, psi = (float(row[c]) for c in ("phi", "theta", "psi"))
    # Third column of the rotation matrix of q.
    axis = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    ux = math.cos(phi) * math.sin(theta) * math.cos(psi) + math.sin(phi) * math.sin(psi)
    uy = math.cos(phi) * math.sin(theta) * math.sin(psi) - math.sin(phi) * math.cos(psi)
    want = (ux, uy, math.cos(phi) * math.cos(theta))
    if any(abs(a - b) > 1e-9 for a, b in zip(axis, want)) or abs(w * w + x * x + y * y + z * z - 1) > 1e-12:
        problems.append(f"tick {row['tick']}: orientation {q} is not eq (4)'s attitude")


def check_timing(msg, problems):
    # start_jitter_ns is 0 (not measured) in lockstep.
    hops = [k for k in msg if k.endswith("_ns") and k != "start_jitter_ns"]
    if any(not isinstance(msg[k], int) or msg[k] <= 0 for k in hops):
        problems.append(f"tick {msg['tick']}: timing values not positive integers: {msg}")
    elif msg["end_to_end_ns"] < max(
        msg["hop_orchestrator_to_plant_ns"], msg["hop_controller_to_orchestrator_ns"]
    ):
        problems.append(f"tick {msg['tick']}: a hop is longer than the whole tick: {msg}")


def check_message(topic, msg, tick, rows, problems, compared):
    """One decoded message of tick `tick` against trajectory.csv."""
    if topic == "/timing":
        check_timing(msg, problems)
        return
    row = rows[tick]
    if topic in ("/pose", "/tf"):
        check_pose(msg, row, problems)
        compared[topic] = compared.get(topic, 0) + 1
    for t, name, column in AGAINST_CSV:
        if t == topic:
            compared[topic] = compared.get(topic, 0) + 1
            if field(msg, name) != float(row[column]):
                problems.append(
                    f"tick {tick}: {topic}.{name} = {field(msg, name)}, trajectory.csv {column} = {row[column]}"
                )


def read(run_dir):
    rows = trajectory(f"{run_dir}/trajectory.csv")
    tick_at = {round(float(r["t"]) * 1e9): k for k, r in rows.items()}
    with open(f"{run_dir}/flight.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        stats = summary.statistics
        channels = summary.channels.values()
        schemas = {c.topic: summary.schemas[c.schema_id] for c in channels}
        problems, compared, by_topic = [], {}, {}
        with_jitter = 0
        last_log_time = -1
        # File order (not the index's): log times never go back.
        path_points = 0
        for schema, channel, m, decoded in reader.iter_decoded_messages(log_time_order=False):
            topic = channel.topic
            msg = to_dict(decoded)
            if topic == "/trajectory":
                # The reference path, once at t = 0.
                path_points += sum(len(line["points"]) for e in msg["entities"] for line in e["lines"])
                continue
            if "timestamp" in msg:
                # Foxglove's own types carry no tick: find it by the log time, check the stamp.
                ts = msg["timestamp"]
                tick = tick_at.get(m.log_time, -1)
                if ts["seconds"] * 10**9 + ts["nanos"] != m.log_time:
                    problems.append(f"{topic}: timestamp {ts} is not the log time {m.log_time}")
            else:
                tick = msg["tick"]
            if tick not in rows:
                problems.append(f"{topic}: message at {m.log_time} ns of no tick of trajectory.csv")
                continue
            check_message(topic, msg, tick, rows, problems, compared)
            want_ns = round(float(rows[tick]["t"]) * 1e9)
            if (m.log_time, m.publish_time) != (want_ns, want_ns):
                problems.append(
                    f"{topic} tick {tick}: log/publish time {m.log_time}/{m.publish_time}, t = {want_ns} ns"
                )
            if m.log_time < last_log_time:
                problems.append(f"{topic} tick {tick}: log time goes back")
            last_log_time = m.log_time
            with_jitter += msg.get("start_jitter_ns", 0) > 0
            if topic != "/timing":
                by_topic.setdefault(topic, []).append((m.log_time, m.data.hex()))
    return {
        "profile": header.profile,
        "library": header.library,
        "chunks": stats.chunk_count,
        "start_ns": stats.message_start_time,
        "end_ns": stats.message_end_time,
        "counts": {c.topic: stats.channel_message_counts.get(c.id, 0) for c in channels},
        "schemas": {t: s.name for t, s in schemas.items()},
        "schema_encodings": sorted({s.encoding for s in schemas.values()}),
        "message_encodings": sorted({c.message_encoding for c in channels}),
        "csv_rows": len(rows),
        "bytes": os.path.getsize(f"{run_dir}/flight.mcap"),
        "compressions": sorted({c.compression for c in summary.chunk_indexes}),
        "trajectory_points": path_points,
        "compared": compared,
        "timing_with_start_jitter": with_jitter,
        "problems": problems[:20],
        "problem_count": len(problems),
    }, by_topic


def main():
    reports, flights = [], []
    for d in sys.argv[1:]:
        report, by_topic = read(d)
        reports.append(report)
        flights.append(by_topic)
    # Channels that do not depend on the wall clock: the same messages in every run.
    same = all(f == flights[0] for f in flights[1:])
    print(json.dumps({"runs": reports, "same_flight_messages": same}))


main()
