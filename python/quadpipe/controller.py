"""What a controller's author sees: :class:`Controller`, its inputs and its answer.

Units (docs/decisions.md §1, eq (2)-(5)): SI throughout. The four inputs
``u = (u1, u2, u3, u4)`` are forces [N]: ``u1``, ``u2`` the roll and pitch
torques divided by the arm length ``l`` (roll torque = ``l * u1``), ``u3``
the yaw torque divided by ``l`` (yaw torque = ``l * u3``, docs/decisions.md P5) and
``u4`` the total thrust. The plant applies ``phi'' = ... + (l/Ix) u1``,
``theta'' = ... + (l/Iy) u2``, ``psi'' = ... + (l/Iz) u3`` and
``z'' = -g + cos(phi) cos(theta) u4 / m``.
"""

from __future__ import annotations

import math
import numbers
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np
from numpy.typing import NDArray

from . import model, reference, wire
from .errors import CommandError, JobError, StepFailure
from .model import QuadParams

#: A numpy vector of float64, the type of every array the SDK hands over.
FloatArray = NDArray[np.float64]
#: What :meth:`Controller.step` may return besides a :class:`Command`: the four inputs,
#: a list, a tuple or a numpy array of numbers (a string is refused).
Inputs = Union[Sequence[float], FloatArray]


@dataclass
class Estimate:
    """The estimator's output for tick ``tick`` (numpy float64 arrays of 3, SI units).

    Angles are the Z-Y-X Euler angles ``(phi, theta, psi)`` of eq (3).
    """

    tick: int
    t_s: float  # simulated time of the tick, tick * dt [s]
    angles: FloatArray  # phi, theta, psi [rad]
    rates: FloatArray  # the observer's angle rates phidot, thetadot, psidot [rad/s]
    angle_dot: FloatArray  # observer's angle derivative, rate + z_a (eq 7) [rad/s]
    accel_corr: FloatArray  # SMO disturbance correction w + z_b (eq 8) [rad/s^2]
    pos: FloatArray  # X, Y, z [m]
    vel: FloatArray  # [m/s]


@dataclass
class Command:
    """A controller's answer: ``u = (u1, u2, u3, u4)`` [N], the eq (2) inputs.

    ``u1``, ``u2``, ``u3``: roll, pitch and yaw torques divided by the arm
    length ``l`` [N m / m = N] (docs/decisions.md P5); ``u4``: the total thrust [N].
    ``sliding`` (6 sliding variables, channels phi, theta, psi, z, x, y) and
    ``angle_ref`` (desired phi, theta, psi [rad]) are recorded in
    ``trajectory.csv`` when given (zeros otherwise).
    """

    u: Inputs
    sliding: Inputs | None = None
    angle_ref: Inputs | None = None


@dataclass
class Job:
    """The controller's job as the orchestrator hands it over (JSON on stdin).

    ``raw`` is the whole document; ``kind`` the law the run asked for
    (``"nsmc"``, ``"smc"`` or ``"pid"``); ``dt_s`` the control period [s];
    ``params`` the quadrotor (:class:`quadpipe.QuadParams`); ``control`` the
    gains of the built-in laws (``nsmc``, ``pid``, ``horizontal_loop``);
    ``reference`` the position reference (``kind`` ``hold``, ``min_jerk`` or
    ``step``, see :class:`quadpipe.Trajectory`); ``slot`` the hot-swap slot
    this process serves; ``takeover_tick`` the tick a stand-by controller
    takes over at (``None``: active from the start); ``resume`` the state to
    resume from after a restart; ``args`` the user's own command-line
    arguments (see :mod:`quadpipe.args`).
    """

    raw: dict[str, Any]
    kind: str
    dt_s: float
    params: QuadParams
    control: dict[str, Any]
    reference: dict[str, Any]
    slot: int
    takeover_tick: int | None
    resume: dict[str, Any] | None
    args: list[str] = field(default_factory=list)

    @classmethod
    def from_json(cls, doc: object, args: Sequence[str] = ()) -> Job:
        """The job from its JSON document; raises :class:`JobError` naming a missing or bad field.

        ``params`` must hold every field of :class:`QuadParams` and no other.
        """
        if not isinstance(doc, dict):
            raise JobError(f"the job is a JSON object, got {type(doc).__name__}")
        try:
            takeover = doc.get("takeover_tick")
            return cls(
                raw=doc,
                kind=str(doc.get("kind", "nsmc")),
                dt_s=float(doc["dt_s"]),
                params=_params(doc),
                control=_object(doc, "control", required=False),
                reference=_object(doc, "reference"),
                slot=int(doc.get("slot") or 0),
                takeover_tick=None if takeover is None else int(takeover),
                resume=doc.get("resume"),
                args=list(args),
            )
        except JobError:
            raise
        except KeyError as e:
            raise JobError(f"missing field {e}") from e
        except (TypeError, ValueError) as e:
            raise JobError(f"bad field: {e}") from e


