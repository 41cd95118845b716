"""The paper's NSMC law in numpy, as a pipeline controller process.

Eq 9-20 as corrected by docs/decisions.md §3-§4 (S1, S2, C1-C4). The Python twin
of ``controller/src/lib.rs`` (``Controller::step_smc``) and
``controller/src/law.rs`` (``sliding_law``, ``desired_angles``): the same
operations in the same order, so that in lockstep it flies the same
trajectory as the Rust NSMC (the end-to-end test compares them).

    orchestrator launch --scenario A --controller-cmd "python3 python/examples/nsmc.py"

The job's ``kind`` picks NSMC or the conventional SMC (q = 0 on every
channel); ``control.nsmc`` holds the gains of the six channels.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from quadpipe import Command, Controller, Estimate, Job, Reference, model, run, wire

Vec = NDArray[np.float64]

CHANNELS = ("phi", "theta", "psi", "z", "x", "y")
U4_EPS_N = 1e-6  # below this total thrust [N] the horizontal direction is undefined
MIN_TILT_COS = 0.3  # floor of cos(phi) cos(theta) in the thrust law (C4)


class Gains:
    """Sliding-law gains of a group of channels, as numpy arrays."""

    def __init__(self, table: dict[str, Any], names: tuple[str, ...], linear: bool) -> None:
        def col(key: str) -> Vec:
            return np.array([float(table[n][key]) for n in names])

        self.lam, self.mu_a, self.mu_b = col("lambda"), col("mu_a"), col("mu_b")
        self.beta, self.a = col("beta"), col("a")
        self.q = np.zeros(len(names)) if linear else col("q")
        theta_s = np.array([math.atan(1.0 / x) for x in self.lam])  # section 3
        self.sin_s = np.array([math.sin(x) for x in theta_s])
        self.cos_s = np.array([math.cos(x) for x in theta_s])


def tanh(v: Vec) -> Vec:
    """Elementwise tanh, with libm's tanh."""
    # libm's tanh, the one Rust's f64::tanh calls (numpy's may differ in the last bit).
    return np.array([math.tanh(x) for x in v])


def sliding_law(g: Gains, surface: str, e1: Vec, e2: Vec, v1: Vec) -> tuple[Vec, Vec]:
    """Eq (9)-(16): commanded error acceleration and sliding variable per channel.

    ``e1`` the error, ``e2`` the rate error, ``v1`` the law's value of e1'.
    """
    sigma = e2 + g.lam * e1  # eq (9)
    p = e2 - e1 / g.lam

    def reach(s: Vec) -> Vec:  # eq (14), (16)
        return -g.mu_a * np.clip(s / g.beta, -1.0, 1.0) - g.mu_b * s

    if surface == "eq11":
        half_height = 0.5 * g.q * g.cos_s  # eq (11): h(p) = (q cos theta_s/2) tanh(a p/2)
        slope = 0.25 * g.q * g.cos_s * g.a
        t = tanh(0.5 * g.a * p)
        hp = slope * (1.0 - t * t)
        sighat = sigma - half_height * t
        return (reach(sighat) - (g.lam + hp / g.lam) * v1) / (1.0 - hp), sighat  # C1, C2
    a12 = g.a * g.sin_s  # eq (12) as printed (docs/decisions.md S1: only locally stable)
    half_height = 0.5 * g.q
    slope = 0.25 * g.q * a12
    t = tanh(0.5 * a12 * sigma)
    hp = slope * (1.0 - t * t)
    sighat = p + half_height * t
    return (reach(sighat) - (g.lam * hp - 1.0 / g.lam) * v1) / (1.0 + hp), sighat


def clip(v: float, lo: float, hi: float) -> float:
    """``v`` clipped to ``[lo, hi]``."""
    return min(max(v, lo), hi)


