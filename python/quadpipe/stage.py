"""The stage protocol for a controller written in Python.

This is the Python twin of ``wire/src/stage/`` (``stage::serve`` with the
``Controller`` role): the orchestrator starts the program as

    PROGRAM [USER ARGS] --run-id <16 hex digits> --wait block|spin|yield|hybrid[:us]
            [--core N] [--no-notify] [--rt-priority P] [--mlock] [--event socket] [--protocol V]

with the controller's job (JSON) on standard input. The SDK takes its own
arguments and leaves the user's (:mod:`quadpipe.args`). The program opens
its ports on the run's services (publisher of ``command`` first, then the
subscriber of ``estimate``; a stand-by controller subscribes to ``command``
before both), answers every estimate routed to its slot with one command of
the same tick, forwards STOP and ERROR, and exits when the route moves away
from it (hot swap), when the orchestrator goes away (parent-death signal and
a check of the parent every 100 ms) or on SIGTERM/SIGINT.

The user writes a :class:`~quadpipe.Controller` subclass with one method,
``step``, and calls :func:`run`; see ``python/examples/pd.py``.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import io
import json
import os
import signal
import sys
import time
import traceback
from collections.abc import Sequence
from types import FrameType
from typing import Any, Callable, NoReturn

from . import wire
from .args import StageArgs, parse_args, user_args
from .controller import Controller, Job, Stepper, estimate_from_msg, fill, raised
from .errors import JobError, StageExit, StepFailure

#: How often a waiting stage checks that the orchestrator is alive [s].
PARENT_CHECK_S = 0.1
#: Queue depth of a stand-by controller's subscriptions [samples] (Rust: WATCHER_BUFFER).
WATCHER_BUFFER = 1024

#: What :func:`run` is given: a :class:`Controller` subclass, or any callable
#: that makes a controller from the :class:`Job`.
ControllerFactory = Callable[[Job], Controller]

_CLOCK = time.CLOCK_MONOTONIC


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC [ns], the clock of every ``Header`` stamp."""
    return time.clock_gettime_ns(_CLOCK)


# --------------------------------------------------------------------------
# The process shell.


def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(None, use_errno=True)


