"""The job, the Controller's attributes, and the harness: what a step sees and what it may return."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadpipe import Command, Controller, Estimate, Job, JobError, Reference, StepFailure, model, wire
from quadpipe.controller import Inputs
from quadpipe.testing import ControllerHarness, job_document


class Echo(Controller):
    """Returns fixed inputs and remembers what it was handed."""

    def __init__(self, job: Job) -> None:
        super().__init__(job)
        self.seen: list[tuple[Estimate, Reference]] = []
        self.taken_over: list[wire.CommandMsg | None] = []
        self.answer: Command | Inputs = [0.1, -0.2, 0.03, 2.5]

    def step(self, est: Estimate, ref: Reference) -> Command | Inputs:
        self.seen.append((est, ref))
        return self.answer

    def take_over(self, last_command: wire.CommandMsg | None) -> None:
        self.taken_over.append(last_command)


class Raises(Controller):
    def step(self, est: Estimate, ref: Reference) -> Command:
        return Command(u=[self.gain(est.tick), 0.0, 0.0, 0.0])

    def gain(self, tick: int) -> float:
        return 1.0 / (tick - 100)


def test_the_controller_sees_the_job_params_period_and_its_own_args() -> None:
    h = ControllerHarness(Echo, dt_s=0.002, params={"mass_kg": 0.5}, args=["--kp", "30"])
    c = h.controller
    assert c.dt_s == 0.002
    assert c.params["mass_kg"] == 0.5
    assert c.params["arm_m"] == model.DEFAULT_PARAMS["arm_m"]
    assert c.args == ["--kp", "30"]
    assert c.job.kind == "nsmc"
    assert c.job.takeover_tick is None


def test_estimates_and_references_are_handed_over_at_the_ticks_time() -> None:
    ref = {"kind": "step", "from": [0.0, 0.0, 0.0], "to": [1.0, 2.0, 3.0], "at_s": 0.5}
    h = ControllerHarness(Echo, reference=ref)
    h.step(h.estimate(499, angles=[0.1, 0.2, 0.3], rates=[1.0, 2.0, 3.0], pos=[4.0, 5.0, 6.0]))
    h.step(h.estimate(500, accel_corr=[7.0, 8.0, 9.0], angle_dot=[0.5, 0.5, 0.5]))
    (e0, r0), (e1, r1) = h.controller.seen
    assert e0.t_s == pytest.approx(0.499)
    assert e0.angles.dtype == np.float64
    assert list(e0.angles) == [0.1, 0.2, 0.3]
    assert list(e0.angle_dot) == [1.0, 2.0, 3.0]  # defaults to the rates
    assert list(e0.pos) == [4.0, 5.0, 6.0]
    assert list(r0.pos) == [0.0, 0.0, 0.0]
    assert list(r1.pos) == [1.0, 2.0, 3.0]
    assert list(e1.accel_corr) == [7.0, 8.0, 9.0]
    assert list(e1.angle_dot) == [0.5, 0.5, 0.5]


def test_the_command_and_its_wire_sample() -> None:
    h = ControllerHarness(Echo)
    cmd = h.step(h.estimate(3))
    assert list(cmd.u) == [0.1, -0.2, 0.03, 2.5]
    out = h.sent[-1]
    assert out.header.tick == 3
    assert list(out.u) == [0.1, -0.2, 0.03, 2.5]
    assert list(out.state[0:4]) == [0.1, -0.2, 0.03, 2.5]
    assert out.state[4] == model.residual_omega([0.1, -0.2, 0.03, 2.5], model.DEFAULT_PARAMS)
    assert list(out.sliding) == [0.0] * 6  # not given


def test_a_standby_controller_takes_over_once_with_the_handover() -> None:
    last = wire.CommandMsg()
    last.state[4] = 42.0
    h = ControllerHarness(Echo, takeover_tick=10, handover=last)
    h.step(h.estimate(10))
    h.step(h.estimate(11))
    assert len(h.controller.taken_over) == 1
    taken = h.controller.taken_over[0]
    assert taken is not None
    assert taken.state[4] == 42.0


def test_an_exception_in_step_names_itself_and_keeps_the_traceback() -> None:
    h = ControllerHarness(Raises)
    h.step(h.estimate(99))
    with pytest.raises(StepFailure) as e:
        h.step(h.estimate(100))
    assert e.value.code == wire.ERROR_INTERNAL
    assert e.value.what.startswith("the controller raised ZeroDivisionError at tick 100: ")
    assert e.value.what.endswith("division by zero")  # Python's own text, "float ..." on some versions
    assert e.value.detail.startswith("Traceback (most recent call last):")
    assert "in gain" in e.value.detail
    assert "1.0 / (tick - 100)" in e.value.detail


@pytest.mark.parametrize(
    ("answer", "problem"),
    [
        ([1.0, 2.0, 3.0], "`u` has 4 values, got 3"),
        ([1.0, 2.0, math.nan, 4.0], "is not finite"),
        (Command(u=[0.0] * 4, sliding=[0.0] * 5), "`sliding` has 6 values, got 5"),
        (Command(u=[0.0] * 4, angle_ref=[0.0] * 4), "`angle_ref` has 3 values, got 4"),
        (["a", 0.0, 0.0, 0.0], "`u` is not a sequence of numbers"),
    ],
)
def test_a_command_that_is_not_4_finite_inputs_fails_the_tick(answer: Command | Inputs, problem: str) -> None:
    h = ControllerHarness(Echo)
    h.controller.answer = answer
    with pytest.raises(StepFailure) as e:
        h.step(h.estimate(7))
    assert e.value.code == wire.ERROR_INTERNAL
    assert e.value.what.startswith("command of tick 7 ")
    assert problem in e.value.what
    assert h.sent == []


def test_a_non_finite_estimate_is_malformed_and_not_stepped() -> None:
    h = ControllerHarness(Echo)
    with pytest.raises(StepFailure) as e:
        h.step(h.estimate(5, pos=[0.0, math.inf, 0.0]))
    assert e.value.code == wire.ERROR_MALFORMED
    assert h.controller.seen == []


def test_a_job_without_its_fields_is_refused_by_name() -> None:
    doc = job_document()
    del doc["dt_s"]
    with pytest.raises(JobError, match="missing field 'dt_s'"):
        Job.from_json(doc)
    with pytest.raises(JobError, match="`params` is a JSON object, got list"):
        Job.from_json({**job_document(), "params": []})
    with pytest.raises(JobError, match="is a JSON object, got str"):
        Job.from_json("nsmc")


def test_the_base_step_is_abstract() -> None:
    h = ControllerHarness(Controller)
    with pytest.raises(StepFailure, match="raised NotImplementedError"):
        h.step(h.estimate(0))
