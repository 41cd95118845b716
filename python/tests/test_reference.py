"""The references at known points: minimum jerk (s = 10 t^3 - 15 t^4 + 6 t^5), hold, step."""

from __future__ import annotations

import pytest

from quadpipe import Trajectory

A, B, C = [3.0, 3.0, 0.0], [5.0, 3.0, 1.25], [5.0, 5.0, 2.5]
SEG = 8.0
MJ = Trajectory({"kind": "min_jerk", "waypoints": [A, B, C], "start_s": 1.0, "segment_s": SEG})


def test_min_jerk_rests_at_the_ends() -> None:
    for t, where in ((0.0, A), (1.0, A), (17.0, C), (40.0, C)):
        r = MJ.eval(t)
        assert list(r.pos) == pytest.approx(where)
        assert list(r.vel) == [0.0] * 3
        assert list(r.acc) == [0.0] * 3


def test_min_jerk_midpoint_of_the_first_segment() -> None:
    # s(1/2) = 1/2, s'(1/2) = 15/8, s''(1/2) = 0
    r = MJ.eval(1.0 + SEG / 2)
    d = [b - a for a, b in zip(A, B)]
    assert list(r.pos) == pytest.approx([a + 0.5 * di for a, di in zip(A, d)])
    assert list(r.vel) == pytest.approx([1.875 * di / SEG for di in d])
    assert list(r.acc) == pytest.approx([0.0] * 3, abs=1e-12)


def test_min_jerk_quarter_of_the_second_segment() -> None:
    tau = 0.25
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    ds = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / SEG
    dds = (60 * tau - 180 * tau**2 + 120 * tau**3) / SEG**2
    r = MJ.eval(1.0 + SEG + tau * SEG)
    d = [c - b for b, c in zip(B, C)]
    assert list(r.pos) == pytest.approx([b + s * di for b, di in zip(B, d)])
    assert list(r.vel) == pytest.approx([ds * di for di in d])
    assert list(r.acc) == pytest.approx([dds * di for di in d])
    assert r.acc[2] > 0.0  # still accelerating towards C


def test_hold_and_step() -> None:
    assert list(Trajectory({"kind": "hold", "pos": [1.0, 2.0, 3.0]}).eval(5.0).pos) == [1.0, 2.0, 3.0]
    step = Trajectory({"kind": "step", "from": A, "to": C, "at_s": 2.0})
    assert list(step.eval(1.999).pos) == A
    assert list(step.eval(2.0).pos) == C


def test_unknown_kind_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown reference kind `circle`"):
        Trajectory({"kind": "circle"})