def _watch_parent() -> int:
    """SIGTERM when the parent dies (prctl PR_SET_PDEATHSIG); the parent's pid."""
    _libc().prctl(1, signal.SIGTERM, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    return os.getppid()


def _take_privileges(args: StageArgs) -> None:
    if args.core is not None:
        os.sched_setaffinity(0, {args.core})
    if args.rt_priority is not None:
        # Refused without privileges: the orchestrator reads back what each process got.
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
    if args.mlock:
        _libc().mlockall(3)  # MCL_CURRENT | MCL_FUTURE; refused silently like the Rust stages


def line_buffered_stdout() -> None:
    """Make ``print()`` reach the orchestrator line by line while the run flies."""
    if isinstance(sys.stdout, io.TextIOWrapper):
        sys.stdout.reconfigure(line_buffering=True)


class _Terminated(Exception):
    pass


# --------------------------------------------------------------------------
# Ports.


class _Ports:
    """The controller's ports, opened in the order the orchestrator's connection check relies on.

    The services exist already: the orchestrator creates them with the run's
    limits, so they are only opened here.
    """

    def __init__(self, iox: Any, node: Any, args: StageArgs, standby: bool) -> None:
        self.iox = iox
        self.args = args
        run = args.run_id
        est_name = wire.service_name(run, wire.EstimateMsg.TOPIC)
        cmd_name = wire.service_name(run, wire.CommandMsg.TOPIC)
        self.cmd_service: Any = self._pubsub(node, cmd_name, wire.CommandMsg)
        self.watch: Any = None
        if standby:
            self.watch = self.cmd_service.subscriber_builder().buffer_size(WATCHER_BUFFER).create()
        self.publisher: Any = self.cmd_service.publisher_builder().max_loaned_samples(1).create()
        self.notifier: Any = self._event(node, cmd_name).notifier_builder().create()
        self.est_service: Any = self._pubsub(node, est_name, wire.EstimateMsg)
        depth = WATCHER_BUFFER if standby else None
        builder = self.est_service.subscriber_builder()
        if depth:
            builder = builder.buffer_size(depth)
        self.subscriber: Any = builder.create()
        self.listener: Any = self._event(node, est_name).listener_builder().create()

    def _pubsub(self, node: Any, name: str, cls: type[wire.Mirror]) -> Any:
        iox = self.iox
        try:
            return node.service_builder(iox.ServiceName.new(name)).publish_subscribe(cls).open()
        except Exception as e:
            raise StageExit(1, f"error: open service '{name}' ({cls.type_name()}): {e!r}") from e

    def _event(self, node: Any, name: str) -> Any:
        iox = self.iox
        try:
            return node.service_builder(iox.ServiceName.new(name + "/wake")).event().open()
        except Exception as e:
            raise StageExit(1, f"error: open event '{name}/wake': {e!r}") from e

    def close(self) -> None:
        for port in ("subscriber", "listener", "publisher", "notifier", "watch"):
            p = getattr(self, port, None)
            if p is not None:
                p.delete()
        self.est_service = self.cmd_service = None


class _Stage:
    """Receiving with the run's wait strategy, watching the parent and signals."""

    def __init__(self, iox: Any, args: StageArgs) -> None:
        self.iox = iox
        self.args = args
        self.parent = _watch_parent()
        self.terminated = False
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)
        _take_privileges(args)
        iox.set_log_level_from_env_or(iox.LogLevel.Error)
        name = iox.NodeName.new(wire.node_name(args.run_id, "controller-py"))
        self.node: Any = (
            iox.NodeBuilder.new()
            .name(name)
            .signal_handling_mode(iox.SignalHandlingMode.Disabled)
            .create(iox.ServiceType.Ipc)
        )

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        self.terminated = True

    def orphaned(self) -> bool:
        return os.getppid() != self.parent

    def recv(self, ports: _Ports) -> wire.EstimateMsg:
        """The next estimate (a copy).

        Waits per the run's strategy and checks the parent every :data:`PARENT_CHECK_S`.
        """
        args = self.args
        check_at = time.monotonic() + PARENT_CHECK_S
        spin_until = time.monotonic() + args.spin_s
        block_slice = self.iox.Duration.from_millis(10)
        while True:
            sample = ports.subscriber.receive()
            if sample is not None:
                msg = wire.EstimateMsg.from_buffer_copy(sample.payload().contents)
                sample.delete()
                return msg
            if self.terminated:
                raise _Terminated()
            now = time.monotonic()
            if now >= check_at:
                if self.orphaned():
                    raise _Terminated()
                check_at = now + PARENT_CHECK_S
            if args.wait == "block" or (args.wait == "hybrid" and now >= spin_until):
                ports.listener.timed_wait(block_slice)
            else:
                os.sched_yield()

    def cleanup_dead_nodes(self) -> None:
        with contextlib.suppress(Exception):
            self.node.try_cleanup_dead_nodes()


# --------------------------------------------------------------------------
# The protocol loop.


def _answering(up: wire.Header) -> wire.CommandMsg:
    out = wire.CommandMsg()
    out.header.protocol = wire.PROTOCOL_VERSION
    out.header.stage = wire.CONTROLLER
    out.header.run_id = up.run_id
    out.header.tick = up.tick
    out.header.sim_time_s = up.sim_time_s
    out.header.route = up.route
    return out


def _say(name: str, message: str, detail: str = "") -> None:
    """Print a failure on stderr, traceback first, before the orchestrator hears of it."""
    if detail:
        sys.stderr.write(detail if detail.endswith("\n") else detail + "\n")
    sys.stderr.write(f"{name}: {message}\n")
    sys.stderr.flush()


