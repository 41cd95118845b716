"""The quadrotor model's numbers a controller needs, from the ``params`` of the job.

Rust: ``common/src/params.rs``, ``common/src/mixing.rs``. The arithmetic is
written in the same order as the Rust code, so that the same IEEE-754
operations give the same bits.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

#: The paper's printed rotor inertia (docs/decisions.md P3), used only with ``paper_literal_jr``.
PAPER_LITERAL_JR = 1.4193

#: The default ``params`` (Rust ``QuadParams::default()``): paper Table 1 with
#: docs/decisions.md P3 and P4, and the chosen rotor constants of section 1.
DEFAULT_PARAMS: dict[str, Any] = {
    "mass_kg": 0.23,
    "arm_m": 0.215,
    "ix_kgm2": 5.136e-3,
    "iy_kgm2": 5.136e-3,
    "iz_kgm2": 1.0616e-2,
    "jr_kgm2": 1.4193e-5,
    "gravity_mps2": 9.8,
    "thrust_factor_ns2": 2.98e-6,
    "drag_torque_nms2": 1.14e-7,
    "paper_literal_gyro_sign": False,
    "paper_literal_jr": False,
}


@dataclass(frozen=True)
class Coeffs:
    """Coefficients of eq (4) with docs/decisions.md P1 and P2 applied."""

    c1: float  # (Iy - Iz)/Ix
    c2: float  # Jr/Ix
    c3: float  # (Iz - Ix)/Iy (P1)
    c4: float  # Jr/Iy
    c5: float  # (Ix - Iy)/Iz
    c6: float  # l/Ix [1/(kg m)]
    c7: float  # l/Iy
    c8: float  # l/Iz
    s_r: float  # gyroscopic sign, roll
    s_p: float  # gyroscopic sign, pitch (P2: -1)
    m: float  # mass [kg]
    g: float  # gravity [m/s^2]


def coeffs(p: Mapping[str, Any]) -> Coeffs:
    """Eq (4) coefficients from the job's ``params``."""
    jr = PAPER_LITERAL_JR if p.get("paper_literal_jr") else p["jr_kgm2"]
    ix, iy, iz, arm = p["ix_kgm2"], p["iy_kgm2"], p["iz_kgm2"], p["arm_m"]
    return Coeffs(
        c1=(iy - iz) / ix,
        c2=jr / ix,
        c3=(iz - ix) / iy,
        c4=jr / iy,
        c5=(ix - iy) / iz,
        c6=arm / ix,
        c7=arm / iy,
        c8=arm / iz,
        s_r=1.0,
        s_p=1.0 if p.get("paper_literal_gyro_sign") else -1.0,
        m=p["mass_kg"],
        g=p["gravity_mps2"],
    )


def omega_squared(u: Sequence[float], p: Mapping[str, Any]) -> list[float]:
    """Inverse of eq (2): squared rotor speeds [rad^2/s^2], each clipped at zero."""
    t = p["thrust_factor_ns2"]
    d = p["drag_torque_nms2"] / p["arm_m"]  # P5: drag torque over arm length
    a = u[0] / t
    b = u[1] / t
    c = u[2] / d
    s = u[3] / t
    even = 0.5 * (s + c)
    odd = 0.5 * (s - c)
    o2 = 0.5 * (even - a)
    o4 = 0.5 * (even + a)
    o1 = 0.5 * (odd - b)
    o3 = 0.5 * (odd + b)
    return [max(o1, 0.0), max(o2, 0.0), max(o3, 0.0), max(o4, 0.0)]


def residual_omega(u: Sequence[float], p: Mapping[str, Any]) -> float:
    """Residual rotor speed ``Omega = O2 + O4 - O1 - O3`` [rad/s] of eq (2)."""
    sq = omega_squared(u, p)
    return math.sqrt(sq[1]) + math.sqrt(sq[3]) - math.sqrt(sq[0]) - math.sqrt(sq[2])
