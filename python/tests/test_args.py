"""Stage arguments: the SDK takes its own and leaves the user's."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from quadpipe import StageExit, user_args, wire
from quadpipe.args import parse_args
from quadpipe.stage import serve

STAGE = ["--run-id", "00000000000000ff", "--wait", "hybrid:20", "--protocol", str(wire.PROTOCOL_VERSION)]


def test_the_users_arguments_pass_through_in_order() -> None:
    args, mine = parse_args(["--kp", "30", "-v", "gains.toml", *STAGE, "--no-notify"])
    assert mine == ["--kp", "30", "-v", "gains.toml"]
    assert args.run_id == 0xFF
    assert args.wait == "hybrid"
    assert args.spin_s == pytest.approx(20e-6)
    assert args.notify is False
    assert user_args(["--kp", "30", *STAGE]) == ["--kp", "30"]


def test_every_stage_option_is_parsed() -> None:
    args, mine = parse_args([*STAGE, "--core", "1", "--rt-priority", "40", "--mlock", "--event", "socket"])
    assert mine == []
    assert (args.core, args.rt_priority, args.mlock, args.notify) == (1, 40, True, True)
    assert parse_args(["--run-id", "1", "--wait", "hybrid"])[0].spin_s == pytest.approx(50e-6)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--kp", "30"], "--run-id is required"),
        (["--run-id"], "--run-id needs a value"),
        (["--run-id", "xyz"], "--run-id: invalid literal"),
        (["--run-id", "1", "--wait", "sleepy"], "unknown wait strategy `sleepy`"),
        (["--run-id", "1", "--wait", "hybrid:x"], "--wait: invalid literal"),
        (["--run-id", "1", "--event", "futex"], "only the socket event"),
    ],
)
def test_bad_stage_arguments_are_usage_errors(argv: list[str], message: str) -> None:
    with pytest.raises(StageExit) as e:
        parse_args(argv)
    assert e.value.code == 2
    assert message in e.value.message


def test_another_protocol_exits_with_the_versioned_code() -> None:
    with pytest.raises(StageExit) as e:
        parse_args(["--run-id", "1", "--protocol", str(wire.PROTOCOL_VERSION + 1)])
    assert e.value.code == wire.PROTOCOL_EXIT_BASE + wire.PROTOCOL_VERSION
    assert f"protocol v{wire.PROTOCOL_VERSION + 1}" in e.value.message


def test_serve_reports_a_usage_error_on_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    from quadpipe import Controller

    assert serve(Controller, ["--kp", "30"]) == 2
    err = capsys.readouterr().err
    assert "error: --run-id is required" in err
    assert "unknown argument" not in err


def test_an_example_with_its_own_arguments_refuses_only_a_missing_run_id() -> None:
    # A real process: `run` parses sys.argv. Without --run-id it stops before any iceoryx2 state.
    pd = Path(__file__).resolve().parents[1] / "examples" / "pd.py"
    p = subprocess.run(
        [sys.executable, str(pd), "--kp", "30"], capture_output=True, text=True, timeout=60, check=False
    )
    assert p.returncode == 2, p.stderr
    assert "pd.py: error: --run-id is required" in p.stderr