def _params(doc: dict[str, Any]) -> QuadParams:
    params = _object(doc, "params")
    try:
        return QuadParams.from_json(params)
    except ValueError as e:
        raise JobError(f"`params`: {e}") from e


def _object(doc: dict[str, Any], key: str, required: bool = True) -> dict[str, Any]:
    value = doc[key] if required else doc.get(key, {})
    if not isinstance(value, dict):
        raise JobError(f"`{key}` is a JSON object, got {type(value).__name__}")
    return value


class Controller:
    """Base class of a Python controller. Implement :meth:`step`.

    Attributes set here, for :meth:`step` to use:

    - ``self.job``: the :class:`Job` (the whole document in ``job.raw``).
    - ``self.dt_s``: the control period [s] (``job.dt_s``, default 0.001).
    - ``self.args``: the user's own command-line arguments (a list of
      strings): those of ``--controller-cmd`` after the program, without
      the SDK's stage arguments.
    - ``self.params``: the quadrotor, a frozen :class:`quadpipe.QuadParams`
      (Rust ``QuadParams``): ``mass_kg`` (m [kg]), ``arm_m`` (l [m]),
      ``ix_kgm2``, ``iy_kgm2``, ``iz_kgm2`` (Ix, Iy, Iz [kg m^2]),
      ``jr_kgm2`` (rotor inertia Jr [kg m^2]), ``gravity_mps2`` (g [m/s^2]),
      ``thrust_factor_ns2`` (thrust factor t of eq (2) [N s^2]),
      ``drag_torque_nms2`` (rotor drag torque coefficient [N m s^2]; eq (2)'s
      ``d`` is this over ``l``), ``paper_literal_gyro_sign`` and
      ``paper_literal_jr`` (the switches of docs/decisions.md P2 and P3).
      :func:`quadpipe.model.coeffs` turns them into the eq (4) coefficients.

    ``print()`` works: the SDK makes standard output line-buffered.
    """

    def __init__(self, job: Job) -> None:
        """Keep the job; a subclass reads its gains here (call ``super().__init__(job)``)."""
        self.job = job
        self.params = job.params
        self.dt_s = job.dt_s
        self.args = list(job.args)

    def step(self, est: Estimate, ref: reference.Reference) -> Command | Inputs:
        """One control tick.

        ``est`` is the :class:`Estimate` of this tick, ``ref`` the
        :class:`quadpipe.Reference` at the tick's time. Return a
        :class:`Command` (or just the four inputs ``u`` [N]: a list, a tuple
        or a numpy array of 4 finite numbers). An exception ends the run: its
        traceback, its type and its message are printed on stderr and the
        run fails at this tick.
        """
        raise NotImplementedError

    def take_over(self, last_command: wire.CommandMsg | None) -> None:
        """Hot swap: called once before the first routed tick of a stand-by controller.

        ``last_command`` is the last :class:`~quadpipe.wire.CommandMsg` of the
        controller it replaces (``None`` if it saw none); ``state[0:4]`` is
        its ``u`` and ``state[4]`` its residual rotor speed [rad/s].
        """

    def resume(self, state: dict[str, Any]) -> None:
        """Restart: the state the previous process of this slot published last.

        Keys ``prev_u`` (4 inputs [N]), ``prev_omega`` [rad/s], ``vel_int``
        and ``rate_int`` (3 each, the PID's integrators).
        """


def as_command(result: Command | Inputs) -> Command:
    """The answer of :meth:`Controller.step` as a checked :class:`Command` of float64 arrays.

    Raises :class:`CommandError` unless ``u`` is 4 finite numbers, ``sliding``
    6 and ``angle_ref`` 3 (when given), each a list, a tuple or a 1-D numpy
    array of numbers: a string such as ``"1234"`` is refused, not read digit by digit.
    """
    cmd = result if isinstance(result, Command) else Command(u=result)
    u = _floats("u", cmd.u, 4)
    if not all(math.isfinite(x) for x in u):
        raise CommandError(f"`u` is not finite: {list(u)}")
    sliding = None if cmd.sliding is None else _floats("sliding", cmd.sliding, 6)
    angle_ref = None if cmd.angle_ref is None else _floats("angle_ref", cmd.angle_ref, 3)
    return Command(u=u, sliding=sliding, angle_ref=angle_ref)


