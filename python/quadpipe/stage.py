"""The stage protocol for a controller written in Python.

This is the Python twin of ``wire/src/stage.rs`` (``stage::serve`` with the
``Controller`` role): the orchestrator starts the program as

    PROGRAM --run-id <16 hex digits> --wait block|spin|yield|hybrid[:us]
            [--core N] [--no-notify] [--rt-priority P] [--mlock] [--protocol V]

with the controller's job (JSON) on standard input. The program opens its
ports on the run's services (publisher of ``command`` first, then the
subscriber of ``estimate``; a stand-by controller subscribes to ``command``
before both), answers every estimate routed to its slot with one command of
the same tick, forwards STOP and ERROR, and exits when the route moves away
from it (hot swap), when the orchestrator goes away (parent-death signal and
a check of the parent every 100 ms) or on SIGTERM/SIGINT.

The user writes a :class:`Controller` subclass with one method, ``step``,
and calls :func:`run`; see ``python/examples/pd.py``.
"""

import ctypes
import gc
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from . import model, reference, wire

#: How often a waiting stage checks that the orchestrator is alive [s].
PARENT_CHECK_S = 0.1
#: Queue depth of a stand-by controller's subscriptions [samples] (Rust: WATCHER_BUFFER).
WATCHER_BUFFER = 1024

_CLOCK = time.CLOCK_MONOTONIC


def monotonic_ns():
    """CLOCK_MONOTONIC [ns], the clock of every ``Header`` stamp."""
    return time.clock_gettime_ns(_CLOCK)


class StageExit(Exception):
    """Ends the stage with ``code`` after printing ``message`` (if any)."""

    def __init__(self, code, message=""):
        super().__init__(message)
        self.code = code
        self.message = message


# --------------------------------------------------------------------------
# What the user sees.


@dataclass
class Estimate:
    """The estimator's output for tick ``tick`` (numpy arrays of 3, SI units)."""

    tick: int
    t_s: float  # simulated time of the tick, tick * dt [s]
    angles: np.ndarray  # phi, theta, psi [rad]
    rates: np.ndarray  # body rates [rad/s]
    angle_dot: np.ndarray  # observer's angle derivative [rad/s]
    accel_corr: np.ndarray  # SMO disturbance correction [rad/s^2] (eq 8)
    pos: np.ndarray  # [m]
    vel: np.ndarray  # [m/s]


@dataclass
class Command:
    """A controller's answer: ``u`` = (u1, u2, u3, u4) [N], eq (2) inputs.

    ``sliding`` (6 sliding variables) and ``angle_ref`` (desired phi, theta,
    psi [rad]) are recorded in ``trajectory.csv`` when given."""

    u: np.ndarray
    sliding: Optional[np.ndarray] = None
    angle_ref: Optional[np.ndarray] = None


