"""Eq (4) coefficients and the eq (2) mixing, against docs/decisions.md §1 computed here."""

from __future__ import annotations

import dataclasses
import math

import pytest

from quadpipe import QuadParams, model

# An asymmetric vehicle, so that c1, c3, c5 are not zero and a swapped index shows.
ODD = QuadParams(ix_kgm2=4.0e-3, iy_kgm2=6.0e-3, iz_kgm2=9.0e-3, arm_m=0.2, jr_kgm2=2.0e-5)


def test_defaults_are_table_1_with_p3() -> None:
    p = QuadParams()
    assert (p.mass_kg, p.arm_m, p.gravity_mps2) == (0.23, 0.215, 9.8)
    assert (p.ix_kgm2, p.iy_kgm2, p.iz_kgm2) == (5.136e-3, 5.136e-3, 1.0616e-2)
    assert p.jr_kgm2 == pytest.approx(1.4193e-5)  # P3: the exponent restored


def test_coefficients_follow_eq_4_with_p1_and_p2() -> None:
    ix, iy, iz, arm, jr = 4.0e-3, 6.0e-3, 9.0e-3, 0.2, 2.0e-5
    c = model.coeffs(ODD)
    assert c.c1 == pytest.approx((iy - iz) / ix)
    assert c.c1 == pytest.approx(-0.75)
    # P1: (Iz - Ix)/Iy = +5/6, not the (Ix - Iz)/Iy = -5/6 printed in eq (1).
    assert c.c3 == pytest.approx((iz - ix) / iy)
    assert c.c3 == pytest.approx(5.0 / 6.0)
    assert c.c5 == pytest.approx((ix - iy) / iz)
    assert (c.c2, c.c4) == pytest.approx((jr / ix, jr / iy))
    assert (c.c6, c.c7, c.c8) == pytest.approx((arm / ix, arm / iy, arm / iz))
    assert (c.s_r, c.s_p) == (1.0, -1.0)  # P2
    assert (c.m, c.g) == (0.23, 9.8)


def test_paper_literal_switches() -> None:
    c = model.coeffs(dataclasses.replace(ODD, paper_literal_gyro_sign=True, paper_literal_jr=True))
    assert c.s_p == 1.0
    assert c.c2 == pytest.approx(1.4193 / 4.0e-3)


def _mix(o: list[float], p: QuadParams) -> list[float]:
    """Eq (2) forward, from rotor speeds [rad/s]: u1..u4 [N] with d = kd_torque / l (P5)."""
    t, d = p.thrust_factor_ns2, p.drag_torque_nms2 / p.arm_m
    s = [w * w for w in o]
    return [
        t * (s[3] - s[1]),
        t * (s[2] - s[0]),
        d * (s[1] + s[3] - s[0] - s[2]),
        t * sum(s),
    ]


def test_mixing_inverts_eq_2() -> None:
    o = [410.0, 395.0, 402.0, 420.0]
    u = _mix(o, ODD)
    assert model.omega_squared(u, ODD) == pytest.approx([w * w for w in o], rel=1e-12)
    assert model.residual_omega(u, ODD) == pytest.approx(o[1] + o[3] - o[0] - o[2], rel=1e-9)


def test_hover_has_no_residual_speed() -> None:
    p = QuadParams()
    u4 = p.mass_kg * p.gravity_mps2
    sq = model.omega_squared([0.0, 0.0, 0.0, u4], p)
    assert sq == pytest.approx([u4 / (4 * p.thrust_factor_ns2)] * 4)
    assert model.residual_omega([0.0, 0.0, 0.0, u4], p) == pytest.approx(0.0, abs=1e-9)


def test_negative_squared_speeds_are_clipped() -> None:
    # A roll input far beyond what the thrust can give: rotor 2 would need a negative square.
    sq = model.omega_squared([1.0, 0.0, 0.0, 0.1], QuadParams())
    assert sq[1] == 0.0
    assert all(x >= 0.0 for x in sq)
    assert math.isfinite(model.residual_omega([1.0, 0.0, 0.0, 0.1], QuadParams()))