class _Loop:
    def __init__(self, stage: _Stage, ports: _Ports, controller: Controller, job: Job, name: str) -> None:
        self.stage = stage
        self.ports = ports
        self.job = job
        self.name = name
        self.stepper = Stepper(controller, job)
        self.active = job.takeover_tick is None
        self.last_seen: wire.CommandMsg | None = None

    def send(self, out: wire.CommandMsg) -> None:
        h = out.header
        h.publish_ns = monotonic_ns()
        sample = self.ports.publisher.loan_uninit().write_payload(out)
        delivered = sample.send()
        if self.stage.args.notify:
            self.ports.notifier.notify()
        subscribers = self.ports.cmd_service.dynamic_config.number_of_subscribers
        if delivered < subscribers:
            # A subscriber that did not get it: the stale port of a dead process?
            self.stage.cleanup_dead_nodes()
            subscribers = self.ports.cmd_service.dynamic_config.number_of_subscribers
            if delivered < subscribers:
                raise StageExit(
                    1,
                    f"error: overflow on service '{wire.service_name(h.run_id, 'command')}': "
                    f"delivered to {delivered} of {subscribers} subscribers",
                )

    def drain_watch(self) -> None:
        if self.ports.watch is None:
            return
        while True:
            s = self.ports.watch.receive()
            if s is None:
                return
            self.last_seen = wire.CommandMsg.from_buffer_copy(s.payload().contents)
            s.delete()

    def run(self) -> int:
        slot = self.job.slot
        while True:
            msg = self.stage.recv(self.ports)
            recv_ns = monotonic_ns()
            up = msg.header
            self.drain_watch()
            stopping = up.flags & (wire.FLAG_STOP | wire.FLAG_ERROR)
            if up.route != slot:
                if self.active or stopping:
                    return 0  # swapped out, or the run ends
                continue
            self.active = True
            out = _answering(up)
            out.header.recv_ns = recv_ns
            if stopping:
                out.header.flags = up.flags
                out.header.origin = up.origin
                self.send(out)
                return 1 if up.flags & wire.FLAG_ERROR else 0
            self.answer(msg, out)
            out.header.compute_ns = monotonic_ns() - recv_ns
            self.send(out)

    def answer(self, msg: wire.EstimateMsg, out: wire.CommandMsg) -> None:
        up = msg.header
        try:
            if up.protocol != wire.PROTOCOL_VERSION or up.run_id != self.stage.args.run_id:
                raise StepFailure(wire.ERROR_MALFORMED, f"estimate of tick {up.tick} is not of this run")
            cmd = self.stepper.answer(estimate_from_msg(msg), self.last_seen)
        except StepFailure as f:
            self.fail(out, f)
        fill(out, cmd, self.job.params)

    def fail(self, out: wire.CommandMsg, f: StepFailure) -> NoReturn:
        _say(self.name, f"error: {f.what}", f.detail)
        out.header.set_error(wire.CONTROLLER, f.code)
        try:
            self.send(out)
        finally:
            raise StageExit(1)


def _start(controller_class: ControllerFactory, job: Job) -> Controller:
    """The controller made and resumed; its exception ends the stage with its traceback."""
    method = "__init__"
    try:
        controller = controller_class(job)
        if job.resume:
            method = "resume"
            controller.resume(job.resume)
    except StageExit:
        raise
    except Exception as e:
        sys.stderr.write(traceback.format_exc())
        raise StageExit(1, f"error: {raised(e, method)}") from e
    return controller


def run(controller_class: ControllerFactory, argv: Sequence[str] | None = None) -> NoReturn:
    """Run ``controller_class`` as the pipeline's controller process and exit with the stage's code.

    ``controller_class`` is a :class:`Controller` subclass (called with the
    :class:`Job`). ``argv`` defaults to ``sys.argv[1:]``; the SDK's stage
    arguments are taken out of ``sys.argv`` (the user's remain, see
    :mod:`quadpipe.args`), and standard output is made line-buffered.
    """
    if argv is None:
        argv = sys.argv[1:]
        sys.argv[1:] = user_args(argv)
    sys.exit(serve(controller_class, argv))


def serve(controller_class: ControllerFactory, argv: Sequence[str]) -> int:
    """:func:`run` without the exit: returns the exit code."""
    # The import is slow: after the arguments are checked. The bindings ship no types.
    import iceoryx2 as iox  # type: ignore[import-untyped]

    line_buffered_stdout()
    stage: _Stage | None = None
    ports: _Ports | None = None
    name = os.path.basename(sys.argv[0]) or "python-controller"
    try:
        args, mine = parse_args(argv)
        stage = _Stage(iox, args)
        try:
            job = Job.from_json(json.load(sys.stdin), mine)
        except (JobError, ValueError) as e:
            raise StageExit(1, f"error: job: {e}") from e
        controller = _start(controller_class, job)
        ports = _Ports(iox, stage.node, args, standby=job.takeover_tick is not None)
        return _Loop(stage, ports, controller, job, name).run()
    except _Terminated:
        return 0 if stage is not None and stage.orphaned() else 1
    except StageExit as e:
        if e.message:
            _say(name, e.message)
        return e.code
    finally:
        if ports is not None:
            ports.close()
        if stage is not None:
            if stage.orphaned():
                # The orchestrator is gone and cannot clean up; the last stage does.
                stage.cleanup_dead_nodes()
            # The node goes with its last reference (the bindings have no explicit release).
            stage.node = None
        ports = stage = None
        gc.collect()
