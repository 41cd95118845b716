"""The live views reached by a real client of the Foxglove protocol.

A ``websockets`` client speaking ``foxglove.sdk.v1`` subscribes to ``/pose``
of a ``sim --live 127.0.0.1:0 --live-wait`` flight (the flight's first tick
waits for the subscription, so the client sees it from the start), decodes
every message with the schema the server advertised, and compares each with
the row of its tick in ``trajectory.csv``; and the same of an observer,
``orchestrator live RUN_ID``, attached to a real-time ``launch``.

The flight is flown by the release build of the orchestrator
(``cargo build --release --workspace`` first; ``QUADPIPE_ORCHESTRATOR``
points at another binary).
"""

from __future__ import annotations

import base64
import csv
import json
import math
import re
import struct
import subprocess
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect
from websockets.typing import Subprotocol

TICKS = 3000
#: ``--live-rate`` 100 Hz over ``dt = 1 ms``: one tick in ten is served.
STRIDE = 10
DT_NS = 1_000_000
#: Log time of the last served tick [ns].
LAST_NS = (TICKS - STRIDE) * DT_NS
#: Guard against a hung server (not a time that is asserted) [s].
RECV_TIMEOUT_S = 60.0
#: Foxglove's binary opcodes (server to client).
MESSAGE_DATA, TIME = 1, 2


def decoder(channel: dict[str, Any]) -> Callable[[bytes], Any]:
    """The protobuf decoder of an advertised channel, built from its own schema (a FileDescriptorSet)."""
    assert (channel["encoding"], channel["schemaEncoding"]) == ("protobuf", "protobuf")
    schema = Schema(
        id=1, name=channel["schemaName"], encoding="protobuf", data=base64.b64decode(channel["schema"])
    )
    decode = DecoderFactory().decoder_for("protobuf", schema)
    assert decode is not None
    return decode


def watch(uri: str, last_ns: int | None = LAST_NS) -> tuple[list[tuple[int, Any]], list[int], dict[str, Any]]:
    """Subscribe to ``/pose`` at ``uri``; the decoded poses, the time messages, the advertised channel.

    Until the pose and the time message of ``last_ns`` are in, or (``None``) until the server closes.
    """
    poses: list[tuple[int, Any]] = []
    times: list[int] = []
    with connect(uri, subprotocols=[Subprotocol("foxglove.sdk.v1")], max_size=None) as ws:
        channels: dict[str, dict[str, Any]] = {}
        while "/pose" not in channels:
            text = ws.recv(timeout=RECV_TIMEOUT_S)
            if isinstance(text, str) and json.loads(text)["op"] == "advertise":
                channels.update({c["topic"]: c for c in json.loads(text)["channels"]})
        pose = channels["/pose"]
        decode = decoder(pose)
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": pose["id"]}]}))
        # Until the last served tick's pose and time message are both in (they come in either order).
        while last_ns is None or not poses or poses[-1][0] < last_ns or not times or times[-1] < last_ns:
            try:
                msg = ws.recv(timeout=RECV_TIMEOUT_S)
            except ConnectionClosed:
                break
            if isinstance(msg, str):
                continue
            if msg[0] == MESSAGE_DATA:
                sub, log_time = struct.unpack_from("<IQ", msg, 1)
                assert sub == 7
                poses.append((log_time, decode(msg[13:])))
            elif msg[0] == TIME:
                times.append(struct.unpack_from("<Q", msg, 1)[0])
    return poses, times, pose


def read_table(path: Path) -> dict[int, dict[str, float]]:
    """``trajectory.csv`` by tick."""
    with open(path, newline="") as f:
        return {int(r["tick"]): {k: float(v) for k, v in r.items()} for r in csv.DictReader(f)}


def first_match(stream: Iterable[str], pattern: str, lines: list[str]) -> re.Match[str]:
    """Read ``stream`` (collected in ``lines``) up to the first line matching ``pattern``."""
    for line in stream:
        lines.append(line)
        m = re.search(pattern, line)
        if m:
            return m
    raise AssertionError("".join(lines))


