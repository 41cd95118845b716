"""Step a controller without a pipeline: its job, its estimates, its commands.

:class:`ControllerHarness` builds the :class:`~quadpipe.Job` the
orchestrator would hand over (JSON round trip included), makes the
controller from it, turns estimates into the :class:`~quadpipe.Estimate`
the SDK would hand over (through the wire type), evaluates the reference at
the tick's time and checks the answer as the stage does::

    from quadpipe.testing import ControllerHarness

    h = ControllerHarness(MyController, args=["--kp", "30"])
    cmd = h.step(h.estimate(0, angles=[0.1, 0.0, 0.0]))
    assert cmd.u[0] < 0.0  # a positive roll is driven back

A failure the stage would flag (an exception in ``step``, a command that is
not 4 finite inputs, a non-finite estimate) raises :class:`~quadpipe.StepFailure`.
"""

from __future__ import annotations

import copy
import json
from collections.abc import Sequence
from typing import Any, Callable, Generic, TypeVar

from . import wire
from .controller import Command, Controller, Estimate, Job, Stepper, estimate_from_msg, fill
from .model import QuadParams

C = TypeVar("C", bound=Controller)
#: The control period the orchestrator uses by default [s].
DEFAULT_DT_S = 0.001


def job_document(
    *,
    kind: str = "nsmc",
    dt_s: float = DEFAULT_DT_S,
    params: QuadParams | None = None,
    control: dict[str, Any] | None = None,
    reference: dict[str, Any] | None = None,
    slot: int = 0,
    takeover_tick: int | None = None,
    resume: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """A job document as the orchestrator writes it on the controller's stdin.

    ``params`` defaults to ``QuadParams()`` (e.g. ``QuadParams(mass_kg=0.5)``
    for a heavier vehicle); the reference defaults to holding the origin.
    """
    return {
        "kind": kind,
        "dt_s": dt_s,
        "params": (QuadParams() if params is None else params).to_json(),
        "control": copy.deepcopy(control or {}),
        "reference": copy.deepcopy(reference or {"kind": "hold", "pos": [0.0, 0.0, 0.0]}),
        "resume": resume,
        "slot": slot,
        "takeover_tick": takeover_tick,
    }


class ControllerHarness(Generic[C]):
    """A controller stepped tick by tick, without a pipeline.

    Keyword arguments are those of :func:`job_document`, plus ``args`` (the
    user's command-line arguments, :attr:`quadpipe.Controller.args`) and
    ``handover`` (the command a stand-by controller is handed at its take-over).
    """

    def __init__(
        self,
        controller_class: Callable[[Job], C],
        *,
        args: Sequence[str] = (),
        handover: wire.CommandMsg | None = None,
        **job: Any,
    ) -> None:
        """Build the job, the controller, and resume it when the job says so."""
        doc = json.loads(json.dumps(job_document(**job)))  # what crosses the pipe
        self.job = Job.from_json(doc, args)
        self.controller = controller_class(self.job)
        if self.job.resume:
            self.controller.resume(self.job.resume)
        self.handover = handover
        self._stepper = Stepper(self.controller, self.job)
        #: The wire samples the stage would have published, one per :meth:`step`.
        self.sent: list[wire.CommandMsg] = []

    def estimate(
        self,
        tick: int,
        *,
        angles: Sequence[float] = (0.0, 0.0, 0.0),
        rates: Sequence[float] = (0.0, 0.0, 0.0),
        angle_dot: Sequence[float] | None = None,
        accel_corr: Sequence[float] = (0.0, 0.0, 0.0),
        pos: Sequence[float] = (0.0, 0.0, 0.0),
        vel: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> Estimate:
        """The :class:`Estimate` of ``tick`` as the SDK hands it over (``t_s = tick * dt_s``).

        ``angle_dot`` defaults to ``rates``.
        """
        msg = wire.EstimateMsg()
        msg.header.protocol = wire.PROTOCOL_VERSION
        msg.header.stage = wire.ESTIMATOR
        msg.header.tick = tick
        msg.header.sim_time_s = tick * self.job.dt_s
        msg.angles[:] = [float(x) for x in angles]
        msg.rates[:] = [float(x) for x in rates]
        msg.angle_dot[:] = [float(x) for x in (rates if angle_dot is None else angle_dot)]
        msg.accel_corr[:] = [float(x) for x in accel_corr]
        msg.pos[:] = [float(x) for x in pos]
        msg.vel[:] = [float(x) for x in vel]
        return estimate_from_msg(msg)

    def step(self, est: Estimate) -> Command:
        """One tick: the checked :class:`Command` (float64 arrays); raises ``StepFailure``."""
        cmd = self._stepper.answer(est, self.handover)
        out = wire.CommandMsg()
        out.header.protocol = wire.PROTOCOL_VERSION
        out.header.stage = wire.CONTROLLER
        out.header.tick = est.tick
        out.header.sim_time_s = est.t_s
        fill(out, cmd, self.job.params)
        self.sent.append(out)
        return cmd