@dataclass
class Job:
    """The controller's job as the orchestrator hands it over (JSON on stdin)."""

    raw: dict
    dt_s: float
    params: dict
    control: dict
    reference: dict
    slot: int
    takeover_tick: Optional[int]
    resume: Optional[dict]

    @classmethod
    def from_json(cls, doc):
        try:
            return cls(
                raw=doc,
                dt_s=float(doc["dt_s"]),
                params=doc["params"],
                control=doc.get("control", {}),
                reference=doc["reference"],
                slot=int(doc.get("slot") or 0),
                takeover_tick=doc.get("takeover_tick"),
                resume=doc.get("resume"),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise StageExit(1, f"error: job: missing or bad field {e}") from e


class Controller:
    """Base class of a Python controller. Implement :meth:`step`.

    ``self.job`` is the :class:`Job`, ``self.params`` the quadrotor's
    parameters (``mass_kg``, ``arm_m``, ``ix_kgm2``, ... as in the job) and
    ``self.dt_s`` the control period [s]."""

    def __init__(self, job):
        self.job = job
        self.params = job.params
        self.dt_s = job.dt_s

    def step(self, est, ref):
        """One control tick: ``est`` an :class:`Estimate`, ``ref`` a
        :class:`quadpipe.reference.Reference` at the tick's time. Return a
        :class:`Command` (or just the four inputs ``u``)."""
        raise NotImplementedError

    def take_over(self, last_command):
        """Hot swap: called once before the first routed tick of a stand-by
        controller, with the last :class:`~quadpipe.wire.CommandMsg` of the
        controller it replaces (``None`` if it saw none)."""

    def resume(self, state):
        """Restart: the state the previous process of this slot published
        last (``prev_u``, ``prev_omega``, ``vel_int``, ``rate_int``)."""


# --------------------------------------------------------------------------
# The process shell.


@dataclass
class Args:
    run_id: int
    wait: str = "block"
    spin_s: float = 0.0
    core: Optional[int] = None
    notify: bool = True
    rt_priority: Optional[int] = None
    mlock: bool = False


def parse_args(argv):
    """Parse the stage arguments (without the program name)."""
    a = Args(run_id=-1)
    it = iter(argv)
    for arg in it:
        try:
            if arg == "--run-id":
                a.run_id = int(next(it), 16)
            elif arg == "--wait":
                a.wait, a.spin_s = _wait(next(it))
            elif arg == "--core":
                a.core = int(next(it))
            elif arg == "--no-notify":
                a.notify = False
            elif arg == "--rt-priority":
                a.rt_priority = int(next(it))
            elif arg == "--mlock":
                a.mlock = True
            elif arg == "--protocol":
                theirs = int(next(it))
                if theirs != wire.PROTOCOL_VERSION:
                    raise StageExit(
                        wire.PROTOCOL_EXIT_BASE + wire.PROTOCOL_VERSION,
                        f"error: the orchestrator speaks protocol v{theirs}, this stage "
                        f"(quadpipe Python SDK) v{wire.PROTOCOL_VERSION}",
                    )
            else:
                raise StageExit(2, f"error: unknown argument `{arg}`")
        except StopIteration:
            raise StageExit(2, f"error: {arg} needs a value") from None
        except ValueError as e:
            raise StageExit(2, f"error: {arg}: {e}") from None
    if a.run_id < 0:
        raise StageExit(2, "error: --run-id is required")
    return a


def _wait(text):
    if text in ("block", "spin", "yield"):
        return text, 0.0
    if text.startswith("hybrid"):
        us = float(text.split(":", 1)[1]) if ":" in text else 50.0
        return "hybrid", us * 1e-6
    raise ValueError(f"unknown wait strategy `{text}`")


def _libc():
    return ctypes.CDLL(None, use_errno=True)


def _watch_parent():
    """SIGTERM when the parent dies (prctl PR_SET_PDEATHSIG); the parent's pid."""
    _libc().prctl(1, signal.SIGTERM, 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    return os.getppid()


def _take_privileges(args):
    if args.core is not None:
        os.sched_setaffinity(0, {args.core})
    if args.rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.rt_priority))
        except OSError:
            pass  # the orchestrator reads back what each process got
    if args.mlock:
        _libc().mlockall(3)  # MCL_CURRENT | MCL_FUTURE; refused silently like the Rust stages


class _Terminated(Exception):
    pass


# --------------------------------------------------------------------------
# Ports.


class _Ports:
    """The controller's ports, opened in the order the orchestrator's
    connection check relies on. The services exist already: the orchestrator
    creates them with the run's limits, so they are only opened here."""

    def __init__(self, iox, node, args, standby):
        self.iox = iox
        self.args = args
        run = args.run_id
        est_name = wire.service_name(run, wire.EstimateMsg.TOPIC)
        cmd_name = wire.service_name(run, wire.CommandMsg.TOPIC)
        self.cmd_service = self._pubsub(node, cmd_name, wire.CommandMsg)
        self.watch = None
        if standby:
            self.watch = self.cmd_service.subscriber_builder().buffer_size(WATCHER_BUFFER).create()
        self.publisher = self.cmd_service.publisher_builder().max_loaned_samples(1).create()
        self.notifier = self._event(node, cmd_name).notifier_builder().create()
        self.est_service = self._pubsub(node, est_name, wire.EstimateMsg)
        depth = WATCHER_BUFFER if standby else None
        builder = self.est_service.subscriber_builder()
        if depth:
            builder = builder.buffer_size(depth)
        self.subscriber = builder.create()
        self.listener = self._event(node, est_name).listener_builder().create()

    def _pubsub(self, node, name, cls):
        iox = self.iox
        try:
            return node.service_builder(iox.ServiceName.new(name)).publish_subscribe(cls).open()
        except Exception as e:
            raise StageExit(1, f"error: open service '{name}' ({cls.type_name()}): {e!r}") from e

    def _event(self, node, name):
        iox = self.iox
        try:
            return node.service_builder(iox.ServiceName.new(name + "/wake")).event().open()
        except Exception as e:
            raise StageExit(1, f"error: open event '{name}/wake': {e!r}") from e

    def close(self):
        for port in ("subscriber", "listener", "publisher", "notifier", "watch"):
            p = getattr(self, port, None)
            if p is not None:
                p.delete()
        self.est_service = self.cmd_service = None


class _Stage:
    """Receiving with the run's wait strategy, watching the parent and signals."""

    def __init__(self, iox, args):
        self.iox = iox
        self.args = args
        self.parent = _watch_parent()
        self.terminated = False
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)
        _take_privileges(args)
        iox.set_log_level_from_env_or(iox.LogLevel.Error)
        name = iox.NodeName.new(wire.node_name(args.run_id, "controller-py"))
        self.node = (
            iox.NodeBuilder.new()
            .name(name)
            .signal_handling_mode(iox.SignalHandlingMode.Disabled)
            .create(iox.ServiceType.Ipc)
        )

    def _on_signal(self, signum, _frame):
        self.terminated = True

    def orphaned(self):
        return os.getppid() != self.parent

    def recv(self, ports):
        """The next estimate (a copy), waiting per the run's strategy and
        checking the parent every :data:`PARENT_CHECK_S`."""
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

    def cleanup_dead_nodes(self):
        try:
            self.node.try_cleanup_dead_nodes()
        except Exception:  # noqa: BLE001 - best effort, as in the Rust stages
            pass


