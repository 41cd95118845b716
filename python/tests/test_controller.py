"""The job, the Controller's attributes, and the harness: what a step sees and what it may return."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pytest

from quadpipe import (
    Command,
    Controller,
    Estimate,
    Job,
    JobError,
    QuadParams,
    Reference,
    StageExit,
    StepFailure,
    model,
    wire,
)
from quadpipe.controller import Inputs
from quadpipe.stage import _start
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


class RaisesOnTakeOver(Echo):
    def take_over(self, last_command: wire.CommandMsg | None) -> None:
        raise RuntimeError("no handover")


class RaisesAtStart(Controller):
    def __init__(self, job: Job) -> None:
        super().__init__(job)
        self.gains = job.control["mine"]


def test_the_controller_sees_the_job_params_period_and_its_own_args() -> None:
    h = ControllerHarness(Echo, dt_s=0.002, params=QuadParams(mass_kg=0.5), args=["--kp", "30"])
    c = h.controller
    assert c.dt_s == 0.002
    assert c.params == QuadParams(mass_kg=0.5)
    assert c.params.mass_kg == 0.5
    assert c.params.arm_m == QuadParams().arm_m == 0.215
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
    assert out.state[4] == model.residual_omega([0.1, -0.2, 0.03, 2.5], QuadParams())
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
    assert e.value.what.startswith("the controller's step raised ZeroDivisionError at tick 100: ")
    assert e.value.what.endswith("division by zero")  # Python's own text, "float ..." on some versions
    assert e.value.detail.startswith("Traceback (most recent call last):")
    assert "in gain" in e.value.detail
    assert "1.0 / (tick - 100)" in e.value.detail


@pytest.mark.parametrize(
    ("answer", "problem"),
    [
        ([1.0, 2.0, 3.0], "`u` has 4 values, got 3"),
        ([1.0, 2.0, math.nan, 4.0], "`u` is not finite"),
        (Command(u=[0.0] * 4, sliding=[0.0] * 5), "`sliding` has 6 values, got 5"),
        (Command(u=[0.0] * 4, angle_ref=[0.0] * 4), "`angle_ref` has 3 values, got 4"),
        (["a", 0.0, 0.0, 0.0], "`u` holds numbers only, got str 'a'"),
        (["1", 2, 3, 4], "`u` holds numbers only, got str '1'"),
        ([True, 0.0, 0.0, 2.0], "`u` holds numbers only, got bool True"),
        ([1j, 0.0, 0.0, 2.0], "`u` holds numbers only, got complex 1j"),
        ("1234", "`u` is a list, a tuple or a numpy array of numbers, got str '1234'"),
        (b"1234", "got bytes b'1234'"),
        (Command(u="1234"), "got str '1234'"),  # type: ignore[arg-type]
        (Command(u=[0.0] * 4, sliding="123456"), "`sliding` is a list"),  # type: ignore[arg-type]
        ({1: 1.0, 2: 2.0, 3: 3.0, 4: 4.0}, "got dict"),
        (range(4), "got range"),
        (np.array(["1", "2", "3", "4"]), "`u` is a 1-D numpy array of numbers, got a <U1 array of"),
        (np.zeros((4, 1)), "got a float64 array of shape (4, 1)"),
        (np.array([True, False, True, True]), "got a bool array"),
        (None, "got NoneType None"),
    ],
)
def test_a_command_that_is_not_4_finite_inputs_fails_the_tick(answer: Command | Inputs, problem: str) -> None:
    h = ControllerHarness(Echo)
    h.controller.answer = answer
    with pytest.raises(StepFailure) as e:
        h.step(h.estimate(7))
    assert e.value.code == wire.ERROR_INTERNAL
    assert e.value.what.startswith("the controller's command of tick 7 is refused: ")
    assert problem in e.value.what
    assert h.sent == []


@pytest.mark.parametrize(
    "answer",
    [
        (0.5, -1.0, 0, 2),
        [np.float64(0.5), np.int64(-1), 0.0, 2.0],
        np.array([0.5, -1.0, 0.0, 2.0]),
        np.array([1, -1, 0, 2], dtype=np.int32),
        Command(u=(0.5, -1.0, 0.0, 2.0), sliding=np.arange(6.0), angle_ref=[0, 0, 0]),
    ],
)
def test_a_list_tuple_or_array_of_4_numbers_is_a_command(answer: Command | Inputs) -> None:
    h = ControllerHarness(Echo)
    h.controller.answer = answer
    cmd = h.step(h.estimate(7))
    u = answer.u if isinstance(answer, Command) else answer
    assert isinstance(cmd.u, np.ndarray)
    assert cmd.u.dtype == np.float64
    assert list(cmd.u) == [float(x) for x in u]
    assert list(h.sent[-1].u) == list(cmd.u)


def test_an_exception_in_take_over_names_the_method() -> None:
    h = ControllerHarness(RaisesOnTakeOver, takeover_tick=10)
    with pytest.raises(StepFailure) as e:
        h.step(h.estimate(10))
    assert e.value.what == "the controller's take_over raised RuntimeError at tick 10: no handover"
    assert "in take_over" in e.value.detail


def test_an_exception_at_start_is_the_controllers(capsys: pytest.CaptureFixture[str]) -> None:
    job = Job.from_json(job_document())
    with pytest.raises(StageExit) as e:
        _start(RaisesAtStart, job)
    assert e.value.code == 1
    assert e.value.message == "error: the controller's __init__ raised KeyError: 'mine'"
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):")
    assert 'job.control["mine"]' in err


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


def test_params_are_typed_and_frozen() -> None:
    job = Job.from_json(job_document(params=QuadParams(mass_kg=0.5, paper_literal_jr=True)))
    assert isinstance(job.params, QuadParams)
    assert job.params.mass_kg == 0.5
    assert job.params.paper_literal_jr is True
    with pytest.raises(dataclasses.FrozenInstanceError):
        job.params.mass_kg = 1.0  # type: ignore[misc]


def _with_params(**change: Any) -> dict[str, Any]:
    doc = job_document()
    doc["params"] = {**doc["params"], **change}
    return doc


def test_params_with_an_unknown_or_missing_field_are_refused_by_name() -> None:
    with pytest.raises(JobError, match=r"^`params`: unknown field `mas_kg` \(the fields: mass_kg, arm_m, "):
        Job.from_json(_with_params(mas_kg=0.5))
    doc = job_document()
    del doc["params"]["jr_kgm2"]
    with pytest.raises(JobError, match=r"^`params`: missing field `jr_kgm2`$"):
        Job.from_json(doc)


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        ({"mass_kg": "0.23"}, "`params`: `mass_kg` is a number, got '0.23'"),
        ({"arm_m": True}, "`params`: `arm_m` is a number, got True"),
        ({"ix_kgm2": 0.0}, "`params`: `ix_kgm2` must be > 0, got 0.0"),
        ({"gravity_mps2": math.inf}, "`params`: `gravity_mps2` must be finite, got inf"),
        ({"jr_kgm2": -1e-6}, "`params`: `jr_kgm2` must be >= 0, got -1e-06"),
        ({"paper_literal_jr": 1}, "`params`: `paper_literal_jr` is true or false, got 1"),
    ],
)
def test_params_with_a_bad_value_are_refused_by_name(change: dict[str, Any], problem: str) -> None:
    with pytest.raises(JobError) as e:
        Job.from_json(_with_params(**change))
    assert str(e.value) == problem


def test_params_read_back_what_they_write() -> None:
    p = QuadParams(mass_kg=1, jr_kgm2=0, paper_literal_gyro_sign=True)
    assert isinstance(p.mass_kg, float)  # the JSON's integer is the f64 Rust reads
    assert QuadParams.from_json(p.to_json()) == p
    assert list(p.to_json()) == [f.name for f in dataclasses.fields(QuadParams)]


def test_the_base_step_is_abstract() -> None:
    h = ControllerHarness(Controller)
    with pytest.raises(StepFailure, match="raised NotImplementedError"):
        h.step(h.estimate(0))
