"""The stage arguments the orchestrator appends to a controller's command.

The orchestrator starts ``--controller-cmd "python3 mine.py --kp 30"`` as

    python3 mine.py --kp 30 --run-id <16 hex digits> --wait block|spin|yield|hybrid[:us]
                    [--core N] [--no-notify] [--rt-priority P] [--mlock] [--event socket]
                    [--protocol V]

The SDK takes its own options (:data:`WITH_VALUE` and :data:`FLAGS`, with
the value that follows an option of :data:`WITH_VALUE`) and leaves every
other argument, in order, to the user's program: ``["--kp", "30"]`` above,
found in :attr:`quadpipe.Controller.args` and, once :func:`quadpipe.run` has
started, in ``sys.argv[1:]``. The SDK's option names are therefore reserved.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass

from . import wire
from .errors import StageExit

#: The SDK's options that take a value (the next argument).
WITH_VALUE = ("--run-id", "--wait", "--core", "--rt-priority", "--event", "--protocol")
#: The SDK's options without a value.
FLAGS = ("--no-notify", "--mlock")
#: Spin time of ``--wait hybrid`` without ``:us`` [us] (Rust: the same default).
HYBRID_DEFAULT_US = 50.0


@dataclass
class StageArgs:
    """The stage arguments, parsed (Rust: ``quad_wire::stage::StageArgs``)."""

    run_id: int
    wait: str = "block"  # block, spin, yield or hybrid
    spin_s: float = 0.0  # hybrid: spin this long before blocking [s]
    core: int | None = None  # pin the process to this CPU
    notify: bool = True  # wake the next stage with an event after each sample
    rt_priority: int | None = None  # SCHED_FIFO priority, if granted
    mlock: bool = False  # lock the process's memory


def split_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``argv`` (without the program name) into the SDK's arguments and the user's.

    An SDK option of :data:`WITH_VALUE` takes the argument after it (when
    there is one); nothing is validated here.
    """
    ours: list[str] = []
    theirs: list[str] = []
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg in WITH_VALUE:
            ours.extend(argv[i : i + 2])
            i += 2
        elif arg in FLAGS:
            ours.append(arg)
            i += 1
        else:
            theirs.append(arg)
            i += 1
    return ours, theirs


def user_args(argv: Sequence[str] | None = None) -> list[str]:
    """The user's arguments: ``argv`` (default ``sys.argv[1:]``) without the SDK's.

    Use it to parse your own options at module level, before :func:`quadpipe.run`::

        opts = argparse.ArgumentParser().parse_args(quadpipe.user_args())
    """
    return split_args(sys.argv[1:] if argv is None else argv)[1]


def parse_args(argv: Sequence[str]) -> tuple[StageArgs, list[str]]:
    """Parse the stage arguments out of ``argv`` (without the program name).

    Returns the parsed SDK arguments and the user's arguments (in order).
    Raises :class:`StageExit` with code 2 for a bad or missing value or a
    missing ``--run-id``, and with ``wire.PROTOCOL_EXIT_BASE + PROTOCOL_VERSION``
    when the orchestrator speaks another protocol version.
    """
    ours, theirs = split_args(argv)
    a = StageArgs(run_id=-1)
    it = iter(ours)
    for arg in it:
        try:
            if arg in FLAGS:
                a.notify = a.notify and arg != "--no-notify"
                a.mlock = a.mlock or arg == "--mlock"
            else:
                _take_value(a, arg, next(it))
        except StopIteration:
            raise StageExit(2, f"error: {arg} needs a value") from None
        except ValueError as e:
            raise StageExit(2, f"error: {arg}: {e}") from None
    if a.run_id < 0:
        raise StageExit(2, "error: --run-id is required")
    return a, theirs


def _take_value(a: StageArgs, arg: str, value: str) -> None:
    """Set the field of option ``arg`` (one of :data:`WITH_VALUE`) from ``value``."""
    if arg == "--run-id":
        a.run_id = int(value, 16)
    elif arg == "--wait":
        a.wait, a.spin_s = parse_wait(value)
    elif arg == "--core":
        a.core = int(value)
    elif arg == "--rt-priority":
        a.rt_priority = int(value)
    elif arg == "--event" and value != "socket":
        # iceoryx2's Python bindings speak only the default service type (a
        # socket wakes a listener); the orchestrator passes `--event futex`
        # only when told to (`pipeline.event = "futex"`), never for `auto`.
        raise ValueError(
            f"`{value}`: the Python SDK speaks only the socket event (set pipeline.event = auto or socket)"
        )
    elif arg == "--protocol":
        theirs = int(value)
        if theirs != wire.PROTOCOL_VERSION:
            raise StageExit(
                wire.PROTOCOL_EXIT_BASE + wire.PROTOCOL_VERSION,
                f"error: the orchestrator speaks protocol v{theirs}, this stage "
                f"(quadpipe Python SDK) v{wire.PROTOCOL_VERSION}",
            )


def parse_wait(text: str) -> tuple[str, float]:
    """``--wait``'s value as (strategy, spin time [s]); raises ``ValueError`` if unknown."""
    if text in ("block", "spin", "yield"):
        return text, 0.0
    if text == "hybrid":
        return "hybrid", HYBRID_DEFAULT_US * 1e-6
    if text.startswith("hybrid:"):
        us = int(text.removeprefix("hybrid:"))  # whole microseconds, as the Rust side
        if us < 0:
            raise ValueError(f"negative spin time in `{text}`")
        return "hybrid", us * 1e-6
    raise ValueError(f"unknown wait strategy `{text}`")
