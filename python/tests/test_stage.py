"""The process shell's promises that need no pipeline: sys.argv, stdout, the exit code."""

from __future__ import annotations

import subprocess
import sys

import pytest

from quadpipe import Controller, run


def test_run_leaves_only_the_users_arguments_in_sys_argv(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", ["mine.py", "--kp", "30", "--wait", "spin", "--no-notify"])
    with pytest.raises(SystemExit) as e:
        run(Controller)  # no --run-id: a usage error before any iceoryx2 state
    assert e.value.code == 2
    assert sys.argv == ["mine.py", "--kp", "30"]


def test_stdout_becomes_line_buffered_on_a_pipe() -> None:
    script = (
        "import sys\n"
        "from quadpipe.stage import line_buffered_stdout\n"
        "before = sys.stdout.line_buffering\n"
        "line_buffered_stdout()\n"
        "print(before, sys.stdout.line_buffering)\n"
    )
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, check=True)
    assert p.stdout.split() == ["False", "True"]