def _floats(name: str, values: object, n: int) -> FloatArray:
    if isinstance(values, np.ndarray):
        if values.ndim != 1 or values.dtype.kind not in "iuf":
            what = f"{values.dtype} array of shape {values.shape}"
            raise CommandError(f"`{name}` is a 1-D numpy array of numbers, got a {what}")
        items: Sequence[object] = list(values)
    elif isinstance(values, (list, tuple)):
        items = values
    else:
        what = f"{type(values).__name__} {values!r}"
        raise CommandError(f"`{name}` is a list, a tuple or a numpy array of numbers, got {what}")
    v = np.array([_number(name, x) for x in items], dtype=np.float64)
    if v.shape != (n,):
        raise CommandError(f"`{name}` has {n} values, got {len(v)}")
    return v


def _number(name: str, x: object) -> float:
    # bool is an int to Python, and a True thrust a slip: refused with the strings.
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise CommandError(f"`{name}` holds numbers only, got {type(x).__name__} {x!r}")
    return float(x)


def estimate_from_msg(msg: wire.EstimateMsg) -> Estimate:
    """The :class:`Estimate` a controller is handed for the wire sample ``msg`` (copies)."""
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


def fill(out: wire.CommandMsg, cmd: Command, params: QuadParams) -> None:
    """Write the checked ``cmd`` (see :func:`as_command`) into the wire sample ``out``."""
    u = [float(x) for x in cmd.u]
    out.u[:] = u
    if cmd.sliding is not None:
        out.sliding[:] = [float(x) for x in cmd.sliding]
    if cmd.angle_ref is not None:
        out.angle_ref[:] = [float(x) for x in cmd.angle_ref]
    # The controller state every law hands over (Rust: controller::job::state_to_wire):
    # the command just given and its residual rotor speed (eq 2).
    out.state[0:4] = u
    out.state[4] = model.residual_omega(u, params)


class Stepper:
    """One tick of a controller, as the stage (and :mod:`quadpipe.testing`) runs it.

    Checks the estimate, calls :meth:`Controller.take_over` before a stand-by
    controller's first tick, evaluates the reference at the tick's time,
    calls :meth:`Controller.step` and checks its answer. Any failure raises
    :class:`StepFailure` with the wire error code the stage flags the tick with.
    """

    def __init__(self, controller: Controller, job: Job) -> None:
        """Step ``controller`` with the reference of ``job``."""
        self.controller = controller
        self.trajectory = reference.Trajectory(job.reference)
        self.active = job.takeover_tick is None

    def answer(self, est: Estimate, last_seen: wire.CommandMsg | None = None) -> Command:
        """The checked command for ``est``; ``last_seen`` is handed to a taking-over controller."""
        tick = est.tick
        if not all(math.isfinite(x) for a in (est.angles, est.rates, est.pos, est.vel) for x in a):
            raise StepFailure(wire.ERROR_MALFORMED, f"estimate of tick {tick} has non-finite values")
        try:
            ref = self.trajectory.eval(est.t_s)
        except (KeyError, TypeError, ValueError, IndexError) as e:
            what = f"the job's reference cannot be evaluated at tick {tick}: {type(e).__name__} {e}"
            raise StepFailure(wire.ERROR_INTERNAL, what) from e
        method = "take_over"
        try:
            if not self.active:
                self.controller.take_over(last_seen)
                self.active = True
            method = "step"
            result = self.controller.step(est, ref)
        except Exception as e:
            raise StepFailure(wire.ERROR_INTERNAL, raised(e, method, tick), traceback.format_exc()) from e
        try:
            return as_command(result)
        except CommandError as e:
            what = f"the controller's command of tick {tick} is refused: {e}"
            raise StepFailure(wire.ERROR_INTERNAL, what) from e


def raised(e: BaseException, method: str, tick: int | None = None) -> str:
    """What the stage says of the exception ``e`` out of the controller's ``method``.

    ``"the controller's step raised KeyError at tick 100: 'gain'"``: the
    exception is the controller's, named by its type and its message.
    """
    at = "" if tick is None else f" at tick {tick}"
    text = str(e)
    return f"the controller's {method} raised {type(e).__name__}{at}" + (f": {text}" if text else "")