# --------------------------------------------------------------------------
# The protocol loop.


def _estimate(msg):
    h = msg.header
    view = np.ctypeslib.as_array
    return Estimate(
        tick=h.tick,
        t_s=h.sim_time_s,
        angles=view(msg.angles).copy(),
        rates=view(msg.rates).copy(),
        angle_dot=view(msg.angle_dot).copy(),
        accel_corr=view(msg.accel_corr).copy(),
        pos=view(msg.pos).copy(),
        vel=view(msg.vel).copy(),
    )


def _answering(up):
    out = wire.CommandMsg()
    out.header.protocol = wire.PROTOCOL_VERSION
    out.header.stage = wire.CONTROLLER
    out.header.run_id = up.run_id
    out.header.tick = up.tick
    out.header.sim_time_s = up.sim_time_s
    out.header.route = up.route
    return out


def _fill(out, cmd, params):
    if not isinstance(cmd, Command):
        cmd = Command(u=np.asarray(cmd, dtype=float))
    u = [float(x) for x in cmd.u]
    if len(u) != 4:
        raise ValueError(f"a command has 4 inputs u1..u4, got {len(u)}")
    out.u[:] = u
    if cmd.sliding is not None:
        out.sliding[:] = [float(x) for x in cmd.sliding]
    if cmd.angle_ref is not None:
        out.angle_ref[:] = [float(x) for x in cmd.angle_ref]
    # The controller state every law hands over (Rust: controller::job::state_to_wire):
    # the command just given and its residual rotor speed (eq 2).
    out.state[0:4] = u
    out.state[4] = model.residual_omega(u, params)


class _Loop:
    def __init__(self, stage, ports, controller, job):
        self.stage = stage
        self.ports = ports
        self.controller = controller
        self.job = job
        self.trajectory = reference.Trajectory(job.reference)
        self.active = job.takeover_tick is None
        self.last_seen = None

    def send(self, out):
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

    def drain_watch(self):
        if self.ports.watch is None:
            return
        while True:
            s = self.ports.watch.receive()
            if s is None:
                return
            self.last_seen = wire.CommandMsg.from_buffer_copy(s.payload().contents)
            s.delete()

    def run(self):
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

    def answer(self, msg, out):
        up = msg.header
        if up.protocol != wire.PROTOCOL_VERSION or up.run_id != self.stage.args.run_id:
            self.fail(out, wire.ERROR_MALFORMED, f"estimate of tick {up.tick} is not of this run")
        est = _estimate(msg)
        if not all(math.isfinite(x) for a in (est.angles, est.rates, est.pos, est.vel) for x in a):
            self.fail(out, wire.ERROR_MALFORMED, f"estimate of tick {up.tick} has non-finite values")
        try:
            if not self.active:
                self.controller.take_over(self.last_seen)
                self.active = True
            cmd = self.controller.step(est, self.trajectory.eval(est.t_s))
            _fill(out, cmd, self.job.params)
        except StageExit:
            raise
        except Exception as e:
            self.fail(out, wire.ERROR_INTERNAL, f"step at tick {up.tick} raised {e!r}")
        if not all(math.isfinite(x) for x in out.u):
            self.fail(out, wire.ERROR_INTERNAL, f"command of tick {up.tick} is not finite: {list(out.u)}")

    def fail(self, out, code, what):
        out.header.set_error(wire.CONTROLLER, code)
        try:
            self.send(out)
        finally:
            raise StageExit(1, f"error: {what}")


def run(controller_class, argv=None):
    """Run ``controller_class`` (a :class:`Controller` subclass, called with
    the :class:`Job`) as the pipeline's controller process; exits the
    program with the stage's exit code."""
    sys.exit(serve(controller_class, sys.argv[1:] if argv is None else argv))


def serve(controller_class, argv):
    """:func:`run` without the exit: returns the exit code."""
    import iceoryx2 as iox  # the import is slow: after the arguments are checked

    stage = ports = None
    name = os.path.basename(sys.argv[0]) or "python-controller"
    try:
        args = parse_args(argv)
        stage = _Stage(iox, args)
        job = Job.from_json(json.load(sys.stdin))
        controller = controller_class(job)
        if job.resume:
            controller.resume(job.resume)
        ports = _Ports(iox, stage.node, args, standby=job.takeover_tick is not None)
        return _Loop(stage, ports, controller, job).run()
    except _Terminated:
        return 0 if stage is not None and stage.orphaned() else 1
    except StageExit as e:
        if e.message:
            print(f"{name}: {e.message}", file=sys.stderr)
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
