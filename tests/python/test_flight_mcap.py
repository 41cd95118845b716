"""``flight.mcap`` read back with the field's own readers.

The PyPI ``mcap`` reader and its protobuf decoder (``mcap-protobuf-support``)
decode every message of a ``sim`` flight with the schemas the file carries,
and every value is compared with the row of its tick in ``trajectory.csv``.

The flight is flown by the release build of the orchestrator
(``cargo build --release --workspace`` first; ``QUADPIPE_ORCHESTRATOR``
points at another binary).
"""

from __future__ import annotations

import csv
import math
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

TICKS = 2000
#: The budget of the whole log [bytes per tick].
MAX_BYTES_PER_TICK = 800

#: The 3-D view's channels: written every SCENE_EVERY-th tick (100 Hz of
#: simulated time at dt = 1 ms; the values they show are on /state and
#: /reference at every tick).
SCENE = ("/pose", "/tf", "/reference_pose")
SCENE_EVERY = 10

#: The flight's channels and their schemas.
SCHEMAS = {
    "/pose": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransform",
    "/reference_pose": "foxglove.PoseInFrame",
    "/state": "quadpipe.v1.TrueState",
    "/measurement": "quadpipe.v1.Measurement",
    "/estimate": "quadpipe.v1.Estimate",
    "/command": "quadpipe.v1.Command",
    "/reference": "quadpipe.v1.Reference",
}

#: quadpipe.v1 field -> trajectory.csv column, per topic (fields the file has).
COLUMNS = {
    "/state": {
        f"{n}{u}": n
        for n, u in [
            ("phi", "_rad"),
            ("phidot", "_rad_s"),
            ("theta", "_rad"),
            ("thetadot", "_rad_s"),
            ("psi", "_rad"),
            ("psidot", "_rad_s"),
            ("z", "_m"),
            ("zdot", "_m_s"),
            ("x", "_m"),
            ("xdot", "_m_s"),
            ("y", "_m"),
            ("ydot", "_m_s"),
        ]
    },
    "/measurement": {"phi_rad": "phi_meas", "theta_rad": "theta_meas", "psi_rad": "psi_meas"},
    "/estimate": {
        "phi_rad": "phi_hat",
        "theta_rad": "theta_hat",
        "psi_rad": "psi_hat",
        "phidot_rad_s": "phidot_hat",
        "thetadot_rad_s": "thetadot_hat",
        "psidot_rad_s": "psidot_hat",
    },
    "/command": {
        "u1_N": "u1",
        "u2_N": "u2",
        "u3_N": "u3",
        "u4_N": "u4",
        "omega_rad_s": "Omega",
        "phi_d_rad": "phi_d",
        "theta_d_rad": "theta_d",
        "psi_d_rad": "psi_d",
        **{f"s_{c}": f"s_{c}" for c in ("phi", "theta", "psi", "z", "x", "y")},
    },
    "/reference": {"x_m": "x_ref", "y_m": "y_ref", "z_m": "z_ref"},
}


@pytest.fixture(scope="module")
def flight(orchestrator: Path) -> Iterator[Path]:
    """A 2 s ``sim`` flight of scenario A in a folder removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="quadpipe-mcap-") as d:
        args = ["sim", "--scenario", "A", "--seed", "7", "--duration", "2", "--out", d]
        done = subprocess.run([str(orchestrator), *args], capture_output=True, text=True, check=False)
        assert done.returncode == 0, done.stderr
        yield Path(d)


def rows(run: Path) -> dict[int, dict[str, float]]:
    """``trajectory.csv`` by tick."""
    with open(run / "trajectory.csv", newline="") as f:
        return {int(r["tick"]): {k: float(v) for k, v in r.items()} for r in csv.DictReader(f)}


def stamp_ns(ts: Any) -> int:
    """A ``google.protobuf.Timestamp`` (Foxglove's ``timestamp``) in ns."""
    return int(ts.seconds) * 10**9 + int(ts.nanos)


def check_pose(position: Any, q: Any, row: dict[str, float]) -> None:
    """Check a pose against the true state of its row.

    Position = the true (x, y, z); the unit quaternion turns the body's
    thrust axis into eq (4)'s ``(ux, uy, cos phi cos theta)``.
    """
    assert (position.x, position.y, position.z) == (row["x"], row["y"], row["z"])
    w, x, y, z = q.w, q.x, q.y, q.z
    phi, theta, psi = row["phi"], row["theta"], row["psi"]
    axis = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    ux = math.cos(phi) * math.sin(theta) * math.cos(psi) + math.sin(phi) * math.sin(psi)
    uy = math.cos(phi) * math.sin(theta) * math.sin(psi) - math.sin(phi) * math.cos(psi)
    want = (ux, uy, math.cos(phi) * math.cos(theta))
    assert all(abs(a - b) < 1e-9 for a, b in zip(axis, want)), (axis, want)
    assert abs(w * w + x * x + y * y + z * z - 1) < 1e-12


def check(topic: str, msg: Any, row: dict[str, float], log_time: int) -> None:
    """One decoded message against the row of its tick."""
    if topic == "/pose":
        assert msg.frame_id == "world"
        assert stamp_ns(msg.timestamp) == log_time
        check_pose(msg.pose.position, msg.pose.orientation, row)
    elif topic == "/tf":
        assert (msg.parent_frame_id, msg.child_frame_id) == ("world", "body")
        assert stamp_ns(msg.timestamp) == log_time
        check_pose(msg.translation, msg.rotation, row)
    elif topic == "/reference_pose":
        p, q = msg.pose.position, msg.pose.orientation
        assert (p.x, p.y, p.z) == (row["x_ref"], row["y_ref"], row["z_ref"])
        assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    else:
        assert msg.tick == int(row["tick"])
        for name, column in COLUMNS[topic].items():
            assert getattr(msg, name) == row[column], (topic, name, int(row["tick"]))


def test_every_message_decodes_and_equals_the_trajectory(flight: Path) -> None:
    table = rows(flight)
    assert len(table) == TICKS
    tick_at = {round(r["t"] * 1e9): k for k, r in table.items()}
    counts: dict[str, int] = {}
    lines = []
    with open(flight / "flight.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        assert summary.statistics is not None
        assert summary.statistics.chunk_count >= 1
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert schema is not None
            assert (schema.encoding, channel.message_encoding) == ("protobuf", "protobuf")
            assert message.publish_time == message.log_time
            if channel.topic == "/trajectory":
                assert message.log_time == 0
                lines.append(decoded)
                continue
            assert schema.name == SCHEMAS[channel.topic], channel.topic
            tick = tick_at[message.log_time]
            if channel.topic in SCENE:
                assert tick % SCENE_EVERY == 0, (channel.topic, tick)
            check(channel.topic, decoded, table[tick], message.log_time)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts == {t: TICKS // SCENE_EVERY if t in SCENE else TICKS for t in SCHEMAS}
    # The reference path: one LINE_STRIP from the reference at t = 0.
    assert len(lines) == 1
    (entity,) = lines[0].entities
    (line,) = entity.lines
    first, start = line.points[0], table[0]
    assert (first.x, first.y, first.z) == (start["x_ref"], start["y_ref"], start["z_ref"])
    assert len(line.points) > 2


def test_the_log_is_within_the_size_target(flight: Path) -> None:
    size = (flight / "flight.mcap").stat().st_size
    assert size / TICKS <= MAX_BYTES_PER_TICK, f"{size / TICKS:.0f} bytes per tick"