def desired_angles(ux: float, uy: float, psi: float, sin_tilt: float) -> tuple[float, float]:
    """Eq (20): desired roll and pitch [rad], asin arguments clipped (C4)."""
    sp, cp = math.sin(psi), math.cos(psi)
    s = min(max(sin_tilt, 0.0), 0.999_999)
    a1 = clip(ux * sp - uy * cp, -s, s)
    a2 = clip((ux * cp + uy * sp) / math.sqrt(1.0 - a1 * a1), -s, s)
    return math.asin(a1), math.asin(a2)


def wrap_pi(a: float) -> float:
    """``a`` [rad] wrapped into ``[-pi, pi)``."""
    return a if -math.pi <= a < math.pi else (a + math.pi) % (2.0 * math.pi) - math.pi


class Nsmc(Controller):
    """NSMC (or, with the job's ``kind`` ``smc``, the conventional SMC)."""

    def __init__(self, job: Job) -> None:
        super().__init__(job)
        cfg = job.control["nsmc"]
        linear = job.raw["kind"] == "smc"
        self.surface = "eq11" if linear else cfg["surface"]
        self.att = Gains(cfg, CHANNELS[:3], linear)
        self.pos = Gains(cfg, CHANNELS[3:], linear)  # z, x, y
        self.c = model.coeffs(self.params)
        self.sin_tilt = math.sin(math.radians(cfg["tilt_limit_deg"]))
        self.u4_max_n = cfg["u4_max_factor"] * self.c.m * self.c.g
        self.horizontal = job.control.get("horizontal_loop", True)
        self.prev_omega = 0.0  # Omega [rad/s] of the previous command (C4)

    def resume(self, state: dict[str, Any]) -> None:
        self.prev_omega = state["prev_omega"]

    def take_over(self, last: wire.CommandMsg | None) -> None:
        if last is not None:
            self.prev_omega = last.state[4]

    def step(self, est: Estimate, ref: Reference) -> Command:
        c = self.c
        # Altitude and position (channels z, x, y), C3.
        idx = [2, 0, 1]
        e1 = est.pos[idx] - ref.pos[idx]
        e2 = est.vel[idx] - ref.vel[idx]
        acc, s_pos = sliding_law(self.pos, self.surface, e1, e2, e2)
        tilt = max(math.cos(est.angles[0]) * math.cos(est.angles[1]), MIN_TILT_COS)
        u4 = clip(c.m * (c.g + (ref.acc[2] + acc[0])) / tilt, 0.0, self.u4_max_n)
        phi_d = theta_d = 0.0
        if self.horizontal:
            ux, uy = (
                (c.m * (ref.acc[0] + acc[1]) / u4, c.m * (ref.acc[1] + acc[2]) / u4)
                if u4 > U4_EPS_N
                else (0.0, 0.0)
            )
            phi_d, theta_d = desired_angles(ux, uy, est.angles[2], self.sin_tilt)
        angle_ref = np.array([phi_d, theta_d, 0.0])
        # Attitude (channels phi, theta, psi) with the observer's corrections.
        e1 = est.angles - angle_ref
        e1[2] = wrap_pi(e1[2])
        alpha, s_att = sliding_law(self.att, self.surface, e1, est.rates, est.angle_dot)
        x2, x4, x6 = est.rates
        om = self.prev_omega
        ac = est.accel_corr
        u1 = (alpha[0] - c.c1 * x4 * x6 - c.s_r * c.c2 * x4 * om - ac[0]) / c.c6
        u2 = (alpha[1] - c.c3 * x2 * x6 - c.s_p * c.c4 * x2 * om - ac[1]) / c.c7
        u3 = (alpha[2] - c.c5 * x2 * x4 - ac[2]) / c.c8
        u = [float(u1), float(u2), float(u3), float(u4)]
        self.prev_omega = model.residual_omega(u, self.params)
        return Command(u=u, sliding=np.concatenate([s_att, s_pos]), angle_ref=angle_ref)


if __name__ == "__main__":
    run(Nsmc)
