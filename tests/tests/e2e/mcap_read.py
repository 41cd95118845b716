"""Read flight.mcap files back with the PyPI `mcap` reader and report what
they hold, as one JSON document on stdout (the Rust test asserts on it).

Usage: python mcap_read.py RUN_DIR [RUN_DIR ...]
Each RUN_DIR holds flight.mcap and trajectory.csv of one run.
"""

import csv
import json
import math
import sys

from mcap.reader import make_reader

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
    hops = [k for k in msg if k.endswith("_ns")]
    if any(not isinstance(msg[k], int) or msg[k] <= 0 for k in hops):
        problems.append(f"tick {msg['tick']}: timing values not positive integers: {msg}")
    elif msg["end_to_end_ns"] < max(msg["hop_orchestrator_to_plant_ns"], msg["hop_controller_to_orchestrator_ns"]):
        problems.append(f"tick {msg['tick']}: a hop is longer than the whole tick: {msg}")


def check_message(topic, schema, msg, tick, rows, problems, compared):
    """One decoded message of tick `tick` against its schema and trajectory.csv."""
    props = set(schema["properties"])
    if not set(msg) <= props or not set(schema.get("required", [])) <= set(msg):
        problems.append(f"{topic}: fields {sorted(msg)} do not fit the schema {sorted(props)}")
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
                problems.append(f"tick {tick}: {topic}.{name} = {field(msg, name)}, trajectory.csv {column} = {row[column]}")


def read(run_dir):
    rows = trajectory(f"{run_dir}/trajectory.csv")
    tick_at = {round(float(r["t"]) * 1e9): k for k, r in rows.items()}
    with open(f"{run_dir}/flight.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        stats = summary.statistics
        channels = summary.channels.values()
        schemas = {c.topic: summary.schemas[c.schema_id] for c in channels}
        decoded_schemas = {t: json.loads(s.data) for t, s in schemas.items()}
        problems, compared, by_topic = [], {}, {}
        with_jitter = 0
        last_log_time = -1
        # File order (not the index's): log times never go back.
        for schema, channel, m in reader.iter_messages(log_time_order=False):
            topic = channel.topic
            msg = json.loads(m.data)
            if "timestamp" in msg:
                # Foxglove's own types carry no tick: find it by the log time, check the stamp.
                ts = msg["timestamp"]
                tick = tick_at.get(m.log_time, -1)
                if ts["sec"] * 10**9 + ts["nsec"] != m.log_time:
                    problems.append(f"{topic}: timestamp {ts} is not the log time {m.log_time}")
            else:
                tick = msg["tick"]
            if tick not in rows:
                problems.append(f"{topic}: message at {m.log_time} ns of no tick of trajectory.csv")
                continue
            check_message(topic, decoded_schemas[topic], msg, tick, rows, problems, compared)
            want_ns = round(float(rows[tick]["t"]) * 1e9)
            if (m.log_time, m.publish_time, m.sequence) != (want_ns, want_ns, tick):
                problems.append(f"{topic} tick {tick}: log/publish time, sequence {m.log_time}/{m.publish_time}/{m.sequence}, t = {want_ns} ns")
            if m.log_time < last_log_time:
                problems.append(f"{topic} tick {tick}: log time goes back")
            last_log_time = m.log_time
            with_jitter += "start_jitter_ns" in msg
            if topic != "/timing":
                by_topic.setdefault(topic, []).append((m.log_time, m.data.decode()))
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