def test_an_observer_serves_a_running_launch_to_a_foxglove_client(orchestrator: Path) -> None:
    """``live RUN_ID`` attached to a real-time ``launch``: every pose it serves is its tick's row."""
    with tempfile.TemporaryDirectory(prefix="quadpipe-observe-") as d:
        args = ["launch", "--scenario", "B", "--seed", "7", "--duration", "4", "--rate", "500", "--out", d]
        run = subprocess.Popen(
            [str(orchestrator), *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        run_lines: list[str] = []
        obs_lines: list[str] = []
        try:
            assert run.stderr is not None
            run_id = first_match(run.stderr, r"run ([0-9a-f]{16}): stages connected", run_lines).group(1)
            obs = subprocess.Popen(
                [str(orchestrator), "live", run_id, "--addr", "127.0.0.1:0", "--idle", "2"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            try:
                assert obs.stderr is not None
                uri = first_match(obs.stderr, r"live view of run \S+ on (ws://\S+)", obs_lines).group(1)
                poses, times, channel = watch(uri, last_ns=None)
            finally:
                _, obs_rest = obs.communicate(timeout=RECV_TIMEOUT_S)
        finally:
            _, run_rest = run.communicate(timeout=RECV_TIMEOUT_S)
        assert run.returncode == 0, "".join(run_lines) + run_rest
        assert obs.returncode == 0, "".join(obs_lines) + obs_rest
        assert "samples seen" in obs_rest, obs_rest
        table = read_table(Path(d) / "trajectory.csv")
    assert channel["schemaName"] == "foxglove.PoseInFrame"
    tick_at = {round(r["t"] * 1e9): k for k, r in table.items()}
    assert len(poses) >= 100, len(poses)
    ticks = [tick_at[t] for t, _ in poses]
    assert all(k % STRIDE == 0 for k in ticks), ticks[:20]
    assert ticks == sorted(set(ticks)), "each served tick once, in order"
    for (log_time, msg), k in zip(poses, ticks):
        row, p = table[k], msg.pose.position
        assert int(msg.timestamp.seconds) * 10**9 + int(msg.timestamp.nanos) == log_time
        assert (p.x, p.y, p.z) == (row["x"], row["y"], row["z"]), k
    assert times == sorted(times)


def test_a_foxglove_client_sees_every_served_pose_equal_to_its_row(orchestrator: Path) -> None:
    with tempfile.TemporaryDirectory(prefix="quadpipe-live-") as d:
        args = ["sim", "--scenario", "A", "--seed", "7", "--duration", "3", "--out", d]
        live = ["--live", "127.0.0.1:0", "--live-wait"]
        proc = subprocess.Popen(
            [str(orchestrator), *args, *live], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        try:
            assert proc.stderr is not None
            lines = []
            for line in proc.stderr:
                lines.append(line)
                m = re.search(r"live view on (ws://\S+)", line)
                if m:
                    break
            assert m, "".join(lines)
            poses, times, channel = watch(m.group(1))
        finally:
            _, rest = proc.communicate(timeout=RECV_TIMEOUT_S)
        assert proc.returncode == 0, "".join(lines) + rest
        table = read_table(Path(d) / "trajectory.csv")
    assert channel["schemaName"] == "foxglove.PoseInFrame"
    assert len(table) == TICKS
    tick_at = {round(r["t"] * 1e9): k for k, r in table.items()}
    assert len(poses) >= 100, len(poses)
    ticks = [tick_at[t] for t, _ in poses]
    assert all(k % STRIDE == 0 for k in ticks), ticks[:20]
    assert ticks == sorted(set(ticks)), "each served tick once, in order"
    assert ticks[0] == 0, "--live-wait: the client sees the flight from its first tick"
    for (log_time, msg), k in zip(poses, ticks):
        row, p, q = table[k], msg.pose.position, msg.pose.orientation
        assert msg.frame_id == "world"
        assert int(msg.timestamp.seconds) * 10**9 + int(msg.timestamp.nanos) == log_time
        assert (p.x, p.y, p.z) == (row["x"], row["y"], row["z"]), k
        # The same quaternion as flight.mcap's (checked against eq (4) there): yaw and unit norm here.
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        assert abs(yaw - row["psi"]) < 1e-9, (k, yaw, row["psi"])
        assert abs(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z - 1) < 1e-12
    # The app's clock follows the simulated time: one time message per served tick, never going back.
    assert len(times) >= len(poses) - 1
    assert times == sorted(times)
    assert {t for t, _ in poses} <= set(times)
