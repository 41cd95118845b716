"""The example laws: the PD's signs, and one NSMC tick against docs/decisions.md §4 by hand."""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import pytest

from quadpipe import QuadParams, model
from quadpipe.testing import ControllerHarness

P = QuadParams()
M, G, L = P.mass_kg, P.gravity_mps2, P.arm_m


def test_pd_drives_a_tilted_estimate_back(pd_example: ModuleType) -> None:
    h = ControllerHarness(pd_example.Pd)
    cmd = h.step(h.estimate(0, angles=[0.1, -0.2, 0.05]))
    u1, u2, u3, u4 = cmd.u
    assert (u1 < 0.0, u2 > 0.0, u3 < 0.0) == (True, True, True)
    assert u1 == pytest.approx(-pd_example.KP * 0.1 * P.ix_kgm2 / L)
    assert u4 == pytest.approx(M * G / (math.cos(0.1) * math.cos(-0.2)))


def test_pd_damps_rates_and_holds_altitude(pd_example: ModuleType) -> None:
    h = ControllerHarness(pd_example.Pd)
    cmd = h.step(h.estimate(0, rates=[1.0, 0.0, 0.0], pos=[0.0, 0.0, -0.5], vel=[0.0, 0.0, 0.2]))
    assert cmd.u[0] == pytest.approx(-pd_example.KD * 1.0 * P.ix_kgm2 / L)
    az = -pd_example.KPZ * -0.5 - pd_example.KDZ * 0.2  # below the reference, climbing slowly: push up
    assert cmd.u[3] == pytest.approx(M * (G + az))
    assert cmd.u[3] > M * G


def _gains(lam: float, mu_a: float, mu_b: float, beta: float, q: float, a: float) -> dict[str, float]:
    return {"lambda": lam, "mu_a": mu_a, "mu_b": mu_b, "beta": beta, "q": q, "a": a}


# Distinct gains per channel, so that a channel mix-up shows (q a cos(theta_s) / 4 < 1 on each, S2).
NSMC: dict[str, Any] = {
    "nsmc": {
        "phi": _gains(2.0, 30.0, 30.0, 0.5, 0.5, 4.0),
        "theta": _gains(2.5, 25.0, 20.0, 0.4, 0.6, 3.0),
        "psi": _gains(1.5, 20.0, 10.0, 0.6, 0.4, 2.0),
        "z": _gains(2.2, 30.0, 15.0, 0.5, 0.5, 4.0),
        "x": _gains(0.3, 0.1, 0.08, 0.2, 2.0, 1.0),
        "y": _gains(0.3, 0.1, 0.05, 0.2, 2.0, 1.0),
        "surface": "eq11",
        "tilt_limit_deg": 30.0,
        "u4_max_factor": 3.0,
    },
    "horizontal_loop": False,
}


def _law(g: dict[str, float], e1: float, e2: float, v1: float) -> float:
    """docs/decisions.md §4, the exact law on the eq (11) surface: e2'_cmd."""
    lam, q, a = g["lambda"], g["q"], g["a"]
    cos_s = math.cos(math.atan(1.0 / lam))
    sigma = e2 + lam * e1
    p = e2 - e1 / lam
    h = q * cos_s / 2.0 * math.tanh(a * p / 2.0)
    h_dot = q * cos_s * a / 4.0 * (1.0 - math.tanh(a * p / 2.0) ** 2)
    sighat = sigma - h
    sat = max(-1.0, min(1.0, sighat / g["beta"]))
    return (-g["mu_a"] * sat - g["mu_b"] * sighat - (lam + h_dot / lam) * v1) / (1.0 - h_dot)


def test_nsmc_one_tick_by_hand(nsmc_example: ModuleType) -> None:
    omega = 60.0  # the previous tick's residual rotor speed [rad/s] (C4), from a resume
    resume = {"prev_u": [0.0] * 4, "prev_omega": omega, "vel_int": [0.0] * 3, "rate_int": [0.0] * 3}
    h = ControllerHarness(nsmc_example.Nsmc, control=NSMC, resume=resume)
    angles, rates = [0.12, -0.08, 0.03], [0.4, -0.3, 0.2]
    angle_dot, corr = [0.41, -0.29, 0.21], [0.5, -0.7, 0.2]
    pos, vel = [0.0, 0.0, -0.02], [0.0, 0.0, 0.01]
    cmd = h.step(
        h.estimate(0, angles=angles, rates=rates, angle_dot=angle_dot, accel_corr=corr, pos=pos, vel=vel)
    )

    g = NSMC["nsmc"]
    c = model.coeffs(P)
    acc_z = _law(g["z"], pos[2], vel[2], vel[2])
    u4 = M * (G + 0.0 + acc_z) / max(math.cos(angles[0]) * math.cos(angles[1]), 0.3)
    assert 0.0 < u4 < 3.0 * M * G  # inside C4's clip, so the law itself is compared
    alpha = [_law(g[n], angles[i], rates[i], angle_dot[i]) for i, n in enumerate(("phi", "theta", "psi"))]
    x2, x4, x6 = rates
    u1 = (alpha[0] - c.c1 * x4 * x6 - c.s_r * c.c2 * x4 * omega - corr[0]) / c.c6
    u2 = (alpha[1] - c.c3 * x2 * x6 - c.s_p * c.c4 * x2 * omega - corr[1]) / c.c7
    u3 = (alpha[2] - c.c5 * x2 * x4 - corr[2]) / c.c8
    assert list(cmd.u) == pytest.approx([u1, u2, u3, u4], rel=1e-12)
    assert cmd.angle_ref is not None
    assert list(cmd.angle_ref) == [0.0, 0.0, 0.0]  # horizontal loop open: level attitude
    # The sign of the pitch gyroscopic term is P2's: flipping it changes u2.
    u2_paper = (alpha[1] - c.c3 * x2 * x6 - c.c4 * x2 * omega - corr[1]) / c.c7  # s_p = +1
    assert cmd.u[1] != pytest.approx(u2_paper, rel=1e-9)


def test_nsmc_commands_a_tilt_towards_the_reference(nsmc_example: ModuleType) -> None:
    control = {**NSMC, "horizontal_loop": True}
    h = ControllerHarness(
        nsmc_example.Nsmc, control=control, reference={"kind": "hold", "pos": [1.0, 0.0, 0.0]}
    )
    cmd = h.step(h.estimate(0))
    assert cmd.angle_ref is not None
    phi_d, theta_d, psi_d = cmd.angle_ref
    # X'' = (cos phi sin theta cos psi + sin phi sin psi) u4/m: at psi = 0, +x needs theta_d > 0.
    assert theta_d > 0.0
    assert phi_d == pytest.approx(0.0, abs=1e-12)
    assert psi_d == 0.0
    assert abs(theta_d) <= math.radians(30.0) + 1e-12  # C4


def test_nsmc_clips_the_thrust_at_zero(nsmc_example: ModuleType) -> None:
    h = ControllerHarness(nsmc_example.Nsmc, control=NSMC)
    cmd = h.step(h.estimate(0, pos=[0.0, 0.0, 1.0], vel=[0.0, 0.0, 1.0]))  # far above: fall
    assert cmd.u[3] == 0.0
